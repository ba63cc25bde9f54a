"""The data behind the report's figures: each builder returns an ``xarray.Dataset``, and the
figure functions of :mod:`encircle.outputs` draw exactly those (so the NetCDF files written
beside the figures are what is drawn)."""

from __future__ import annotations

import dataclasses
import json

import numpy as np

__all__ = [
    "SNAPSHOT_TIMES",
    "ONE_D_TAUS",
    "ONE_D_K1",
    "ideal_lambda2",
    "results_dataset",
    "data_formation",
    "data_1d_convergence",
    "data_observer_example",
    "data_lemma1",
    "data_proof_terms",
    "table_dataset",
]

#: instants of Fig. 1
SNAPSHOT_TIMES = (0.0, 4.0, 60.0)
#: the taus of Fig. 3 (``[-0.4, 0.4] \ {0}``)
ONE_D_TAUS = (-0.4, -0.3, -0.2, -0.1, 0.1, 0.2, 0.3, 0.4)
#: the project's proportional gain of the 1-D example (reading decision 6)
ONE_D_K1 = 0.3


def ideal_lambda2(offsets, R, sigma) -> float:
    """``lambda_2`` of the ideal formation: UAVs exactly at ``P_i`` around the target."""
    from encircle.model.graph import algebraic_connectivity, laplacian, weights

    off = np.asarray(offsets, float)
    pos = np.vstack([off, np.zeros((1, 2))])
    return float(algebraic_connectivity(laplacian(weights(pos, R, sigma))))


def results_dataset(results, dim, values):
    """Stack ``Result.to_xarray()`` of several runs along a new dimension ``dim``."""
    import pandas as pd
    import xarray as xr

    dss = [r.to_xarray() for r in results]
    ds = xr.concat(dss, dim=pd.Index(list(values), name=dim), combine_attrs="drop_conflicts")
    ds.attrs["integrator"] = json.dumps([r.integrator for r in results])
    ds.attrs["params"] = json.dumps([r.params for r in results])
    return ds


def data_formation(n=4, delta=100.0):
    """Fig. 2: offsets of the used angles ``2 pi i / n`` and of the printed ``2 pi i / 3``."""
    import xarray as xr

    used = 2 * np.pi * np.arange(1, n + 1) / n
    printed = 2 * np.pi * np.arange(1, n + 1) / 3
    off = lambda a: delta * np.stack([np.cos(a), np.sin(a)], -1)  # noqa: E731
    return xr.Dataset(
        {"psi_used": ("uav", used, {"units": "rad"}),
         "psi_printed": ("uav", printed, {"units": "rad"}),
         "offset_used": (("uav", "xy"), off(used), {"units": "m"}),
         "offset_printed": (("uav", "xy"), off(printed), {"units": "m"})},
        coords={"uav": [f"uav{i + 1}" for i in range(n)], "xy": ["x", "y"]},
        attrs={"delta_m": delta, "n": n,
               "note": "used: psi_i = 2 pi i / n (reading decision 1); printed: 2 pi i / 3"})


def data_1d_convergence(taus=ONE_D_TAUS, k1=ONE_D_K1, t_end=12.0, dt=1e-3, t_out=0.01,
                        t_end_example=6.0):
    """Fig. 3: the 1-D system ``eqn:SysDyn1D`` from ``(1, -1)``.

    Simulated by fixed-step RK4 (:func:`encircle.paper.analysis.simulate_1d`) with the project's
    gains ``k1``, ``k2 = k1 + 1 + tau`` for each ``tau``, beside the closed form
    ``eqn:soln1D``; and the worked example (``tau = -0.4``) with both gain readings of
    :data:`encircle.paper.analysis.GAIN_READINGS_1D`.
    """
    import xarray as xr

    from encircle.paper.analysis import (
        GAIN_READINGS_1D,
        gains_1d,
        settling_time_1d,
        simulate_1d,
        special_solution_1d,
    )

    t = np.round(np.arange(0.0, t_end + 0.5 * t_out, t_out), 10)
    x1, x2, e1, e2 = [], [], [], []
    for tau in taus:
        _, x = simulate_1d(tau, k1, gains_1d(tau, k1), (1.0, -1.0), t_eval=t, dt=dt)
        a, b = special_solution_1d(t, tau, 1.0)
        x1.append(x[:, 0]), x2.append(x[:, 1]), e1.append(a), e2.append(b)
    te = np.round(np.arange(0.0, t_end_example + 0.5 * t_out, t_out), 10)
    ex = {}
    for key, g in GAIN_READINGS_1D.items():
        _, x = simulate_1d(g["tau"], g["k1"], g["k2"], (1.0, -1.0), t_eval=te, dt=dt)
        ex[key] = x
    tau_ex = GAIN_READINGS_1D["paper"]["tau"]
    ex_exact, _ = special_solution_1d(te, tau_ex, 1.0)
    return xr.Dataset(
        {"x1": (("tau", "time"), np.array(x1)), "x2": (("tau", "time"), np.array(x2)),
         "x1_exact": (("tau", "time"), np.array(e1)),
         "x2_exact": (("tau", "time"), np.array(e2)),
         "k2": ("tau", np.array([gains_1d(tau, k1) for tau in taus])),
         "ex_x1_paper": ("time_ex", ex["paper"][:, 0]),
         "ex_x2_paper": ("time_ex", ex["paper"][:, 1]),
         "ex_x1_project": ("time_ex", ex["project"][:, 0]),
         "ex_x2_project": ("time_ex", ex["project"][:, 1]),
         "ex_x1_exact": ("time_ex", ex_exact)},
        coords={"tau": list(taus), "time": ("time", t, {"units": "s"}),
                "time_ex": ("time_ex", te, {"units": "s"})},
        attrs={"k1": k1, "dt": dt, "integrator": "rk4 (fixed step)",
               "gains": "k2 = k1 + 1 + tau (reading decision 6)",
               "ex_tau": tau_ex, "ex_settling_time": settling_time_1d(tau_ex, 1.0),
               "ex_gains_paper": json.dumps(GAIN_READINGS_1D["paper"]),
               "ex_gains_project": json.dumps(GAIN_READINGS_1D["project"])})


def data_observer_example(t_end=20.0, dt=1e-3, every=10):
    """Fig. 4: the observer example for both observers (``eqn:linObsv``,
    ``eqn:nonlinObsv``), RK4 at ``dt``, kept every ``every``-th sample.

    Returns
    -------
    examples : dict of ObserverExample (thinned), ds : xarray.Dataset
    """
    import xarray as xr

    from encircle.model.observers import observer_example

    examples = {}
    for kind in ("linear", "fractional"):
        ex = observer_example(kind, t_end=t_end, dt=dt)
        examples[kind] = dataclasses.replace(ex, t=ex.t[::every], states=ex.states[::every],
                                             estimates=ex.estimates[::every])
    first = examples["linear"]
    ds = xr.Dataset(
        {"state": (("time", "component"), first.states),
         "estimate": (("observer", "time", "component"),
                      np.stack([examples[k].estimates for k in examples])),
         "time_to_1e-3": ("observer", [examples[k].time_to(1e-3) for k in examples])},
        coords={"time": ("time", first.t, {"units": "s"}), "observer": list(examples),
                "component": ["y1", "y2"]},
        attrs={"integrator": "rk4 (fixed step)", "dt": dt, "stored_every": every,
               "initial_state": "[1, -1]", "initial_estimate": "[-1, 1]",
               "powers_fractional": "3/5, 1/5", "gains": "l1 = l2 = 1"})
    return examples, ds


def data_lemma1(taus=(-0.2, -0.1), r_min=1e-2, r_max=1e2, n_r=801):
    """Lemma 1: ``f_bar(r)`` (``eqn:funcResidue``) for the paper's fractional powers
    ``alpha1``, ``alpha2`` of each ``tau < 0``, the bound ``2^(1-alpha) - 1`` and
    ``alpha = 1 - log2(1 + eps)``."""
    import xarray as xr

    from encircle.paper.analysis import alpha_for_eps, powers, residual_bound, residual_function

    r = np.geomspace(r_min, r_max, n_r)
    alphas, ts, which = [], [], []
    for tau in taus:
        a1, a2 = powers(tau)
        for a, w in ((a1, "alpha1"), (a2, "alpha2")):
            alphas.append(a), ts.append(tau), which.append(w)
    f = np.array([residual_function(r, a) for a in alphas])
    eps = np.linspace(0.0, 0.5, 201)
    return xr.Dataset(
        {"f": (("power", "r"), f), "bound": ("power", [residual_bound(a) for a in alphas]),
         "f_max": ("power", f.max(axis=1)), "r_at_max": ("power", r[f.argmax(axis=1)]),
         "alpha_of_eps": ("eps", [alpha_for_eps(e) for e in eps])},
        coords={"r": r, "power": np.arange(len(alphas)), "alpha": ("power", alphas),
                "tau": ("power", ts), "which": ("power", which), "eps": eps},
        attrs={"equation": "eqn:funcResidue, ineq:err3"})


def data_proof_terms(results, sets, f_floor=None):
    """The proof terms of every run (:func:`encircle.paper.claims.residual_terms`) on one grid.

    Returns
    -------
    ds : xarray.Dataset
        ``F_norm``, ``r_s_norm``, ``ratio``, ``inv_norm`` over (``run``, ``time``),
        coords ``set``, ``tau`` on ``run``.
    terms : list of dict
        The per-run dicts of :func:`~encircle.paper.claims.residual_terms`.
    """
    import xarray as xr

    from encircle.paper.claims import F_FLOOR, residual_terms

    f_floor = F_FLOOR if f_floor is None else f_floor
    terms = [residual_terms(r, f_floor=f_floor) for r in results]
    stack = lambda k: np.stack([d[k] for d in terms])  # noqa: E731
    ds = xr.Dataset(
        {"F_norm": (("run", "time"), stack("F_norm"), {"units": "m/s^2"}),
         "r_s_norm": (("run", "time"), stack("r_s_norm"), {"units": "m/s^2"}),
         "ratio": (("run", "time"), stack("ratio")),
         "inv_norm": (("run", "time"), stack("inv_norm"))},
        coords={"time": ("time", results[0].t, {"units": "s"}), "run": np.arange(len(results)),
                "set": ("run", list(sets)),
                "tau": ("run", [float(r.params["tau"]) for r in results])},
        attrs={"paper_bound": 1.0, "f_floor": f_floor,
               "equations": "eqn:errDynmFin, eqn:NLerrSP, eqn:normRs, eqn:normMat"})
    return ds, terms



def table_dataset(table):
    """The claims table (one row per set and tau) as a Dataset over (set, tau)."""
    import xarray as xr

    return xr.Dataset.from_dataframe(table.set_index(["set", "tau"]))
