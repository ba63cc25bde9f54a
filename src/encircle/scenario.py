"""A scenario: every input of one closed-loop run, validated once, immutable.

Data flows one way: ``Scenario -> simulate -> Result -> metrics, plots, report``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from .control import Controller
from .dynamics import UAVModel
from .errors import ValidationError, check_array
from .formation import Formation
from .graph import Graph
from .sensing import MeasurementNoise
from .targets import PaperManeuver, TargetMotion

__all__ = ["Scenario"]


@dataclass(frozen=True, eq=False)
class Scenario:
    """One closed-loop run of n UAVs around a moving target.

    Parameters
    ----------
    initial : array (n, 4)
        Initial UAV states ``[x (m), y (m), v (m/s), phi (rad)]`` (``eqn:model``).
    formation : Formation
        Desired offsets ``P_i`` from the target; ``formation.n`` must equal n.
    target : TargetMotion
        The target's (non-reactive) trajectory.
    graph : Graph
        Communication model ``R``, ``sigma`` (``eqn:adj``).
    controller : Controller
        ``tau``, gains, neighbour-acceleration mode, control timing.
    uav : UAVModel
        Speed bounds and actuator limits.
    observer : Observer or None
        Speed observer run alongside the simulation (see :mod:`encircle.observers`).
    observer_initial_speed : array (n,) or None
        Initial speed estimates in m/s; default ``(v_min + v_max) / 2`` for every UAV (the
        observer knows nothing of the speed but its bounds). The position-like observer state
        ``zh`` starts at its measured value.
    noise : MeasurementNoise
        Noise on the observer's measurements (the controller uses the true state).
    name : str
        A label carried into results.
    """

    initial: np.ndarray
    formation: Formation | None = None
    target: TargetMotion = field(default_factory=PaperManeuver)
    graph: Graph = field(default_factory=Graph)
    controller: Controller = field(default_factory=Controller)
    uav: UAVModel = field(default_factory=UAVModel)
    observer: object | None = None
    observer_initial_speed: np.ndarray | None = None
    noise: MeasurementNoise = field(default_factory=MeasurementNoise)
    name: str = "scenario"

    def __post_init__(self):
        init = check_array("initial", self.initial, (None, 4))
        n = init.shape[0]
        if n < 1:
            raise ValidationError("initial", "no UAV", "at least one row [x, y, v, phi]")
        object.__setattr__(self, "initial", init)
        for fname, cls in (("graph", Graph), ("controller", Controller), ("uav", UAVModel),
                           ("noise", MeasurementNoise)):
            if not isinstance(getattr(self, fname), cls):
                raise ValidationError(fname, getattr(self, fname), f"a {cls.__name__}")
        if not isinstance(self.target, TargetMotion):
            raise ValidationError("target", self.target, "a TargetMotion")
        form = self.formation if self.formation is not None else Formation.regular(n)
        if not isinstance(form, Formation):
            raise ValidationError("formation", form, "a Formation")
        if form.n != n:
            raise ValidationError("formation.n", form.n, f"= n = {n} (one offset per UAV)")
        object.__setattr__(self, "formation", form)
        v = init[:, 2]
        bad = np.flatnonzero((v < self.uav.v_min) | (v > self.uav.v_max))
        if bad.size:
            i = int(bad[0])
            raise ValidationError(f"initial[{i}].v", float(v[i]),
                                  f"within [uav.v_min, uav.v_max] = [{self.uav.v_min:g}, {self.uav.v_max:g}]")
        from .observers import make_observer

        object.__setattr__(self, "observer", make_observer(self.observer))
        if self.observer_initial_speed is not None:
            vh = check_array("observer_initial_speed", self.observer_initial_speed, (n,))
            object.__setattr__(self, "observer_initial_speed", vh)

    @property
    def n(self) -> int:
        """Number of UAVs."""
        return self.initial.shape[0]

    @property
    def initial_speed_estimates(self) -> np.ndarray:
        """Initial speed estimates ``(n,)`` actually used."""
        if self.observer_initial_speed is not None:
            return self.observer_initial_speed
        return np.full(self.n, 0.5 * (self.uav.v_min + self.uav.v_max))

    def replace(self, **changes) -> "Scenario":
        """A copy with some fields changed (validated again). Keys ``tau``, ``k1``, ``k2``,
        ``R``, ``sigma``, ``delta``, ``v_min``, ``v_max`` reach into the sub-objects."""
        sub = {"controller": ("tau", "k1", "k2", "neighbour_accel", "sample_period"),
               "graph": ("R", "sigma"),
               "uav": ("v_min", "v_max", "max_accel", "max_turn_rate")}
        out = {}
        for obj, keys in sub.items():
            mine = {k: changes.pop(k) for k in keys if k in changes}
            if mine:
                out[obj] = dataclasses.replace(changes.pop(obj, getattr(self, obj)), **mine)
        if "delta" in changes:
            out["formation"] = Formation(n=self.n, delta=changes.pop("delta"),
                                         angles=self.formation.angles)
        unknown = set(changes) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            k = sorted(unknown)[0]
            raise ValidationError(k, changes[k], "a Scenario field or one of tau, k1, k2, R, sigma, "
                                  "delta, v_min, v_max, max_accel, max_turn_rate")
        out.update(changes)
        return dataclasses.replace(self, **out)
