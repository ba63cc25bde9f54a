"""The sections of a scenario file, each read into the object the Python API builds:
the declared components (``[graph]``, ``[uav]``, ``[noise]``, ``[wind]``, ``[comm]``: their
keys are the classes' declared parameters, :mod:`encircle.model.parameters`), the
controller (``law`` and that law's parameters), the observer, the formation, the faults,
the horizon and the integrator. ``initial`` and ``[target]`` have modules of their own
(:mod:`encircle.io.initial`, :mod:`encircle.io.target_table`). The keys are documented with
the scenario file, :doc:`/formats/scenario`.
"""

from __future__ import annotations

import math

import numpy as np

from encircle.errors import ValidationError
from encircle.io.checking import (
    ConfigError,
    Context,
    check_keys,
    read_count,
    read_int,
    read_matrix,
    is_number,
    read_number,
    read_str,
    read_vector,
)
from encircle.model.faults import Fault, Faults, random_faults
from encircle.model.formation import Formation
from encircle.model.integrator import METHODS
from encircle.model.laws.base import ControlLaw
from encircle.model.limits import MAX_STEPS, MAX_T_END, MAX_UAVS
from encircle.model.observers import FRACTIONAL_TAU_O, Observer
from encircle.model.parameters import Param, params_of
from encircle.model.registry import law_class
from encircle.model.integrator import PATHS, sample_times

__all__ = ["INTEGRATOR_KEYS", "INTEGRATOR_FIELDS", "RUN_KEYS", "FORMATION_KEYS",
           "OBSERVER_KEYS", "kind_keys", "read_param", "read_component", "read_controller",
           "read_observer", "read_formation", "read_faults", "RANDOM_FAULT_KEYS", "read_t_end",
           "read_method",
           "read_integrator"]

#: the keys of ``[integrator]`` that every method takes: the output times and the
#: engine's options of :func:`encircle.simulate` (``lambda2_every``, ``path``)
RUN_KEYS = ("method", "t_sample", "lambda2_every", "path")
#: the keys of ``[integrator]``: :data:`RUN_KEYS` and every method's parameters
INTEGRATOR_KEYS = (*RUN_KEYS, *dict.fromkeys(
    k for cls in METHODS.values() for k, _ in params_of(cls)))
#: the keys of ``[formation]`` by kind
FORMATION_KEYS = {"polygon": ("kind", "delta", "angles", "offsets", "reslot", "orbit_rate"),
                  "lattice": ("kind", "spacing", "reslot", "orbit_rate"),
                  "rings": ("kind", "spacing", "first_radius", "stagger", "reslot",
                            "orbit_rate")}
#: the keys of an ``[observer]`` table
OBSERVER_KEYS = ("kind", "tau_o", "l1", "l2", "name", "frame", "initial_speed")


def kind_keys(section: str, kind: str) -> tuple[str, ...] | None:
    """The keys a ``controller`` of law ``kind``, an ``integrator`` of method ``kind`` or a
    ``formation`` of kind ``kind`` takes; None for a kind that is not known (a law that
    cannot be imported, a misspelt method: its table's reader reports it)."""
    if section == "controller":
        try:
            cls = law_class(kind)
        except ValidationError:
            return None
        return ("law", *(k for k, _ in params_of(cls)))
    if section == "integrator":
        cls = METHODS.get(kind)
        return None if cls is None else (*RUN_KEYS, *(k for k, _ in params_of(cls)))
    if section == "formation":
        return FORMATION_KEYS.get(kind)
    return None

#: the run's arguments -> their keys in a file (for the errors of the run's checks)
INTEGRATOR_FIELDS = {"method": "integrator.method", "dt": "integrator.dt",
                     "rtol": "integrator.rtol", "atol": "integrator.atol",
                     "t_sample": "integrator.t_sample"}


def read_param(ctx: Context, key: str, p: Param, v: object) -> object:
    """A file value of declared parameter ``p`` (type checks; ranges are the class's)."""
    if p.kind == "int":
        return read_int(ctx, key, v)
    if p.kind in ("choice", "str"):
        return read_str(ctx, key, v)
    if p.length is not None and isinstance(v, list):
        return tuple(read_vector(ctx, key, v, p.length))
    if p.per_uav and isinstance(v, list):  # one value per UAV (a mixed fleet)
        return tuple(float(x) for x in read_vector(ctx, key, v))
    return read_number(ctx, key, v)


def read_component(ctx: Context, d: object, cls: type, name: str,
                   extra: tuple[str, ...] = ()) -> object:
    """A flat table straight into the component ``cls``: its keys are its declared
    parameters (:mod:`encircle.model.parameters`) plus ``extra`` (handled by the caller)."""
    decl = dict(params_of(cls))
    check_keys(ctx, d, tuple(decl) + tuple(extra), name)
    kw, found = {}, []
    for k, p in decl.items():  # each value on its own first, so that every bad one is listed
        if k in d:
            try:
                kw[k] = read_param(ctx, f"{name}.{k}", p, d[k])
                try:
                    p.check(f"{name}.{k}", kw[k])
                except ValidationError as e:
                    ctx.from_validation(e)
            except ConfigError as e:
                found.extend(e.errors)
    if found:
        found[0].errors = found
        raise found[0]
    try:  # then what relates them (v_min < v_max, ...)
        return cls(**kw)
    except ValidationError as e:
        ctx.from_validation(e)


def read_controller(ctx: Context, d: object) -> ControlLaw:
    """``[controller]``: ``law`` (default ``"fractional"``) and that law's parameters."""
    if not isinstance(d, dict):
        ctx.type_error("controller", d, "a table")
    law = read_str(ctx, "controller.law", d.get("law", "fractional"))
    try:
        cls = law_class(law)
    except ValidationError as e:
        ctx.range_error("controller.law", law, e.allowed)
    return read_component(ctx, {k: v for k, v in d.items() if k != "law"}, cls, "controller",
                          extra=("law",))


def read_observer(ctx: Context, d: object) -> tuple[Observer | str | None, np.ndarray | None]:
    """``observer``: a name or a table -> (observer spec for Scenario, initial speeds or
    None)."""
    if isinstance(d, str):
        if d not in ("linear", "fractional", "none"):
            ctx.range_error("observer", d, "one of 'linear', 'fractional', 'none', or a table")
        return (None if d == "none" else d), None
    if not isinstance(d, dict):
        ctx.type_error("observer", d, "'linear', 'fractional', 'none' or a table")
    check_keys(ctx, d, OBSERVER_KEYS, "observer")
    speeds = read_vector(ctx, "observer.initial_speed", d["initial_speed"]) \
        if "initial_speed" in d else None
    kind = read_str(ctx, "observer.kind", d["kind"]) if "kind" in d else None
    if kind is not None and kind not in ("linear", "fractional"):
        ctx.range_error("observer.kind", kind, "one of 'linear', 'fractional'")
    if kind is not None and "tau_o" in d:
        ctx.range_error("observer.tau_o", d["tau_o"], "omitted when observer.kind is given")
    if kind is None and "tau_o" not in d:
        ctx.fail("observer", "an observer table needs kind = \"linear\" | \"fractional\" or tau_o")
    tau_o = read_number(ctx, "observer.tau_o", d["tau_o"]) if "tau_o" in d else \
        (0.0 if kind == "linear" else FRACTIONAL_TAU_O)
    kw = {k: read_number(ctx, f"observer.{k}", d[k]) for k in ("l1", "l2") if k in d}
    name = read_str(ctx, "observer.name", d.get("name", kind or ""))
    if "frame" in d:
        kw["frame"] = read_str(ctx, "observer.frame", d["frame"])
    try:
        return Observer(tau_o, name=name, **kw), speeds
    except ValidationError as e:
        ctx.from_validation(e, {"tau_o": "observer.tau_o", "l1": "observer.l1",
                                "l2": "observer.l2", "name": "observer.name",
                                "frame": "observer.frame"})


def read_formation(ctx: Context, fd: object, n: int) -> Formation:
    """``[formation]``: a polygon (``delta``, ``angles``), explicit ``offsets``, or a large
    formation of given ``spacing``: ``kind = "lattice"`` (hexagonal-lattice disc) or
    ``kind = "rings"`` (concentric rings, optional ``first_radius`` and ``stagger``); any
    of them rotating about the target at ``orbit_rate`` (rad/s, or ``"auto"``:
    :mod:`encircle.model.orbit`)."""
    orbit = {}
    if isinstance(fd, dict) and "orbit_rate" in fd:
        v = fd["orbit_rate"]
        if not (v == "auto" or is_number(v)):
            ctx.type_error("formation.orbit_rate", v, 'a number (rad/s) or "auto"')
        orbit["orbit_rate"] = v if isinstance(v, str) else float(v)
    if isinstance(fd, dict) and fd.get("kind", "polygon") != "polygon":
        kind = read_str(ctx, "formation.kind", fd["kind"])
        if kind not in ("lattice", "rings"):
            ctx.range_error("formation.kind", kind, "one of 'polygon', 'lattice', 'rings'")
        check_keys(ctx, fd, FORMATION_KEYS[kind], "formation")
        if "spacing" not in fd:
            ctx.fail("formation.spacing", f"formation.spacing is missing: a {kind} formation "
                     "needs the distance between slots, m")
        kw = {"spacing": read_number(ctx, "formation.spacing", fd["spacing"])}
        if "first_radius" in fd:
            kw["first_radius"] = read_number(ctx, "formation.first_radius", fd["first_radius"])
        if "stagger" in fd:
            if not isinstance(fd["stagger"], bool):
                ctx.type_error("formation.stagger", fd["stagger"], "true or false")
            kw["stagger"] = fd["stagger"]
        try:
            return getattr(Formation, kind)(n, **kw, **orbit)
        except ValidationError as e:
            ctx.from_validation(e)
    check_keys(ctx, fd, FORMATION_KEYS["polygon"], "formation")
    fkw = {}
    if "delta" in fd:
        fkw["delta"] = read_number(ctx, "formation.delta", fd["delta"])
    if "angles" in fd:
        fkw["angles"] = read_vector(ctx, "formation.angles", fd["angles"])
    if "offsets" in fd:
        if "delta" in fd:
            ctx.range_error("formation.delta", fd["delta"], "omitted when formation.offsets is given")
        fkw["offsets"] = read_matrix(ctx, "formation.offsets", fd["offsets"], 2)
    try:
        return Formation(n=n, **fkw, **orbit)
    except ValidationError as e:
        ctx.from_validation(e)


#: the keys of ``[random_faults]`` and their defaults (:func:`~encircle.model.faults.random_faults`)
RANDOM_FAULT_KEYS = {"fraction": 0.0, "t": None, "kind": "drop", "seed": 0}


def read_faults(ctx: Context, entries: object, reslot: str, random: object = None,
                n: int | None = None) -> Faults:
    """``[[faults]]`` entries (``uav``, ``t``, ``kind``), ``[random_faults]`` (``fraction``,
    ``t = [t0, t1]``, ``kind``, ``seed``: drawn over the ``n`` UAVs, never one listed) and
    ``formation.reslot``."""
    if not isinstance(entries, list) or not all(isinstance(e, dict) for e in entries):
        ctx.type_error("faults", entries, "a list of tables [[faults]] with uav, t, kind")
    out = []
    for k, e in enumerate(entries):
        check_keys(ctx, e, ("uav", "t", "kind"), f"faults[{k}]")
        for key in ("uav", "t"):
            if key not in e:
                ctx.fail(f"faults[{k}].{key}", f"faults[{k}].{key} is missing")
        # a TOML integer (1-based; its upper bound, the number of UAVs, is the Faults' own)
        uav = read_count(ctx, f"faults[{k}].uav", e["uav"], 1, MAX_UAVS)
        t = read_number(ctx, f"faults[{k}].t", e["t"])
        try:
            out.append(Fault(uav=uav, t=t, kind=e.get("kind", "drop")))
        except ValidationError as err:
            ctx.from_validation(err, {"faults.uav": f"faults[{k}].uav",
                                      "faults.t": f"faults[{k}].t",
                                      "faults.kind": f"faults[{k}].kind"})
    if random is not None and n is not None:
        if not isinstance(random, dict):
            ctx.type_error("random_faults", random, "a table with fraction, t, kind, seed")
        check_keys(ctx, random, tuple(RANDOM_FAULT_KEYS), "random_faults")
        r = dict(RANDOM_FAULT_KEYS, **random)
        if r["t"] is None:
            ctx.fail("random_faults.t", "random_faults.t is missing: [t0, t1], the window "
                                        "(s) the fault times are drawn from")
        seed = read_count(ctx, "random_faults.seed", r["seed"], 0, 2**31 - 1)
        fraction = read_number(ctx, "random_faults.fraction", r["fraction"])
        window = r["t"]
        if not isinstance(window, list) or len(window) != 2:
            ctx.type_error("random_faults.t", window, "[t0, t1], 0 <= t0 <= t1 (s)")
        window = [read_number(ctx, "random_faults.t", w) for w in window]
        try:
            out.extend(random_faults(n, fraction, tuple(window), r["kind"], seed,
                                     exclude=[f.uav for f in out]))
        except ValidationError as err:
            ctx.from_validation(err)
    try:
        return Faults(faults=tuple(out), reslot=reslot)
    except ValidationError as err:
        ctx.from_validation(err)


def read_t_end(ctx: Context, data: dict) -> float:
    """``t_end`` (default 150 s): finite, > 0 and at most :data:`~encircle.model.limits.MAX_T_END`."""
    t_end = read_number(ctx, "t_end", data.get("t_end", 150.0))
    if not (t_end > 0 and math.isfinite(t_end)):
        ctx.range_error("t_end", t_end, "a finite number > 0")
    if not t_end <= MAX_T_END:
        ctx.range_error("t_end", t_end, f"a finite number > 0 and <= {MAX_T_END:g} s")
    return t_end


def read_method(ctx: Context, integ: dict) -> tuple[str, object, dict]:
    """``[integrator]``: ``method`` and the chosen method's parameters (``t_sample`` is the
    caller's) -> (name, method object, parameters as given)."""
    check_keys(ctx, integ, INTEGRATOR_KEYS, "integrator")
    method = read_str(ctx, "integrator.method", integ.get("method", "adaptive"))
    if method not in METHODS:
        ctx.range_error("integrator.method", method,
                        "one of " + ", ".join(repr(m) for m in METHODS))
    cls = METHODS[method]
    mine = dict(params_of(cls))
    for k in integ:
        if k not in mine and k not in RUN_KEYS:
            hint = " (fixed step: set dt)" if method == "rk4" else " (set rtol, atol)"
            ctx.range_error(f"integrator.{k}", integ[k], f"omitted with method={method!r}{hint}")
    kw = {k: read_param(ctx, f"integrator.{k}", p, integ[k]) for k, p in mine.items() if k in integ}
    try:
        return method, cls(**kw), kw
    except ValidationError as e:
        ctx.from_validation(e, {k: f"integrator.{k}" for k in mine})


def read_integrator(ctx: Context, integ: dict, t_end: float | None,
                    controller: ControlLaw | None) -> tuple:
    """``[integrator]`` -> (method name, method object, its parameters as given, t_sample as
    given, output times, the engine's options ``{"lambda2_every", "path"}`` as given);
    ``t_end`` and ``controller`` (None: failed) check the output times and the controller's
    sample period against the method."""
    method, meth, kw = read_method(ctx, integ)
    engine = {}
    if "lambda2_every" in integ:  # samples, so at most every step's
        engine["lambda2_every"] = read_count(ctx, "integrator.lambda2_every",
                                             integ["lambda2_every"], 1, MAX_STEPS)
    if "path" in integ:
        path = read_str(ctx, "integrator.path", integ["path"])
        if path not in PATHS:
            ctx.range_error("integrator.path", path, "one of " + ", ".join(map(repr, PATHS)))
        engine["path"] = path
    t_sample = None
    if "t_sample" in integ:
        ts = integ["t_sample"]
        t_sample = read_number(ctx, "integrator.t_sample", ts) if not isinstance(ts, list) else \
            read_vector(ctx, "integrator.t_sample", ts)
    try:
        if controller is not None:
            meth.check_sample_period(controller.sample_period)
        ts = sample_times(t_end, t_sample) if t_end is not None else None
    except ValidationError as e:
        ctx.from_validation(e, INTEGRATOR_FIELDS)
    return method, meth, kw, t_sample, ts, engine
