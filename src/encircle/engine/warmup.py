"""Compile every engine kernel into the on-disk cache (run once by the set-up step), so that a
fresh process's first ``simulate`` only loads machine code. Also removes the cached kernels
of other code versions (:func:`encircle.engine.cache.prune`).

Usage: ``python -m encircle.engine.warmup``
"""

from __future__ import annotations

import time

__all__ = ["warmup"]


def warmup() -> float:
    """Run each law under each integrator, batched (parallel) and single (serial), with and
    without an observer. Returns seconds."""
    import encircle
    from encircle.analysis import simulate_1d
    from encircle.engine import cache
    from encircle.laws import LAWS
    from encircle.observers import observer_example

    t0 = time.perf_counter()
    cache.prune()
    base = encircle.paper_scenario("A", -0.1)
    for law in LAWS:
        s = base.replace(law=law)
        for method in ("adaptive", "rk4"):
            encircle.simulate(s, t_end=1.0, method=method, observer="fractional")
            encircle.simulate_many([s, s], t_end=1.0, method=method)
    simulate_1d(-0.2, 0.3, 1.1, t_end=0.1)
    observer_example("fractional", t_end=0.1)
    return time.perf_counter() - t0


if __name__ == "__main__":
    print(f"encircle: compiled engine kernels in {warmup():.1f} s")
