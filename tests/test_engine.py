"""The compiled closed loop against references nobody here wrote: the paper's closed-form
1-D solution, a plain numpy transcription of eqn:controllerCJ, scipy, and itself at other
steps (convergence order)."""

import numpy as np
import pytest

import encircle
from encircle import Controller, Formation, Graph, Scenario, UAVModel, simulate, simulate_many
from encircle.paper.analysis import special_solution_1d
from encircle.run.simulation import evaluate_rhs
from encircle.model.integrator import RK4, Adaptive
from encircle.paper.reference import ReferenceModel
from encircle.model.targets import Circle, ConstantVelocity


# --------------------------------------------------------------------------- eqn:soln1D
def _pair_scenario(tau, k1):
    """One UAV whose only neighbour is a target at constant velocity: its error to the target
    obeys x1' = x2, x2' = -k1 sig(x1)^a1 - k2 sig(x2)^a2 on the x axis (eqn:ModelStSp)."""
    k2 = k1 + 1.0 + tau
    delta = 50.0
    # error e = p - P - p_t = (1, 0), e' = (-1, 0): the special start x2(0) = -x1(0)^(1+tau)
    init = np.array([[delta + 1.0, 0.0, 9.0, 0.0]])
    return Scenario(initial=init, formation=Formation(1, offsets=[[delta, 0.0]]),
                    target=ConstantVelocity(velocity=(10.0, 0.0)), graph=Graph(300.0, 10.0),
                    controller=Controller(tau=tau, k1=k1, k2=k2), uav=UAVModel(5.0, 25.0))


@pytest.mark.parametrize("tau", [-0.4, -0.2, 0.2, 0.4])
@pytest.mark.parametrize("method", [RK4(dt=1e-4), Adaptive(rtol=1e-12, atol=1e-12)])
def test_pair_dynamics_reproduce_closed_form(tau, method):
    s = _pair_scenario(tau, k1=0.3)
    t = np.linspace(0.0, 8.0, 161)
    r = simulate(s, t_end=8.0, method=method, t_sample=t)
    x1 = r.positions[:, 0, 0] - r.positions[:, 1, 0] - 50.0
    y1 = r.positions[:, 0, 1] - r.positions[:, 1, 1]
    ex1, ex2 = special_solution_1d(t, tau, 1.0)
    np.testing.assert_allclose(x1, ex1, atol=1e-6)
    vx = r.speeds[:, 0] * np.cos(r.headings[:, 0]) - 10.0
    if isinstance(method, Adaptive) and tau == -0.4:
        # After settling (t = 2.5 s) the error is rounding noise of ~1e-14 m in positions of
        # ~100 m, which sig(.)^0.2 amplifies to ~1e-3 m/s^2: a floor set by floating point,
        # felt in proportion to the step. Before settling the closed form holds to 1e-6.
        settled = t >= 2.5
        np.testing.assert_allclose(vx[~settled], ex2[~settled], atol=1e-6)
        assert np.abs(vx[settled]).max() < 1e-4
    else:
        np.testing.assert_allclose(vx, ex2, atol=1e-6)
    assert np.abs(y1).max() == 0.0


def test_pair_with_wrong_gain_relation_leaves_closed_form():
    """The check above can fail: with k2 - k1 != 1 + tau the start is not special."""
    s = _pair_scenario(-0.2, k1=0.3).replace(k2=1.6)
    t = np.linspace(0.0, 4.0, 41)
    r = simulate(s, t_end=4.0, t_sample=t)
    x1 = r.positions[:, 0, 0] - r.positions[:, 1, 0] - 50.0
    assert np.abs(x1 - special_solution_1d(t, -0.2, 1.0)[0]).max() > 1e-2


# --------------------------------------------------------------------------- numpy oracle
def _colwise_rel(a, b):
    """Norm-wise relative error of each column."""
    return np.abs(a - b).max(axis=0) / np.abs(b).max(axis=0)


@pytest.mark.parametrize("seed", range(20))
def test_compiled_rhs_matches_numpy_transcription(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 7))
    tau = float(rng.uniform(-0.45, 0.45))
    R = float(rng.uniform(150, 400))
    target = Circle(radius=300.0, speed=12.0)
    t = float(rng.uniform(0, 50))
    p_t = target.sample(np.array([t]))[0][0]
    # around the target's position at t, some links in range and some not
    init = np.column_stack([p_t + rng.uniform(-0.8 * R, 0.8 * R, (n, 2)), rng.uniform(6, 24, n),
                            rng.uniform(-np.pi, np.pi, n)])
    s = Scenario(initial=init, formation=Formation(n, float(rng.uniform(50, 150))), target=target,
                 graph=Graph(R, float(rng.uniform(0, 12))),
                 controller=Controller(tau=tau, k1=float(rng.uniform(0.2, 3)), k2=float(rng.uniform(0.2, 3))))
    d, u = evaluate_rhs(s, t, init, tab_h=1e-3)
    ref = ReferenceModel(s)
    u_ref = ref.inputs(t, init.ravel())
    d_ref = ref(t, init.ravel()).reshape(n, 4)
    if np.all(u_ref == 0):  # nobody reaches the target: everyone holds
        np.testing.assert_array_equal(u, 0.0)
    else:
        assert np.all(_colwise_rel(u, u_ref) < 1e-10), _colwise_rel(u, u_ref)
    assert np.all(_colwise_rel(d[:, :2], d_ref[:, :2]) < 1e-13)


def test_oracle_check_detects_a_wrong_power():
    """The comparison above fails for a law with a different power: it can fail."""
    s = encircle.paper_scenario("B", -0.2)
    _, u = evaluate_rhs(s, 3.0, s.initial)
    u_ref = ReferenceModel(s.replace(tau=-0.19)).inputs(3.0, s.initial.ravel())
    assert np.any(_colwise_rel(u, u_ref) > 1e-4)


# --------------------------------------------------------------------------- integrators
def _smooth_scenario():
    """tau = 0, all links always in range, no speed bound touched: a smooth right-hand side."""
    P = Formation(3, 100.0).offsets
    init = np.column_stack([P + [[8, -5], [-6, 4], [3, 7]], [10.6, 10.0, 9.8], [0.25, 0.1, 0.22]])
    return Scenario(initial=init, formation=Formation(3, 100.0),
                    target=ConstantVelocity((10.0, 2.0)), graph=Graph(1000.0, 1.0),
                    controller=Controller(tau=0.0, k1=0.5, k2=1.2), uav=UAVModel(1.0, 40.0))


def test_rk4_is_fourth_order_on_a_smooth_case():
    s = _smooth_scenario()
    ts = np.linspace(0, 20, 11)
    ref = simulate(s, t_end=20.0, method=RK4(dt=0.002), t_sample=ts)
    assert ref.metrics()["time_on_bound"] == 0.0
    errs = []
    for dt in (0.2, 0.1, 0.05):
        r = simulate(s, t_end=20.0, method=RK4(dt=dt), t_sample=ts)
        errs.append(np.abs(r.positions - ref.positions).max())
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all((orders > 3.7) & (orders < 4.3)), (errs, orders)


def test_adaptive_agrees_with_rk4_at_tight_tolerance():
    s = _smooth_scenario()
    ts = np.linspace(0, 20, 201)
    a = simulate(s, t_end=20.0, method=Adaptive(rtol=1e-11, atol=1e-11), t_sample=ts)
    b = simulate(s, t_end=20.0, method=RK4(dt=0.005), t_sample=ts)
    np.testing.assert_allclose(a.positions, b.positions, atol=1e-8)
    np.testing.assert_allclose(a.inputs, b.inputs, atol=1e-8)


def test_adaptive_agrees_with_scipy_on_the_paper_run():
    """An independent integrator (scipy DOP853) on the numpy transcription."""
    from scipy.integrate import solve_ivp

    s = encircle.paper_scenario("A", 0.0)
    ts = np.linspace(0, 10, 101)
    ref = ReferenceModel(s)
    sol = solve_ivp(ref, (0, 10), s.initial.ravel(), method="DOP853", rtol=1e-11, atol=1e-11, t_eval=ts)
    r = simulate(s, t_end=10.0, t_sample=ts)
    got = r.positions[:, :4]
    want = sol.y.T.reshape(len(ts), 4, 4)[:, :, :2]
    # the speed bound is a switching surface: both see it, to integrator accuracy
    np.testing.assert_allclose(got, want, atol=1e-4)


def test_sampled_output_is_independent_of_the_step():
    s = encircle.paper_scenario("A", -0.1)
    r1 = simulate(s, t_end=20.0, method="rk4", dt=0.01, t_sample=0.5)
    r2 = simulate(s, t_end=20.0, method="rk4", dt=0.01, t_sample=np.arange(0.0, 20.0001, 0.5))
    np.testing.assert_array_equal(r1.positions, r2.positions)
    r3 = simulate(s, t_end=20.0, method="rk4", dt=0.004, t_sample=0.5)
    assert np.abs(r3.positions - r1.positions).max() < 0.05


@pytest.mark.parametrize("tau", [-0.45, -0.3, 0.5])
def test_adaptive_work_is_bounded_for_extreme_tau(tau):
    s = encircle.paper_scenario("A", tau)
    m = Adaptive(max_steps=20_000)
    r = simulate(s, t_end=150.0, method=m)
    info = r.integrator
    assert info["steps"] <= 1.01 * m.max_steps + 1
    assert np.all(np.isfinite(r.positions))
    if info["steps"] >= m.max_steps:
        assert info["limited"] is True


# --------------------------------------------------------------------------- batching
def test_batched_equals_one_at_a_time_exactly():
    scen = encircle.paper_scenarios()[:6] + [_smooth_scenario()]
    for method in ("adaptive", "rk4"):
        batch = simulate_many(scen, t_end=30.0, method=method)
        for s, rb in zip(scen, batch):
            r1 = simulate(s, t_end=30.0, method=method)
            np.testing.assert_array_equal(rb.positions, r1.positions)
            np.testing.assert_array_equal(rb.inputs, r1.inputs)
            np.testing.assert_array_equal(rb.lambda2, r1.lambda2)
            assert rb.integrator == r1.integrator and rb.events == r1.events
        serial = simulate_many(scen, t_end=30.0, method=method, parallel=False)
        for a, b in zip(batch, serial):
            np.testing.assert_array_equal(a.positions, b.positions)


def test_batch_keeps_order_across_different_n():
    scen = [_smooth_scenario(), encircle.paper_scenario("A", 0.0), _smooth_scenario().replace(tau=-0.1)]
    res = simulate_many(scen, t_end=5.0)
    assert [r.n for r in res] == [3, 4, 3]
    assert res[2].params["tau"] == -0.1


# --------------------------------------------------------------------------- modes
@pytest.mark.parametrize("mode, tol", [("exact", 1e-6), ("previous", 1e-2), ("target", 0.2)])
def test_neighbour_acceleration_modes_form_the_square(mode, tol):
    # "target" feeds forward only a_it/W_i of the target's acceleration: behind a manoeuvring
    # target it keeps a small steady error, which the other two modes do not.
    s = encircle.paper_scenario("A", 0.0, neighbour_accel=mode)
    r = simulate(s, t_end=150.0)
    assert r.formation_error[-1].max() < tol
    assert r.params["neighbour_accel"] == mode


def test_target_only_mode_lags_a_manoeuvring_target_but_not_a_straight_one():
    man = simulate(encircle.paper_scenario("A", 0.0, neighbour_accel="target"), t_end=150.0)
    line = simulate(encircle.paper_scenario("A", 0.0, neighbour_accel="target",
                                            target=ConstantVelocity((10.0, 0.0))), t_end=150.0)
    assert man.formation_error[-1].max() > 1e-2
    assert line.formation_error[-1].max() < 1e-6


def test_previous_mode_differs_from_exact():
    a = simulate(encircle.paper_scenario("A", 0.0), t_end=20.0)
    b = simulate(encircle.paper_scenario("A", 0.0, neighbour_accel="previous"), t_end=20.0)
    assert np.abs(a.positions - b.positions).max() > 1e-3


@pytest.mark.parametrize("method", ["rk4", "adaptive"])
def test_zero_order_hold_holds_inputs_between_samples(method):
    # (with the paper's gains a 0.5 s hold is unstable: the law asks ~250 m/s^2 at first)
    s = encircle.paper_scenario("A", 0.0, sample_period=0.1)
    r = simulate(s, t_end=40.0, method=method, t_sample=0.01)
    k = np.searchsorted(r.t, 10.0)
    # inside one hold interval [10, 10.1) the commanded turn rate does not change
    seg = r.inputs[k + 1:k + 9, :, 1]
    np.testing.assert_allclose(seg, np.broadcast_to(seg[0], seg.shape), atol=1e-12)
    assert np.abs(r.inputs[k + 12, :, 1] - seg[0]).max() > 1e-12  # the next hold differs
    assert r.formation_error[-1].max() < 0.01


def test_zoh_rk4_needs_dt_dividing_the_period():
    s = encircle.paper_scenario("A", 0.0, sample_period=0.5)
    with pytest.raises(encircle.ValidationError, match="dt"):
        simulate(s, t_end=1.0, method="rk4", dt=0.3)


def test_actuator_limits_are_respected():
    s = encircle.paper_scenario("A", -0.1, max_accel=3.0, max_turn_rate=0.5)
    r = simulate(s, t_end=60.0)
    assert np.abs(r.inputs[..., 0]).max() <= 3.0 + 1e-12
    assert np.abs(r.inputs[..., 1]).max() <= 0.5 + 1e-12


# --------------------------------------------------------------------------- disconnection
def test_disconnected_uav_holds_and_is_recorded():
    init = encircle.paper.scenarios.INITIAL_SETS["A"].copy()
    init[3, :2] = [5000.0, 5000.0]  # far out of range of everyone
    s = encircle.paper_scenario("A", -0.1).replace(initial=init)
    for method in ("adaptive", "rk4"):
        r = simulate(s, t_end=30.0, method=method)
        assert np.all(np.isfinite(r.positions)) and np.all(np.isfinite(r.inputs))
        np.testing.assert_array_equal(r.inputs[:, 3], 0.0)  # holds speed and heading
        assert r.speeds[-1, 3] == pytest.approx(init[3, 2])
        # the others still form up around the target
        assert r.formation_error[-1, :3].max() < 5.0


def test_loss_of_link_events_are_recorded():
    # UAV 1 starts near the edge of range, heading out, too slow a turner to come back in time;
    # UAV 2 starts out of range, holding a heading that brings it back in at t = 40 s.
    init = np.array([[0.0, 280.0, 25.0, np.pi / 2], [0.0, 700.0, 10.0, -np.pi / 2]])
    s = Scenario(initial=init, formation=Formation(2, 50.0), target=ConstantVelocity((0.0, 0.0)),
                 graph=Graph(300.0, 10.0), controller=Controller(0.0, 1.0, 1.6),
                 uav=UAVModel(5.0, 25.0, max_turn_rate=0.1))
    r = simulate(s, t_end=60.0)
    assert np.all(np.isfinite(r.positions)) and np.all(np.isfinite(r.inputs))
    kinds = [(e["uav"], e["event"]) for e in r.events]
    assert (1, "lost") in kinds and (2, "regained") in kinds
    regained = [e["time"] for e in r.events if e == {**e, "uav": 2, "event": "regained"}][0]
    assert regained == pytest.approx(40.0, abs=1e-6)  # 400 m at 10 m/s to reach range 300
    assert r.metrics()["disconnections"] == sum(k[1] == "lost" for k in kinds)


def test_atol_per_state_kind_is_used_and_validated():
    s = encircle.paper_scenario("A", -0.2)
    tight = simulate(s, t_end=60.0, method=Adaptive(rtol=1e-9, atol=1e-9))
    loose_v = simulate(s, t_end=60.0, method=Adaptive(rtol=1e-9, atol=(1e-9, 1e-6, 1e-6)))
    assert loose_v.integrator["atol"] == (1e-9, 1e-6, 1e-6)
    assert loose_v.integrator["steps"] < tight.integrator["steps"]
    assert np.abs(loose_v.positions - tight.positions).max() < 1e-2
    with pytest.raises(encircle.ValidationError, match="atol"):
        Adaptive(atol=(1e-9, 0.0, 1e-6))
    with pytest.raises(encircle.ValidationError, match="atol"):
        Adaptive(atol=(1e-9, 1e-6))
