"""Compile every engine kernel into the on-disk cache (run once by the set-up step), so that a
fresh process's first ``simulate`` only loads machine code. Also removes the cached kernels
of other code versions (:func:`encircle.engine.cache.prune`).

Usage: ``python -m encircle.engine.warmup``

The engine's kernels are the same for every law (a law enters as the addresses of its
compiled callbacks, :mod:`encircle.engine.callbacks`), so each is compiled once, in this
one process: the laws' callbacks (about a second each), then each integrator's kernels,
which share most of theirs (the right-hand side, the output, the control memory). Splitting the integrators
over two processes was measured no faster in wall time on two cores and took 1.5-1.9x the
CPU, both processes compiling the shared kernels.
"""

from __future__ import annotations

import time

__all__ = ["warmup", "warmup_all"]


def warmup() -> float:
    """Compile (or load) the laws' callbacks and each integrator's kernels, single (serial)
    with an observer and batched (parallel) without; the batch metrics' kernels and the
    analysis' (:func:`~encircle.analysis.simulate_1d`, the observer example). Returns
    seconds."""
    import encircle
    from encircle.analysis import simulate_1d
    from encircle.batch_metrics import simulate_metrics
    from encircle.laws import LAWS
    from encircle.observers import observer_example

    t0 = time.perf_counter()
    for law in LAWS.values():
        law.code()
    s = encircle.paper_scenario("A", -0.1)
    for method in ("adaptive", "rk4"):
        encircle.simulate(s, t_end=1.0, method=method, observer="fractional")
        encircle.simulate_many([s, s], t_end=1.0, method=method)
    simulate_metrics([s, s], t_end=1.0, parallel=False)  # the metrics of sweeps and tunes
    simulate_1d(-0.2, 0.3, 1.1, t_end=0.1)
    observer_example("fractional", t_end=0.1)
    return time.perf_counter() - t0


def warmup_all() -> float:
    """Prune stale kernels, then compile everything (:func:`warmup`). Returns seconds."""
    from encircle.engine import cache

    t0 = time.perf_counter()
    cache.prune()
    warmup()
    return time.perf_counter() - t0


if __name__ == "__main__":
    print(f"encircle: compiled engine kernels in {warmup_all():.1f} s")
