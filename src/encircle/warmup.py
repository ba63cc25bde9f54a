"""Compile every engine kernel into the on-disk cache (run once by the set-up step), so that a
fresh process's first ``simulate`` only loads machine code. Also removes the cached kernels
of other code versions (:func:`encircle.numerics.cache.prune`).

Usage: ``python -m encircle.warmup [--all]``

The engine's kernels are the same for every law (a law enters as the addresses of its
compiled callbacks, :mod:`encircle.numerics.callbacks`), so each is compiled once, in this
process: the laws' callbacks (about a second each), then each integrator's kernels, which
share most of theirs (the right-hand side, the output, the control memory), so they stay
in one process (split over two, the integrators took no less wall time on two cores and
1.5-1.9x the CPU). The kernels that share nothing with the engine's, the batch metrics'
and the analysis' (fixed-step), compile meanwhile in a second process where there is a
second core.

The engine's two other paths, real conditions and the large-swarm law, are specialisations
of their own that compile on first use, a minute and a half to two minutes each (both
integrators); ``--all``
compiles them too, after the rest, one process per path (for example on a cluster's
machines before a sweep).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

__all__ = ["warmup", "warmup_all", "warmup_path", "PATHS"]


def _conditions():
    import encircle

    return encircle.paper_scenario("A", -0.1).replace(
        **{"comm.period": 0.1, "comm.latency": 0.2, "comm.loss": 0.1})


def _swarm():
    from encircle.io.scenario_file import scenario_from_dict

    return scenario_from_dict({
        "initial": {"n": 60, "seed": 0, "x": [-30.0, 30.0], "y": [-30.0, 30.0],
                    "v": [8.0, 12.0], "phi": [-0.3, 0.3], "relative_to": "slots"},
        "formation": {"kind": "lattice", "spacing": 120.0}}).scenario


#: the paths ``--all`` adds: a scenario that takes each
PATHS = {"conditions": _conditions, "swarm": _swarm}


def warmup(engine: bool = True, aside: bool = True) -> float:
    """Compile (or load) the kernels; returns seconds.

    ``engine``: the laws' callbacks and each integrator's kernels, single (serial) with an
    observer and batched (parallel) without. ``aside``: the kernels that share nothing with
    those, the batch metrics' (on the arrays a batch of the engine gives them) and the
    analysis' (:func:`~encircle.paper.analysis.simulate_1d`, the observer example)."""
    t0 = time.perf_counter()
    if engine:
        _engine()
    if aside:
        _aside()
    return time.perf_counter() - t0


def _engine():
    import encircle
    from encircle.model.laws.registry import LAWS

    for law in LAWS.values():
        law.code()
    s = encircle.paper_scenario("A", -0.1)
    for method in ("adaptive", "rk4"):
        encircle.simulate(s, t_end=1.0, method=method, observer="fractional")
        encircle.simulate_many([s, s], t_end=1.0, method=method)


def _aside():
    import numpy as np

    import encircle
    from encircle.paper.analysis import simulate_1d
    from encircle.run.batch_metrics import EngineRun, batch_metrics
    from encircle.engine.layout import NSTATE
    from encircle.model.observers import observer_example

    # the metrics of sweeps and tunes, on arrays of the types a batch of the engine gives
    s = encircle.paper_scenario("A", -0.1)
    t = np.linspace(0.0, 1.0, 11)
    states = np.zeros((t.shape[0], s.n, NSTATE))
    states[:, :, 2] = 10.0
    runs = [EngineRun(s, t, states, np.zeros((t.shape[0], s.n, 2)), np.ones(t.shape[0]),
                      np.zeros((0, 3)), {}) for _ in range(2)]
    batch_metrics(runs)
    simulate_1d(-0.2, 0.3, 1.1, t_end=0.1)
    observer_example("fractional", t_end=0.1)


def warmup_path(name: str) -> float:
    """Compile the kernels of the path ``name`` of :data:`PATHS` under each integrator.
    Returns seconds."""
    import encircle

    t0 = time.perf_counter()
    s = PATHS[name]()
    for method in ("adaptive", "rk4"):
        encircle.simulate(s, t_end=0.5, method=method)
    return time.perf_counter() - t0


def warmup_all(paths=()) -> float:
    """Prune stale kernels, compile everything (:func:`warmup`: the kernels aside in a second
    process when there is a second core), then the ``paths`` of :data:`PATHS`, one process
    each, as many at a time as there are cores. Returns seconds."""
    from encircle.numerics import cache

    t0 = time.perf_counter()
    cache.prune()
    if _cores() > 1:
        aside = subprocess.Popen([sys.executable, "-m", "encircle.warmup", "--aside"])
        warmup(aside=False)
        if aside.wait() != 0:
            raise SystemExit("encircle: compiling the metrics' and analysis' kernels failed")
    else:
        warmup()
    todo, running = list(paths), []
    while todo or running:
        while todo and len(running) < _cores():
            running.append(subprocess.Popen([sys.executable, "-m", "encircle.warmup",
                                             "--path", todo.pop(0)]))
        done = running.pop(0)
        if done.wait() != 0:
            raise SystemExit(f"encircle: compiling the {done.args[-1]} path failed")
    return time.perf_counter() - t0


def _cores() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description="Compile the engine's kernels into the cache.")
    ap.add_argument("--all", action="store_true",
                    help="also the real-conditions and large-swarm paths (minutes)")
    ap.add_argument("--path", choices=sorted(PATHS), help=argparse.SUPPRESS)
    ap.add_argument("--aside", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.path:
        warmup_path(args.path)
    elif args.aside:
        warmup(engine=False)
    else:
        secs = warmup_all(sorted(PATHS) if args.all else ())
        print(f"encircle: compiled engine kernels in {secs:.1f} s")
