"""The compiled engine: right-hand side, integrators, batching. Internal; the public entry
points are :func:`encircle.simulate` and :func:`encircle.simulate_many`.

Layer 3, above the model: it calls the components' compiled kernels and packs nothing itself
(the run layer packs a scenario into its arrays).

Compiler options. The kernels between an integrator's loop and the law (the right-hand
side, the stages, the output, the control memory, the observer ride) allocate nothing and
are compiled with ``_nrt=False``: no reference counting of the arrays passed down at each
call, which otherwise took a third of the time of a small swarm's run. Flags are inherited
by callees that set none, so the few kernels they call that do allocate (``lambda_2``'s
eigensolver, the large-swarm law) say ``_nrt=True``, and every work array handed down is a
plain array (no container). All kernels use numpy's error model (no division checks).

Laws. A control law enters the kernels as the addresses of its two compiled C callbacks
(:mod:`encircle.numerics.callbacks`), the same type for every law, so the kernels are
compiled once for all laws and a new law compiles only its callbacks.

Vector maths. The laws' pair terms are evaluated a block of pairs at a time (:mod:`.pairs`),
so the fractional law's signed powers and the edge weights' exponentials are vectors,
computed by glibc's libmvec where the machine has it (:mod:`.vecmath`; its choice is part
of the cache's fingerprint). The in-loop ``lambda_2`` of a few agents uses Jacobi rotations
on the deflated Laplacian instead of LAPACK (:func:`.rhs.lambda2`).
"""

from __future__ import annotations

import functools
import hashlib
from pathlib import Path

from encircle.numerics import cache as _cache

__all__ = ["fingerprint"]

# modules outside the kernels whose code also decides a run's numbers
_RESULT_MODULES = ("run/simulation.py", "run/result.py", "measure/metrics.py",
                   "model/targets.py", "model/formation.py", "model/scenario.py")


@functools.lru_cache(maxsize=1)
def fingerprint() -> str:
    """A hash of the code that computes results (every kernel source and the modules that
    pack inputs and unpack results), so stored results can be matched to it: a resumed
    sweep refuses a store written by other code."""
    root = Path(__file__).resolve().parent.parent
    h = hashlib.sha256(_cache.kernel_fingerprint().encode())
    for name in _RESULT_MODULES:
        h.update(name.encode())
        h.update((root / name).read_bytes())
    return h.hexdigest()[:16]
