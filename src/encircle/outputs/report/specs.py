"""The report's figures: what each one draws, from which data, and its caption.

A :class:`FigureSpec` names a figure function of :mod:`encircle.outputs` with picklable
arguments (so that it can be drawn in a worker process) and the builder of the data written
beside it. Every number in a caption is computed here from the runs and datasets (nothing
is typed in), and every equation is named by the paper's number and label.
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction
from typing import Callable

import numpy as np

from encircle.paper.scenarios import eq
from encircle.outputs.report.data import SNAPSHOT_TIMES, results_dataset, table_dataset

__all__ = ["FigureSpec", "figure_specs", "OBSERVER_THRESHOLD", "num", "tau_str"]

#: estimation error (and m/s for speeds) whose first-stay-below time Figs. 4 and 5 mark
OBSERVER_THRESHOLD = 1e-3


@dataclass
class FigureSpec:
    """One figure of the report.

    ``draw = (name, args, kwargs)`` names a figure function, ``"module.function"`` of a
    module of :mod:`encircle.outputs` (``"run_figures.fig_run"``,
    :func:`.drawing.plot_function`), and its (picklable) arguments, so that figures can be
    drawn in worker processes; ``data`` builds the ``xarray.Dataset`` written beside the
    figure; ``section`` is one of
    ``"paper"``, ``"claims"``, ``"proof"``, ``"alternative"``, ``"beyond"``.
    """

    stem: str
    label: str
    title: str
    caption: str
    draw: tuple
    data: Callable
    section: str = "paper"

    def figure(self):
        """Draw the figure in this process."""
        from encircle.outputs.report.drawing import plot_function

        name, args, kwargs = self.draw
        return plot_function(name)(*args, **kwargs)


def _call(name, *args, **kwargs):
    return (name, args, kwargs)


def num(x, digits=3) -> str:
    """``x`` with ``digits`` significant digits and a true minus sign."""
    return f"{float(x):.{digits}g}".replace("-", "\u2212")


def tau_str(tau) -> str:
    """``'+0.1'``, ``'-0.2'``, ``'0'``: tau as in the figure file names."""
    return f"{tau:+g}".replace("+0", "0") if tau == 0 else f"{tau:+g}"


def _frac(x) -> str:
    return str(Fraction(float(x)).limit_denominator(20))


def _ten_power(x) -> str:
    """``1e-3`` as ``10⁻³`` (a power of ten), else ``num(x)``."""
    e = np.log10(x)
    if abs(e - round(e)) < 1e-9:
        return "10" + str(int(round(e))).translate(str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹"))
    return num(x)


def _metric_line(m):
    return (f"Convergence {num(m['convergence_time'])} s, peak |v′| {num(m['peak_dv'])} m/s², "
            f"peak |φ′| {num(m['peak_dphi'])} rad/s, effort {num(m['effort'], 4)} m/s, "
            f"smoothness {num(m['smoothness'], 4)} m/s², time on a speed bound "
            f"{num(m['time_on_bound'])} s")


def _split_note(t_split, t_end):
    from encircle.outputs.time_axes import SPLIT_SHARE, split_factor

    if t_split is None:
        return ""
    k = split_factor(0.0, t_split, t_end)
    return (f" Time axes: linear over the transient (to {num(t_split)} s, "
            f"{SPLIT_SHARE:.0%} of the width), then compressed ×{k:.0f}.")


def figure_specs(by, alt_by, obs_runs, ds_1d, examples, ds_obs_ex, ds_lemma, ds_proof,
                 table, verdicts, lam_sq, taus, t_end, f_floor, threshold, paired=None):
    """The report's figures, in order (Figures 1-12, then C1, L1, P1, U1, U2); ``paired``:
    the claims' paired verdicts over random starts (:mod:`.starts`), stated in Figure C1."""
    from encircle.paper.analysis import GAIN_READINGS_1D
    from encircle.measure.metrics import convergence_time
    from encircle.outputs.run_figures import run_input_limits
    from encircle.outputs.style import tau_label
    from encircle.outputs.time_axes import transient_end

    specs = []
    a01 = by[("A", -0.1)]
    p = a01.params
    runs_A = [by[("A", t)] for t in taus]
    all_runs = list(by.values())
    t_split = transient_end(all_runs, threshold)

    def snapshot_data():
        from encircle.model.graph import weights

        ds = a01.to_xarray()
        idx = [int(np.argmin(np.abs(a01.t - t))) for t in SNAPSHOT_TIMES]
        W = weights(a01.positions[idx], a01.params["R"], a01.params["sigma"])
        ds["snapshot_weights"] = (("snapshot", "agent", "agent_j"), W)
        return ds.assign_coords(snapshot=("snapshot", a01.t[idx]), agent_j=ds["agent"].values)

    times = ", ".join(num(t) for t in SNAPSHOT_TIMES[:-1]) + f" and {num(SNAPSHOT_TIMES[-1])}"
    k_peak = int(np.argmax(a01.lambda2))
    specs.append(FigureSpec(
        "fig01_scenario", "Figure 1", "Symmetric target-centric formation (snapshots)",
        f"Set A, τ = {num(p['tau'])} at t = {times} s: the {a01.n} UAVs (coloured, arrows = "
        f"heading), the target (black star), the desired slots pₜ + Pᵢ (squares, circle of "
        f"radius δ = {num(p['delta'])} m) and the communication links, drawn with width ∝ "
        f"aᵢⱼ ({eq('eqn:adj')}). λ₂ starts at {num(a01.lambda2[0])} (the final square: "
        f"{num(lam_sq)}) and peaks at {num(a01.lambda2[k_peak])} at t = "
        f"{num(a01.t[k_peak])} s, while the UAVs pass close to each other.",
        _call("paper_figures.fig_scenario", a01, SNAPSHOT_TIMES), snapshot_data))

    n, delta = a01.n, float(p["delta"])
    printed = np.degrees(2 * np.pi * np.arange(1, n + 1) / 3) % 360
    same = [(i, j) for i in range(n) for j in range(i) if abs(printed[i] - printed[j]) < 1e-6]
    clash = (f"uav{same[0][0] + 1} lands on uav{same[0][1] + 1}'s slot" if same
             else "no two UAVs share a slot")
    specs.append(FigureSpec(
        "fig02_formation", "Figure 2", f"Desired formation for {n} UAVs",
        f"(a) The formation used: Pᵢ = δ[cos ψᵢ, sin ψᵢ], ψᵢ = 2πi/n ({eq('eqn:obj')}, "
        f"reading decision 1), δ = {num(delta)} m. (b) As printed in the paper, "
        f"ψᵢ = 2πi/3: {clash}, so it cannot be meant; it is not used.",
        _call("paper_figures.fig_formation", n, delta), lambda: _formation_data(n, delta)))

    taus_1d = [float(x) for x in ds_1d["tau"].values]
    g_pap, g_pro = GAIN_READINGS_1D["paper"], GAIN_READINGS_1D["project"]
    tau_ex = float(ds_1d.attrs["ex_tau"])
    specs.append(FigureSpec(
        "fig03_1d_convergence", "Figure 3", "Influence of τ on the 1-D convergence",
        f"(a, b) The 1-D system {eq('eqn:SysDyn1D')} from (1, −1) for τ ∈ "
        f"[{num(min(taus_1d))}, {num(max(taus_1d))}] \\ {{0}}, with the project's gains "
        f"k1 = {num(ds_1d.attrs['k1'])}, k2 = k1 + 1 + τ (reading decision 6), simulated by "
        f"RK4 (dt = {num(ds_1d.attrs['dt'] * 1e3)} ms); dotted: the closed form "
        f"{eq('eqn:soln1D')}, which the simulation follows. τ < 0 reaches 0 in finite time "
        f"t = x1(0)^−τ/(−τ); τ > 0 decays like a power of t. (c) The worked example "
        f"τ = {num(tau_ex)} with both gain readings: the paper's k1 = {num(g_pap['k1'])}, "
        f"k2 = {num(g_pap['k2'])} (alternative) follows (1 − {num(-tau_ex)}t)^"
        f"({_frac(-1 / tau_ex)}) until it reaches 0 at {num(ds_1d.attrs['ex_settling_time'])} s, "
        f"then leaves the origin (unstable); the project's k1 = {num(g_pro['k1'])}, "
        f"k2 = {num(g_pro['k2'])} stays at 0.",
        _call("paper_figures.fig_1d_convergence", ds_1d), lambda: ds_1d))

    thr = OBSERVER_THRESHOLD
    tt = {k: examples[k].time_to(thr) for k in examples}
    fr = examples["fractional"]
    chat = float(np.median(fr.max_abs_error[fr.t > tt["fractional"] + 1.0]))
    pw = fr.observer.powers
    specs.append(FigureSpec(
        "fig04_observer_example", "Figure 4", "Linear and nonlinear observers (example)",
        f"The plant {eq('eqn:exmpDynm')} from {ds_obs_ex.attrs['initial_state']} with the "
        f"linear observer {eq('eqn:linObsv')} and the fractional-power observer "
        f"{eq('eqn:nonlinObsv')} (powers {_frac(pw[0])}, {_frac(pw[1])}), both from "
        f"{ds_obs_ex.attrs['initial_estimate']}, gains l1 = {num(fr.observer.l1)}, "
        f"l2 = {num(fr.observer.l2)}, RK4 dt = {num(ds_obs_ex.attrs['dt'] * 1e3)} ms. The "
        f"estimation error stays below {_ten_power(thr)} from t = {tt['fractional']:.2f} s "
        f"(fractional) and {tt['linear']:.2f} s (linear). Once settled, the fractional "
        f"observer's error chatters at about {chat:.0e}: its right-hand side is not "
        f"Lipschitz at zero error, so it settles to the level of the integration step, while "
        f"the linear observer's error keeps decaying exponentially.",
        _call("paper_figures.fig_observer_example", examples, thr), lambda: ds_obs_ex))

    def speed_error(r):
        return np.abs(r.speeds[:, :r.n] - r.speed_estimates).max(axis=1)

    ot = {k: convergence_time(r.t, speed_error(r), thr) for k, r in obs_runs.items()}
    rf_ = obs_runs["fractional"]
    ef = speed_error(rf_)
    fchat = (float(np.median(ef[rf_.t > ot["fractional"] + 5.0]))
             if np.isfinite(ot["fractional"]) else float("nan"))
    v0 = 0.5 * (rf_.params["v_min"] + rf_.params["v_max"])
    specs.append(FigureSpec(
        "fig05_observer_run", "Figure 5", "Observer estimating every UAV's speed",
        f"Set A, τ = {num(rf_.params['tau'])}: each UAV's speed (solid) and its estimate "
        f"(dashed), estimates starting at (v_min + v_max)/2 = {num(v0)} m/s (reading decision "
        f"5). The fractional observer (the paper's) brings every error below "
        f"{_ten_power(thr)} m/s from t = {num(ot['fractional'])} s, the linear baseline from "
        f"t = {num(ot['linear'])} s. The fractional error then stays near {fchat:.0e} m/s, "
        f"the level of the observer's fixed step "
        f"({num(rf_.integrator.get('observer_dt', float('nan')))} s).",
        _call("paper_figures.fig_observer_run", obs_runs, thr),
        lambda: results_dataset(list(obs_runs.values()), "observer", list(obs_runs))))

    lim = run_input_limits(runs_A)
    first = 6

    def run_figure(r, title):
        # Figures 6-10 and U1: the same input limits and time axes, to compare by eye
        return _call("run_figures.fig_run", r, input_limits=lim, threshold=threshold,
                     t_split=t_split, title=title)

    for k, tau in enumerate(taus):
        r = by[("A", tau)]
        specs.append(FigureSpec(
            f"fig{first + k:02d}_run_A_tau{tau_str(tau)}", f"Figure {first + k}",
            f"Results of the formation controller with {tau_label(tau)}",
            f"Set A, {tau_label(tau)} (α₁ = {num(r.params['alpha1'])}, α₂ = "
            f"{num(r.params['alpha2'])}, {eq('eqn:controllerCJ')}): (a) trajectories, (b) "
            f"control inputs on symmetric-log axes with the same limits in Figures "
            f"{first}-{first + len(taus) - 1}, (c) speed and heading (unwrapped), (d) "
            f"position errors |pᵢ − pₜ − Pᵢ| (log axis) with the {num(threshold)} m "
            f"threshold. {_metric_line(r.metrics(threshold))}."
            + _split_note(t_split, t_end),
            run_figure(r, f"set A, {tau_label(tau)} (α₁ = {r.params['alpha1']:.3g}, "
                          f"α₂ = {r.params['alpha2']:.3g})"),
            (lambda r=r: r.to_xarray())))

    for k, s in enumerate(("A", "B")):
        rs = [by[(s, t)] for t in taus]
        lam0 = rs[0].lambda2[0]
        better = "above" if lam0 > lam_sq else "below"
        specs.append(FigureSpec(
            f"fig{first + len(taus) + k}_lambda2_{s}", f"Figure {first + len(taus) + k}",
            f"Connectivity profiles with varying τ, initial condition {s}",
            f"λ₂(t) of the {len(rs)} runs of set {s}, the whole run. Dashed: λ₂ of the ideal "
            f"formation around the target, {num(lam_sq, 4)}; set {s} starts {better} it "
            f"(λ₂(0) = {num(lam0, 4)}) and every run ends within "
            f"{num(max(abs(r.lambda2[-1] - lam_sq) for r in rs), 2)} of it."
            + _split_note(t_split, t_end),
            _call("run_figures.fig_lambda2", rs, reference=lam_sq, t_split=t_split,
                  title=f"connectivity profiles, initial set {s}"),
            (lambda rs=rs: results_dataset(rs, "tau", list(taus)))))

    n_starts = max((x.pairs for v in paired or () for _, x in v.comparisons), default=0)
    specs.append(FigureSpec(
        "figC1_claims", "Figure C1", "The paper's four claims, measured",
        "The metrics that decide the claims (Result.metrics(), meanings in the table above) "
        "against τ; circles: set A, squares: set B. Titles give the verdict of the rule "
        "stated with the table"
        + ("" if not paired else
           f", then the paired verdict over {n_starts} random starts with the median paired "
           "difference (% of the τ > 0 median), its 95 % bootstrap interval and the "
           "Holm-adjusted p-value (the table below)") + ".",
        _call("claims_figure.fig_claims", table, verdicts, paired=paired),
        lambda: table_dataset(table),
        section="claims"))
    pw_text = "; ".join(
        f"τ = {num(t)}: " + ", ".join(
            f"{w.replace('alpha', 'α')} = {num(a)}" for a, w, tt_ in zip(
                ds_lemma["alpha"].values, ds_lemma["which"].values, ds_lemma["tau"].values)
            if tt_ == t)
        for t in dict.fromkeys(float(x) for x in ds_lemma["tau"].values))
    specs.append(FigureSpec(
        "figL1_lemma1", "Figure L1", "Lemma 1: the residual function and its bound",
        f"(a) f̄(r) of {eq('eqn:funcResidue')} for the paper's fractional powers ({pw_text}) "
        f"with the bound 2^(1−α) − 1 of {eq('ineq:err3')} (thin lines). (b) "
        f"α = 1 − log2(1 + ε), the power that guarantees f̄ ≤ ε; dots: the bound each paper "
        f"power gives, diamonds: the largest f̄ measured (at most "
        f"{num(float(ds_lemma['f_max'].max()))}, against bounds up to "
        f"{num(float(ds_lemma['bound'].max()))}). The bound holds but is not tight; it is "
        f"about one ratio of distances in 1-D, not about the residual r_s itself.",
        _call("proof_figures.fig_lemma1", ds_lemma), lambda: ds_lemma, section="proof"))
    t_proof = float(t_split) if t_split is not None else 30.0
    specs.append(FigureSpec(
        "figP1_proof_terms", "Figure P1", "The residual r_s against F along every run",
        f"Top: ‖F‖ (solid, the z2 row of the homogeneous part of {eq('eqn:NLerrSP1')}) and "
        f"‖r_s‖ (dashed) for every run (τ = 0 has r_s = 0 exactly). Middle: their ratio where "
        f"‖F‖ exceeds {_ten_power(f_floor)} of its maximum (after finite-time convergence both "
        f"vanish). Bottom: the true ‖(Lₙ + Bₙ)⁻¹‖₂ = 1/λ_min(Lₙ + Bₙ) against the paper's "
        f"bound {num(ds_proof.attrs['paper_bound'])} ({eq('eqn:normMat')}). First "
        f"{num(t_proof)} s (afterwards nothing changes).",
        _call("proof_figures.fig_proof_terms", ds_proof, t_max=t_proof), lambda: ds_proof,
        section="proof"))

    a_alt = alt_by[("A", -0.1)]
    tgt = a_alt.scenario.target if a_alt.scenario is not None else None
    amp = getattr(tgt, "amplitude", None)
    per = getattr(tgt, "period", None)
    man = (f"[0, {num(amp)} sin(2πt/{num(per)})]" if amp is not None and per is not None
           else "of the Simulation Results")
    specs.append(FigureSpec(
        "figU1_unicycle_run_A_tau-0.1", "Figure U1",
        f"Alternative reading of the target manoeuvre (unicycle): set A, τ = "
        f"{num(a_alt.params['tau'])}",
        f"ALTERNATIVE READING (reading decision 2): the target's input {man} read as "
        f"[v′, φ′], so the target loops. Same panels as Figures {first}-"
        f"{first + len(taus) - 1}. {_metric_line(a_alt.metrics(threshold))}."
        + _split_note(t_split, t_end),
        run_figure(a_alt, "Alternative (unicycle) target manoeuvre: set A, "
                          f"τ = {num(a_alt.params['tau'])}"),
        lambda: a_alt.to_xarray(), section="alternative"))
    alt_rs = [alt_by[("A", t)] for t in taus]
    specs.append(FigureSpec(
        "figU2_unicycle_lambda2_A", "Figure U2",
        "Alternative reading (unicycle): connectivity profiles, set A",
        f"ALTERNATIVE READING (reading decision 2): λ₂(t) for the {len(alt_rs)} values of τ "
        f"of set A when the target flies the unicycle reading of the manoeuvre."
        + _split_note(t_split, t_end),
        _call("run_figures.fig_lambda2", alt_rs, reference=lam_sq, t_split=t_split,
              title="Alternative (unicycle) manoeuvre: connectivity, set A"),
        lambda: results_dataset(alt_rs, "tau", list(taus)), section="alternative"))
    for spec in specs:                  # every figure's title starts with its label
        name, args, kwargs = spec.draw
        spec.draw = (name, args, {"label": spec.label, **kwargs})
    return specs


def _formation_data(n, delta):
    from encircle.outputs.report.data import data_formation

    return data_formation(n, delta)
