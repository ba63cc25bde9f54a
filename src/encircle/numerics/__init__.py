"""Layer 1, numerics: compiled building blocks that know nothing of UAVs.

The fingerprint-keyed kernel cache (:mod:`.cache`, installed on import, before any kernel is
defined), vector maths (:mod:`.vecmath`), the Runge-Kutta tableaus and small kernels
(:mod:`.kernels`), pair buffers and the law callbacks (:mod:`.pairs`, :mod:`.callbacks`), the
preconditioner (:mod:`.preconditioner`) and the fixed-step RK4 of the worked examples
(:mod:`.fixed_step`). Imports nothing of encircle but :mod:`encircle.errors`.
"""

from encircle.numerics import cache as _cache

_cache.install()

__all__: list[str] = []
