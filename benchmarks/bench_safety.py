"""W2 with the safety filter (issue 31): ``encircle sweep examples/monte-carlo-1000.toml``
with ``safety.filter = "cbf"`` against the same sweep without it, in the same benchmark
run, and the no-collision certificate over the 1000 starts.

    python benchmarks/bench_safety.py [--repeats 2] [--no-certificate]

The two sweeps are timed as whole fresh processes (:mod:`bench_sweep`'s ``time_sweep``),
best of ``--repeats``, after one warm-up each that fills numba's cache. The certificate
runs the 1000 starts with the filter through :func:`encircle.simulate_many` (100 s,
W2's tolerances, output every 0.02 s, in chunks) and takes each run's closest pair between
the samples too (cubic Hermite on the sampled positions and velocities,
``tests/test_safety_filter.py``'s ``refined_min_distance``): over the starts whose pairs
are all at least ``2 d`` apart none may come closer than ``d``; for the others it says
which the filter kept apart and which it could not (a pair that starts closer than ``d``
cannot be helped; the speed cannot drop below ``v_min``). ``--conditions`` repeats the
certificate under late and lost messages (0.1 s broadcasts, 0.3 s late, 30 % lost: the
law reads the messages, the filter the sensed states) and with one UAV per start stuck or
dropping out at a seeded time in 1-15 s (the others keep the whole pair condition against
it), each against the same starts without the filter; there a pair of which neither UAV
acts any more is not the filter's (no filter separates two UAVs that both no longer
act), and the closest pair with at least one UAV under control is reported.

    python benchmarks/bench_safety.py --lattice-crossing [--n 1024] [--taus -0.1 0.1]
        [--t-end 40] [--block 240] [--t-sample 0.05]

    python benchmarks/bench_safety.py --lattice [--repeats 2] [--t-end 100]

``--lattice`` times, instead, ``examples/lattice-1024.toml`` (1024 UAVs, 100 s adaptive, the
large-swarm path; the filter never binds there) with and without ``safety.filter = "cbf"``
in this process, alternated, best of ``--repeats`` after a short warm-up of each, on one
thread (``parallel=False``: the ratio is the filter's work, not the thread pool's), and
prints CPU and wall seconds, steps and evaluations and the ratio against the 1.5x target.

``--lattice-crossing`` runs, instead, the certificate on the large-swarm path: the lattice
of ``examples/lattice-1024.toml`` (``initial.n = --n``) started on its own slots, but each
UAV on the slot of another UAV of its block (squares of ``--block`` m of the formation
frame, a random cycle through each block's slots: :func:`crossing_start`), so that every
pair starts a lattice spacing apart (120 m, at least ``2 d``) and the paths to the slots
cross. Each ``tau`` is flown ``--t-end`` s without and with the filter (the same start,
one run at a time in this process, after a short warm-up of each), and the two arms are
printed with their ratios: CPU seconds, steps, the closest pair on the samples
(``min_separation``) and between them (:func:`refined_closest`), the pairs closer than
``d``, the slack episodes, the convergence time, the effort, the final error and the UAVs
still off their slots. Between the samples, the cubic interpolant itself errs by a few
1e-4 m where the filter switches on (the acceleration has a kink there): a pair that reads
that far below ``d`` only between 0.05 s samples is to be checked with ``--t-sample 0.01``.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "tests"))

from bench_sweep import FILE, time_sweep  # noqa: E402

TARGET_RATIO = 1.5


def filtered_file(tmp: Path) -> Path:
    """examples/monte-carlo-1000.toml with ``safety.filter = "cbf"`` in its ``[scenario]``
    (the base resolved against the examples folder)."""
    text = FILE.read_text()
    text = text.replace('base = "paper-A.toml"', f'base = "{(FILE.parent / "paper-A.toml").as_posix()}"')
    text = text.replace("[scenario]\n", '[scenario]\nsafety.filter = "cbf"\n', 1)
    text = text.replace('name = "monte-carlo-1000"', 'name = "monte-carlo-1000-cbf"')
    out = tmp / "monte-carlo-1000-cbf.toml"
    out.write_text(text)
    return out


def _faults(count: int, seed: int = 5):
    """One fault per start: a random UAV stuck or dropping out at a time in 1-15 s."""
    from encircle.model.faults import Fault, Faults

    rng = np.random.default_rng(seed)
    return [Faults(faults=(Fault(uav=int(rng.integers(1, 5)), t=float(rng.uniform(1, 15)),
                                 kind=str(rng.choice(["stuck", "drop"]))),))
            for _ in range(count)]


def _controlled_closest(r, s) -> float:
    """The closest sampled pair with at least one UAV whose filter still acts."""
    from encircle.engine.safety_filter import filter_acts
    from encircle.measure.separation import pair_distances

    d = pair_distances(r.positions[:, :s.n])
    acts = filter_acts(s, r.t)
    if acts is not None:
        i, j = np.triu_indices(s.n, 1)
        d = np.where((acts[:, i] > 0) | (acts[:, j] > 0), d, np.inf)
    return float(d.min())


def certificate(chunk: int = 100, condition: str = "ideal", filt: str = "cbf") -> pd.DataFrame:
    """The W2 starts with ``safety.filter = filt`` under ``condition`` ("ideal",
    "messages" or "faults"): per start, the closest pair at the start, ``d``, the closest
    approach (between the samples; under faults, of the pairs with a UAV under control, on
    the samples) and the slack episodes."""
    import encircle
    from encircle.measure.separation import pair_distances
    from encircle.model.comm import Comm
    from encircle.studies.sweep import load_sweep
    from test_safety_filter import refined_min_distance

    sw = load_sweep(FILE)
    specs = [sw.run_spec(r) for r in range(sw.n_runs)]
    faults = _faults(len(specs))
    rows = []
    for a in range(0, len(specs), chunk):
        part = specs[a:a + chunk]
        scen = []
        for k, s in enumerate(part):
            ch = {"safety.filter": filt}
            if condition == "messages":
                ch["comm"] = Comm(period=0.1, latency=0.3, loss=0.3, seed=2)
            elif condition == "faults":
                ch["faults"] = faults[a + k]
            scen.append(s.scenario.replace(**ch, name=s.scenario.name))
        res = encircle.simulate_many(scen, t_end=part[0].t_end, rtol=1e-6, atol=1e-6,
                                     t_sample=0.02)
        for s, r in zip(scen, res):
            d = s.safety.distance or s.uav.safety_radius
            start = pair_distances(s.initial[None, :, :2]).min()
            near = (_controlled_closest(r, s) if condition == "faults"
                    else refined_min_distance(r, s.n))
            rows.append({"start": start, "d": d, "closest": near,
                         "slack": sum(e["event"] == "safety_slack" for e in r.events)})
    return pd.DataFrame(rows)


def report(cert: pd.DataFrame, label: str, seconds: float) -> None:
    """Print the certificate's line for one table of :func:`certificate`."""
    far = cert["start"] >= 2 * cert["d"]
    ok = cert["closest"] >= cert["d"] * (1 - 1e-5)
    clean = far & (cert["slack"] == 0)
    print(f"certificate, {label}, over {len(cert)} starts ({seconds:.0f} s): "
          f"{int(far.sum())} start with every pair >= 2 d apart, of which "
          f"{int((far & ~ok).sum())} come closer than d (closest "
          f"{cert.loc[far, 'closest'].min():.6g} m; without a slack episode "
          f"{cert.loc[clean, 'closest'].min():.6g} m); of the {int((~far).sum())} others, "
          f"{int((~far & ok).sum())} kept >= d, {int((~far & ~ok).sum())} not (closest "
          f"{cert.loc[~far, 'closest'].min():.4g} m; {int((cert['start'] < cert['d']).sum())} "
          f"start closer than d); runs with slack episodes: {int((cert['slack'] > 0).sum())}")


LATTICE = HERE.parent / "examples" / "lattice-1024.toml"


def crossing_start(n: int = 1024, block: float = 240.0, seed: int = 0):
    """The lattice of ``examples/lattice-1024.toml`` with ``n`` UAVs, started on its own
    slots with each UAV on the slot of another of its block: the formation frame is cut into
    squares of side ``block`` m, and each square's UAVs, in a random order (``seed``), start
    each on the slot of the one before it (a single cycle, so none starts on its own slot
    unless it is alone in its square). Speeds and headings are the file's draws. Returns
    the :class:`~encircle.io.scenario_file.RunSpec` of the file and the scenario with that
    start."""
    import encircle

    spec = encircle.load_scenario(LATTICE, overrides=[f"initial.n={n}"])
    s = spec.scenario
    off = s.formation.offsets
    cell = np.floor(off / block).astype(np.int64)
    _, key = np.unique(cell, axis=0, return_inverse=True)
    rng = np.random.default_rng(seed)
    slot = np.arange(n)
    for k in range(key.max() + 1):
        order = rng.permutation(np.flatnonzero(key.ravel() == k))
        slot[order] = np.roll(order, 1)  # UAV order[m] starts on slot order[m - 1]
    p0 = s.target.sample(np.zeros(1))[0][0]
    init = s.initial.copy()
    init[:, :2] = p0 + off[slot]
    return spec, s.replace(initial=init, name=f"lattice-crossing-{n}")


def refined_closest(r, n: int, d: float):
    """The closest UAV pair of a run between its samples too, on any number of UAVs:
    the pairs within ``2 d`` at either end of a sample interval (a k-d tree per sample; a
    pair below ``d`` inside the interval is within ``d + v h`` of one end, so the output
    step must keep ``2 v_max h <= d``) are refined on the positions' cubic Hermite
    interpolant (``tests/test_safety_filter.py``'s ``refined_min_distance``, there over
    every pair). Returns ``(closest m, {(i, j): closest m of each pair found within 2 d})``
    (0-based UAVs, ``i < j``)."""
    from scipy.spatial import cKDTree

    t, p = r.t, r.positions[:, :n]
    vel = r.speeds[:, :n, None] * np.stack([np.cos(r.headings[:, :n]),
                                            np.sin(r.headings[:, :n])], -1)
    near = [cKDTree(p[k]).query_pairs(2 * d, output_type="ndarray") for k in range(len(t))]
    s = np.linspace(0, 1, 64)[:, None, None]
    h00, h10, h01, h11 = (2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2,
                          s**3 - s**2)
    pairs: dict = {}
    for k in range(len(t) - 1):
        q = np.concatenate([near[k], near[k + 1]]).reshape(-1, 2)
        if not len(q):
            continue
        i, j = np.unique(q, axis=0).T
        h = t[k + 1] - t[k]
        x = (h00 * (p[k, i] - p[k, j]) + h10 * h * (vel[k, i] - vel[k, j])
             + h01 * (p[k + 1, i] - p[k + 1, j]) + h11 * h * (vel[k + 1, i] - vel[k + 1, j]))
        dist = np.hypot(x[..., 0], x[..., 1]).min(axis=0)
        for a, b, e in zip(i.tolist(), j.tolist(), dist.tolist()):
            if e < pairs.get((a, b), np.inf):
                pairs[(a, b)] = e
    if not pairs:  # no pair ever within 2 d: the closest sample is the answer
        from encircle.measure.separation import closest

        return float(closest(p).min()), pairs
    return min(pairs.values()), pairs


def crossing_arm(s, t_end: float, t_sample: float) -> dict:
    """One run of the crossing start ``s``: its CPU seconds, integrator counts, separation
    (sampled and refined) and formation metrics."""
    import encircle

    d = s.safety.distance or s.uav.safety_radius
    c0 = time.process_time()
    w0 = time.perf_counter()
    r = encircle.simulate(s, t_end=t_end, rtol=1e-6, atol=1e-6, t_sample=t_sample,
                          lambda2_every=10**6)  # lambda_2 once: the certificate needs none
    cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    m = r.metrics()
    near, pairs = refined_closest(r, s.n, d)
    ca = [e for e in r.events if e["event"] == "close_approach"]
    slack = [e for e in r.events if e["event"] == "safety_slack"]
    return {"cpu": cpu, "wall": wall, "path": r.integrator["path"],
            "steps": r.integrator["steps"], "evaluations": r.integrator["rhs_evaluations"],
            "sampled": m["min_separation"], "refined": near,
            "pairs_sampled": len({(e["uav"], e["other"]) for e in ca}),
            "pairs_refined": sum(v < d for v in pairs.values()),
            "pairs_below_tol": sum(v < d * (1 - 1e-5) for v in pairs.values()),
            "slack": len(slack), "slack_max": max((e["slack"] for e in slack), default=0.0),
            "convergence_time": m["convergence_time"], "effort": m["effort"],
            "final_error": m["final_error"], "d": d,
            "off_slot": int((r.formation_error[-1] > 1.0).sum())}


def lattice_crossing(n: int, taus, t_end: float, block: float, t_sample: float = 0.05):
    """Print the crossing certificate's two arms per ``tau`` and their ratios."""
    _, base = crossing_start(n, block)
    p = base.initial[:, :2]
    i, j = np.triu_indices(n, 1)
    start = float(np.hypot(*(p[i] - p[j]).T).min())
    off = base.formation.offsets
    moved = np.linalg.norm(p - base.target.sample(np.zeros(1))[0][0] - off, axis=1)
    load0 = os.getloadavg()
    print(f"lattice crossing: {n} UAVs of examples/lattice-1024.toml, each started on another "
          f"slot of its {block:g} m block ({int((moved > 0).sum())} moved, mean "
          f"{moved.mean():.0f} m, at most {moved.max():.0f} m from their slots); closest pair "
          f"at the start {start:.1f} m; {t_end:g} s, rtol = atol = 1e-6, output every "
          f"{t_sample:g} s; load {load0[0]:.2f}")
    for arm in ("none", "cbf"):  # the kernels of both arms from the cache, not timed
        crossing_arm(base.replace(**{"safety.filter": arm}), 0.2, t_sample)
    rows = (("cpu", "CPU s", True), ("wall", "wall s", True), ("steps", "steps", True),
            ("evaluations", "evaluations", True),
            ("sampled", "closest pair, samples (min_separation) m", False),
            ("refined", "closest pair, between samples m", False),
            ("pairs_sampled", "pairs closer than d, samples (close_approaches)", False),
            ("pairs_refined", "pairs closer than d, between samples", False),
            ("pairs_below_tol", "  of which by more than 1e-5 d", False),
            ("slack", "slack episodes", False), ("slack_max", "largest slack", False),
            ("convergence_time", "convergence time s", True), ("effort", "effort m/s", True),
            ("final_error", "final error m", True),
            ("off_slot", "UAVs more than 1 m off their slot at the end", False))
    for tau in taus:
        row = {arm: crossing_arm(base.replace(**{"controller.tau": tau, "safety.filter": arm}),
                                 t_end, t_sample) for arm in ("none", "cbf")}
        a, b = row["none"], row["cbf"]
        head = f"tau = {tau:g} ({a['path']} path, d = {a['d']:g} m)"
        print(f"  {head:<50}{'none':>14}{'cbf':>14}{'cbf / none':>12}")
        for key, label, ratio in rows:
            r = f"{b[key] / a[key]:12.3g}" if ratio and a[key] else ""
            print(f"    {label:<48}{a[key]:>14.6g}{b[key]:>14.6g}{r}")
    load1 = os.getloadavg()
    print(f"  load at the end {load1[0]:.2f} (1 min), {load1[1]:.2f} (5 min)")


def lattice_arm(filt: str, t_end: float) -> dict:
    """One run of ``examples/lattice-1024.toml`` with ``safety.filter = filt`` for ``t_end``
    s, as the file sets it up, on one thread: CPU and wall seconds, steps, evaluations."""
    import encircle

    spec = encircle.load_scenario(LATTICE, overrides=[f"safety.filter={filt}"])
    c0, w0 = time.process_time(), time.perf_counter()
    r = encircle.simulate(spec.scenario, t_end=t_end, method=spec.integrator,
                          t_sample=spec.t_sample, parallel=False)
    return {"cpu": time.process_time() - c0, "wall": time.perf_counter() - w0,
            "steps": r.integrator["steps"], "rejected": r.integrator["rejected"],
            "evaluations": r.integrator["rhs_evaluations"],
            "slack": sum(e["event"] == "safety_slack" for e in r.events),
            "closest": r.metrics()["min_separation"]}


def lattice(repeats: int, t_end: float) -> float:
    """Print ``--lattice``'s two arms (best of ``repeats``, alternated) and their ratio;
    returns the CPU ratio."""
    for arm in ("none", "cbf"):  # the kernels of both arms from the cache, not timed
        lattice_arm(arm, 0.5)
    load0 = os.getloadavg()
    runs = {"none": [], "cbf": []}
    for _ in range(repeats):
        for arm in ("none", "cbf"):
            runs[arm].append(lattice_arm(arm, t_end))
    load1 = os.getloadavg()
    best = {arm: min(rs, key=lambda r: r["cpu"]) for arm, rs in runs.items()}
    print(f"examples/lattice-1024.toml, {t_end:g} s, safety.filter = 'cbf' vs none (one "
          f"thread, best of {repeats}, alternated; load {load0[0]:.2f} at the start, "
          f"{load1[0]:.2f} at the end)")
    for arm in ("none", "cbf"):
        b = best[arm]
        each = ", ".join(f"{r['cpu']:.2f}" for r in runs[arm])
        print(f"  {arm:>4}: {b['cpu']:6.2f} s CPU (runs {each}), {b['wall']:6.2f} s wall; "
              f"{b['steps']} steps ({b['rejected']} rejected), {b['evaluations']} evaluations; closest pair {b['closest']:.1f} m, "
              f"{b['slack']} slack episodes")
    a, b = best["none"], best["cbf"]
    ratio = b["cpu"] / a["cpu"]
    print(f"  cbf / none: {ratio:.2f}x CPU, {b['wall'] / a['wall']:.2f}x wall, "
          f"{b['steps'] / a['steps']:.2f}x steps, {b['evaluations'] / a['evaluations']:.2f}x "
          f"evaluations, {b['cpu'] / b['evaluations'] / (a['cpu'] / a['evaluations']):.2f}x "
          f"CPU per evaluation (target <= {TARGET_RATIO:g}x: "
          f"{'met' if ratio <= TARGET_RATIO else 'NOT met'})")
    return ratio


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=2,
                    help="timed sweeps (--lattice: runs of each arm), best kept")
    ap.add_argument("--no-certificate", action="store_true")
    ap.add_argument("--conditions", action="store_true",
                    help="the certificate under messages and faults too")
    ap.add_argument("--lattice-crossing", action="store_true",
                    help="only the certificate on the crossing lattice (large-swarm path)")
    ap.add_argument("--lattice", action="store_true",
                    help="only examples/lattice-1024.toml with and without the filter")
    ap.add_argument("--n", type=int, default=1024, help="UAVs of the crossing lattice")
    ap.add_argument("--taus", type=float, nargs="+", default=[-0.1, 0.1])
    ap.add_argument("--t-end", type=float, default=None,
                    help="horizon, s (--lattice-crossing: 40, --lattice: 100)")
    ap.add_argument("--block", type=float, default=240.0, help="crossing block side, m")
    ap.add_argument("--t-sample", type=float, default=0.05,
                    help="crossing output step, s (at most d / (2 v_max))")
    args = ap.parse_args(argv)
    if args.lattice_crossing:
        lattice_crossing(args.n, args.taus, 40.0 if args.t_end is None else args.t_end,
                         args.block, args.t_sample)
        return 0
    if args.lattice:
        lattice(args.repeats, 100.0 if args.t_end is None else args.t_end)
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        cbf = filtered_file(tmp)
        out = tmp / "mc"
        warm_plain = time_sweep(out)
        plain = min(time_sweep(out) for _ in range(args.repeats))
        t_plain = pd.read_parquet(out / "summary.parquet")
        out_cbf = tmp / "mc-cbf"
        import bench_sweep

        bench_sweep.FILE = cbf  # time_sweep sweeps bench_sweep.FILE
        warm_cbf = time_sweep(out_cbf)
        filt = min(time_sweep(out_cbf) for _ in range(args.repeats))
        t_cbf = pd.read_parquet(out_cbf / "summary.parquet")
        bench_sweep.FILE = FILE
    ratio = filt / plain
    print("W2: encircle sweep examples/monte-carlo-1000.toml, safety.filter = 'cbf' vs none")
    print(f"  none: {plain:7.2f} s   cbf: {filt:7.2f} s   (best of {args.repeats}; warm-ups "
          f"{warm_plain:.1f} / {warm_cbf:.1f} s)  ratio {ratio:.2f}x (target <= "
          f"{TARGET_RATIO:g}x: {'met' if ratio <= TARGET_RATIO else 'NOT met'})")
    for col in ("convergence_time", "final_error", "effort", "min_separation"):
        if col in t_plain and col in t_cbf:
            a, b = t_plain[col].to_numpy(float), t_cbf[col].to_numpy(float)
            print(f"  {col:>18}: median none {np.nanmedian(a):.4g}, cbf {np.nanmedian(b):.4g};"
                  f" max none {np.nanmax(a):.4g}, cbf {np.nanmax(b):.4g}")
    if "min_separation" in t_plain:
        for r in (10.0, 5.0, 1.0):
            print(f"  runs with a sampled pair closer than {r:g} m: none "
                  f"{int((t_plain['min_separation'] < r).sum())}, cbf "
                  f"{int((t_cbf['min_separation'] < r).sum())}")
    if args.no_certificate:
        return 0
    t0 = time.perf_counter()
    report(certificate(), "ideal", time.perf_counter() - t0)
    if args.conditions:
        for cond in ("messages", "faults"):
            t0 = time.perf_counter()
            base = certificate(condition=cond, filt="none")
            t1 = time.perf_counter()
            cert = certificate(condition=cond)
            t2 = time.perf_counter()
            print(f"{cond}: without the filter {int((base['closest'] < base['d']).sum())} of "
                  f"{len(base)} runs come closer than d (closest {base['closest'].min():.3g} m;"
                  f" {t1 - t0:.0f} s), with it {int((cert['closest'] < cert['d']).sum())} "
                  f"({t2 - t1:.0f} s, {(t2 - t1) / (t1 - t0):.2f}x)")
            report(cert, cond, t2 - t1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
