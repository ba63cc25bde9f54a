"""A scenario: every input of one closed-loop run, validated once, immutable.

Data flows one way: ``Scenario -> simulate -> Result -> metrics, plots, report``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from .laws import ControlLaw, FractionalPower
from .schema import params_of
from .dynamics import UAVModel
from .errors import ValidationError, check_array
from .formation import Formation
from .graph import Graph
from .sensing import MeasurementNoise
from .comm import Comm
from .faults import Faults
from .wind import Wind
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
    controller : ControlLaw
        The control law (:mod:`encircle.laws`; default the paper's
        :class:`~encircle.laws.FractionalPower`) with its gains, neighbour-acceleration mode
        and control timing.
    uav : UAVModel
        Speed bounds and actuator limits.
    observer : Observer or None
        Speed observer run alongside the simulation (see :mod:`encircle.observers`).
    observer_initial_speed : array (n,) or None
        Initial speed estimates in m/s; default ``(v_min + v_max) / 2`` for every UAV (the
        observer knows nothing of the speed but its bounds). The position-like observer state
        ``zh`` starts at its measured value.
    wind : Wind
        Constant wind and gusts added to the kinematics (:mod:`encircle.wind`; default none).
    comm : Comm
        Broadcast period, latency, jitter and loss of the UAVs' messages
        (:mod:`encircle.comm`; default ideal: current states known).
    faults : Faults
        UAV faults (drop, silent, stuck) and the reslot policy (:mod:`encircle.faults`).
    noise : MeasurementNoise
        Noise on the observer's measurements (the controller uses the true state).
    name : str
        A label carried into results.
    """

    initial: np.ndarray
    formation: Formation | None = None
    target: TargetMotion = field(default_factory=PaperManeuver)
    graph: Graph = field(default_factory=Graph)
    controller: ControlLaw = field(default_factory=FractionalPower)
    uav: UAVModel = field(default_factory=UAVModel)
    observer: object | None = None
    observer_initial_speed: np.ndarray | None = None
    noise: MeasurementNoise = field(default_factory=MeasurementNoise)
    wind: Wind = field(default_factory=Wind)
    comm: Comm = field(default_factory=Comm)
    faults: Faults = field(default_factory=Faults)
    name: str = "scenario"

    def __post_init__(self):
        init = check_array("initial", self.initial, (None, 4))
        n = init.shape[0]
        if n < 1:
            raise ValidationError("initial", "no UAV", "at least one row [x, y, v, phi]")
        object.__setattr__(self, "initial", init)
        for fname, cls in (("graph", Graph), ("controller", ControlLaw), ("uav", UAVModel),
                           ("noise", MeasurementNoise), ("wind", Wind), ("comm", Comm),
                           ("faults", Faults)):
            if not isinstance(getattr(self, fname), cls):
                raise ValidationError(fname, getattr(self, fname), f"a {cls.__name__}")
        if not isinstance(self.target, TargetMotion):
            raise ValidationError("target", self.target, "a TargetMotion")
        if not isinstance(self.name, str) or "\0" in self.name:
            raise ValidationError("name", self.name, "a string (without NUL characters)")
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
        self.faults.check(n)
        if self.controller.speed_source == "observer" and self.observer is None:
            raise ValidationError("controller.speed_source", "observer",
                                  "'true' when the scenario has no observer (set observer)")
        from .engine.sparse_law import DENSE_MAX_N

        if n > DENSE_MAX_N:
            for key, on in (("controller.speed_source", self.controller.speed_source == "observer"),
                            ("comm.period", self.comm.active), ("faults", bool(self.faults))):
                if on:
                    raise ValidationError(key, getattr(self.comm, "period") if key == "comm.period"
                                          else ("observer" if key.startswith("controller")
                                                else "faults"),
                                          f"its default with n = {n} UAVs: real conditions "
                                          f"need n <= {DENSE_MAX_N} (the dense path)")
        if self.observer_initial_speed is not None:
            vh = check_array("observer_initial_speed", self.observer_initial_speed, (n,))
            object.__setattr__(self, "observer_initial_speed", vh)

    @property
    def conditioned(self) -> bool:
        """True when the real-conditions law runs (faults, messages or output feedback)."""
        return (bool(self.faults) or self.comm.active
                or self.controller.speed_source == "observer")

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
        """A copy with some fields changed (validated again).

        Keys are Scenario fields, declared parameters by name where the name is unique
        (``tau``, ``k1``, ``R``, ``sigma``, ``v_min``, ``l1``, ...: :mod:`encircle.schema`),
        or dotted ``section_name`` keys as in files, passed as ``**{"graph.R": 250.0}``;
        ``law`` switches the control law (shared parameters carry over); ``delta`` rebuilds
        the polygon.
        """
        from .laws import LAWS

        subs = {sec: getattr(self, sec) for sec in _SECTIONS}
        edits: dict = {sec: {} for sec in _SECTIONS}
        law = changes.pop("law", changes.pop("controller.law", None))
        if law is not None:
            from .errors import check_choice

            check_choice("controller.law", law, tuple(LAWS))
        for key in list(changes):
            if "." in key:
                sec, name = key.split(".", 1)
            else:
                owners = [sec for sec, comp in subs.items()
                          if comp is not None and key in comp.values()]
                if law is not None and key in {n for n, _ in params_of(LAWS[law])}:
                    owners = ["controller"]
                if len(owners) != 1:
                    continue
                sec, name = owners[0], key
            if sec not in _SECTIONS:
                continue
            edits[sec][name] = changes.pop(key)
        out = {}
        for sec, kw in edits.items():
            given = sec in changes
            comp = changes.pop(sec) if given else subs[sec]
            if given:
                out[sec] = comp
            if sec == "controller" and law is not None and law != comp.law:
                keep = {k: v for k, v in comp.values().items()
                        if k in {n for n, _ in params_of(LAWS[law])}}
                out[sec] = LAWS[law](**{**keep, **kw})
            elif kw:
                if comp is None:
                    raise ValidationError(f"{sec}.{next(iter(kw))}", kw[next(iter(kw))],
                                          f"omitted: this scenario has no {sec}")
                bad = sorted(set(kw) - set(comp.values()))
                if bad:
                    raise ValidationError(f"{sec}.{bad[0]}", kw[bad[0]],
                                          "one of " + ", ".join(comp.values()))
                out[sec] = dataclasses.replace(comp, **kw)
        if "delta" in changes:
            out["formation"] = Formation(n=self.n, delta=changes.pop("delta"),
                                         angles=self.formation.angles)
        unknown = set(changes) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            k = sorted(unknown)[0]
            raise ValidationError(k, changes[k], "a Scenario field, a parameter name (tau, k1, "
                                  "R, v_min, ...), section.name, law or delta")
        out.update(changes)
        return dataclasses.replace(self, **out)


#: sections whose parameters ``Scenario.replace`` reaches into
_SECTIONS = ("graph", "uav", "controller", "observer", "noise", "wind", "comm")
