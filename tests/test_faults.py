"""Faults (drop, silent, stuck) and reslot = redistribute."""

import numpy as np
import pytest

import encircle
from encircle.model.integrator import RK4
from encircle.model.faults import Fault, Faults, redistribute
from encircle.model.targets import ConstantVelocity


def _run(faults=(), reslot="none", t_end=80.0, n=5, method=None, tau=0.0):
    s = encircle.paper_scenario("A", 0.0)
    init = np.vstack([s.initial, [[30.0, 60.0, 9.0, 0.5]]])[:n]
    s = encircle.Scenario(initial=init, target=ConstantVelocity(velocity=(10.0, 0.0)),
                          controller=encircle.FractionalPower(tau=tau),
                          faults=Faults(faults=tuple(faults), reslot=reslot))
    return encircle.simulate(s, t_end=t_end, method=method or "adaptive")


def test_redistribute_gives_the_regular_gon_with_least_motion():
    # survivors of a 5-gon after UAV 3 drops: a regular 4-gon of the same radius
    ang = 2 * np.pi * np.arange(1, 6) / 5
    off = 100 * np.stack([np.cos(ang), np.sin(ang)], -1)
    keep = [0, 1, 3, 4]
    new = redistribute(off[keep])
    a = np.sort(np.mod(np.arctan2(new[:, 1], new[:, 0]), 2 * np.pi))
    assert np.allclose(np.hypot(new[:, 0], new[:, 1]), 100.0)
    assert np.allclose(np.diff(np.r_[a, a[0] + 2 * np.pi]), np.pi / 2)
    # least total angular motion: brute force over every rotation (fine grid) and assignment
    import itertools
    old = ang[keep]
    best = np.inf
    for rot in np.linspace(0, np.pi / 2, 2001):
        for perm in itertools.permutations(range(4)):
            slots = rot + np.pi / 2 * np.array(perm)
            d = np.abs(np.mod(old - slots + np.pi, 2 * np.pi) - np.pi).sum()
            best = min(best, d)
    got = np.abs(np.mod(old - np.arctan2(new[:, 1], new[:, 0]) + np.pi, 2 * np.pi) - np.pi).sum()
    assert got <= best + 1e-9


def test_drop_with_redistribute_converges_to_the_smaller_gon():
    r = _run([Fault(uav=3, t=30.0, kind="drop")], reslot="redistribute", t_end=120.0)
    pos = r.positions[-1]
    rel = pos[[0, 1, 3, 4]] - pos[-1]
    ang = np.sort(np.mod(np.arctan2(rel[:, 1], rel[:, 0]), 2 * np.pi))
    assert np.allclose(np.hypot(rel[:, 0], rel[:, 1]), 100.0, atol=1e-3)
    assert np.allclose(np.diff(np.r_[ang, ang[0] + 2 * np.pi]), np.pi / 2, atol=1e-4)
    assert np.isnan(r.formation_error[-1, 2]) and r.metrics()["final_error"] < 1e-3
    assert {"time": 30.0, "uav": 3, "event": "fault", "kind": "drop"} in r.events
    # the dropped UAV flies straight on from the drop: constant speed and heading
    k = r.t >= 30.0
    assert np.ptp(r.speeds[k, 2]) < 1e-9 and np.ptp(r.headings[k, 2]) < 1e-9


def test_drop_without_reslot_leaves_a_gap():
    r = _run([Fault(uav=3, t=30.0, kind="drop")], t_end=120.0)
    assert np.nanmax(r.formation_error[-1]) < 1e-3  # survivors keep their slots
    assert np.isnan(r.formation_error[-1, 2])


def test_silent_uav_still_follows_but_is_not_seen():
    # (tau = 0 would not do: in "exact" mode the linear law's (L + B) cancels, so the
    # graph does not matter while every UAV hears the target)
    ideal = _run(t_end=60.0, tau=-0.1)
    r = _run([Fault(uav=2, t=0.0, kind="silent")], t_end=60.0, tau=-0.1)
    assert r.metrics()["final_error"] < 1e-2  # it still hears the target: it converges too
    assert np.abs(r.positions - ideal.positions).max() > 1.0  # the others lost a neighbour


def test_stuck_inputs_freeze():
    r = _run([Fault(uav=1, t=5.0, kind="stuck")], t_end=20.0, method=RK4(dt=0.01))
    k = r.t >= 5.0 + 1e-9
    u = r.inputs[k, 0]
    on_bound = (r.speeds[k, 0] <= 5.0 + 1e-9) | (r.speeds[k, 0] >= 25.0 - 1e-9)
    assert np.ptp(u[:, 1]) < 1e-12  # turn rate frozen
    assert np.ptp(u[~on_bound, 0]) < 1e-12


def test_faults_validated():
    with pytest.raises(encircle.ValidationError, match="faults.kind"):
        Fault(uav=1, t=1.0, kind="explode")
    with pytest.raises(encircle.ValidationError, match=r"faults\[0\].uav"):
        _run([Fault(uav=9, t=1.0)])
    with pytest.raises(encircle.ValidationError, match="formation.reslot"):
        Faults(reslot="shuffle")


def test_fault_never_striking_equals_ideal():
    # a fault at the horizon (one beyond it is refused) runs the real-conditions law
    # (ordered pairs, masks) with nothing changed before it: the ideal law to rounding under
    # fixed steps; under error control the rounding only moves step choices, at the
    # tolerance's level
    s = encircle.paper_scenario("B", -0.1)
    late = s.replace(faults=Faults(faults=(Fault(uav=1, t=20.0),)))
    a = encircle.simulate(s, t_end=20.0, method=RK4(dt=0.01))
    b = encircle.simulate(late, t_end=20.0, method=RK4(dt=0.01))
    assert np.abs(a.positions - b.positions).max() < 1e-9
    a = encircle.simulate(s, t_end=20.0)
    b = encircle.simulate(late, t_end=20.0)
    assert np.abs(a.positions - b.positions).max() < 1e-4


def test_faults_from_file(tmp_path):
    from encircle.io.checking import ConfigError
    from encircle.io.scenario_file import load_scenario

    f = tmp_path / "f.toml"
    head = "initial = [[0.0, 0.0, 10.0, 0.0], [10.0, 0.0, 10.0, 0.0], [0.0, 10.0, 10.0, 0.0]]\n"
    f.write_text(head + '[formation]\nreslot = "redistribute"\n'
                 '[[faults]]\nuav = 2\nt = 4.0\nkind = "silent"\n[[faults]]\nuav = 1\nt = 2.0\n')
    fs = load_scenario(f).scenario.faults
    assert fs.reslot == "redistribute"
    assert fs.faults == (Fault(uav=1, t=2.0, kind="drop"), Fault(uav=2, t=4.0, kind="silent"))
    f.write_text(head + '[[faults]]\nuav = 2\nt = 4.0\nkind = "melt"\n')
    with pytest.raises(ConfigError, match=r"faults\[0\].kind"):
        load_scenario(f)
    f.write_text(head + '[[faults]]\nuav = 7\nt = 4.0\n')
    with pytest.raises(ConfigError, match=r"faults\[0\].uav"):
        load_scenario(f)
