"""A design review of a small fixed-wing fleet around a ground vehicle: the paper's law with
fixed slots against a rotating standoff formation, ideal and under each real condition.

    python benchmarks/study_design_review.py [--quick] [--out out/bench] [--starts N]
        [--threshold M] [--fleet FILE]

The fleet is ``examples/design-review.toml``: six UAVs (airspeed 12-25 m/s, a 30 degree
bank limit, +-2 m/s^2, 30 m separation) around a vehicle on a road that drives 150 s at
8 m/s (below the UAVs' least airspeed) and then, from 180 s, at 15 m/s; 300 s, fixed-step
RK4 at 0.02 s. The file has every condition on; each condition here keeps one of them and
takes the others out (``load_scenario(..., unset=...)``):

- ``ideal``: none;
- ``wind``: 5 m/s from the north-west with 1 m/s gusts (``[wind]``);
- ``telemetry``: messages at 5 Hz, 0.1-0.3 s late, 10 % lost (``[comm]``);
- ``GPS``: each UAV's controller works from 1.5 m GPS fixes at 5 Hz, a GPS ground speed,
  and the vehicle's own GPS relayed 0.2 s late (``[noise]`` with ``feedback =
  "measured"``, ``controller.speed_source = "gps"``);
- ``all``: the file as it is.

Each under fixed slots (``formation.orbit_rate = 0``) and the file's rotating formation
(0.121 rad/s: no rate keeps the slots within 12-25 m/s around this vehicle, so ``"auto"``
is refused; this one has the least error around the 8 m/s vehicle), from the same seeded
random starts (``initial.sample = 0, 1, ...``), all in one batched
``encircle.simulate_many`` call. Per cell (:func:`table`), over the starts:

- ``formed 8``, ``formed 15``: the fraction of starts with every UAV within ``--threshold``
  of its slot over the last 30 s of the 8 m/s stretch (120-150 s) and of the 15 m/s
  stretch (270-300 s);
- ``in form 8``, ``in form 15``: the median fraction of each stretch (0-150 s, 180-300 s)
  with every UAV within the threshold;
- from ``Result.metrics(threshold, window=30)``: the medians of ``time_in_formation`` (the
  whole run) and ``window_rms_error`` (the last 30 s); ``min_separation``, the closest
  approach of any two UAVs (the least and the median over the starts) and how many starts
  came closer than ``uav.safety_radius`` (30 m); the medians of ``time_on_turn_limit``,
  ``time_on_accel_limit`` and ``peak_roll_rate``.

A second table runs ``[safety] filter = "cbf"`` in the ideal and wind conditions, and a
third the conditions with telemetry under ``comm.hold = "extrapolate"`` (each message
carried to the present at its velocity and acceleration) instead of the file's ``"hold"``.

Prints the three tables and writes ``design_review.png`` (per-start dots and the median of each
cell, fixed and rotating side by side, per condition) into ``--out``.
"""

from __future__ import annotations

import argparse
import time
import warnings
from pathlib import Path

import numpy as np

import encircle

FLEET = Path(__file__).resolve().parent.parent / "examples" / "design-review.toml"

#: condition -> the sections of the fleet file taken out for it
REAL = ("wind", "comm", "noise", "controller.speed_source")
CONDITIONS = {
    "ideal": REAL,
    "wind": ("comm", "noise", "controller.speed_source"),
    "telemetry": ("wind", "noise", "controller.speed_source"),
    "GPS": ("wind", "comm"),
    "all": (),
}
#: slots -> the overrides of the fleet file for them
SLOTS = {"fixed": ("formation.orbit_rate=0",), "rotating": ()}
#: the road's stretches (s): the vehicle at 8 m/s, then at 15 m/s
SLOW, FAST = (0.0, 150.0), (180.0, 300.0)
#: the end of each stretch over which "formed" asks every UAV to be within the threshold, s
HOLD = 30.0
#: from this time on (s) the closest approach is that of UAVs that have joined up
JOINED = 60.0

COLUMNS = ("formed 8", "formed 15", "in form 8", "in form 15", "time_in_formation",
           "window_rms_error", "min_separation", "median_separation", "closer",
           "min_separation_time", "separation after", "time_on_turn_limit",
           "time_on_accel_limit", "peak_roll_rate")


def spec(condition: str, slots: str, sample: int, t_end: float | None = None,
         extra: tuple = (), fleet: Path = FLEET):
    """The fleet file for one cell and start (a :class:`~encircle.io.scenario_file.RunSpec`)."""
    over = list(SLOTS[slots]) + [f"initial.sample={sample}"] + list(extra)
    if t_end is not None:
        over.append(f"t_end={t_end!r}")
    return encircle.load_scenario(fleet, overrides=over, unset=CONDITIONS[condition])


def run_cells(cells, samples, t_end=None, extra=(), fleet=FLEET):
    """Every (condition, slots) of ``cells`` from each start of ``samples``, one batch.

    Returns ``{(condition, slots): [Result, ...]}`` in the order of ``samples``.
    """
    specs = {c: [spec(*c, k, t_end, extra, fleet) for k in samples] for c in cells}
    flat = [s for c in cells for s in specs[c]]
    with warnings.catch_warnings():
        # fixed slots around the 8 m/s vehicle and the orbit around the 15 m/s one are
        # infeasible by design: that is what the study measures
        warnings.simplefilter("ignore", encircle.errors.InfeasibleSlotsWarning)
        warnings.simplefilter("ignore", encircle.errors.ConnectivityWarning)
        res = encircle.simulate_many([s.scenario for s in flat], **flat[0].simulate_kwargs())
    out, k = {}, 0
    for c in cells:
        out[c] = res[k:k + len(samples)]
        k += len(samples)
    return out


def in_formation(r, window, threshold):
    """The fraction of the samples of ``window = (t0, t1)`` with every UAV's formation error
    below ``threshold`` (m)."""
    w = (r.t >= window[0]) & (r.t <= window[1])
    return float(np.mean(np.max(r.formation_error[w], axis=1) < threshold))


def per_start(r, threshold=15.0):
    """The figures of one run (the columns of :func:`table` before the reduction)."""
    m = r.metrics(threshold=threshold, window=HOLD)
    return {
        "formed 8": float(in_formation(r, (SLOW[1] - HOLD, SLOW[1]), threshold) == 1.0),
        "formed 15": float(in_formation(r, (FAST[1] - HOLD, FAST[1]), threshold) == 1.0),
        "in form 8": in_formation(r, SLOW, threshold),
        "in form 15": in_formation(r, FAST, threshold),
        **{k: m[k] for k in ("time_in_formation", "window_rms_error", "min_separation",
                             "min_separation_time", "time_on_turn_limit",
                             "time_on_accel_limit", "peak_roll_rate")},
        "safety_radius": r.params.get("safety_radius", 30.0),
        "separation after": closest(r, JOINED),
    }


def closest(r, t0):
    """The least distance between two UAVs of ``r`` over the samples from ``t0`` on (m)."""
    p = r.positions[r.t >= t0, :-1]
    i, j = np.triu_indices(p.shape[1], 1)
    return float(np.min(np.linalg.norm(p[:, i] - p[:, j], axis=-1)))


def table(runs, threshold=15.0):
    """One row per cell of ``runs`` (:func:`run_cells`): the columns of :data:`COLUMNS`
    (the module's text), and ``"starts"``, the per-start figures behind them.

    Fractions of starts (``formed``) are means; ``min_separation`` is the least over the
    starts, ``median_separation`` its median, ``closer`` the number of starts closer than
    ``uav.safety_radius``, ``separation after`` the least over the starts of the closest
    approach from :data:`JOINED` on; every other column is the median over the starts.
    """
    rows = {}
    for cell, rs in runs.items():
        one = [per_start(r, threshold) for r in rs]
        col = {k: np.array([o[k] for o in one]) for k in one[0]}
        sep = col["min_separation"]
        rows[cell] = {
            "formed 8": float(col["formed 8"].mean()),
            "formed 15": float(col["formed 15"].mean()),
            **{k: float(np.median(col[k])) for k in (
                "in form 8", "in form 15", "time_in_formation", "window_rms_error",
                "min_separation_time", "time_on_turn_limit", "time_on_accel_limit",
                "peak_roll_rate")},
            "min_separation": float(sep.min()),
            "median_separation": float(np.median(sep)),
            "closer": int(np.sum(sep < col["safety_radius"])),
            "separation after": float(col["separation after"].min()),
            "starts": col,
        }
    return rows


def starts_closer(results, distance):
    """How many of ``results`` start with two UAVs closer than ``distance`` (m)."""
    k = 0
    for r in results:
        p = r.positions[0, :-1]
        d = np.hypot(*(p[:, None, :] - p[None, :, :]).transpose(2, 0, 1))
        k += int(np.min(d[np.triu_indices(len(p), 1)]) < distance)
    return k


def print_table(rows, n):
    head = ("condition  slots     formed 8/15  in form 8/15  whole  RMS 30s  closest "
            "(min/med)  at    <30m  after 60s  turn lim  accel lim  roll pk")
    print(head)
    print("                                    (median)     run    (m)      (m)"
          f"               (s)   of {n}  (min, m)   (frac)    (frac)     (rad/s)")
    for (cond, slots), r in rows.items():
        print(f"{cond:10s} {slots:9s} {r['formed 8']:4.2f}/{r['formed 15']:4.2f}    "
              f"{r['in form 8']:4.2f}/{r['in form 15']:4.2f}     {r['time_in_formation']:4.2f}  "
              f"{r['window_rms_error']:7.1f}  {r['min_separation']:5.1f}/"
              f"{r['median_separation']:5.1f}  {r['min_separation_time']:5.1f} "
              f"{r['closer']:4d}  {r['separation after']:9.1f}  {r['time_on_turn_limit']:8.2f}  "
              f"{r['time_on_accel_limit']:9.2f}  {r['peak_roll_rate']:7.2f}")


PANELS = (("in form 8", "in formation, 8 m/s stretch\n(fraction of 0-150 s)", "frac"),
          ("in form 15", "in formation, 15 m/s stretch\n(fraction of 180-300 s)", "frac"),
          ("window_rms_error",
           "RMS of the largest formation error,\nlast 30 s (m; below 0.1 at 0.1)", "log"),
          ("min_separation", "closest approach of two UAVs,\nwhole run (m)", "sep"),
          ("separation after", "closest approach of two UAVs,\nfrom 60 s on (m)", "sep"),
          ("time_on_turn_limit", "time on the bank limit\n(fraction of the run, worst UAV)",
           "frac"),
          ("time_on_accel_limit", "time on the accel limit\n(fraction of the run, worst UAV)",
           "frac"),
          ("peak_roll_rate", "peak roll rate of the bank command\n(rad/s)", "lin"))


def figure(rows, path, threshold):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    conds = list(dict.fromkeys(c for c, _ in rows))
    colours = {"fixed": "C0", "rotating": "C3"}
    fig, axes = plt.subplots(2, 4, figsize=(16, 7.5))
    rng = np.random.default_rng(0)  # the dots' horizontal jitter only
    for ax, (key, label, scale) in zip(axes.ravel(), PANELS):
        for i, c in enumerate(conds):
            for dx, s in ((-0.18, "fixed"), (0.18, "rotating")):
                y = rows[(c, s)]["starts"][key]
                if scale == "log":  # an error below 0.1 m drawn at 0.1 m (the ideal runs)
                    y = np.maximum(y, 0.1)
                x = i + dx + rng.uniform(-0.07, 0.07, y.size)
                ax.plot(x, y, "o", ms=3.5, alpha=0.45, color=colours[s], mec="none")
                ax.plot([i + dx - 0.13, i + dx + 0.13], [np.median(y)] * 2, "-",
                        color="k", lw=2.2)
        if scale == "sep":
            ax.axhline(30.0, color="0.4", ls="--", lw=1)
            ax.text(-0.45, 31.0, "30 m required", ha="left", va="bottom", fontsize=8,
                    color="0.3")
        if scale in ("sep", "log"):
            ax.set_yscale("log")
            ax.yaxis.set_major_locator(matplotlib.ticker.FixedLocator(
                [0.1, 0.3, 1, 3, 10, 20, 30, 50, 100, 200, 300]))
            ax.yaxis.set_major_formatter(matplotlib.ticker.FormatStrFormatter("%g"))
            ax.yaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        elif scale == "frac":
            ax.set_ylim(-0.04, 1.04)
        else:
            ax.set_ylim(bottom=0.0)
        ax.set_xticks(range(len(conds)), conds)
        ax.set_xlim(-0.5, len(conds) - 0.5)
        ax.set_title(label, fontsize=10)
        ax.grid(axis="y", alpha=0.3)
    handles = [plt.Line2D([], [], marker="o", ls="", color=colours[s], label=f"{s} slots")
               for s in colours] + [plt.Line2D([], [], color="k", lw=2.2, label="median")]
    n = len(rows[next(iter(rows))]["starts"]["min_separation"])
    fig.legend(handles=handles, loc="upper center", ncol=3, frameon=False,
               bbox_to_anchor=(0.5, 1.0))
    fig.suptitle(f"6 fixed-wing UAVs (12-25 m/s, 30 deg bank, 2 m/s^2) around a vehicle at 8 "
                 f"then 15 m/s: {n} starts per cell, in formation = every UAV within "
                 f"{threshold:g} m of its slot", fontsize=10, y=0.96)
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="3 starts instead of 30")
    ap.add_argument("--starts", type=int, default=None, help="the number of random starts")
    ap.add_argument("--threshold", type=float, default=15.0,
                    help="in formation: every UAV within this of its slot, m (default 15, a "
                         "tenth of the standoff radius)")
    ap.add_argument("--fleet", type=Path, default=FLEET,
                    help="the fleet file (default examples/design-review.toml; the stretches "
                         "stay 0-150 s and 180-300 s)")
    ap.add_argument("--out", default="out/bench")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    n = args.starts or (3 if args.quick else 30)
    samples = range(n)
    cells = [(c, s) for c in CONDITIONS for s in SLOTS]
    runs = run_cells(cells, samples, fleet=args.fleet)
    rows = table(runs, args.threshold)
    print(f"{args.fleet.name}: {n} starts per cell, 300 s; in formation: every UAV within "
          f"{args.threshold:g} m of its slot ({time.perf_counter() - t0:.0f} s)\n")
    print_table(rows, n)

    safe_cells = [(c, s) for c in ("ideal", "wind") for s in SLOTS]
    safe_runs = run_cells(safe_cells, samples, extra=('safety.filter="cbf"',),
                          fleet=args.fleet)
    safe = table(safe_runs, args.threshold)
    print('\n[safety] filter = "cbf" (distance = uav.safety_radius = 30 m), the same starts')
    print_table(safe, n)
    print(f"starts with two UAVs closer than 2 x 30 m at t = 0 (the filter's certificate "
          f"needs 60 m): {starts_closer(runs[('ideal', 'fixed')], 60.0)} of {n}")
    for c, rs in safe_runs.items():
        k = sum(any(e["event"] == "safety_slack" for e in r.events) for r in rs)
        print(f"{c[0]}, {c[1]} slots: {k} of {n} runs relaxed the filter's constraints "
              "(safety_slack events: the bank and accel limits could not keep every pair)")

    ext_cells = [(c, s) for c in ("telemetry", "all") for s in SLOTS]
    ext = table(run_cells(ext_cells, samples, extra=('comm.hold="extrapolate"',),
                          fleet=args.fleet), args.threshold)
    print('\ncomm.hold = "extrapolate" (each message carried to the present), the same starts')
    print_table(ext, n)

    figure(rows, out / "design_review.png", args.threshold)
    print(f"\nwrote {out / 'design_review.png'} ({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
