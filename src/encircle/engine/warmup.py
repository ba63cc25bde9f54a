"""Compile every engine kernel into the on-disk cache (run once by the set-up step), so that a
fresh process's first ``simulate`` only loads machine code. Also removes the cached kernels
of other code versions (:func:`encircle.engine.cache.prune`).

Usage: ``python -m encircle.engine.warmup [--law NAME]``

The laws' kernels are specialised per law (the pair term is an argument of every kernel
above it), so they are compiled in one process per law, as many at a time as there are
cores; the law-independent kernels ride along, the batch metrics' with the last law and the
analysis' with the first, so the processes take about the same time. A final pass in this
process then loads them all, and compiles anything a concurrent write to a shared cache
index left out.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

__all__ = ["warmup", "warmup_all"]


def warmup(laws=None) -> float:
    """Run each law (default: all of :data:`encircle.laws.LAWS`) under each integrator,
    batched (parallel) and single (serial), with and without an observer; with the last
    law the batch metrics' kernel, with the first the analysis' kernels
    (:func:`~encircle.analysis.simulate_1d`, the observer example). Returns seconds."""
    import encircle
    from encircle.analysis import simulate_1d
    from encircle.laws import LAWS
    from encircle.observers import observer_example

    t0 = time.perf_counter()
    base = encircle.paper_scenario("A", -0.1)
    for law in (LAWS if laws is None else laws):
        s = base.replace(law=law)
        for method in ("adaptive", "rk4"):
            encircle.simulate(s, t_end=1.0, method=method, observer="fractional")
            encircle.simulate_many([s, s], t_end=1.0, method=method)
    first, last = list(LAWS)[0], list(LAWS)[-1]
    if laws is None or last in laws:  # the compiled metrics of sweeps and tunes, with the
        from encircle.batch_metrics import simulate_metrics  # last law's own (compiled) kernels

        s = base.replace(law=last)
        simulate_metrics([s, s], t_end=1.0, parallel=False)
    if laws is None or first in laws:
        simulate_1d(-0.2, 0.3, 1.1, t_end=0.1)
        observer_example("fractional", t_end=0.1)
    return time.perf_counter() - t0


def _cores() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def warmup_all() -> float:
    """Prune stale kernels, compile each law in its own process (up to one per core), then
    load everything here. Returns seconds."""
    from encircle.engine import cache
    from encircle.laws import LAWS

    t0 = time.perf_counter()
    cache.prune()
    todo = list(LAWS)
    running: list[subprocess.Popen] = []
    while todo or running:
        while todo and len(running) < _cores():
            running.append(subprocess.Popen([sys.executable, "-m", "encircle.engine.warmup",
                                             "--law", todo.pop(0)]))
        done = running.pop(0)
        if done.wait() != 0:
            raise SystemExit(f"encircle: compiling the engine failed ({done.args[-1]} law)")
    warmup()
    return time.perf_counter() - t0


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description="Compile the engine's kernels into the cache.")
    ap.add_argument("--law", help="only this law's kernels, in this process")
    args = ap.parse_args()
    if args.law:
        warmup([args.law])
    else:
        print(f"encircle: compiled engine kernels in {warmup_all():.1f} s")
