"""Every bound declared on a component's parameters is enforced by its declaration, once.

For every declared numeric parameter of every built-in component class
(:func:`encircle.model.registry.component_classes`), and each of its bounds (``gt``, ``ge``,
``lt``, ``le`` of :class:`~encircle.model.parameters.Param`): a value just beyond the bound is
refused with a :class:`~encircle.errors.ValidationError` naming ``section.name`` and the
declaration's own range (so the bound is not missing, and no other check reports it first),
and the value at the bound (just inside a strict one) is accepted (so no second check,
tighter or elsewhere, duplicates it). The magnitudes that :mod:`encircle.model.limits` names
for these parameters are declared on them.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from encircle.errors import ValidationError
from encircle.model import limits as L
from encircle.model.parameters import params_of
from encircle.model.registry import component_classes

#: values for declared fields without a default
REQUIRED = {("observer", "tau_o"): 0.0}
#: other fields set so that a value at a bound meets the conditions between fields
#: (``v_min < v_max``, comm delays only with broadcasts, ``h_min < h_max``)
COMPANIONS = {
    ("uav", "v_max"): {"v_min": 5e-324},
    ("comm", "latency"): {"period": 0.1},
    ("comm", "jitter"): {"period": 0.1},
    ("comm", "loss"): {"period": 0.1},
    ("integrator", "h_max"): {"h_min": 1e-12},
    # the target's measurement needs the law to use measurements
    ("noise", "target_position_std"): {"feedback": "measured"},
    ("noise", "target_velocity_std"): {"feedback": "measured"},
    ("noise", "target_period"): {"feedback": "measured"},
    ("noise", "target_latency"): {"feedback": "measured"},
}
#: the magnitudes limits names for declared parameters: key -> (lower, upper) as declared
#: (``("ge", x)``, ``("gt", x)``, ...; ``None``: no such bound)
EXPECTED = {
    "graph.R": (("gt", 0), ("le", L.DISTANCE_MAX)),
    "graph.sigma": (("ge", 0), ("le", L.SIGMA_MAX)),
    "uav.v_max": (("gt", 0), ("le", L.SPEED_MAX)),
    "uav.max_accel": (("gt", 0), ("le", L.ACCEL_MAX)),
    "uav.max_turn_rate": (("gt", 0), ("le", L.TURN_RATE_MAX)),
    "uav.max_roll_rate": (("gt", 0), ("le", L.TURN_RATE_MAX)),
    "controller.tau": (("gt", -0.5), ("le", L.TAU_MAX)),
    "controller.k1": (("ge", L.GAIN_MIN), ("le", L.GAIN_MAX)),
    "controller.k2": (("ge", L.GAIN_MIN), ("le", L.GAIN_MAX)),
    "controller.s_p": (("gt", 0), ("le", L.GAIN_MAX)),
    "controller.s_v": (("gt", 0), ("le", L.GAIN_MAX)),
    "observer.l1": (("ge", L.GAIN_MIN), ("le", L.GAIN_MAX)),
    "observer.l2": (("ge", L.GAIN_MIN), ("le", L.GAIN_MAX)),
    "noise.position_std": (("ge", 0), ("le", L.NOISE_POSITION_MAX)),
    "noise.heading_std": (("ge", 0), ("le", L.NOISE_HEADING_MAX)),
    "noise.seed": (("ge", 0), ("le", L.SEED_MAX)),
    "wind.velocity": (("ge", -L.SPEED_MAX), ("le", L.SPEED_MAX)),
    "wind.gust_std": (("ge", 0), ("le", L.SPEED_MAX)),
    "wind.seed": (("ge", 0), ("le", L.SEED_MAX)),
    "comm.seed": (("ge", 0), ("le", L.SEED_MAX)),
    "integrator.rtol": (("ge", L.TOL_MIN), ("lt", 1)),
    "integrator.atol": (("ge", L.TOL_MIN), ("le", L.ATOL_MAX)),
    "integrator.max_steps": (("ge", 10), ("le", L.MAX_STEPS)),
}


def _classes():
    # the built-in classes only: a law a user's module names is registered by whichever
    # test loaded it, and its declarations are its own
    return [(sec, cls) for sec, cls in component_classes()
            if cls.__module__.startswith("encircle.")]


def _values(p, op, b):
    """(a value just beyond bound ``op b``, the value at it or just inside it)."""
    if p.kind == "int":
        return {"ge": (b - 1, b), "le": (b + 1, b)}[op]
    b = float(b)
    inside = 1e-9 * max(1.0, abs(b))  # a strict bound: a value clearly on its side
    return {"gt": (b, b + inside), "ge": (float(np.nextafter(b, -math.inf)), b),
            "lt": (b, b - inside), "le": (float(np.nextafter(b, math.inf)), b)}[op]


def _cases():
    out = []
    for sec, cls in _classes():
        for name, p in params_of(cls):
            if p.kind not in ("real", "int"):
                continue
            for op in ("gt", "ge", "lt", "le"):
                b = getattr(p, op)
                if b is not None:
                    out.append(pytest.param(sec, cls, name, p, op, b,
                                            id=f"{cls.__name__}.{name}-{op}"))
    return out


CASES = _cases()


def _build(sec, cls, name, p, value):
    kw = {n: v for (s, n), v in REQUIRED.items() if s == sec and n != name}
    kw.update(COMPANIONS.get((sec, name), {}))
    if p.length is not None:  # a list: the value first, the others at their default
        default = {f.name: f.default for f in dataclasses.fields(cls)}[name]
        rest = list(default) if isinstance(default, tuple) else p.length * [default]
        value = (value, *rest[1:])
    kw[name] = value
    return cls(**kw)


def test_every_class_is_covered_and_buildable():
    assert len(CASES) > 40
    for sec, cls in _classes():
        kw = {n: v for (s, n), v in REQUIRED.items() if s == sec}
        cls(**kw)  # the defaults (and the required values) are valid


@pytest.mark.parametrize("sec, cls, name, p, op, b", CASES)
def test_beyond_a_declared_bound_is_refused_by_its_declaration(sec, cls, name, p, op, b):
    beyond, _ = _values(p, op, b)
    with pytest.raises(ValidationError) as e:
        _build(sec, cls, name, p, beyond)
    assert e.value.field == f"{sec}.{name}", str(e.value)
    one = dataclasses.replace(p, length=None).allowed()
    if p.per_uav:  # one number beyond the bound: the one number's range, as before lists
        assert e.value.allowed == dataclasses.replace(p, per_uav=False).allowed()
    else:
        assert e.value.allowed == (p.allowed() if p.length is None
                                   else f"{one} (each of the {p.length})"), str(e.value)
    msg = str(e.value)
    assert msg.startswith(f"{sec}.{name} = ") and "is out of range: must be" in msg


@pytest.mark.parametrize("sec, cls, name, p, op, b", CASES)
def test_at_a_declared_bound_is_accepted(sec, cls, name, p, op, b):
    _, inside = _values(p, op, b)
    comp = _build(sec, cls, name, p, inside)
    got = getattr(comp, name)
    assert (got[0] if p.length is not None else got) == inside


def test_a_scalar_beyond_a_per_kind_bound_is_refused_too():
    for sec, cls in _classes():
        for name, p in params_of(cls):
            if p.length is None or p.le is None:
                continue
            with pytest.raises(ValidationError) as e:
                cls(**{name: float(np.nextafter(p.le, math.inf))})
            assert e.value.field == f"{sec}.{name}" and e.value.allowed == p.allowed()


@pytest.mark.parametrize("key", sorted(EXPECTED))
def test_the_limits_magnitudes_are_declared(key):
    sec, name = key.split(".")
    decls = [dict(params_of(cls))[name] for s, cls in _classes()
             if s == sec and name in dict(params_of(cls))]
    assert decls, key
    (lo_op, lo), (hi_op, hi) = EXPECTED[key]
    for p in decls:  # e.g. k1 of every built-in law
        assert getattr(p, lo_op) == lo and getattr(p, hi_op) == hi, (key, p)
        for op in {"gt", "ge", "lt", "le"} - {lo_op, hi_op}:
            assert getattr(p, op) is None, (key, op)
