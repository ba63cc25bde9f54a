"""What a run will cost, estimated before it runs, so that the page refuses (or runs in the
background) what would stall it.

The estimate is a sum of terms linear in a few coefficients, each the cost of one kind of
work, over counts read from the run spec alone (nothing is simulated)::

    seconds = C_FIXED
            + W (C_DENSE_N n + C_DENSE_N2 n^2)          n <= 56: the dense law
            + W (C_SPARSE_N n + C_SPARSE_ND n d)        n > 56: neighbour lists, CG
            + C_OBSERVER n t_end / observer_dt          an observer alongside the run
            + C_OUTPUT T n                              samples, metrics, the result
            + L (C_L2_N2 n^2 + C_L2_EDGE n d / 2)       n > 56: lambda_2 by eigsh, L times

with ``n`` UAVs, ``d`` neighbours per UAV within ``R`` (the larger of the start's and the
slots' mean, counted by a k-d tree), ``T`` output samples, ``L = ceil(T / lambda2_every)``
and ``W`` the right-hand-side evaluations, ``rhs = 7.3 steps`` (adaptive; ``4 steps`` and a
weight 0.4 for rk4, whose steps carry no error control), from a model of the steps:

* adaptive, ideal: ``steps = (45 + 2.3 t_end + 1.2 d) (1e-6 / rtol)^(1/5)`` (the initial
  transient, then a step rate that grows with the coupling ``d``; a fifth-order pair);
* messages (``comm.period = p``) add ``t_end max(r / p, min(4.5 / p, 15))`` steps, ``r``
  the instants a period the integrator cuts its steps at (1; 2 when the reads, ``t +
  latency``, fall between the broadcasts): a few steps after each instant while the period
  is long, one step an instant once it is short; gusts add ``t_end min(0.6 / gust_period,
  15)`` (their table's kinks);
* the observer in the loop with a fractional observer (finite-time, stiff) takes
  ``t_end (60 + 1.9 d)`` steps (a linear one costs as the ideal run);
* noise the law reads, held at ``noise.period = q`` (each sample a jump the integrator
  cuts its steps at), adds ``2.5 t_end / q`` steps with measured feedback
  (``noise.feedback = "measured"``) and position, heading or continuous target noise,
  ``1.5 t_end / q`` with a noisy GPS speed (``noise.speed_std > 0``), and a target sampled
  every ``noise.target_period = s`` with noise ``t_end max(2.5 / s, min(22 / s, 25))``;
  a zero-order hold (``controller.sample_period = Ts``) adds ``t_end / Ts`` (read off 4
  UAVs over 60 s, within 30 % of the measured steps);
* rk4: ``t_end / dt`` steps.

Calibration. The coefficients are fitted (non-negative least squares on relative error,
:func:`fit`) to the timed runs of :data:`CASES` (:func:`calibrate`, with the measured
right-hand-side counts, so that the fit does not inherit the step model's error); the step
model's constants were read off the same runs (within 25 % of the measured steps). The coefficients in use are the
mean of two calibrations on the reference machine (2 cores shared with other work, whose
load made the same run vary up to threefold between calibrations): over :data:`CASES`
(0.01 s to 2.6 s) each fit's estimates were within a factor 1.7 of its measured times, the
median ratio 1.0, which is what refusing runs of "more than about a second" needs. To
recalibrate on another machine::

    python -m encircle.explore.cost          # times CASES (about a minute), prints the fit

The page also scales every estimate by the median ratio measured / estimated of its last
runs (:func:`machine_factor`, clamped to [0.5, 3]), so a slower or busier machine refuses
sooner.

What the estimate leaves out: the first run of an engine path in a worker process loads its
compiled code (about a second) or, with a cold on-disk cache, compiles it (a minute or
more); the page runs those in the background with a cancel (:mod:`.runner`), it does not
refuse them.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

__all__ = ["BUDGET", "MAX_BACKGROUND", "COEFFICIENTS", "CASES", "Estimate", "features",
           "estimate", "engine_path", "fits", "seconds_with", "culprit", "lambda2_every_fit",
           "machine_factor", "describe",
           "calibrate", "fit", "main"]

#: the page runs at once what it estimates to take at most this long (s); beyond, it refuses,
#: or runs in the background when asked to
BUDGET = 1.0
#: never run what is estimated to take longer than this (s), even in the background: that is
#: ``encircle run``'s work
MAX_BACKGROUND = 900.0

#: the cost of each kind of work, s per unit (see the module docstring); fitted by :func:`fit`
#: to :func:`calibrate`'s runs on the reference machine
COEFFICIENTS = {
    "C_FIXED": 2.0e-3,
    "C_DENSE_N": 4.0e-7,
    "C_DENSE_N2": 5.4e-8,
    "C_SPARSE_N": 4.1e-6,
    "C_SPARSE_ND": 1.0e-8,
    "C_OBSERVER": 3.7e-7,
    "C_OUTPUT": 7.0e-7,
    "C_L2_N2": 1.9e-7,
    "C_L2_EDGE": 2.0e-7,
}
#: right-hand-side evaluations per step, and the weight of one (adaptive: the error
#: estimate and the dense output; rk4: neither)
_RHS_PER_STEP = {"adaptive": 7.3, "rk4": 4.0}
_RHS_WEIGHT = {"adaptive": 1.0, "rk4": 0.4}
#: past this many UAVs the neighbour count is not worth counting: such a run is refused
#: whatever it is (the count itself would take a while)
_COUNT_MAX_N = 50_000


@dataclass(frozen=True)
class Estimate:
    """The cost model's answer for one run.

    Attributes
    ----------
    seconds : float
        Estimated wall time in the worker.
    steps : float
        Estimated integrator steps.
    terms : dict
        Seconds by kind of work (``engine``, ``observer``, ``output``, ``lambda2``).
    feats : dict
        The counts the estimate used (:func:`features`).
    """

    seconds: float
    steps: float
    terms: dict
    feats: dict


def _mean_neighbours(points: np.ndarray, R: float) -> float:
    """Mean number of other points within ``R`` of each (a k-d tree counts the pairs without
    listing them)."""
    from scipy.spatial import cKDTree

    n = points.shape[0]
    if n < 2:
        return 0.0
    tree = cKDTree(points)
    return float(tree.count_neighbors(tree, R) - n) / n


def engine_path(spec) -> str:
    """The engine specialisation a run spec takes: ``method/dense|sparse/ideal|cond`` (the
    first run of each in a process loads, or compiles, its code)."""
    from encircle.model.limits import DENSE_MAX_N

    path = getattr(spec, "path", "auto")
    sparse = path == "sparse" or (path != "dense" and spec.scenario.n > DENSE_MAX_N)
    return (f"{spec.method}/{'sparse' if sparse else 'dense'}/"
            f"{'cond' if spec.scenario.conditioned else 'ideal'}")


def features(spec) -> dict:
    """The counts the cost model reads from a run spec (:class:`~encircle.io.scenario_file.RunSpec`)."""
    from encircle.run.simulation import sample_times

    s = spec.scenario
    n = s.n
    if n <= _COUNT_MAX_N:
        d = max(_mean_neighbours(s.initial[:, :2], s.graph.R),
                _mean_neighbours(np.asarray(s.formation.offsets, float), s.graph.R))
    else:
        d = float(n - 1)
    T = int(sample_times(spec.t_end, spec.t_sample).size)
    integ = spec.integrator
    obs = s.observer
    return dict(
        n=n, d=d, t_end=float(spec.t_end), T=T, method=spec.method,
        path=getattr(spec, "path", "auto"), sparse=engine_path(spec).split("/")[1] == "sparse",
        dt=getattr(integ, "dt", None), rtol=getattr(integ, "rtol", None),
        observer_dt=getattr(integ, "observer_dt", 0.002),
        period=s.comm.period, latency=s.comm.latency,
        gust_period=s.wind.gust_period if s.wind.gust_std > 0 else None,
        observer=None if obs is None else ("linear" if obs.tau_o == 0 else "fractional"),
        in_loop=s.controller.speed_source == "observer",
        lambda2_every=int(getattr(spec, "lambda2_every", 1) or 1),
        **_noise_features(s))


def _noise_features(s) -> dict:
    """The held noise the law reads (``noise_rate``, jumps the integrator meets a second,
    weighted by the steps each costs; ``noise_knob``, the control most of it comes from)
    and the zero-order hold's period (``hold``, s; 0: continuous control)."""
    nz = s.noise
    rate, knob = 0.0, "feedback"
    if nz.measured:
        own = nz.position_std > 0 or nz.heading_std > 0
        target = nz.target_position_std > 0 or nz.target_velocity_std > 0
        if own or (target and nz.target_period is None):
            rate += 2.5 / nz.period
        if target and nz.target_period is not None:
            p = nz.target_period
            rate += max(2.5 / p, min(22.0 / p, 25.0))
    if s.controller.speed_source == "gps" and nz.speed_std > 0:
        if rate < 1.5 / nz.period:
            knob = "speed_std"
        rate += 1.5 / nz.period
    return dict(noise_rate=rate, noise_knob=knob, hold=s.controller.sample_period or 0.0)


def _steps(f: dict) -> dict:
    """Estimated steps, by cause: ``base``, ``comm``, ``gusts`` (adaptive), or the fixed
    grid (rk4); ``loop``: the observer in the loop's extra."""
    t_end, d = f["t_end"], f["d"]
    if f["method"] == "rk4":
        return {"base": math.ceil(t_end / f["dt"] - 1e-9), "comm": 0.0, "gusts": 0.0, "loop": 0.0,
                "noise": 0.0, "hold": 0.0}
    rtol = f["rtol"] or 1e-6
    base = (45.0 + 2.3 * t_end + 1.2 * d) * (1e-6 / rtol) ** 0.2
    comm = gusts = loop = 0.0
    p = f["period"]
    if p > 0:
        k = f["latency"] / p
        instants = (2.0 if abs(k - round(k)) > 1e-9 else 1.0) / p  # broadcasts and reads a second
        comm = t_end * max(instants, min(4.5 / p, 15.0))
    if f["gust_period"]:
        gusts = t_end * min(0.6 / f["gust_period"], 15.0)
    noise = t_end * f.get("noise_rate", 0.0)
    hold = t_end / f["hold"] if f.get("hold") else 0.0
    if f["in_loop"] and f["observer"] == "fractional":
        loop = max(0.0, t_end * (60.0 + 1.9 * d) - base - comm - gusts - noise - hold)
    return {"base": base, "comm": comm, "gusts": gusts, "loop": loop, "noise": noise,
            "hold": hold}


def _terms(f: dict, rhs: float, coef: dict) -> dict:
    """Seconds by kind of work, for ``rhs`` right-hand-side evaluations."""
    n, d = f["n"], f["d"]
    W = rhs * _RHS_WEIGHT[f["method"]]
    if f["sparse"]:
        engine = W * (coef["C_SPARSE_N"] * n + coef["C_SPARSE_ND"] * n * d)
        L = math.ceil(f["T"] / max(1, f["lambda2_every"]))
        lam = L * (coef["C_L2_N2"] * n * n + coef["C_L2_EDGE"] * n * d / 2)
    else:
        engine = W * (coef["C_DENSE_N"] * n + coef["C_DENSE_N2"] * n * n)
        lam = 0.0
    obs = coef["C_OBSERVER"] * n * f["t_end"] / f["observer_dt"] \
        if f["observer"] is not None and not f["in_loop"] else 0.0
    return {"fixed": coef["C_FIXED"], "engine": engine, "observer": obs,
            "output": coef["C_OUTPUT"] * f["T"] * n, "lambda2": lam}


def estimate(spec, factor: float = 1.0, coef: dict | None = None) -> Estimate:
    """The estimated cost of one run spec, times ``factor`` (:func:`machine_factor`)."""
    f = features(spec)
    steps = _steps(f)
    total = sum(steps.values())
    terms = _terms(f, _RHS_PER_STEP[f["method"]] * total, coef or COEFFICIENTS)
    return Estimate(seconds=factor * sum(terms.values()), steps=total,
                    terms={k: factor * v for k, v in terms.items()}, feats=dict(f, **{
                        f"steps_{k}": v for k, v in steps.items()}))


def _seconds(f: dict, coef: dict | None = None) -> float:
    """The estimate of a run from its counts alone (``f`` as :func:`features` gives)."""
    steps = sum(_steps(f).values())
    return sum(_terms(f, _RHS_PER_STEP[f["method"]] * steps, coef or COEFFICIENTS).values())


def seconds_with(est: Estimate, factor: float = 1.0, **changes) -> float:
    """The estimate of ``est``'s run with some of its counts changed (:func:`features`'
    names: ``rtol``, ``lambda2_every``, ``t_end``, ...), times ``factor``."""
    return factor * _seconds(dict(est.feats, **changes))


def _largest(fits, lo: float, hi: float, integer: bool) -> float:
    """The largest x in [lo, hi] with ``fits(x)`` (monotone: fits at lo, not at hi), by
    bisection; ``lo`` when nothing larger fits."""
    for _ in range(40):
        mid = (lo + hi) / 2
        if integer:
            mid = math.floor(mid)
            if mid <= lo:
                break
        (lo, hi) = (mid, hi) if fits(mid) else (lo, mid)
        if not integer and hi - lo < 1e-3 * hi:
            break
    return lo


def fits(est: Estimate, budget: float, factor: float = 1.0) -> dict:
    """What would fit in ``budget`` seconds with the rest of the run unchanged:
    ``{"n": the most UAVs (0: not even one), "t_end": the longest horizon in s (0: none)}``
    (the neighbour count held, capped at ``n - 1``; the samples scaled with the horizon)."""
    f = est.feats

    from encircle.model.limits import DENSE_MAX_N

    def at_n(n):
        sparse = f["path"] == "sparse" or (f["path"] != "dense" and n > DENSE_MAX_N)
        return factor * _seconds(dict(f, n=int(n), d=min(f["d"], n - 1), sparse=sparse)) \
            <= budget

    def at_t(t):
        return factor * _seconds(dict(f, t_end=t, T=max(2, math.ceil(f["T"] * t / f["t_end"])))) \
            <= budget

    n = _largest(at_n, 1, f["n"], True) if at_n(1) else 0
    t = _largest(at_t, 0.0, f["t_end"], False) if at_t(1e-3 * f["t_end"]) else 0.0
    return {"n": int(n), "t_end": float(t)}


def culprit(est: Estimate) -> str:
    """The knob the cost comes from most (its message goes beside it): a real condition
    that makes most of the steps (``speed_source``, ``comm_period``, ``gust_std``), the
    large-swarm path's ``lambda_2`` when it is most of the time (``lambda2_every``), else
    ``n`` for a large swarm or ``t_end``."""
    f = est.feats
    for knob, key in (("speed_source", "steps_loop"), ("comm_period", "steps_comm"),
                      ("gust_std", "steps_gusts"), (f.get("noise_knob"), "steps_noise"),
                      ("sample_period", "steps_hold")):
        if f[key] > 0.5 * est.steps:
            return knob
    if est.terms["lambda2"] > 0.5 * est.seconds:
        return "lambda2_every"
    return "n" if f["n"] > 16 else "t_end"


def lambda2_every_fit(est: Estimate, budget: float, factor: float = 1.0) -> int | None:
    """The smallest ``integrator.lambda2_every`` that brings the run within ``budget``
    (None: none does)."""
    f = est.feats
    for every in (2, 3, 5, 10, 20, 50, 100, 200, 500, 1000):
        if factor * _seconds(dict(f, lambda2_every=every)) <= budget:
            return every
    return None


def machine_factor(timings) -> float:
    """How much slower (or faster) this machine is than the model: the median of measured /
    estimated seconds over ``timings`` (pairs ``(estimated, measured)`` of runs estimated at
    0.05 s or more), clamped to [0.5, 3]; 1 without any."""
    r = [m / e for e, m in timings if e >= 0.05 and m > 0]
    if not r:
        return 1.0
    return float(min(3.0, max(0.5, np.median(r))))


def describe(seconds: float) -> str:
    """A duration as the page says it (``35 ms``, ``1.2 s``, ``4 min``, ``3.5 h``)."""
    if seconds < 1:
        return f"{1e3 * seconds:.0f} ms"
    if seconds < 90:
        return f"{seconds:.2g} s"
    if seconds < 5400:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.2g} h"


# ------------------------------------------------------------------------ calibration
def _case(n, t_end, patch=None, lattice=False) -> dict:
    return {"n": n, "t_end": t_end, "patch": patch or {}, "lattice": lattice}


#: the timed runs of :func:`calibrate`: the page's scenario (set A's target, random starts
#: in 150 m, the regular polygon: every UAV a neighbour of every other) at several sizes,
#: horizons and conditions, and hexagonal-lattice swarms (local neighbourhoods)
CASES = (
    _case(4, 60.0), _case(16, 60.0), _case(32, 30.0), _case(32, 150.0), _case(56, 30.0),
    _case(16, 30.0, {"integrator": {"method": "rk4", "dt": 0.01, "t_sample": 0.1}}),
    _case(8, 60.0, {"observer": "fractional"}),
    _case(16, 30.0, {"observer": "fractional", "controller": {"speed_source": "observer"}}),
    _case(16, 60.0, {"comm": {"period": 0.1, "latency": 0.2, "loss": 0.1}}),
    _case(32, 30.0, {"comm": {"period": 0.1, "latency": 0.25}}),
    _case(16, 60.0, {"wind": {"velocity": [3.0, 0.0], "gust_std": 1.0}}),
    _case(57, 60.0), _case(64, 30.0), _case(128, 30.0, lattice=True), _case(256, 20.0, lattice=True),
    _case(256, 20.0, {"integrator": {"lambda2_every": 1000}}, lattice=True),
)


def _table(case: dict) -> dict:
    import copy

    from encircle.explore.settings import PAPER_BASE, RANDOM_TEMPLATE

    d = copy.deepcopy(PAPER_BASE)
    d["t_end"] = case["t_end"]
    d["initial"] = dict(RANDOM_TEMPLATE, n=case["n"], seed=1)
    if case["lattice"]:
        d["formation"] = {"kind": "lattice", "spacing": 120.0}
        d["initial"] = {"n": case["n"], "seed": 0, "x": [-30.0, 30.0], "y": [-30.0, 30.0],
                        "v": [8.0, 12.0], "phi": [-0.3, 0.3], "relative_to": "slots"}
    for sec, val in case["patch"].items():
        rk4 = sec == "integrator" and val.get("method") == "rk4"  # no rtol, atol then
        merge = isinstance(val, dict) and isinstance(d.get(sec), dict) and not rk4
        d[sec] = {**d[sec], **val} if merge else val
    return d


def calibrate(cases=CASES, log=print) -> list[dict]:
    """Time each case (after a short run of the same kind, which loads its compiled code)
    and return rows: the case's counts (:func:`features`), the measured steps, right-hand
    sides and seconds, and the model's estimate."""
    from encircle.io.scenario_file import scenario_from_dict
    from encircle.run.simulation import simulate_many

    rows = []
    for case in cases:
        spec = scenario_from_dict(_table(case))
        short = scenario_from_dict(_table(dict(case, t_end=1.0)))
        simulate_many([short.scenario], **short.simulate_kwargs())
        t0 = time.perf_counter()
        res = simulate_many([spec.scenario], **spec.simulate_kwargs())[0]
        sec = time.perf_counter() - t0
        est = estimate(spec)
        row = dict(est.feats, seconds=sec, steps=res.integrator.get("steps"),
                   rhs=res.integrator.get("rhs_evaluations"), estimated=est.seconds,
                   estimated_steps=est.steps)
        rows.append(row)
        if log:
            log(f"n = {row['n']:5d}  t_end = {row['t_end']:6.1f}  {_label(case):38s} "
                f"{sec:8.3f} s  (estimated {est.seconds:8.3f} s)  steps {row['steps']:6d} "
                f"(estimated {est.steps:7.0f})")
    return rows


def _label(case: dict) -> str:
    parts = ["lattice" if case["lattice"] else "polygon"]
    for sec, val in case["patch"].items():
        parts.append(f"{sec}: " + ", ".join(f"{k}={v}" for k, v in val.items())
                     if isinstance(val, dict) else f"{sec}={val}")
    return "; ".join(parts)[:38]


def fit(rows) -> dict:
    """The coefficients that fit ``rows`` (from :func:`calibrate`) best in relative error,
    non-negative (scipy's ``nnls``), from the measured right-hand-side counts."""
    from scipy.optimize import nnls

    names = list(COEFFICIENTS)
    A, b = [], []
    for r in rows:
        cols = []
        for name in names:
            unit = {k: (1.0 if k == name else 0.0) for k in names}
            cols.append(sum(_terms(r, r["rhs"], unit).values()))
        w = 1.0 / max(r["seconds"], 1e-3)
        A.append([c * w for c in cols])
        b.append(r["seconds"] * w)
    x, _ = nnls(np.asarray(A), np.asarray(b))
    return dict(zip(names, (float(v) for v in x)))


def main() -> None:
    """Time :data:`CASES`, print each against the model, then the fitted coefficients and
    the fit's ratios (``python -m encircle.explore.cost``)."""
    rows = calibrate()
    coef = fit(rows)
    print("\nfitted coefficients (s per unit):")
    for k, v in coef.items():
        print(f"    {k:12s} {v:.3g}   (in use: {COEFFICIENTS[k]:.3g})")
    ratios = []
    for r in rows:
        f = {k: r[k] for k in r}
        steps = sum(_steps(f).values())
        est = sum(_terms(f, _RHS_PER_STEP[f["method"]] * steps, coef).values())
        ratios.append(r["seconds"] / est)
    print(f"measured / estimated with the fitted coefficients: min {min(ratios):.2f}, "
          f"median {np.median(ratios):.2f}, max {max(ratios):.2f}")


if __name__ == "__main__":  # pragma: no cover - a calibration tool
    main()
