"""Rotating standoff formations (``formation.orbit_rate``, :mod:`encircle.model.orbit`).

Checked against closed forms (the slots and their derivatives, the auto rate of one
radius), finite differences, a brute-force sweep over orbit phases, a plain numpy
transcription of the law in the error coordinates, and the fixed-slot runs themselves.
"""

import math
import warnings

import numpy as np
import pytest

from encircle.errors import InfeasibleSlotsWarning, ValidationError
from encircle.model.dynamics import UAVModel
from encircle.model.formation import Formation
from encircle.model.graph import Graph
from encircle.model.comm import Comm
from encircle.model.orbit import (
    auto_orbit_rate,
    orbit_plan,
    slot_accelerations,
    slot_positions,
    slot_velocities,
    target_frame,
    warn_infeasible,
)
from encircle.model.scenario import Scenario
from encircle.model.targets import Circle, ConstantVelocity
from encircle.run.simulation import evaluate_rhs, simulate

# the fleet of issue 33 (airspeed 12 m/s up), around a ground vehicle at 8 m/s
N, RADIUS, V_T = 6, 150.0, 8.0


def _start(n=N, seed=1, r=220.0):
    rng = np.random.default_rng(seed)
    ang = rng.uniform(0, 2 * np.pi, n)
    return np.stack([r * np.cos(ang), r * np.sin(ang), np.full(n, 15.0),
                     rng.uniform(-3, 3, n)], -1)


def _slow(rate, v_max=30.0, **kw):
    return Scenario(initial=_start(), formation=Formation.regular(N, RADIUS, orbit_rate=rate),
                    target=ConstantVelocity(velocity=(V_T, 0.0)),
                    uav=UAVModel(v_min=12.0, v_max=v_max), name="slow", **kw)


def _quiet_simulate(s, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", InfeasibleSlotsWarning)
        return simulate(s, **kw)


# ------------------------------------------------------------------ the slots


def test_slots_and_derivatives_match_their_closed_form():
    f = Formation.regular(5, 120.0)
    om, t = 0.21, np.linspace(0.0, 40.0, 81)
    psi = 2 * np.pi * np.arange(1, 6) / 5
    ang = psi[None, :] + om * t[:, None]
    P = 120.0 * np.stack([np.cos(ang), np.sin(ang)], -1)
    dP = 120.0 * om * np.stack([-np.sin(ang), np.cos(ang)], -1)
    ddP = -120.0 * om * om * np.stack([np.cos(ang), np.sin(ang)], -1)
    np.testing.assert_allclose(slot_positions(f.offsets, om, t), P, atol=1e-10)
    np.testing.assert_allclose(slot_velocities(f.offsets, om, t), dP, atol=1e-10)
    np.testing.assert_allclose(slot_accelerations(f.offsets, om, t), ddP, atol=1e-10)
    # and the derivatives are those of the positions (central differences)
    h = 1e-4
    fd = (slot_positions(f.offsets, om, t + h) - slot_positions(f.offsets, om, t - h)) / (2 * h)
    np.testing.assert_allclose(fd, dP, atol=1e-6)
    fd2 = (slot_velocities(f.offsets, om, t + h) - slot_velocities(f.offsets, om, t - h)) / (2 * h)
    np.testing.assert_allclose(fd2, ddP, atol=1e-6)
    # no rotation: the offsets themselves, bit for bit
    assert np.array_equal(slot_positions(f.offsets, 0.0, t)[7], f.offsets)


def test_target_frame_holds_rotating_slots_still():
    f = Formation.regular(4, 80.0)
    om, t = -0.3, np.linspace(0, 20, 41)
    p_t = np.stack([3.0 * t, 1.0 + 0.5 * t], -1)
    pos = np.concatenate([p_t[:, None] + slot_positions(f.offsets, om, t), p_t[:, None]], 1)
    q = target_frame(pos, t, om)
    np.testing.assert_allclose(q[:, :4], np.broadcast_to(f.offsets, (41, 4, 2)), atol=1e-9)
    np.testing.assert_allclose(q[:, 4], 0.0, atol=1e-12)


# ------------------------------------------------------------------ the auto rate


def _phase_speeds(r, s, om, k=721):
    """Brute force: a slot's inertial speed at every orbit phase, |s e_x + om r J e(phi)|."""
    ph = np.linspace(0, 2 * np.pi, k)
    return np.hypot(s - om * r * np.sin(ph), om * r * np.cos(ph))


def test_auto_rate_closed_form_and_brute_force():
    # one radius and one speed: the least rate carrying the slot above v_min
    om = auto_orbit_rate([150.0], [8.0], 12.0, 30.0)
    assert om == pytest.approx((12.0 + 8.0) / 150.0, rel=1e-12)
    sp = _phase_speeds(150.0, 8.0, om)
    assert sp.min() >= 12.0 - 1e-6 and sp.max() <= 30.0 + 1e-6
    assert _phase_speeds(150.0, 8.0, 0.99 * om).min() < 12.0  # less would not do
    # a fast enough target: fixed slots
    assert auto_orbit_rate([150.0], [12.0, 15.0], 12.0, 30.0) == 0.0
    # v_max - v_min < 2 s: no rate keeps both bounds at every phase
    assert auto_orbit_rate([150.0], [8.0], 12.0, 25.0) is None
    # a slot on the target cannot be carried
    assert auto_orbit_rate([0.0, 100.0], [5.0], 12.0, 40.0) is None


def test_auto_rate_over_rings_and_speeds_is_the_least_allowed():
    radii = Formation.rings(20, 40.0).offsets
    r = np.unique(np.round(np.hypot(*radii.T), 9))
    speeds = np.linspace(3.0, 7.0, 9)
    om = auto_orbit_rate(r, speeds, 10.0, 60.0)
    assert om is not None

    def ok(w):
        return all(_phase_speeds(ri, s, w).min() >= 10.0 - 1e-6
                   and _phase_speeds(ri, s, w).max() <= 60.0 + 1e-6 for ri in r for s in speeds)

    assert ok(om)
    assert not any(ok(w) for w in np.linspace(0.0, om, 200)[:-1])


def test_orbit_rate_validation_and_auto_without_a_rate():
    for bad in ("fast", float("nan"), float("inf"), 2e4, True):
        with pytest.raises(ValidationError, match="formation.orbit_rate"):
            Formation(4, orbit_rate=bad)
    s = _slow("auto", v_max=25.0)
    with pytest.raises(ValidationError, match="formation.orbit_rate.*v_max - v_min"):
        simulate(s, t_end=10.0)
    plan = orbit_plan(s.formation.with_orbit_rate("auto"), s.target, UAVModel(12.0, 30.0), 100.0)
    assert plan.auto and plan.rate == pytest.approx(20.0 / 150.0)


# ------------------------------------------------------------------ the warnings


def test_fixed_slots_around_a_slow_target_warn_naming_v_min():
    s = _slow(0.0)
    with pytest.warns(InfeasibleSlotsWarning, match="uav.v_min"):
        simulate(s, t_end=2.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error", InfeasibleSlotsWarning)
        simulate(_slow("auto"), t_end=2.0)  # the orbit carries the slots: no warning


def test_fixed_slots_around_a_tight_turn_warn_naming_max_turn_rate():
    tgt = Circle(center=(0.0, 0.0), radius=60.0, speed=15.0)  # 0.25 rad/s
    f = Formation.regular(4, 50.0)
    said = warn_infeasible_record(f, tgt, UAVModel(v_min=5.0, v_max=30.0, max_turn_rate=0.1))
    assert any("uav.max_turn_rate" in m for m in said)
    assert not warn_infeasible_record(f, tgt, UAVModel(v_min=5.0, v_max=30.0))


def warn_infeasible_record(f, tgt, uav):
    with warnings.catch_warnings(record=True):
        warnings.simplefilter("always")
        return warn_infeasible(f, tgt, uav, 60.0, 0.0)


# ------------------------------------------------------------------ the law


def _oracle_accelerations(s, t, y):
    """Plain numpy: the paper's law (eqn:controllerCJ, exact solve) in the error
    coordinates q_i = p_i - P_i(t), then p''_i = x_i + P''_i (no limits)."""
    n, c = s.n, s.controller
    d = c.derived()
    a1, a2 = d["alpha1"], d["alpha2"]
    om = s.formation.rate
    p_t, v_t, a_t = (x[0] for x in s.target.sample(np.array([t])))
    P = slot_positions(s.formation.offsets, om, t)[0]
    dP = slot_velocities(s.formation.offsets, om, t)[0]
    ddP = slot_accelerations(s.formation.offsets, om, t)[0]
    p = y[:, :2]
    v = y[:, 2:3] * np.stack([np.cos(y[:, 3]), np.sin(y[:, 3])], -1)
    q, dq = np.vstack([p - P, p_t]), np.vstack([v - dP, v_t])
    allp = np.vstack([p, p_t])
    r = np.linalg.norm(allp[:, None] - allp[None], axis=-1)
    A = np.where(r <= s.graph.R, np.exp(-s.graph.sigma * r / s.graph.R), 0.0)
    np.fill_diagonal(A, 0.0)
    sig = lambda x, a: np.sign(x) * np.abs(x) ** a  # noqa: E731
    M, b = np.zeros((n, n)), np.zeros((n, 2))
    for i in range(n):
        f = sum(A[i, j] * (c.k1 * sig(q[i] - q[j], a1) + c.k2 * sig(dq[i] - dq[j], a2))
                for j in range(n + 1) if j != i)
        M[i, i] = A[i].sum()
        for j in range(n):
            if j != i:
                M[i, j] = -A[i, j]
        b[i] = A[i, n] * a_t - f
    x = np.linalg.solve(M, b)
    return x + ddP


@pytest.mark.parametrize("path", ["dense", "sparse"])
def test_compiled_law_is_the_law_in_the_rotating_error_coordinates(path):
    s = Scenario(initial=_start(5, seed=4, r=120.0),
                 formation=Formation.regular(5, 100.0, orbit_rate=0.17),
                 target=ConstantVelocity(velocity=(6.0, 2.0)), uav=UAVModel(v_min=1.0, v_max=60.0),
                 graph=Graph(R=400.0, sigma=3.0))
    t = 7.3
    y = s.initial.copy()
    _, u = evaluate_rhs(s, t, y, path=path)
    v, phi = y[:, 2], y[:, 3]
    acc = np.stack([np.cos(phi) * u[:, 0] - v * np.sin(phi) * u[:, 1],
                    np.sin(phi) * u[:, 0] + v * np.cos(phi) * u[:, 1]], -1)
    np.testing.assert_allclose(acc, _oracle_accelerations(s, t, y), rtol=1e-6, atol=1e-8)
    # and it is not the fixed-slot law
    _, u0 = evaluate_rhs(s.replace(formation=s.formation.with_orbit_rate(0.0)), t, y, path=path)
    assert np.abs(u0 - u).max() > 1e-2


# ------------------------------------------------------------------ runs


def test_slow_target_forms_a_standoff_orbit_where_fixed_slots_do_not():
    fixed = _quiet_simulate(_slow(0.0), t_end=300.0)
    orbit = simulate(_slow("auto"), t_end=300.0)
    mf, mo = fixed.metrics(), orbit.metrics()
    assert orbit.orbit_rate == pytest.approx(20.0 / 150.0)
    assert orbit.params["orbit"]["auto"] is True
    assert mo["window_rms_error"] < 0.1 and mo["final_error"] < 0.1
    assert mo["convergence_time"] < 200.0
    assert mf["window_rms_error"] > 10.0 and math.isnan(mf["convergence_time"])
    # the UAVs fly the orbit in the target's frame: at the slots, at the standoff radius
    rel = target_frame(orbit.positions, orbit.t, orbit.orbit_rate)
    k = orbit.t >= 250.0
    np.testing.assert_allclose(rel[k, :N], np.broadcast_to(orbit.offsets, rel[k, :N].shape),
                               atol=0.1)
    # the error the Result carries is against the rotating slots P_i(t)
    e = np.linalg.norm(orbit.positions[:, :N] - orbit.target_position[:, None]
                       - orbit.slots(), axis=-1)
    np.testing.assert_allclose(orbit.formation_error, e, atol=1e-9)


def test_zero_rate_is_bit_identical_to_the_default():
    base = Scenario(initial=_start(), formation=Formation.regular(N, RADIUS),
                    target=ConstantVelocity(velocity=(13.0, 0.0)),
                    uav=UAVModel(v_min=12.0, v_max=30.0))
    a = simulate(base, t_end=60.0)
    for zero in (0.0, -0.0, 0):
        b = simulate(base.replace(formation=Formation.regular(N, RADIUS, orbit_rate=zero)),
                     t_end=60.0)
        assert np.array_equal(a.positions, b.positions)
        assert np.array_equal(a.inputs, b.inputs)
        assert np.array_equal(a.formation_error, b.formation_error)
        assert "orbit" not in b.params


def test_dense_and_sparse_paths_agree_on_an_orbit():
    s = _slow("auto")
    d = simulate(s, t_end=150.0, path="dense")
    sp = simulate(s, t_end=150.0, path="sparse")
    np.testing.assert_allclose(sp.positions, d.positions, atol=1e-3)
    assert sp.metrics()["final_error"] == pytest.approx(d.metrics()["final_error"], abs=1e-3)


def test_orbit_under_messages_forms_and_sparse_conditions_refuse():
    s = _slow("auto", comm=Comm(period=0.2, latency=0.1, hold="extrapolate"))
    r = simulate(s, t_end=300.0, path="dense")
    assert r.metrics()["window_rms_error"] < 1.0
    with pytest.raises(ValidationError, match="formation.orbit_rate"):
        simulate(s, t_end=10.0, path="sparse")


def test_batch_metrics_measure_against_the_rotating_slots():
    from encircle.run.batch_metrics import simulate_metrics

    s = _slow("auto")
    m, _ = simulate_metrics([s], t_end=200.0)
    one = simulate(s, t_end=200.0).metrics()
    for k in ("final_error", "window_rms_error", "convergence_time", "time_in_formation"):
        assert m[k][0] == pytest.approx(one[k], rel=1e-9, abs=1e-12)


def test_scenario_file_reads_and_writes_orbit_rate(tmp_path):
    from encircle.io.scenario_file import load_scenario
    from encircle.io.scenario_table import scenario_to_table

    f = tmp_path / "s.toml"
    f.write_text('t_end = 5.0\n[initial]\nn = 4\nseed = 1\n[formation]\ndelta = 90.0\n'
                 'orbit_rate = "auto"\n')
    spec = load_scenario(f)
    assert spec.scenario.formation.orbit_rate == "auto"
    assert scenario_to_table(spec.scenario)["formation"]["orbit_rate"] == "auto"
    f.write_text('t_end = 5.0\n[initial]\nn = 4\nseed = 1\n[formation]\nkind = "rings"\n'
                 'spacing = 40.0\norbit_rate = -0.05\n')
    assert load_scenario(f).scenario.formation.orbit_rate == -0.05
    f.write_text('t_end = 5.0\n[initial]\nn = 4\nseed = 1\n[formation]\norbit_rate = "fast"\n')
    with pytest.raises(Exception, match="formation.orbit_rate"):
        load_scenario(f)
