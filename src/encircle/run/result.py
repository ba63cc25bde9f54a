"""The outcome of one simulated run, with the target as a named agent.

Shapes (``T`` output times, ``n`` UAVs; agent axis = the n UAVs, then ``"target"``):

``t (T,)``, ``positions (T, n+1, 2)``, ``speeds (T, n+1)``, ``headings (T, n+1)``,
``inputs (T, n, 2)`` = applied ``[v', phi']``, ``lambda2 (T,)``,
``formation_error (T, n)`` = ``|p_i - p_t - P_i|``, ``speed_estimates (T, n)`` or None.

In a notebook a result shows itself as a short summary (``repr``) or an HTML card with its
law, key parameters, the conditions that were not ideal (messages, faults, wind, the
observer in the loop, noise: :func:`encircle.run.describe.conditions`, read from ``params``
so that a loaded result shows them too), metrics and a small trajectory plot; a metric
within rounding of 0 is shown as 0 (:func:`encircle.measure.metrics.format_value`).

:meth:`Result.save` writes NetCDF-4 following the CF conventions (see
:meth:`Result.to_xarray`), each numeric variable with the SHA-256 checksum of its values;
:meth:`Result.load` reads it back and verifies them, so that a file altered after it was
written is refused, not read as data.
"""

from __future__ import annotations

import hashlib
import html
import json
import os
import warnings
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from encircle._version import __version__
from encircle.errors import FileFormatError
from encircle.measure.metrics import METRICS, clamp_connectivity, format_value
from encircle.measure.reachability import cut_off_at_start, reachability
from encircle.measure.metrics import WINDOW, metrics as run_metrics
from encircle.measure.separation import close_approaches
from encircle.engine.safety_filter import slack_events
from encircle.engine.rk4 import step_instants
from encircle.model.faults import formation_error
from encircle.model.orbit import orbit_plan, orbit_rate_of, slot_positions
from encircle.model.observers import estimation_stats
from encircle.model.registry import scenario_params
from encircle.paper.equations import paper_citation
from encircle.run.describe import conditions, law_text

if TYPE_CHECKING:  # annotations only
    import matplotlib.figure
    from encircle.model.scenario import Scenario
    import pandas
    import xarray

__all__ = ["Result", "TARGET", "CHECKSUM_ATTR", "checksum"]

#: name of the target on the agent axis
TARGET = "target"
#: the attribute of each numeric variable of a saved result that holds its checksum
CHECKSUM_ATTR = "encircle_sha256"
#: the global attribute that says a file's variables carry checksums
_CHECKSUMS = "encircle_checksums"
#: the global attributes a result's own file has (their absence is said, not guessed)
_RECORDS = ("params", "integrator", "events")


@dataclass(eq=False)
class Result:
    """One run: trajectories, inputs, connectivity, estimates and how they were computed.

    Attributes
    ----------
    t : (T,) seconds
    positions : (T, n+1, 2) metres; the target is the last agent, named ``"target"``
    speeds, headings : (T, n+1) m/s and rad
    inputs : (T, n, 2) applied ``[v' (m/s^2), phi' (rad/s)]``
    lambda2 : (T,) algebraic connectivity of the graph of the UAVs still flying and the
        target (a dropped UAV leaves it; 0 once every UAV dropped out)
    formation_error : (T, n) metres, ``|p_i - p_t - P_i|``
    speed_estimates : (T, n) m/s or None (no observer)
    offsets : (n, 2) desired offsets ``P_i``
    events : list of dict ``{"time", "uav", "event", ...}`` in time order: ``"lost"`` |
        ``"regained"``, a UAV losing or regaining a path to the target (while lost, its group
        holds speed and heading); ``"close_approach"`` (with ``"other"``, ``"until"``,
        ``"distance"``), two UAVs closer than ``uav.safety_radius`` (:mod:`encircle.measure.separation`);
        ``"safety_slack"`` (with ``"until"``, ``"slack"``), a UAV whose safety constraints
        and input limits could not all hold (:mod:`encircle.model.safety`)
    integrator : dict: method, step or tolerances, step counts (``steps``, ``rejected``,
        ``forced`` at ``h_min``, ``rhs_evaluations``; adaptive: ``bound_events``, the steps
        ended at a UAV's arrival on a speed bound; on the large-swarm path, the steps with an
        arrival, most handled inside the step: :mod:`encircle.engine.speed_bound`), version, and the honesty
        flags: ``limited`` (the step limit was reached, or the sampled motion was faster than
        ``v_max`` allows: ``impossible_motion_at`` is the first such output time, and every
        metric is then NaN),
        ``diverged`` (a state, input or ``lambda_2`` became non-finite, first at
        ``diverged_at``; every metric is then NaN)
    params : dict: the scenario's scalar parameters
    scenario : the Scenario (simulated in this process, or rebuilt by :meth:`load`; None
        when loaded from a file that does not record it)
    """

    t: np.ndarray
    positions: np.ndarray
    speeds: np.ndarray
    headings: np.ndarray
    inputs: np.ndarray
    lambda2: np.ndarray
    formation_error: np.ndarray
    offsets: np.ndarray
    speed_estimates: np.ndarray | None = None
    events: list = field(default_factory=list)
    integrator: dict = field(default_factory=dict)
    params: dict = field(default_factory=dict)
    scenario: object | None = None

    @property
    def n(self) -> int:
        """Number of UAVs."""
        return self.inputs.shape[1]

    @property
    def agent_names(self) -> list[str]:
        """``["uav1", ..., "uavn", "target"]``: names along the agent axis."""
        return [f"uav{i + 1}" for i in range(self.n)] + [TARGET]

    @property
    def target_position(self) -> np.ndarray:
        """``(T, 2)``"""
        return self.positions[:, -1]

    @property
    def orbit_rate(self) -> float:
        """The rate (rad/s, counter-clockwise positive) at which the slots rotated about the
        target (``formation.orbit_rate``, ``"auto"`` as chosen; 0: fixed slots)."""
        return orbit_rate_of(self.params)

    def slots(self) -> np.ndarray:
        """The desired offsets ``P_i(t)`` from the target at each sample, ``(T, n, 2)``:
        :attr:`offsets` rotated by ``orbit_rate t`` (:mod:`encircle.model.orbit`)."""
        return slot_positions(self.offsets, self.orbit_rate, self.t)

    @property
    def accelerations(self) -> np.ndarray:
        """Applied UAV accelerations ``p''_i = M_i u_i`` (``eqn:model``), ``(T, n, 2)``."""
        v, phi = self.speeds[:, :-1], self.headings[:, :-1]
        c, s = np.cos(phi), np.sin(phi)
        dv, dphi = self.inputs[..., 0], self.inputs[..., 1]
        return np.stack([c * dv - v * s * dphi, s * dv + v * c * dphi], axis=-1)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_engine(cls, scenario: Scenario, t: np.ndarray, states: np.ndarray, inputs: np.ndarray,
                    lambda2: np.ndarray, events: np.ndarray, info: dict) -> "Result":
        """Assemble from the engine's sampled states ``(T, n, 6)``, inputs ``(T, n, 2)`` and
        algebraic connectivity ``(T,)``."""
        p_t, v_t, _ = scenario.target.sample(t)
        pos = np.concatenate([states[:, :, :2], p_t[:, None, :]], axis=1)
        speeds = np.concatenate([states[:, :, 2], np.hypot(v_t[:, 0], v_t[:, 1])[:, None]], axis=1)
        heads = np.concatenate([states[:, :, 3], np.arctan2(v_t[:, 1], v_t[:, 0])[:, None]], axis=1)
        off = scenario.formation.offsets
        rate = scenario.formation.rate  # the slots P_i(t) rotate at it (encircle.model.orbit)
        slots = off[None] if rate == 0.0 else slot_positions(off, rate, t)
        err = np.linalg.norm(states[:, :, :2] - p_t[:, None, :] - slots, axis=-1)
        if scenario.faults:  # slots moved by a reslot; dropped UAVs leave the formation
            err = formation_error(scenario.faults, t, states[:, :, :2], p_t, off)
        est = states[:, :, 5].copy() if scenario.observer is not None else None
        evs = [{"time": float(e[0]), "uav": int(e[1]) + 1,
                "event": "regained" if e[2] > 0.5 else "lost"} for e in events]
        params = scenario_params(scenario)
        if scenario.formation.rotating and t.shape[0]:  # the rate and what it asks of the UAVs
            params["orbit"] = orbit_plan(scenario.formation, scenario.target, scenario.uav,
                                         float(t[-1])).record()
        if t.shape[0] and not clamp_connectivity(float(lambda2[0]), scenario.n + 1) > 0.0:
            # UAVs cut off from the start: a "lost" event at t = 0 each (the geometry's)
            pos0 = np.vstack([states[0, :, :2], p_t[0][None]])
            evs += [{"time": float(t[0]), "uav": int(i) + 1, "event": "lost"}
                    for i in cut_off_at_start(pos0, scenario.graph.R, scenario.graph.sigma,
                                              scenario.graph.target_link,
                                              params["faults"] if scenario.faults else None,
                                              float(t[0]))]
        faults = scenario.faults.records()
        if info.get("method") == "rk4":  # struck at the first step start at or after
            for f, ta in zip(faults, step_instants([f["time"] for f in faults], info["dt"],
                                                   float(t[-1]))):
                f["time"] = ta
        evs = sorted(evs + faults
                     + close_approaches(t, states[:, :, :2], scenario.uav.safety_radius)
                     + slack_events(scenario, t, states, inputs),
                     key=lambda e: e["time"])
        info = dict(info, version=__version__)
        return cls(t=np.asarray(t, float).copy(), positions=pos, speeds=speeds, headings=heads,
                   inputs=np.asarray(inputs, float).copy(), lambda2=np.asarray(lambda2, float).copy(),
                   formation_error=err,
                   offsets=off.copy(), speed_estimates=est, events=evs, integrator=info,
                   params=params, scenario=scenario)

    # ------------------------------------------------------------------ analysis
    def metrics(self, threshold: float = 1.0, window: float = WINDOW) -> dict:
        """Scalar figures of merit; see :func:`encircle.measure.metrics.metrics` (``window``,
        s: the final window of the offset metrics)."""
        return run_metrics(self, threshold=threshold, window=window)

    def speed_estimation_error(self) -> np.ndarray | None:
        """``speeds - speed_estimates`` of the UAVs, ``(T, n)`` (None without an observer)."""
        if self.speed_estimates is None:
            return None
        return self.speeds[:, :-1] - self.speed_estimates

    def observer_stats(self, t_from: float | None = None) -> dict | None:
        """Speed-estimation error statistics for ``t >= t_from`` (default: the second half
        of the run, after any transient): mean, rms and max-abs per UAV and pooled; see
        :func:`encircle.model.observers.estimation_stats`. None without an observer."""
        if self.speed_estimates is None:
            return None
        if t_from is None:
            t_from = 0.5 * float(self.t[-1])
        return estimation_stats(self.speeds[:, :-1], self.speed_estimates, self.t, t_from)

    def reachability(self) -> dict:
        """Per sample, who can hear the target (:mod:`encircle.measure.reachability`):
        ``reachable`` (T,) the UAVs with a path to it, ``groups`` (T,) the connected groups
        of the UAVs still flying and the target (1: connected), ``lambda2_target`` (T,)
        ``lambda_2`` of the target's group alone (held between the samples where
        ``lambda_2`` itself was computed, ``integrator["lambda2_every"]``)."""
        n = self.n
        every = int(self.integrator.get("lambda2_every", 1) or 1)
        T = self.t.shape[0]
        at = np.zeros(T, dtype=bool)
        at[::every] = True
        at[-1] = True
        return reachability(self.t, self.positions, self.lambda2, self.params.get("R", 300.0),
                            self.params.get("sigma", 10.0),
                            self.params.get("target_link", "range"), self.params.get("faults"),
                            lambda2_at=at,
                            connected=clamp_connectivity(self.lambda2, n + 1) > 0.0)

    def plot(self, **kwargs) -> "matplotlib.figure.Figure":
        """The four-panel figure of the run (trajectories, inputs, speed and heading,
        errors), as :func:`encircle.outputs.run_figures.fig_run`; returns a matplotlib Figure."""
        from encircle.outputs.run_figures import fig_run

        return fig_run(self, **kwargs)

    # ------------------------------------------------------------------ display
    def _key_metrics(self) -> dict:
        try:
            m = self.metrics()
        except Exception:  # noqa: BLE001 - a display must not fail
            return {}
        keys = ["convergence_time", "final_error", "peak_dv", "effort", "lambda2_min"]
        if self.speed_estimates is not None:
            keys.append("speed_est_rms")
        return {k: m[k] for k in keys if k in m}

    def __repr__(self) -> str:
        integ = self.integrator or {}
        method = integ.get("method", "?")
        steps = integ.get("steps")
        how = f"{method}" + (f", {steps} steps" if steps is not None else "")
        name = self.params.get("name")
        head = f"Result({name!r}, " if name else "Result("
        law = self.params.get("law")
        law = f"{law} law, " if law else ""
        met = ", ".join(f"{k}={_fmt(v)}" for k, v in self._key_metrics().items())
        cond = conditions(self.params)
        orbit = ""
        if self.orbit_rate != 0.0:  # a rotating formation (encircle.model.orbit)
            auto = (self.params.get("orbit") or {}).get("auto")
            orbit = f"; slots orbit at {self.orbit_rate:.4g} rad/s" + (" (auto)" if auto else "")

        def text(detail: bool) -> str:
            said = ", ".join(f"{w} ({t})" if detail else w for w, t in cond)
            return (f"{head}n={self.n}, {law}t=[{_fmt(self.t[0])}, {_fmt(self.t[-1])}] s, "
                    f"{len(self.t)} samples, {how}" + orbit
                    + (f"; conditions: {said}" if said else "")
                    + (f"; {met}" if met else "") + ")")

        out = text(True)
        if len(out) >= 500:  # the conditions by name only, so that the metrics still show
            out = text(False)
        return out if len(out) < 500 else out[:496] + "...)"

    def _repr_html_(self) -> str:
        """An HTML card for notebooks: the law, key parameters, the conditions that were not
        ideal, key metrics (with units) and a small SVG plot of the trajectories."""
        esc = html.escape
        p = self.params
        rows = [("UAVs", self.n), ("horizon", f"{_fmt(self.t[-1])} s ({len(self.t)} samples)")]
        law = law_text(p)
        if law:
            rows.append(("control law", law))
        for key, label, unit in (("R", "range R", "m"), ("sigma", "sigma", ""),
                                 ("delta", "radius delta", "m"), ("v_min", "v_min", "m/s"),
                                 ("v_max", "v_max", "m/s"), ("target", "target", "")):
            if key in p and p[key] is not None:
                rows.append((label, f"{_fmt(p[key])} {unit}".strip()))
        obs = p.get("observer")
        if obs:
            rows.append(("observer", f"tau_o = {_fmt(obs.get('tau_o'))}"))
        integ = self.integrator or {}
        if integ:
            rows.append(("integrator", f"{integ.get('method', '?')}"
                         + (f" ({integ['pair']})" if "pair" in integ else "")
                         + (f", {integ['steps']} steps" if "steps" in integ else "")))
        par = "".join(f"<tr><th style='text-align:left'>{esc(str(k))}</th>"
                      f"<td style='text-align:left'>{esc(str(v))}</td></tr>" for k, v in rows)
        cond = conditions(p)
        if cond:  # what made the run less than ideal, under its own heading
            par += ("<tr><th colspan='2' style='text-align:left;padding-top:0.6em'>"
                    "conditions (not ideal)</th></tr>")
            par += "".join(f"<tr><th style='text-align:left'>{esc(w)}</th>"
                           f"<td style='text-align:left'>{esc(t)}</td></tr>" for w, t in cond)
        met = "".join(
            f"<tr><th style='text-align:left' title='{esc(METRICS[k].description)}'>{esc(k)}</th>"
            f"<td style='text-align:right'>{esc(_fmt(v))}</td>"
            f"<td style='text-align:left'>{esc(_unit(METRICS[k].unit))}</td></tr>"
            for k, v in self._key_metrics().items())
        title = esc(str(p.get("name") or "encircle result"))
        return (f"<div class='encircle-result'><strong>{title}</strong>"
                "<div style='display:flex;gap:1.5em;align-items:flex-start;flex-wrap:wrap'>"
                f"<table>{par}</table><table>{met}</table>{self._svg()}</div></div>")

    def _svg(self, size: int = 220) -> str:
        """Trajectories as a small inline SVG (UAVs in the figures' colours, the target dashed
        black, a dot at each end position)."""
        pos = self.positions
        ok = np.isfinite(pos).all(axis=(1, 2))
        pos = pos[ok]
        if pos.shape[0] < 2:
            return ""
        stride = max(1, pos.shape[0] // 400)
        pts = pos[::stride]
        lo, hi = pts.reshape(-1, 2).min(axis=0), pts.reshape(-1, 2).max(axis=0)
        span = float(max(hi - lo)) or 1.0
        pad = 8.0
        scale = (size - 2 * pad) / span

        def xy(q):
            return (pad + (q[..., 0] - lo[0]) * scale, size - pad - (q[..., 1] - lo[1]) * scale)

        parts = []
        palette = _palette()
        for a in range(pts.shape[1]):
            x, y = xy(pts[:, a])
            d = " ".join(f"{u:.1f},{v:.1f}" for u, v in zip(x, y))
            target = a == pts.shape[1] - 1
            colour = "#000000" if target else palette[a % len(palette)]
            dash = " stroke-dasharray='4 3'" if target else ""
            parts.append(f"<polyline points='{d}' fill='none' stroke='{colour}' "
                         f"stroke-width='1.2'{dash}/>")
            parts.append(f"<circle cx='{x[-1]:.1f}' cy='{y[-1]:.1f}' r='2.5' fill='{colour}'/>")
        label = html.escape(f"trajectories, {span:.0f} m across")
        return (f"<svg xmlns='http://www.w3.org/2000/svg' width='{size}' height='{size}' "
                f"viewBox='0 0 {size} {size}' role='img' aria-label='{label}'>"
                f"<title>{label}</title><rect width='100%' height='100%' fill='white' "
                f"stroke='#cccccc'/>{''.join(parts)}</svg>")

    # ------------------------------------------------------------------ export
    def to_xarray(self, metrics: bool = True) -> "xarray.Dataset":
        """An ``xarray.Dataset`` following the CF conventions (``Conventions = "CF-1.10"``).

        Dimensions ``time``, ``agent`` (the n UAVs, then ``"target"``), ``uav`` and ``xy``.
        Every variable and coordinate has a ``long_name``, and every numeric one a CF
        ``units`` string, one unit per variable:

        ===================  ===============  =======  ========================================
        variable             dims             units    meaning
        ===================  ===============  =======  ========================================
        ``time``             time             s        time since the start of the run
        ``position``         time, agent, xy  m        position
        ``speed``            time, agent      m s-1    speed ``v``
        ``heading``          time, agent      rad      heading ``phi`` (not wrapped)
        ``accel``            time, uav        m s-2    applied ``v'``
        ``turn_rate``        time, uav        rad s-1  applied ``phi'``
        ``lambda2``          time             1        algebraic connectivity
        ``formation_error``  time, uav        m        ``|p_i - p_t - P_i|``
        ``offset``           uav, xy          m        desired offset ``P_i``
        ``speed_estimate``   time, uav        m s-1    observer's estimate (if any)
        ===================  ===============  =======  ========================================

        With ``metrics=True`` each metric of :meth:`metrics` is also a scalar variable
        ``metric_<name>`` whose ``units`` and ``long_name`` come from
        :data:`encircle.measure.metrics.METRICS` (NaN where undefined). The global attributes hold
        the integrator, the parameters and the events as strict JSON strings.
        """
        import xarray as xr

        from encircle.io import jsonio

        names = self.agent_names
        data = {
            "position": (("time", "agent", "xy"), self.positions, "m", "position"),
            "speed": (("time", "agent"), self.speeds, "m s-1", "speed"),
            "heading": (("time", "agent"), self.headings, "rad",
                        "heading, counterclockwise from the x axis (not wrapped)"),
            "accel": (("time", "uav"), self.inputs[..., 0], "m s-2",
                      "applied tangential acceleration v' (rate of change of speed)"),
            "turn_rate": (("time", "uav"), self.inputs[..., 1], "rad s-1",
                          "applied turn rate phi'"),
            "lambda2": (("time",), self.lambda2, "1",
                        "algebraic connectivity of the communication graph (UAVs and target)"),
            "formation_error": (("time", "uav"), self.formation_error, "m",
                                "formation error |p_i - p_t - P_i|"),
            "offset": (("uav", "xy"), self.offsets, "m", "desired offset P_i from the target"),
        }
        if self.speed_estimates is not None:
            data["speed_estimate"] = (("time", "uav"), self.speed_estimates, "m s-1",
                                      "observer's speed estimate")
        if metrics:
            for k, v in self.metrics().items():
                m = METRICS.get(k)
                data[f"metric_{k}"] = ((), np.float64(v), m.unit if m else "1",
                                       m.description if m else k)
        coords = {
            "time": ("time", self.t, {"units": "s", "long_name": "time since the start of the run",
                                      "axis": "T"}),
            "agent": ("agent", names, {"long_name": "agent name (the UAVs, then the target)"}),
            "uav": ("uav", names[:-1], {"long_name": "UAV name"}),
            "xy": ("xy", ["x", "y"], {"long_name": "Cartesian component"}),
        }
        ds = xr.Dataset(
            {k: xr.Variable(d, v, attrs={"units": u, "long_name": ln})
             for k, (d, v, u, ln) in data.items()},
            coords={k: xr.Variable(*c) for k, c in coords.items()},
            attrs={"Conventions": "CF-1.10",
                   "title": f"encircle run: {self.params.get('name') or 'unnamed'}",
                   "source": f"encircle {self.integrator.get('version', __version__)}",
                   "references": paper_citation(),
                   "encircle_version": str(self.integrator.get("version", __version__)),
                   "integrator": jsonio.dumps(self.integrator),
                   "params": jsonio.dumps(self.params),
                   "events": jsonio.dumps(self.events)},
        )
        return ds

    def to_dataframe(self) -> "pandas.DataFrame":
        """A long (tidy) ``pandas.DataFrame``: one row per output time and agent.

        ``T (n + 1)`` rows, times in order and, within a time, ``uav1 .. uavn`` then
        ``target``. Columns (units as in :meth:`to_xarray`):

        ``time`` (s), ``agent`` (name), ``x``, ``y`` (m), ``speed`` (m/s), ``heading`` (rad),
        ``dv`` (applied ``v'``, m/s^2), ``dphi`` (applied ``phi'``, rad/s),
        ``formation_error`` (m), ``speed_estimate`` (m/s, only with an observer) and
        ``lambda2`` (the graph's, repeated on every agent's row). The target has no inputs,
        formation error or estimate: NaN in its rows.

        Examples
        --------
        >>> df = result.to_dataframe()                                 # doctest: +SKIP
        >>> df[df.agent == "uav1"].plot(x="time", y="formation_error")  # doctest: +SKIP
        >>> df.groupby("agent").speed.max()                            # doctest: +SKIP
        """
        import pandas as pd

        T, m = self.speeds.shape
        df = pd.DataFrame({
            "time": np.repeat(self.t, m),
            "agent": np.tile(self.agent_names, T),
            "x": self.positions[..., 0].ravel(),
            "y": self.positions[..., 1].ravel(),
            "speed": self.speeds.ravel(),
            "heading": self.headings.ravel(),
        })
        pad = np.full((T, 1), np.nan)
        df["dv"] = np.concatenate([self.inputs[..., 0], pad], axis=1).ravel()
        df["dphi"] = np.concatenate([self.inputs[..., 1], pad], axis=1).ravel()
        df["formation_error"] = np.concatenate([self.formation_error, pad], axis=1).ravel()
        if self.speed_estimates is not None:
            df["speed_estimate"] = np.concatenate([self.speed_estimates, pad], axis=1).ravel()
        df["lambda2"] = np.repeat(self.lambda2, m)
        return df

    def save(self, path: str | os.PathLike) -> None:
        """Write as NetCDF-4 (h5netcdf), CF conventions: the dataset of :meth:`to_xarray`,
        plus the resolved scenario as the strict-JSON attribute ``scenario`` (a scenario-file
        table, :mod:`encircle.io.scenario_table`) when the result has one that a file can
        express, so that :meth:`load` rebuilds it.

        Every numeric variable (coordinates included) carries the SHA-256 checksum of its
        values, :func:`checksum`, as the attribute ``encircle_sha256``; the global attribute
        ``encircle_checksums = "sha256"`` says so. :meth:`load` verifies them."""
        ds = self.to_xarray()
        for name, var in ds.variables.items():
            if var.dtype.kind in "fiub":
                var.attrs[CHECKSUM_ATTR] = checksum(var.values)
        ds.attrs[_CHECKSUMS] = "sha256"
        if self.scenario is not None:
            from encircle.io.checking import ConfigError
            from encircle.io.scenario_table import NotRepresentable, scenario_json

            try:  # validated at this run's horizon, as it was simulated
                ds.attrs["scenario"] = scenario_json(self.scenario, t_end=float(self.t[-1]))
            except NotRepresentable:  # e.g. a target given as a Python function
                pass
            except ConfigError as e:  # a file could not set it up so: save the arrays
                warnings.warn(f"{path}: the scenario is not saved, no scenario file reads it "
                              f"back ({' '.join(str(e).split())}); load gives scenario = None",
                              stacklevel=2)
        ds.to_netcdf(path, engine="h5netcdf")

    @classmethod
    def load(cls, path: str | os.PathLike, verify: bool = True) -> "Result":
        """Read a file written by :meth:`save` (by this version or 0.1.0).

        Arrays, parameters, integrator record and events come back as saved, and
        ``scenario`` is rebuilt from the file's ``scenario`` attribute (equal to the
        scenario that ran: simulating it again gives the same run). A file without that
        attribute (an older file, or a scenario no file can express) loads
        with ``scenario = None``; the parameters are still in ``params``. A ``scenario``
        attribute this version cannot build (a newer file's) gives a warning naming the
        file and the reason, and ``scenario = None``. A file without the parameters,
        integrator record or events (its attributes stripped) loads with what it has, and
        a warning naming the file and what is missing.

        Parameters
        ----------
        path : str or PathLike
        verify : bool
            Check each variable against the checksum :meth:`save` stored with it (a file
            written before checksums has none, and loads as it is). False reads a file
            that fails the check anyway: its values are then not those that were saved.

        Raises
        ------
        FileFormatError
            One line naming the file: missing, foreign or damaged, or (with ``verify``) a
            variable, named, whose values do not match their checksum.
        """
        import xarray as xr

        ds = _read_dataset(path, xr)
        for var in ("position", "speed", "heading", "lambda2", "formation_error",
                    "offset", "time"):
            if var not in ds.variables:
                raise FileFormatError(path, f"not a result file written by encircle run (no "
                                            f"variable {var!r})")
        if verify:
            _verify(path, ds)
        try:
            res = cls.from_xarray(ds)
        except (KeyError, ValueError, TypeError, IndexError) as e:
            raise FileFormatError(path, f"not a result file written by encircle run "
                                        f"({type(e).__name__})") from None
        if "scenario" in ds.attrs:
            from encircle.io.scenario_table import scenario_from_json

            try:
                res.scenario = scenario_from_json(str(ds.attrs["scenario"]),
                                                  file=f"{path}: attribute scenario")
            except Exception as e:  # noqa: BLE001 - JSON or ConfigError: one line either way
                # the arrays are sound: load them, say what is missing
                warnings.warn(f"{path}: its scenario attribute does not build a scenario "
                              f"({' '.join(str(e).split())}); loaded with scenario = None",
                              stacklevel=2)
        missing = [k for k in _RECORDS if k not in ds.attrs]
        if missing:
            if "params" in missing and res.scenario is not None:
                res.params = scenario_params(res.scenario)  # the scenario says them all
            said = {"params": "no parameters (no name, law or conditions)",
                    "integrator": "no integrator record", "events": "no events"}
            got = [said[k] for k in missing if k != "params" or res.scenario is None]
            if "params" in missing and res.scenario is not None:
                got.insert(0, "the parameters of its scenario")
            if res.scenario is None:
                got.insert(0, "scenario = None")
            warnings.warn(f"{path}: has no attribute {', '.join(missing)} (stripped, or not "
                          f"written by encircle): loaded with {', '.join(got)}", stacklevel=2)
        return res

    @classmethod
    def from_xarray(cls, ds: "xarray.Dataset") -> "Result":
        """Rebuild a result from :meth:`to_xarray`'s dataset (also the layout of encircle
        0.1.0, with one ``inputs`` variable ``(time, uav, input)``)."""
        est = ds["speed_estimate"].values if "speed_estimate" in ds else None
        if "accel" in ds:
            inputs = np.stack([ds["accel"].values, ds["turn_rate"].values], axis=-1)
        else:
            inputs = ds["inputs"].values
        for k in ("integrator", "params", "events"):
            if not isinstance(json.loads(ds.attrs.get(k, "{}" if k != "events" else "[]")),
                              list if k == "events" else dict):
                raise ValueError(f"attribute {k!r} is not encircle's")
        n = inputs.shape[1] if inputs.ndim == 3 else -1
        if ds["position"].ndim != 3 or ds["position"].shape[1] != n + 1:
            raise ValueError("inconsistent shapes")
        return cls(t=ds["time"].values, positions=ds["position"].values,
                   speeds=ds["speed"].values, headings=ds["heading"].values,
                   inputs=inputs, lambda2=ds["lambda2"].values,
                   formation_error=ds["formation_error"].values, offsets=ds["offset"].values,
                   speed_estimates=est, events=json.loads(ds.attrs.get("events", "[]")),
                   integrator=json.loads(ds.attrs.get("integrator", "{}")),
                   params=json.loads(ds.attrs.get("params", "{}")))


def checksum(values: np.ndarray) -> str:
    """``"sha256:<hex>"`` of an array's values: its dtype, shape and bytes (little-endian,
    C order, every NaN the same), so that equal values give one checksum however they were
    written and read."""
    a = np.asarray(values)
    a = np.ascontiguousarray(a, dtype=a.dtype.newbyteorder("<"))
    if a.dtype.kind == "f":  # NaN payloads and signs differ between machines and writers
        a = np.where(np.isnan(a), np.array(np.nan, a.dtype), a)
    h = hashlib.sha256(f"{a.dtype.str}{a.shape}".encode())
    h.update(a.tobytes())
    return "sha256:" + h.hexdigest()


def _verify(path, ds) -> None:
    """Raise FileFormatError naming ``path`` and the first variable of ``ds`` whose values do
    not match their stored checksum (or, in a file that declares checksums, that has
    none)."""
    declared = ds.attrs.get(_CHECKSUMS) == "sha256"
    for name, var in ds.variables.items():
        want = var.attrs.get(CHECKSUM_ATTR)
        if want is None:
            if declared and var.dtype.kind in "fiub":
                raise FileFormatError(path, f"variable {name!r} has no checksum, while the "
                                            "file says each has one (damaged or edited); "
                                            "Result.load(path, verify=False) reads it anyway")
            continue
        if checksum(var.values) != str(want):
            raise FileFormatError(path, f"variable {name!r} does not match its checksum: the "
                                        "file was altered or damaged after it was written; "
                                        "Result.load(path, verify=False) reads it anyway")


def _read_dataset(path, xr):
    """The dataset of ``path``, loaded into memory and the file closed; a FileFormatError
    naming ``path`` for a missing or unreadable file.

    A damaged file can fail half-way through h5netcdf's opening and leave a file object
    whose finaliser fails in turn (``'File' object has no attribute '_writable'``), which
    Python prints to stderr as "Exception ignored in ..." after the clean message. While
    the file is read, such failures of h5netcdf's and h5py's finalisers are dropped, and
    the garbage of a failed opening is collected at once; any other goes to the hook.
    """
    import gc
    import sys

    hook = sys.unraisablehook

    def quiet(unraisable):
        where = getattr(unraisable.object, "__module__", None) or ""
        if not where.startswith(("h5netcdf", "h5py")):
            hook(unraisable)

    sys.unraisablehook = quiet
    try:
        try:
            with xr.open_dataset(path, engine="h5netcdf") as ds:
                return ds.load()
        except FileNotFoundError:
            err = FileFormatError(path, "file not found")
        except Exception as e:  # noqa: BLE001 - h5py/h5netcdf/xarray raise many types
            err = FileFormatError(path, f"not a result file written by encircle run (not "
                                        f"NetCDF-4: {type(e).__name__})")
        gc.collect()  # a half-opened file's finaliser runs now, under the quiet hook
    finally:
        sys.unraisablehook = hook
    raise err


def _palette() -> tuple:
    """The UAV colours of the figures, so that the HTML view matches them."""
    from encircle.outputs.style import UAV_COLORS  # the one palette of figures, report and animation
    return tuple(UAV_COLORS)


def _fmt(v) -> str:
    """A number in 4 significant digits, 0 within rounding of it (NaN and None shown as
    such); others as str (:func:`encircle.measure.metrics.format_value`)."""
    return format_value(v)


def _unit(u: str) -> str:
    """A CF unit string as a reader writes it: ``m s-2`` -> ``m/s^2``."""
    return {"1": "", "m s-1": "m/s", "m s-2": "m/s^2", "rad s-1": "rad/s", "s-1": "1/s"}.get(u, u)
