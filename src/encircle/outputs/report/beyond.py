"""The report's "beyond the paper" section: the controller on swarms of hundreds to
thousands of UAVs.

Three studies on a hexagonal-lattice disc (:meth:`encircle.model.formation.Formation.lattice`)
around the paper's target, each UAV starting near its own slot (the large-swarm benchmark's
W3 scenario, ``examples/lattice-1024.toml``):

1. one run of :attr:`BeyondSettings.n` UAVs (1024 by default): snapshots, the formation
   errors over time, ``lambda_2(t)`` (Figures B1, B2);
2. the same scenario for each ``n`` of :attr:`BeyondSettings.ns`: convergence time,
   ``lambda_2`` and the cost of a run against ``n`` (Figure B3);
3. the decentralised ``"rounds"`` neighbour-acceleration mode (``m`` Jacobi rounds of
   neighbour-to-neighbour messages per control update, :mod:`encircle.model.laws.base`) for each
   ``n`` of :attr:`BeyondSettings.rounds_ns` and ``m`` of :attr:`BeyondSettings.rounds_ms`,
   against the exact solve (Figure B4), and the ``"chebyshev"`` mode (the same messages
   combined by Chebyshev semi-iteration) on the same grid (Figure B5).

Every run is kept in ``out/beyond/`` as it finishes (:class:`~encircle.outputs.report.store.RunStore`),
so rerunning ``encircle reproduce`` after a crash, or to redraw, simulates only what is
missing. ``encircle reproduce --no-beyond`` skips the section.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np

from encircle.paper.scenarios import eq
from encircle.outputs.report.specs import FigureSpec, num

__all__ = ["BeyondSettings", "Beyond", "lattice_table", "lattice_scenario", "run_beyond",
           "beyond_specs", "jacobi_radius", "ideal_lambda2", "settled_time", "SETTLED_SHARE",
           "DECENTRALISED_ROUNDS"]


#: the message rounds per control update of the decentralised mode Figure B3 shows beside
#: the exact solve (one of :attr:`BeyondSettings.rounds_ms`, else their largest)
DECENTRALISED_ROUNDS = 16


@dataclass(frozen=True)
class BeyondSettings:
    """What the section simulates (the defaults cost about a minute on two cores)."""

    #: UAVs of the large run (Figures B1, B2)
    n: int = 1024
    #: swarm sizes of the scaling study (Figure B3); ``n`` is reused if among them
    ns: tuple = (16, 32, 64, 128, 256, 512, 1024)
    #: horizon (s) of the large run and the scaling study (they converge in about 7 s)
    t_end: float = 20.0
    #: swarm sizes and rounds of the message-rounds study (Figure B4)
    rounds_ns: tuple = (16, 64, 256)
    rounds_ms: tuple = (1, 2, 4, 8, 16, 32, 64)
    #: horizon (s) of the message-rounds study
    rounds_t_end: float = 20.0
    #: output spacing (s) of every run
    t_sample: float = 0.25
    #: integrator tolerances (the adaptive method, Tsitouras's 5(4) pair)
    rtol: float = 1e-6
    atol: float = 1e-6
    #: root seed of the initial states
    seed: int = 0

    @classmethod
    def quick(cls) -> "BeyondSettings":
        """Small and short: for tests and a first look (a few seconds)."""
        return cls(n=64, ns=(16, 64), t_end=10.0, rounds_ns=(16,), rounds_ms=(1, 4, 16),
                   rounds_t_end=10.0, t_sample=0.5)


def lattice_table(n: int, seed: int = 0, mode: str = "exact", rounds: int | None = None) -> dict:
    """The scenario table of ``examples/lattice-1024.toml`` (W3) with ``n`` UAVs: a lattice
    of spacing 120 m, ``R = 300`` m, ``sigma = 10``, ``tau = -0.1``, ``k1 = 1``,
    ``k2 = 1.6``, UAVs at their slot + U(-30, 30) m, speed U(8, 12) m/s, heading
    U(-0.3, 0.3); neighbours' accelerations by ``mode`` (``rounds`` messages)."""
    ctrl = {"tau": -0.1, "k1": 1.0, "k2": 1.6, "neighbour_accel": mode}
    if rounds is not None:
        ctrl["rounds"] = int(rounds)
    name = f"lattice-{n}" + ("" if mode == "exact" else f"-{mode}" +
                             (f"{rounds}" if rounds is not None else ""))
    return {"name": name,
            "initial": {"n": int(n), "seed": int(seed), "x": [-30.0, 30.0], "y": [-30.0, 30.0],
                        "v": [8.0, 12.0], "phi": [-0.3, 0.3], "relative_to": "slots"},
            "formation": {"kind": "lattice", "spacing": 120.0},
            "graph": {"R": 300.0, "sigma": 10.0},
            "controller": ctrl}


def lattice_scenario(n: int, seed: int = 0, mode: str = "exact", rounds: int | None = None):
    """The :class:`~encircle.model.scenario.Scenario` of :func:`lattice_table`."""
    from encircle.io.scenario_file import scenario_from_dict

    return scenario_from_dict(lattice_table(n, seed, mode, rounds), file="<beyond>").scenario


def ideal_lambda2(offsets, R: float, sigma: float) -> float:
    """``lambda_2`` of the ideal formation (UAVs exactly at ``P_i`` around the target), by
    the engine's sparse eigensolver (:func:`encircle.engine.connectivity.lambda2_positions`)."""
    from encircle.engine.connectivity import lambda2_positions

    P = np.vstack([np.asarray(offsets, float), [[0.0, 0.0]]])
    return float(lambda2_positions(P, float(R), float(sigma))[0])


def jacobi_radius(offsets, R: float, sigma: float) -> float:
    """Spectral radius of the Jacobi matrix ``D^-1 A`` of the exact solve (UAV-UAV weights
    ``A``, ``D`` = row sums of the weights including the target's) at the formation, the
    target at the origin: the factor by which one round of messages shrinks the error."""
    from encircle.model.graph import weights

    P = np.vstack([np.asarray(offsets, float), [[0.0, 0.0]]])
    W = weights(P, R, sigma)
    n = P.shape[0] - 1
    d = W[:n].sum(axis=1)
    return float(np.max(np.abs(np.linalg.eigvals(W[:n, :n] / d[:, None]))))


@dataclass
class Beyond:
    """The section's runs and data (see :func:`run_beyond`)."""

    settings: BeyondSettings
    threshold: float
    big: object                    # Result of n UAVs
    scaling: object                # xarray.Dataset over n
    rounds: object                 # xarray.Dataset over (n, m)
    lambda2_ideal: float           # of the big run's ideal formation
    cost: list                     # rows {"stage", "runs", "simulated", "cpu", "wall"}
    seconds: float                 # wall time of the whole section
    chebyshev: object = None       # xarray.Dataset over (n, m): the "chebyshev" mode

    def context(self) -> dict:
        """What the template shows."""
        s = self.settings
        sc = self.scaling
        rows = [{"n": int(n), "convergence_time": float(sc["convergence_time"].sel(n=n)),
                 "final_error": float(sc["final_error"].sel(n=n)),
                 "lambda2_final": float(sc["lambda2_final"].sel(n=n)),
                 "lambda2_ideal": float(sc["lambda2_ideal"].sel(n=n)),
                 "steps": int(sc["steps"].sel(n=n)),
                 "cpu": float(sc["cpu_seconds"].sel(n=n))} for n in sc["n"].values]
        return {"settings": dataclasses.asdict(s), "n": s.n, "threshold": self.threshold,
                "scaling_rows": rows, "cost": self.cost, "seconds": self.seconds,
                "cpu": sum(c["cpu"] for c in self.cost),
                "simulated": sum(c["simulated"] for c in self.cost),
                "runs": sum(c["runs"] for c in self.cost),
                "files": "beyond/", "dense_max_n": _dense_max_n()}


def _dense_max_n() -> int:
    from encircle.model.limits import DENSE_MAX_N

    return int(DENSE_MAX_N)


#: a run has converged when its errors stay below the threshold for at least this share
#: of the run at its end (a crossing in the last samples is not convergence)
SETTLED_SHARE = 0.1


def settled_time(res, threshold: float) -> float:
    """:func:`encircle.measure.metrics.convergence_time`, NaN unless the errors then stay below the
    threshold for at least :data:`SETTLED_SHARE` of the run."""
    from encircle.measure.metrics import convergence_time

    tc = convergence_time(res.t, res.formation_error, threshold)
    t0, t1 = float(res.t[0]), float(res.t[-1])
    return tc if np.isfinite(tc) and t1 - tc >= SETTLED_SHARE * (t1 - t0) else float("nan")


def _metrics_row(res, threshold):
    return {"convergence_time": settled_time(res, threshold),
            "final_error": float(res.formation_error[-1].max()),
            "lambda2_final": float(res.lambda2[-1]), "lambda2_min": float(np.min(res.lambda2)),
            "steps": int(res.integrator.get("steps", -1))}


def run_beyond(store_dir, settings: BeyondSettings | None = None, threshold: float = 1.0,
               progress=None) -> Beyond:
    """Simulate (or load from ``store_dir``) every run of the section and gather its data.

    ``progress``: an :class:`encircle.run.progress.Progress` to describe each stage on.
    """
    import xarray as xr

    from encircle.outputs.report.store import RunStore

    s = settings or BeyondSettings()
    t0 = time.perf_counter()
    say = progress.describe if progress is not None else (lambda text: None)
    kw = dict(t_sample=s.t_sample, rtol=s.rtol, atol=s.atol)
    store = RunStore(store_dir, t_end=s.t_end, **kw)
    cost = []

    def stage(name, st, items):
        c0, w0, k0 = time.process_time(), time.perf_counter(), len(st.simulated)
        out = []
        for key, scen in items:
            say(f"beyond the paper: {name}: {scen.name}")
            out.append(st.get(key, scen))
        cost.append({"stage": name, "runs": len(items), "simulated": len(st.simulated) - k0,
                     "cpu": time.process_time() - c0, "wall": time.perf_counter() - w0})
        return out

    ns = sorted(set(int(n) for n in s.ns) | {int(s.n)})
    if not all((store.dir / f"lattice-n{n}-seed{s.seed}.nc").is_file() for n in ns):
        _warm(s)                  # load the compiled kernels before timing any run
    runs = stage(f"lattice runs, n = {', '.join(map(str, ns))}, {num(s.t_end)} s", store,
                 [(f"lattice-n{n}-seed{s.seed}", lattice_scenario(n, s.seed)) for n in ns])
    by_n = dict(zip(ns, runs))
    timings = store.timings()
    rows = [_metrics_row(by_n[n], threshold) for n in ns]
    ideal = [ideal_lambda2(by_n[n].offsets, by_n[n].params["R"], by_n[n].params["sigma"])
             for n in ns]       # sparse: a dense eigensolve of 1025 nodes takes seconds
    cpu = [timings.get(f"lattice-n{n}-seed{s.seed}", {}).get("cpu_seconds", np.nan) for n in ns]
    scaling = xr.Dataset(
        {k: ("n", np.array([r[k] for r in rows]), {"units": u, "long_name": ln}) for k, u, ln in (
            ("convergence_time", "s", "time after which every UAV stays within the threshold"),
            ("final_error", "m", "largest formation error at the end of the run"),
            ("lambda2_final", "1", "algebraic connectivity at the end of the run"),
            ("lambda2_min", "1", "smallest algebraic connectivity over the run"),
            ("steps", "1", "accepted integrator steps"))},
        coords={"n": ("n", ns, {"long_name": "number of UAVs"})},
        attrs={"threshold": threshold, "t_end": s.t_end, "seed": s.seed,
               "dense_max_n": _dense_max_n(),
               "scenario": "lattice spacing 120 m, R = 300 m, sigma = 10, tau = -0.1"})
    scaling["lambda2_ideal"] = ("n", np.array(ideal),
                                {"units": "1", "long_name": "lambda_2 of the ideal formation"})
    scaling["cpu_seconds"] = ("n", np.array(cpu, float),
                              {"units": "s", "long_name": "CPU time of the simulation"})

    rstore = RunStore(store_dir, t_end=s.rounds_t_end, **kw)
    ms = [int(m) for m in s.rounds_ms]
    items = []
    for n in s.rounds_ns:
        items += [(f"rounds-n{n}-m{m}-seed{s.seed}", lattice_scenario(n, s.seed, "rounds", m))
                  for m in ms]
        items.append((f"rounds-n{n}-exact-seed{s.seed}", lattice_scenario(n, s.seed)))
    rr = stage(f"message rounds, n = {', '.join(map(str, s.rounds_ns))}, m = "
               f"{', '.join(map(str, ms))} and exact, {num(s.rounds_t_end)} s", rstore, items)
    k = len(ms) + 1
    grid = [[_metrics_row(rr[i * k + j], threshold) for j in range(len(ms))]
            for i in range(len(s.rounds_ns))]
    exact = [_metrics_row(rr[i * k + len(ms)], threshold) for i in range(len(s.rounds_ns))]
    rounds = xr.Dataset(
        {key: (("n", "m"), np.array([[c[key] for c in row] for row in grid], float),
               {"units": u}) for key, u in (("final_error", "m"), ("convergence_time", "s"),
                                           ("steps", "1"))},
        coords={"n": ("n", list(s.rounds_ns), {"long_name": "number of UAVs"}),
                "m": ("m", ms, {"long_name": "message rounds per control update"})},
        attrs={"threshold": threshold, "t_end": s.rounds_t_end, "seed": s.seed})
    for key, u in (("final_error", "m"), ("convergence_time", "s"), ("steps", "1")):
        rounds[f"exact_{key}"] = ("n", np.array([e[key] for e in exact], float), {"units": u})
    r0 = rr[0]
    rounds["jacobi_radius"] = ("n", [jacobi_radius(rr[i * k].offsets, r0.params["R"],
                                                   r0.params["sigma"])
                                     for i in range(len(s.rounds_ns))],
                               {"units": "1", "long_name": "rho(D^-1 A) at the formation"})
    # the same grid under Chebyshev semi-iteration of the same messages (Figure B5)
    from encircle.model.rounds_bound import scenario_rho

    citems = [(f"chebyshev-n{n}-m{m}-seed{s.seed}", lattice_scenario(n, s.seed, "chebyshev", m))
              for n in s.rounds_ns for m in ms]
    cr = stage(f"Chebyshev rounds, n = {', '.join(map(str, s.rounds_ns))}, m = "
               f"{', '.join(map(str, ms))}, {num(s.rounds_t_end)} s", rstore, citems)
    cgrid = [[_metrics_row(cr[i * len(ms) + j], threshold) for j in range(len(ms))]
             for i in range(len(s.rounds_ns))]
    cheb = rounds.copy()
    for key in ("final_error", "convergence_time", "steps"):
        cheb[key] = (("n", "m"), np.array([[c[key] for c in row] for row in cgrid], float),
                     rounds[key].attrs)
    cheb["rho_used"] = (("n", "m"), np.array([[scenario_rho(sc) for _, sc in
                                               citems[i * len(ms):(i + 1) * len(ms)]]
                                              for i in range(len(s.rounds_ns))]),
                        {"units": "1", "long_name": "the semi-iteration's spectral bound"})
    # the time to formation of a decentralised mode beside the exact one's (Figure B3 (a)):
    # the Chebyshev rounds at a fixed m, the same messages every size gets
    m_show = DECENTRALISED_ROUNDS if DECENTRALISED_ROUNDS in ms else ms[-1]
    dec = np.full(len(ns), np.nan)
    ran = []
    for i, nv in enumerate(s.rounds_ns):
        if int(nv) in ns:
            dec[ns.index(int(nv))] = cgrid[i][ms.index(m_show)]["convergence_time"]
            ran.append(int(nv))
    scaling["convergence_time_decentralised"] = (
        "n", dec, {"units": "s", "mode": "chebyshev", "rounds": m_show, "ran": ran,
                   "long_name": f"convergence time with {m_show} Chebyshev rounds of "
                                "neighbour messages per control update (NaN where not run "
                                "or not converged; run for the n of attribute ran)"})
    big = by_n[int(s.n)]
    return Beyond(settings=s, threshold=threshold, big=big, scaling=scaling, rounds=rounds,
                  lambda2_ideal=float(scaling["lambda2_ideal"].sel(n=int(s.n))), cost=cost,
                  seconds=time.perf_counter() - t0, chebyshev=cheb)


def _decentralised_caption(sc) -> str:
    """Figure B3 (a)'s sentence on the decentralised mode drawn beside the exact solve."""
    if "convergence_time_decentralised" not in sc:
        return ""
    dec = sc["convergence_time_decentralised"]
    ran = set(int(v) for v in np.atleast_1d(dec.attrs.get("ran", [])))
    shown = [(int(n), float(t)) for n, t in zip(sc["n"].values, dec.values) if int(n) in ran]
    if not shown:
        return ""
    parts = [f"n = {n}: " + (f"{num(t)} s" if np.isfinite(t) else "not within the run")
             for n, t in shown]
    return (f" Open squares: the decentralised \"chebyshev\" mode, {dec.attrs['rounds']} rounds "
            f"of neighbour messages per control update ({'; '.join(parts)}): the exact solve "
            "carries the target's information across the whole swarm at once, which no "
            "message-passing swarm can, so its flat curve is a centralised idealisation.")


def _warm(s):
    """One output step of a small (dense) and a large (sparse) swarm, so that the cost
    measured for the first run of each path is not the loading of its kernels."""
    from encircle.run.simulation import simulate

    for n in (16, _dense_max_n() + 8):
        simulate(lattice_scenario(n, s.seed), t_end=s.t_sample, t_sample=s.t_sample,
                 rtol=s.rtol, atol=s.atol)


def _errors_lambda2(res, reference):
    """What Figure B2 draws: the formation errors, lambda_2 and its reference level."""
    ds = res.to_xarray(metrics=False)[["formation_error", "lambda2"]]
    ds["lambda2"].attrs["reference_ideal_formation"] = reference
    return ds


def _call(name, *args, **kwargs):
    return (name, args, kwargs)


def _first_m(ds, i, threshold):
    """The smallest m whose run converged for the i-th n (None if none did)."""
    ok = np.flatnonzero(np.isfinite(ds["convergence_time"].values[i]))
    return int(ds["m"].values[ok[0]]) if ok.size else None


def beyond_specs(bx: Beyond) -> list[FigureSpec]:
    """Figures B1-B5 of the section (``section = "beyond"``; B5 when the data has the
    ``"chebyshev"`` grid)."""
    from encircle.outputs.swarm_plots import slot_spacing

    s, thr, big = bx.settings, bx.threshold, bx.big
    n = big.n
    box = lattice_table(n)["initial"]["x"][1]
    tc = settled_time(big, thr)
    t_mid = float(big.t[np.argmin(np.abs(big.t - (0.5 * tc if np.isfinite(tc) else 2.0)))])
    times = (0.0, t_mid, float(big.t[-1]))
    e0 = big.formation_error[0]
    specs = [FigureSpec(
        f"figB1_lattice{n}_snapshots", "Figure B1",
        f"{n} UAVs on a hexagonal-lattice disc (snapshots)",
        f"The W3 scenario with n = {n}: slots of a hexagonal lattice of spacing "
        f"{num(slot_spacing(big.offsets))} m around the paper's target (out to "
        f"{np.hypot(*big.offsets.T).max():.0f} m), R = {num(big.params['R'])} m, σ = {num(big.params['sigma'])}, τ = "
        f"{num(big.params['tau'])} ({eq('eqn:controllerCJ')}), neighbours' accelerations by "
        f"the exact solve; each UAV starts within ±{num(box)} m of its slot in x and y (errors "
        f"{num(e0.min())}-{num(e0.max())} m). Target-centred at t = "
        + ", ".join(num(t) for t in times) + " s; each dot is a UAV coloured by its formation "
        f"error. Only the {int(np.sum(np.hypot(*big.offsets.T) <= big.params['R']))} UAVs "
        f"inside the dashed circle hear the target; the others learn its motion through "
        f"their neighbours. " + (f"Every UAV is within {num(thr)} m of its slot from t = "
                                 f"{num(tc)} s." if np.isfinite(tc) else
                                 f"Not every UAV settles within {num(thr)} m of its slot.")
        + " The animation of such a run (encircle animate) colours the UAVs the same way.",
        _call("swarm_plots.fig_swarm_snapshot", big, times, threshold=thr, label="Figure B1"),
        lambda: big.to_xarray(), section="beyond")]
    k_min = int(np.argmin(big.lambda2))
    emax = big.formation_error.max(axis=1)
    level = float(np.median(emax[big.t >= big.t[0] + 2.0 / 3.0 * (big.t[-1] - big.t[0])]))
    specs.append(FigureSpec(
        f"figB2_lattice{n}_errors_lambda2", "Figure B2",
        f"{n} UAVs: formation errors and connectivity over time",
        f"The run of Figure B1 ({num(s.t_end)} s, adaptive Tsitouras 5(4), rtol = "
        f"{num(s.rtol)}, {big.integrator.get('steps')} steps). (a) The {n} formation errors "
        f"as median, 5-95 % band and maximum (log axis): the largest "
        + (f"falls below {num(thr)} m for good at {num(tc)} s" if np.isfinite(tc) else
           f"does not settle below {num(thr)} m")
        + f" and ends at about {num(level, 2)} m (median of the largest error over the last "
        f"third of the run). (b) λ₂(t) of "
        f"the {n + 1}-node graph: from {num(big.lambda2[0])} "
        + (f"through its minimum {num(big.lambda2[k_min])} (t = {num(big.t[k_min])} s) "
           if 0 < k_min < len(big.t) - 1 else "")
        + f"to {num(big.lambda2[-1])}; dashed, the ideal lattice's {num(bx.lambda2_ideal)}.",
        _call("swarm_plots.fig_swarm_run", big, reference=bx.lambda2_ideal, threshold=thr,
              label="Figure B2"),
        lambda: _errors_lambda2(big, bx.lambda2_ideal), section="beyond"))
    sc = bx.scaling
    nn = sc["n"].values
    tcs = sc["convergence_time"].values
    lam = sc["lambda2_ideal"].values
    slope = float(np.polyfit(np.log(nn), np.log(lam), 1)[0]) if len(nn) > 1 else float("nan")
    fin = np.isfinite(tcs)
    if fin.all():
        conv = (f"{num(tcs.min())}-{num(tcs.max())} s for every n: each UAV starts near its "
                "slot, and the lattice gives every UAV the same neighbourhood however large the "
                "swarm.")
    else:
        conv = (f"{num(np.nanmin(tcs))}-{num(np.nanmax(tcs))} s where it converged; not "
                f"within the run for n = " + ", ".join(str(int(v)) for v in nn[~fin]) + ".")
    lam_dev = float(np.max(np.abs(sc["lambda2_final"].values - lam) / lam))
    cpu = sc["cpu_seconds"].values
    cslope = (float(np.polyfit(np.log(nn[-3:]), np.log(cpu[-3:]), 1)[0])
              if len(nn) >= 3 and np.all(np.isfinite(cpu[-3:])) else float("nan"))
    specs.append(FigureSpec(
        "figB3_lattice_scaling", "Figure B3", "Convergence, connectivity and cost against n",
        f"The same scenario for n = {', '.join(str(int(v)) for v in nn)} ({num(s.t_end)} s "
        f"each, seed {s.seed}). (a) Convergence time ({num(thr)} m) with the exact (centralised) "
        f"solve of the neighbours' accelerations: " + conv + _decentralised_caption(sc)
        + f" (b) λ₂ of the ideal lattice falls like n^({num(slope, 2)}) (a disc of growing "
        f"diameter is ever easier to cut in two); the runs end within "
        f"{num(100 * lam_dev, 2)} % of their ideal formation's value. (c) CPU time of one run on this machine, from {num(cpu[0])} s "
        f"(n = {int(nn[0])}) to {num(cpu[-1])} s (n = {int(nn[-1])}), growing like "
        f"n^({num(cslope, 2)}) over the three largest (sparse neighbour lists and the conjugate-"
        f"gradient exact solve above {_dense_max_n()} UAVs); measured when each run was simulated.",
        _call("swarm_plots.fig_scaling", sc, label="Figure B3"), lambda: sc,
        section="beyond"))
    rd = bx.rounds
    parts = []
    for i, nv in enumerate(rd["n"].values):
        m1 = _first_m(rd, i, thr)
        parts.append(f"n = {int(nv)}: ρ = {num(rd['jacobi_radius'].values[i], 4)}, "
                     + (f"converged from m = {m1}" if m1 is not None else
                        f"no m up to {int(rd['m'].values[-1])} converged"))
    rho = rd["jacobi_radius"].values
    grows = ("ρ approaches 1 as the swarm grows, so more rounds are needed"
             if len(rho) > 1 and np.all(np.diff(rho) > 0) else "ρ against n")
    specs.append(FigureSpec(
        "figB4_message_rounds", "Figure B4",
        "Decentralised exactness: m rounds of neighbour messages",
        f"The exact solve of the neighbours' accelerations ({eq('eqn:controllerCJ')}, reading "
        f"decision 3) is global. The \"rounds\" mode replaces it by m Jacobi rounds of "
        f"neighbour-to-neighbour messages per control update, from the previous update's "
        f"accelerations (m = 1 is the \"previous\" mode). Same lattice scenario, "
        f"{num(s.rounds_t_end)} s. One round shrinks the error of the accelerations by the "
        f"spectral radius ρ of the Jacobi matrix D⁻¹A at the formation; {grows}: "
        f"{'; '.join(parts)}. (a) Final formation error, "
        f"(b) convergence time (within {num(thr)} m for good, over at least the last "
        f"{SETTLED_SHARE:.0%} of the run); dashed: the exact solve.",
        _call("swarm_plots.fig_rounds", rd, threshold=thr, label="Figure B4"), lambda: rd,
        section="beyond"))
    cd = bx.chebyshev
    if cd is not None:
        parts = []
        for i, nv in enumerate(cd["n"].values):
            mj, mc = _first_m(rd, i, thr), _first_m(cd, i, thr)
            parts.append(f"n = {int(nv)}: " + (f"from m = {mc}" if mc is not None else
                                              f"no m up to {int(cd['m'].values[-1])}")
                         + " (Jacobi: " + (f"{mj}" if mj is not None else "none") + ")")
        specs.append(FigureSpec(
            "figB5_chebyshev_rounds", "Figure B5",
            "Decentralised exactness: Chebyshev semi-iteration of the same messages",
            f"The grid of Figure B4 with neighbour_accel = \"chebyshev\": the same m rounds of "
            f"neighbour messages per control update, each UAV combining its own last two "
            f"estimates by the Chebyshev recurrence (Golub & Varga; Saad, Alg. 12.1) with a "
            f"bound ρ of the spectrum of D⁻¹A: the planned formation's, capped at "
            f"1/cosh(2/m), the interval m rounds can damp. The rounds needed grow like the "
            f"graph's diameter instead of its square. Converged (within {num(thr)} m for good): "
            f"{'; '.join(parts)}. (a) Final formation error, (b) convergence time; dashed: the "
            f"exact solve.",
            _call("swarm_plots.fig_rounds", cd, threshold=thr, label="Figure B5",
                  title="m rounds of Chebyshev semi-iteration against the exact solve"),
            lambda: cd, section="beyond"))
    return specs
