"""A scenario: every input of one closed-loop run, validated once, immutable.

Data flows one way: ``Scenario -> simulate -> Result -> metrics, plots, report``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from encircle.model.laws import ControlLaw, FractionalPower
from encircle.model.laws.registry import law_class, law_name
from encircle.model.parameters import params_of
from encircle.model.dynamics import PER_UAV, UAVModel
from encircle.errors import ValidationError, check_array
from encircle.model.formation import Formation
from encircle.model.graph import Graph
from encircle.model.limits import ANGLE_MAX, POSITION_MAX, SPEED_MAX, check_magnitude
from encircle.model.sensing import MeasurementNoise
from encircle.model.comm import Comm
from encircle.model.faults import Faults
from encircle.model.wind import Wind
from encircle.model.safety import Safety
from encircle.model.targets import PaperManeuver, TargetMotion

__all__ = ["Scenario"]


@dataclass(frozen=True, eq=False)
class Scenario:
    """One closed-loop run of n UAVs around a moving target.

    Parameters
    ----------
    initial : array (n, 4)
        Initial UAV states ``[x (m), y (m), v (m/s), phi (rad)]`` (``eqn:model``): positions
        at most ``1e7`` m and headings at most ``1e4`` rad in magnitude, speeds within
        ``[uav.v_min, uav.v_max]``.
    formation : Formation
        Desired offsets ``P_i`` from the target; ``formation.n`` must equal n.
    target : TargetMotion
        The target's (non-reactive) trajectory.
    graph : Graph
        Communication model ``R``, ``sigma`` (``eqn:adj``).
    controller : ControlLaw
        The control law (:mod:`encircle.model.laws`; default the paper's
        :class:`~encircle.model.laws.FractionalPower`) with its gains, neighbour-acceleration mode
        and control timing.
    uav : UAVModel
        Speed bounds and actuator limits.
    observer : Observer or None
        Speed observer run alongside the simulation (see :mod:`encircle.model.observers`).
    observer_initial_speed : array (n,) or None
        Initial speed estimates in m/s, at most ``1e4`` in magnitude; default
        ``(v_min + v_max) / 2`` for every UAV (the observer knows nothing of the speed but its
        bounds). The position-like observer state ``zh`` starts at its measured value.
    wind : Wind
        Constant wind and gusts added to the kinematics (:mod:`encircle.model.wind`; default none).
    comm : Comm
        Broadcast period, latency, jitter and loss of the UAVs' messages
        (:mod:`encircle.model.comm`; default ideal: current states known).
    faults : Faults
        UAV faults (drop, silent, stuck) and the reslot policy (:mod:`encircle.model.faults`).
    noise : MeasurementNoise
        Noise on the observer's measurements (the controller uses the true state).
    safety : Safety
        The collision-avoidance filter between the law and the UAVs
        (:mod:`encircle.model.safety`; default none).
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
    safety: Safety = field(default_factory=Safety)
    name: str = "scenario"

    def __post_init__(self):
        init = check_array("initial", self.initial, (None, 4))
        n = init.shape[0]
        if n < 1:
            raise ValidationError("initial", "no UAV", "at least one row [x, y, v, phi]")
        check_magnitude("initial.x", init[:, 0], POSITION_MAX, " m")
        check_magnitude("initial.y", init[:, 1], POSITION_MAX, " m")
        check_magnitude("initial.phi", init[:, 3], ANGLE_MAX, " rad")
        object.__setattr__(self, "initial", init)
        for fname, cls in (("graph", Graph), ("controller", ControlLaw), ("uav", UAVModel),
                           ("noise", MeasurementNoise), ("wind", Wind), ("comm", Comm),
                           ("faults", Faults), ("safety", Safety)):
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
        m = self.uav.fleet_size
        if m is not None and m != n:  # a mixed fleet: one value per UAV (initial's rows)
            name = next(k for k in PER_UAV if isinstance(getattr(self.uav, k), tuple))
            raise ValidationError(f"uav.{name}", getattr(self.uav, name),
                                  f"a list of n = {n} values, one per UAV (it has {m})")
        v = init[:, 2]
        vmin, vmax = self.uav.per_uav("v_min", n), self.uav.per_uav("v_max", n)
        bad = np.flatnonzero((v < vmin) | (v > vmax))
        if bad.size:
            i = int(bad[0])
            keys = ("[uav.v_min[{i}], uav.v_max[{i}]]" if self.uav.mixed
                    else "[uav.v_min, uav.v_max]").format(i=i)
            raise ValidationError(f"initial[{i}].v", float(v[i]),
                                  f"within {keys} = [{vmin[i]:g}, {vmax[i]:g}]")
        from encircle.model.observers import make_observer

        object.__setattr__(self, "observer", make_observer(self.observer))
        self.faults.check(n)
        if self.controller.speed_source == "observer" and self.observer is None:
            raise ValidationError("controller.speed_source", "observer",
                                  "'true' when the scenario has no observer (set observer)")
        if np.isfinite(self.uav.per_uav("max_roll_rate", n)).any() \
                and self.controller.sample_period is None:
            # the bank command moves per control sample: continuous control has none
            raise ValidationError("uav.max_roll_rate", self.uav.max_roll_rate,
                                  "inf (no limit) unless controller.sample_period is set (the "
                                  "roll-rate limit acts on the held input, per sample)")
        if self.observer_initial_speed is not None:
            vh = check_array("observer_initial_speed", self.observer_initial_speed, (n,))
            check_magnitude("observer_initial_speed", vh, SPEED_MAX, " m/s")
            object.__setattr__(self, "observer_initial_speed", vh)
        self.safety.check_with(self.uav, self.graph, self.controller, form.offsets)

    @property
    def conditioned(self) -> bool:
        """True when the real-conditions law runs (faults, messages, output feedback, a GPS
        speed or ``noise.feedback = "measured"``)."""
        return (bool(self.faults) or self.comm.active or self.noise.measured
                or self.controller.speed_source in ("observer", "gps"))

    @property
    def measured_table(self) -> bool:
        """True when the run's noise table is the extended one
        (:meth:`~encircle.model.sensing.MeasurementNoise.table` with ``measured``): the law
        uses measurements, or the GPS speed."""
        return self.noise.measured or self.controller.speed_source == "gps"

    @property
    def n(self) -> int:
        """Number of UAVs."""
        return self.initial.shape[0]

    @property
    def initial_speed_estimates(self) -> np.ndarray:
        """Initial speed estimates ``(n,)`` actually used."""
        if self.observer_initial_speed is not None:
            return self.observer_initial_speed
        return 0.5 * (self.uav.per_uav("v_min", self.n) + self.uav.per_uav("v_max", self.n))

    def replace(self, **changes) -> "Scenario":
        """A copy with some fields changed (validated again).

        Keys are Scenario fields, declared parameters by name where the name is unique
        (``tau``, ``k1``, ``R``, ``sigma``, ``v_min``, ``l1``, ...: :mod:`encircle.model.parameters`),
        or dotted ``section_name`` keys as in files, passed as ``**{"graph.R": 250.0}``;
        ``law`` switches the control law (shared parameters carry over); ``delta`` (or
        ``formation.delta``) rebuilds the polygon; ``formation.orbit_rate`` turns the same
        slots.

        The copy's name says what changed: the old name and the changed keys with their
        values, ``"A tau=-0.1 [R=250, controller=bounded]"`` (a change of a copy joins its
        bracket; a key set to the value it has is not named), unless ``name=`` is given.
        """
        if "name" not in changes:
            said = [_change_text(k, v) for k, v in changes.items() if not self._has(k, v)]
            if said:
                changes["name"] = _changed_name(self.name, said)
        subs = {sec: getattr(self, sec) for sec in _SECTIONS}
        edits: dict = {sec: {} for sec in _SECTIONS}
        law = changes.pop("law", changes.pop("controller.law", None))
        law_cls = None if law is None else law_class(law)
        fields = {f.name for f in dataclasses.fields(self)}
        for key in list(changes):
            if "." in key:
                sec, name = key.split(".", 1)
            elif key in fields:  # a Scenario field (name, ...), not an observer's name
                continue
            else:
                owners = [sec for sec, comp in subs.items()
                          if comp is not None and key in comp.values()]
                if law is not None and key in {n for n, _ in params_of(law_cls)}:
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
            if given and kw and comp is not None and not hasattr(comp, "values"):
                # a section given by its spec ("fractional", a table) and edited in the same
                # call: the component the scenario makes of the spec takes the edits
                comp = getattr(dataclasses.replace(self, **{sec: comp}), sec)
            if given:
                out[sec] = comp
            if sec == "controller" and law is not None and law != comp.law:
                keep = {k: v for k, v in comp.values().items()
                        if k in {n for n, _ in params_of(law_cls)}}
                out[sec] = law_cls(**{**keep, **kw})
            elif kw:
                if comp is None:
                    raise ValidationError(f"{sec}.{next(iter(kw))}", kw[next(iter(kw))],
                                          f"omitted: this scenario has no {sec}")
                bad = sorted(set(kw) - set(comp.values()))
                if bad:
                    raise ValidationError(f"{sec}.{bad[0]}", kw[bad[0]],
                                          "one of " + ", ".join(comp.values()))
                out[sec] = dataclasses.replace(comp, **kw)
        # the formation's keys as in files: the polygon's radius and the slots' rotation
        if "formation.delta" in changes:
            changes["delta"] = changes.pop("formation.delta")
        form = self.formation
        turned = "formation.orbit_rate" in changes
        rate = changes.pop("formation.orbit_rate", form.orbit_rate)
        if "delta" in changes:
            out["formation"] = Formation(n=self.n, delta=changes.pop("delta"),
                                         angles=form.angles, orbit_rate=rate)
        elif turned:  # the same slots (a polygon's angles, or offsets)
            out["formation"] = (
                Formation(n=form.n, delta=form.delta, angles=form.angles, orbit_rate=rate)
                if form.angles is not None else
                Formation(n=form.n, offsets=form.offsets, orbit_rate=rate))
        unknown = set(changes) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            k = sorted(unknown)[0]
            raise ValidationError(k, changes[k], "a Scenario field, a parameter name (tau, k1, "
                                  "R, v_min, ...), section.name, law or delta")
        out.update(changes)
        return dataclasses.replace(self, **out)

    def _has(self, key: str, value) -> bool:
        """Whether ``replace(key=value)`` would leave this scenario's ``key`` as it is (then
        the copy's name does not mention it)."""
        import numbers

        sec, _, name = key.rpartition(".")
        try:
            if key in ("law", "controller.law"):
                        return value == law_name(self.controller)
            if key in ("delta", "formation.delta"):
                return float(value) == float(self.formation.delta)
            if sec:
                old = getattr(getattr(self, sec), name)
            elif key in {f.name for f in dataclasses.fields(self)}:
                old = getattr(self, key)
            else:
                owners = [getattr(self, s) for s in _SECTIONS if getattr(self, s) is not None
                          and key in getattr(self, s).values()]
                if len(owners) != 1:
                    return False
                old = getattr(owners[0], key)
            if isinstance(old, np.ndarray) or isinstance(value, np.ndarray):
                return bool(np.array_equal(old, value))
            if all(isinstance(x, numbers.Real) and not isinstance(x, bool) for x in (old, value)):
                return float(old) == float(value)
            return type(old) is type(value) and bool(old == value)
        except Exception:  # noqa: BLE001 - not comparable: say it changed
            return False


#: sections whose parameters ``Scenario.replace`` reaches into
_SECTIONS = ("graph", "uav", "controller", "observer", "noise", "wind", "comm", "safety")


def _change_text(key: str, value) -> str:
    """One change as a name says it: ``R=250``, ``controller=bounded``, ``initial``."""
    import numbers

    if value is None or isinstance(value, (bool, str)):
        text = f"{key}={value}"
    elif isinstance(value, numbers.Real):
        text = f"{key}={float(value):g}"
    elif (isinstance(value, (tuple, list)) and 0 < len(value) <= 4
          and all(isinstance(v, numbers.Real) for v in value)):
        text = f"{key}=(" + ", ".join(f"{float(v):g}" for v in value) + ")"
    elif isinstance(value, ControlLaw):
        text = f"{key}={law_name(value)}"
    elif isinstance(value, TargetMotion):
        text = f"{key}={type(value).__name__}" + (f"({value.reading})"
                                                  if hasattr(value, "reading") else "")
    elif isinstance(getattr(value, "name", None), str) and value.name:
        text = f"{key}={value.name}"  # an observer
    else:
        text = key  # arrays, tables: that it changed
    return text.replace("\0", "")


def _split_changes(text: str) -> list[str]:
    """The entries of a name's bracket, split at the commas outside parentheses."""
    out, depth, cur = [], 0, ""
    for c in text:
        depth += (c == "(") - (c == ")")
        if c == "," and depth == 0:
            out.append(cur.strip())
            cur = ""
        else:
            cur += c
    return [e for e in out + [cur.strip()] if e]


def _changed_name(old: str, said: list[str]) -> str:
    """``old`` with the changes ``said`` in its bracket (an entry of the same key replaced)."""
    base, entries = old, []
    if old.endswith("]") and " [" in old:
        head, _, inner = old[:-1].rpartition(" [")
        if "[" not in inner and "]" not in inner:
            base, entries = head, _split_changes(inner)
    keys = {e.partition("=")[0] for e in said}
    entries = [e for e in entries if e.partition("=")[0] not in keys] + said
    return f"{base} [{', '.join(entries)}]"

