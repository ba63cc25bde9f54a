"""The set-up's one-time compile (``python -m encircle.warmup``) into a fresh cache,
with every law, against the same compile with the paper's law alone, measured in the same
run: what the plug-in laws add to the start-up.

    python benchmarks/bench_compile.py [--repeats 1]

Each compile runs in a fresh process and a fresh, temporary cache folder
(``ENCIRCLE_CACHE_DIR``); the two are alternated. Wall time and the CPU time of the process
and its children are printed. Afterwards, a fresh process's first ``simulate`` with each
law, from that cache, and the first use of each path the set-up does not compile (real
conditions, the large-swarm path: ``python -m encircle.warmup --path NAME``, each
integrator), one after the other in that cache, against issue 30's targets (the set-up
within 60 s with every path, or a path's first run within 10 s).
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time

TARGET_S = 45.0

_ONE_LAW = ("import encircle.model.laws.registry as R; "
            "R.LAWS = {'fractional': R.LAWS['fractional']}; "
            "from encircle.warmup import warmup_all; warmup_all()")
_ALL = "from encircle.warmup import warmup_all; warmup_all()"
_PATH = "from encircle.warmup import warmup_path; warmup_path({!r})"
_FIRST = ("import time, encircle; s = encircle.paper_scenario('A', -0.1); "
          "t = time.perf_counter(); encircle.simulate(s, t_end=150.0); a = time.perf_counter() - t; "
          "t = time.perf_counter(); encircle.simulate(s.replace(law='bounded'), t_end=150.0); "
          "print(a, time.perf_counter() - t)")


def _run(code: str, cache: str) -> tuple[float, float, str]:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", code], env=dict(os.environ, ENCIRCLE_CACHE_DIR=cache),
                         check=True, capture_output=True, text=True).stdout
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=1, help="alternated pairs (default 1)")
    args = ap.parse_args(argv)
    print("the set-up's one-time compile, fresh cache (python -m encircle.warmup)")
    rows = {"every law": [], "the paper's law alone": []}
    first, paths = None, {}
    for _ in range(args.repeats):
        for name, code in (("every law", _ALL), ("the paper's law alone", _ONE_LAW)):
            with tempfile.TemporaryDirectory() as cache:
                rows[name].append(_run(code, cache)[:2])
                if name == "every law" and first is None:
                    first = [float(x) for x in _run(_FIRST, cache)[2].split()]
                    paths = {p: _run(_PATH.format(p), cache)[:2] for p in ("conditions", "swarm")}
    for name, vals in rows.items():
        walls = ", ".join(f"{w:.1f}" for w, _ in vals)
        cpus = ", ".join(f"{c:.1f}" for _, c in vals)
        print(f"  {name:<24} wall {walls} s   CPU {cpus} s")
    best_all = min(w for w, _ in rows["every law"])
    best_one = min(w for w, _ in rows["the paper's law alone"])
    print(f"every law / the paper's law alone: {best_all / best_one:.2f}x wall "
          f"(plug-ins must not make start-up slower)")
    print(f"target: every law <= {TARGET_S:.0f} s: {'met' if best_all <= TARGET_S else 'NOT met'} "
          f"({best_all:.1f} s)")
    print(f"then a fresh process's first simulate (150 s): the paper's law {first[0]:.2f} s, "
          f"the bounded law next {first[1]:.2f} s (target < 1 s: "
          f"{'met' if max(first) < 1.0 else 'NOT met'})")
    for p, (wall, cpu) in paths.items():
        print(f"first use of the {p} path (both integrators), after the set-up: wall {wall:.1f} s, "
              f"CPU {cpu:.1f} s (target: a first run within 10 s: "
              f"{'met' if wall <= 10.0 else 'NOT met'})")
    whole = best_all + sum(w for w, _ in paths.values())
    print(f"the set-up with every path, one after the other: {whole:.1f} s (target 60 s: "
          f"{'met' if whole <= 60.0 else 'NOT met'})")


if __name__ == "__main__":
    main()
