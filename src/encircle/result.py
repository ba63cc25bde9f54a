"""The outcome of one simulated run, with the target as a named agent.

Shapes (``T`` output times, ``n`` UAVs; agent axis = the n UAVs, then ``"target"``):

``t (T,)``, ``positions (T, n+1, 2)``, ``speeds (T, n+1)``, ``headings (T, n+1)``,
``inputs (T, n, 2)`` = applied ``[v', phi']``, ``lambda2 (T,)``,
``formation_error (T, n)`` = ``|p_i - p_t - P_i|``, ``speed_estimates (T, n)`` or None.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np

from . import __version__
from .schema import scenario_params

__all__ = ["Result", "TARGET"]

#: name of the target on the agent axis
TARGET = "target"


@dataclass(eq=False)
class Result:
    """One run: trajectories, inputs, connectivity, estimates and how they were computed.

    Attributes
    ----------
    t : (T,) seconds
    positions : (T, n+1, 2) metres; the target is the last agent, named ``"target"``
    speeds, headings : (T, n+1) m/s and rad
    inputs : (T, n, 2) applied ``[v' (m/s^2), phi' (rad/s)]``
    lambda2 : (T,) algebraic connectivity of the (n+1)-agent graph
    formation_error : (T, n) metres, ``|p_i - p_t - P_i|``
    speed_estimates : (T, n) m/s or None (no observer)
    offsets : (n, 2) desired offsets ``P_i``
    events : list of dict ``{"time", "uav", "event": "lost" | "regained"}``: a UAV losing or
        regaining a path to the target (while lost, its group holds speed and heading)
    integrator : dict: method, step or tolerances, step counts, version, and the honesty
        flags: ``limited`` (the step limit was reached, or the sampled motion was faster than
        ``v_max`` allows: ``impossible_motion_at`` is the first such output time),
        ``diverged`` (a state, input or ``lambda_2`` became non-finite, first at
        ``diverged_at``; every metric is then NaN)
    params : dict: the scenario's scalar parameters
    scenario : the Scenario, when the result was simulated in this process (None if loaded)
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
        return [f"uav{i + 1}" for i in range(self.n)] + [TARGET]

    @property
    def target_position(self) -> np.ndarray:
        """``(T, 2)``"""
        return self.positions[:, -1]

    @property
    def accelerations(self) -> np.ndarray:
        """Applied UAV accelerations ``p''_i = M_i u_i`` (``eqn:model``), ``(T, n, 2)``."""
        v, phi = self.speeds[:, :-1], self.headings[:, :-1]
        c, s = np.cos(phi), np.sin(phi)
        dv, dphi = self.inputs[..., 0], self.inputs[..., 1]
        return np.stack([c * dv - v * s * dphi, s * dv + v * c * dphi], axis=-1)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_engine(cls, scenario, t, states, inputs, lambda2, events, info) -> "Result":
        """Assemble from the engine's sampled states ``(T, n, 6)``, inputs ``(T, n, 2)`` and
        algebraic connectivity ``(T,)``."""
        p_t, v_t, _ = scenario.target.sample(t)
        pos = np.concatenate([states[:, :, :2], p_t[:, None, :]], axis=1)
        speeds = np.concatenate([states[:, :, 2], np.hypot(v_t[:, 0], v_t[:, 1])[:, None]], axis=1)
        heads = np.concatenate([states[:, :, 3], np.arctan2(v_t[:, 1], v_t[:, 0])[:, None]], axis=1)
        off = scenario.formation.offsets
        err = np.linalg.norm(states[:, :, :2] - p_t[:, None, :] - off[None], axis=-1)
        est = states[:, :, 5].copy() if scenario.observer is not None else None
        evs = [{"time": float(e[0]), "uav": int(e[1]) + 1,
                "event": "regained" if e[2] > 0.5 else "lost"} for e in events]
        info = dict(info, version=__version__)
        return cls(t=np.asarray(t, float).copy(), positions=pos, speeds=speeds, headings=heads,
                   inputs=np.asarray(inputs, float).copy(), lambda2=np.asarray(lambda2, float).copy(),
                   formation_error=err,
                   offsets=off.copy(), speed_estimates=est, events=evs, integrator=info,
                   params=scenario_params(scenario), scenario=scenario)

    # ------------------------------------------------------------------ analysis
    def metrics(self, threshold: float = 1.0) -> dict:
        """Scalar figures of merit; see :func:`encircle.metrics.metrics`."""
        from .metrics import metrics

        return metrics(self, threshold=threshold)

    def speed_estimation_error(self) -> np.ndarray | None:
        """``speeds - speed_estimates`` of the UAVs, ``(T, n)`` (None without an observer)."""
        if self.speed_estimates is None:
            return None
        return self.speeds[:, :-1] - self.speed_estimates

    def observer_stats(self, t_from: float | None = None) -> dict | None:
        """Speed-estimation error statistics for ``t >= t_from`` (default: the second half
        of the run, after any transient): mean, rms and max-abs per UAV and pooled; see
        :func:`encircle.observers.estimation_stats`. None without an observer."""
        if self.speed_estimates is None:
            return None
        from .observers import estimation_stats

        if t_from is None:
            t_from = 0.5 * float(self.t[-1])
        return estimation_stats(self.speeds[:, :-1], self.speed_estimates, self.t, t_from)

    def plot(self, **kwargs):
        """The four-panel figure of the run (trajectories, inputs, speed and heading,
        errors), as :func:`encircle.plots.fig_run`; returns a matplotlib Figure."""
        from .plots import fig_run

        return fig_run(self, **kwargs)

    # ------------------------------------------------------------------ export
    def to_xarray(self):
        """An ``xarray.Dataset`` with dims ``time``, ``agent``, ``uav``, ``xy``, ``input``."""
        import xarray as xr

        names = self.agent_names
        data = {
            "position": (("time", "agent", "xy"), self.positions, {"units": "m"}),
            "speed": (("time", "agent"), self.speeds, {"units": "m/s"}),
            "heading": (("time", "agent"), self.headings, {"units": "rad"}),
            "inputs": (("time", "uav", "input"), self.inputs,
                      {"units": "m/s^2, rad/s", "long_name": "applied [v', phi']"}),
            "lambda2": (("time",), self.lambda2, {"long_name": "algebraic connectivity"}),
            "formation_error": (("time", "uav"), self.formation_error, {"units": "m"}),
            "offset": (("uav", "xy"), self.offsets, {"units": "m"}),
        }
        if self.speed_estimates is not None:
            data["speed_estimate"] = (("time", "uav"), self.speed_estimates, {"units": "m/s"})
        ds = xr.Dataset(
            {k: xr.Variable(d, v, attrs=a) for k, (d, v, a) in data.items()},
            coords={"time": ("time", self.t, {"units": "s"}), "agent": names,
                    "uav": names[:-1], "xy": ["x", "y"], "input": ["dv", "dphi"]},
            attrs={"encircle_version": str(self.integrator.get("version", __version__)),
                   "integrator": json.dumps(self.integrator),
                   "params": json.dumps(self.params),
                   "events": json.dumps(self.events)},
        )
        return ds

    def to_dataframe(self):
        """A long ``pandas.DataFrame``: one row per time and agent."""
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

    def save(self, path) -> None:
        """Write as NetCDF-4 (h5netcdf)."""
        self.to_xarray().to_netcdf(path, engine="h5netcdf")

    @classmethod
    def load(cls, path) -> "Result":
        """Read a file written by :meth:`save`.

        Raises :class:`~encircle.errors.FileFormatError` (one line naming the file) for a
        missing, foreign or damaged file.
        """
        import xarray as xr

        from .errors import FileFormatError

        try:
            with xr.open_dataset(path, engine="h5netcdf") as ds:
                ds = ds.load()
        except FileNotFoundError:
            raise FileFormatError(path, "file not found") from None
        except Exception as e:  # noqa: BLE001 - h5py/h5netcdf/xarray raise many types
            raise FileFormatError(path, f"not a result file written by encircle run (not "
                                        f"NetCDF-4: {type(e).__name__})") from None
        for var in ("position", "speed", "heading", "inputs", "lambda2", "formation_error",
                    "offset", "time"):
            if var not in ds.variables:
                raise FileFormatError(path, f"not a result file written by encircle run (no "
                                            f"variable {var!r})")
        try:
            return cls.from_xarray(ds)
        except (KeyError, ValueError, TypeError, IndexError) as e:
            raise FileFormatError(path, f"not a result file written by encircle run "
                                        f"({type(e).__name__})") from None

    @classmethod
    def from_xarray(cls, ds) -> "Result":
        """The inverse of :meth:`to_xarray` (``KeyError``/``ValueError`` if ``ds`` is not
        one of encircle's results)."""
        est = ds["speed_estimate"].values if "speed_estimate" in ds else None
        for k in ("integrator", "params", "events"):
            if not isinstance(json.loads(ds.attrs.get(k, "{}" if k != "events" else "[]")),
                              list if k == "events" else dict):
                raise ValueError(f"attribute {k!r} is not encircle's")
        n = ds["inputs"].shape[1] if ds["inputs"].ndim == 3 else -1
        if ds["position"].ndim != 3 or ds["position"].shape[1] != n + 1:
            raise ValueError("inconsistent shapes")
        return cls(t=ds["time"].values, positions=ds["position"].values,
                   speeds=ds["speed"].values, headings=ds["heading"].values,
                   inputs=ds["inputs"].values, lambda2=ds["lambda2"].values,
                   formation_error=ds["formation_error"].values, offsets=ds["offset"].values,
                   speed_estimates=est, events=json.loads(ds.attrs.get("events", "[]")),
                   integrator=json.loads(ds.attrs.get("integrator", "{}")),
                   params=json.loads(ds.attrs.get("params", "{}")))
