"""The safety filter under real conditions (issue 31 item 2): with faults (a stuck or
dropped UAV no longer filters, the others keep the whole pair condition against it, (S4)
of encircle.model.safety) and with messages (the filter acts on sensed states, the law on
the messages), its programme against scipy's general solver, the certificate on seeded
starts, both engine paths, and the conditions it still refuses."""

import math

import numpy as np
import pytest
from scipy.optimize import minimize

import encircle
from encircle.engine import layout as L
from encircle.engine.safety_filter import dense_filter, filter_acts, state_slack
from encircle.errors import ValidationError
from encircle.model.comm import Comm
from encircle.model.dynamics import UAVModel
from encircle.model.faults import Fault, Faults
from encircle.model.formation import Formation
from encircle.model.registry import pack_engine_params
from encircle.model.safety import Safety
from encircle.model.sensing import MeasurementNoise
from encircle.measure.separation import pair_distances


def _state(rng, n, spread=30.0):
    uav = UAVModel()
    y = np.zeros((n, 6))
    y[:, :2] = rng.uniform(-spread, spread, (n, 2))
    y[:, 2] = rng.uniform(uav.v_min + 0.5, uav.v_max - 0.5, n)
    y[:, 3] = rng.uniform(-math.pi, math.pi, n)
    c = np.zeros((n, 6))
    c[:, 2], c[:, 3] = np.cos(y[:, 3]), np.sin(y[:, 3])
    c[:, 4], c[:, 5] = y[:, 2] * c[:, 2], y[:, 2] * c[:, 3]
    scen = encircle.Scenario(initial=y[:, :4].copy(), formation=Formation(n=n, delta=200.0),
                             safety=Safety(filter="cbf"))
    return y, c, pack_engine_params(scen, L.SLOTS, 0.1)


def _rows(y, i, par, acts, aj):
    """UAV i's half-planes G w >= b, transcribed in numpy from (S2) and (S4): half of the
    pair condition against a UAV that filters, the whole of it (with the other's
    acceleration) against one that does not."""
    d, g1, g2 = par[L.SF_DIST], par[L.SF_G1], par[L.SF_G2]
    ph = y[i, 3]
    Rm = np.array([[np.cos(ph), -np.sin(ph)], [np.sin(ph), np.cos(ph)]])
    vel = lambda k: y[k, 2] * np.array([np.cos(y[k, 3]), np.sin(y[k, 3])])  # noqa: E731
    G, b = [], []
    for j in range(y.shape[0]):
        p = y[i, :2] - y[j, :2]
        if j == i or p @ p > par[L.SF_RANGE] ** 2:
            continue
        vr = vel(i) - vel(j)
        rhs = -2 * vr @ vr - (g1 + g2) * 2 * p @ vr - g1 * g2 * (p @ p - d * d)
        G.append(2 * Rm.T @ p)                        # 2 p . a_i = (2 R^T p) . w
        b.append(rhs / 2 if acts[j] else rhs + 2 * p @ aj[j])
    return np.array(G).reshape(-1, 2), np.array(b)


def _slsqp(G, b, v, u0, par):
    """SLSQP's optimum of (S3) for the rows ``G w >= b`` at speed ``v`` from the nominal
    ``u0``, in its input box (the model's docstring, transcribed); None if infeasible."""
    w0 = np.array([u0[0], v * u0[1]])
    k = par[L.SF_G1]
    lo = max(-par[L.MAXACC], -k * (v - par[L.VMIN]))
    hi = min(par[L.MAXACC], k * (par[L.VMAX] - v))
    wt = v * min(par[L.MAXTURN], max(abs(u0[1]), par[L.SF_TURN]))
    cons = [{"type": "ineq", "fun": lambda w: G @ w - b, "jac": lambda w: G}] if len(b) else []
    res = minimize(lambda w: np.sum((w - w0) ** 2), np.clip(w0, [lo, -wt], [hi, wt]),
                   jac=lambda w: 2 * (w - w0), method="SLSQP", bounds=[(lo, hi), (-wt, wt)],
                   constraints=cons, options={"ftol": 1e-15, "maxiter": 500})
    if not (res.success and (len(b) == 0 or (G @ res.x - b).min() > -1e-9)):
        return None
    return res


def test_filter_against_a_non_filtering_uav_matches_scipy_qp():
    """With some UAVs not filtering (stuck, dropped), every other UAV's input is the
    optimum of its programme with (S4)'s whole-condition rows, as SLSQP finds it, to 1e-8;
    the UAVs that do not filter keep their inputs."""
    rng = np.random.default_rng(7)
    checked = full = 0
    for trial in range(600):
        n = int(rng.integers(2, 6))
        y, c, par = _state(rng, n, spread=15.0)
        acts = (rng.random(n) < 0.6).astype(float)
        u0 = np.column_stack([rng.uniform(-5, 5, n), rng.uniform(-0.5, 0.5, n)])
        acc0 = np.column_stack([np.cos(y[:, 3]) * u0[:, 0] - y[:, 2] * np.sin(y[:, 3]) * u0[:, 1],
                                np.sin(y[:, 3]) * u0[:, 0] + y[:, 2] * np.cos(y[:, 3]) * u0[:, 1]])
        u, acc = u0.copy(), acc0.copy()
        dense_filter(y, par, c, u, acc, acts)
        u_half, acc_half = u0.copy(), acc0.copy()  # every UAV filtering: half rows only
        dense_filter(y, par, c, u_half, acc_half)
        for i in range(n):
            if not acts[i]:
                assert np.array_equal(u[i], u0[i]) and np.array_equal(acc[i], acc0[i])
                continue
            G, b = _rows(y, i, par, acts, acc0)
            v = y[i, 2]
            res = _slsqp(G, b, v, u0[i], par)
            if res is None:
                continue  # infeasible: the slack's case, tested below
            w = np.array([u[i, 0], v * u[i, 1]])
            assert np.allclose(w, res.x, rtol=0, atol=1e-8 * (1 + np.abs(res.x).max())), \
                (trial, i, w, res.x)
            checked += 1
            full += int(not np.allclose(u[i], u_half[i]))  # (S4) made the difference
    assert checked > 400 and full >= 10, (checked, full)


def test_filter_in_the_perceived_frame_matches_scipy_qp():
    """With the UAVs' own speed and heading known only as perceived (the observer in the
    loop, measured feedback), each programme is posed in the perceived frame and speed:
    its optimum, mapped back with the perceived speed, is SLSQP's on a numpy transcription
    of the rows rotated by the perceived heading (to 1e-8); the applied p'' uses the true
    kinematics."""
    rng = np.random.default_rng(11)
    checked = moved = 0
    for trial in range(300):
        n = int(rng.integers(2, 6))
        y, c, par = _state(rng, n, spread=15.0)
        own = np.zeros((n, 6))
        ph = y[:, 3] + rng.normal(0.0, 0.05, n)          # a measured heading
        vh = y[:, 2] * rng.uniform(0.9, 1.1, n)          # an estimated speed
        own[:, :2] = y[:, :2]
        own[:, 2], own[:, 3] = vh * np.cos(ph), vh * np.sin(ph)
        own[:, 4], own[:, 5] = np.cos(ph), np.sin(ph)
        u0 = np.column_stack([rng.uniform(-5, 5, n), rng.uniform(-0.5, 0.5, n)])
        u, acc = u0.copy(), np.zeros((n, 2))
        dense_filter(y, par, c, u, acc, None, own)
        ut, acct = u0.copy(), np.zeros((n, 2))
        dense_filter(y, par, c, ut, acct)                 # the true frame
        for i in range(n):
            yp = y.copy()
            yp[i, 2], yp[i, 3] = np.hypot(own[i, 2], own[i, 3]), ph[i]
            G, b = _rows(yp, i, par, np.ones(n), None)
            # the relative velocity is sensed: the rows' right-hand sides use the true one
            _, b = _rows(y, i, par, np.ones(n), None)
            v = yp[i, 2]
            res = _slsqp(G, b, v, u0[i], par)
            if res is None:
                continue
            want = np.array([res.x[0], res.x[1] / v])
            want[0] = np.clip(want[0], -par[L.MAXACC], par[L.MAXACC])
            assert np.allclose(u[i], want, rtol=0, atol=1e-8 * (1 + np.abs(want).max())), \
                (trial, i, u[i], want)
            vt, pt = y[i, 2], y[i, 3]                      # applied through the true M_i
            assert np.allclose(acc[i], [np.cos(pt) * u[i, 0] - vt * np.sin(pt) * u[i, 1],
                                        np.sin(pt) * u[i, 0] + vt * np.cos(pt) * u[i, 1]])
            checked += 1
            moved += int(not np.allclose(u[i], ut[i]))
    assert checked > 300 and moved > 30, (checked, moved)


def test_state_slack_with_non_filtering_uavs():
    """A UAV that does not filter needs no slack; one closing on it alone needs more than
    it would with the other's half: a non-filtering UAV head-on within reach."""
    y = np.zeros((2, 6))
    y[:, :4] = [[0.0, 0.0, 20.0, 0.0], [15.0, 3.0, 20.0, math.pi]]
    s = encircle.Scenario(initial=y[:, :4].copy(), formation=Formation(n=2, delta=200.0),
                          uav=UAVModel(max_accel=0.5, max_turn_rate=0.05),
                          safety=Safety(filter="cbf"))
    par = pack_engine_params(s, L.SLOTS, 0.1)
    both, alone = np.zeros(2), np.zeros(2)
    state_slack(y, par, both)
    state_slack(y, par, alone, None, np.array([1.0, 0.0]), np.zeros((2, 2)))
    assert alone[1] == 0.0
    assert alone[0] > both[0] > 0.0


def _starts(count, seed, d):
    """Starts of W2's distribution (examples/monte-carlo-1000.toml) whose pairs start at
    least 2 d apart."""
    rng = np.random.default_rng(seed)
    tgt = encircle.Scenario(initial=np.zeros((4, 4)) + [0, 0, 6, 0]).target.sample(
        np.zeros(1))[0][0]
    out = []
    while len(out) < count:
        xy = tgt + rng.uniform(-150, 150, (4, 2))
        i, j = np.triu_indices(4, 1)
        if np.hypot(*(xy[i] - xy[j]).T).min() >= 2 * d:
            out.append(np.column_stack([xy, rng.uniform(5, 10, 4),
                                        rng.uniform(-math.pi, math.pi, 4)]))
    return out


def _closest(r, n, t_from=0.0):
    """The closest pair over the samples from ``t_from`` on (sampled every 0.02 s)."""
    return pair_distances(r.positions[r.t >= t_from, :n]).min()


def test_certificate_with_stuck_and_dropped_uavs():
    """W2-kind starts with one UAV stuck or dropping out at a random time: with the filter
    no run without a reported slack comes closer than d (the others avoid the UAV that no
    longer filters); without the filter many do."""
    d = 10.0
    rng = np.random.default_rng(5)
    starts = _starts(120, 11, d)
    law = encircle.FractionalPower(tau=-0.1)
    faults = [Faults(faults=(Fault(uav=int(rng.integers(1, 5)), t=float(rng.uniform(1, 15)),
                                   kind=str(rng.choice(["stuck", "drop"]))),))
              for _ in starts]
    kw = dict(t_end=40.0, rtol=1e-6, atol=1e-6, t_sample=0.02)
    plain = encircle.simulate_many([encircle.Scenario(initial=x, controller=law, faults=f)
                                    for x, f in zip(starts, faults)], **kw)
    assert sum(_closest(r, 4) < d for r in plain) >= 15
    safe = encircle.simulate_many([encircle.Scenario(initial=x, controller=law, faults=f,
                                                     safety=Safety(filter="cbf"))
                                   for x, f in zip(starts, faults)], **kw)
    slack = [any(e["event"] == "safety_slack" for e in r.events) for r in safe]
    clean = [_closest(r, 4) for r, s in zip(safe, slack) if not s]
    assert len(clean) >= 0.9 * len(starts)
    assert min(clean) >= d * (1 - 1e-4), min(clean)


def test_certificate_under_late_and_lost_messages():
    """Under messages (0.1 s, 0.3 s late, 30 % lost) the law reads the messages and the
    filter the sensed states: no start closer than d, as without messages."""
    d = 10.0
    starts = _starts(60, 12, d)
    law = encircle.FractionalPower(tau=-0.1)
    comm = Comm(period=0.1, latency=0.3, loss=0.3, seed=2)
    kw = dict(t_end=40.0, rtol=1e-6, atol=1e-6, t_sample=0.02)
    plain = encircle.simulate_many([encircle.Scenario(initial=x, controller=law, comm=comm)
                                    for x in starts], **kw)
    assert sum(_closest(r, 4) < d for r in plain) >= 8
    safe = encircle.simulate_many([encircle.Scenario(initial=x, controller=law, comm=comm,
                                                     safety=Safety(filter="cbf"))
                                   for x in starts], **kw)
    slack = [any(e["event"] == "safety_slack" for e in r.events) for r in safe]
    clean = [_closest(r, 4) for r, s in zip(safe, slack) if not s]
    assert len(clean) >= 0.9 * len(starts)
    assert min(clean) >= d * (1 - 1e-4), min(clean)


@pytest.mark.parametrize("measured", [False, True])
def test_both_paths_agree_with_faults_and_messages(measured, tight_lattice):
    """56 UAVs started tight on a lattice, a stuck and a dropped UAV, messages (and
    measured feedback: the filter in the perceived frames): the large-swarm path's filter
    over its lists gives the dense path's run."""
    init, form = tight_lattice
    n = len(init)
    s = encircle.Scenario(initial=init, formation=form,
                          controller=encircle.FractionalPower(tau=-0.1),
                          comm=Comm(period=0.1, latency=0.1, loss=0.1, seed=1),
                          faults=Faults(faults=(Fault(uav=5, t=1.0, kind="stuck"),
                                                Fault(uav=9, t=2.0, kind="drop"))),
                          safety=Safety(filter="cbf", range=100.0))
    if measured:
        s = s.replace(noise=MeasurementNoise(position_std=0.5, heading_std=0.01, period=0.2,
                                             feedback="measured"))
    off = s.replace(**{"safety.filter": "none"})
    kw = dict(t_end=6.0, rtol=1e-8, atol=1e-8, t_sample=0.05)
    dense = encircle.simulate(s, path="dense", **kw)
    sparse = encircle.simulate(s, path="sparse", **kw)
    plain = encircle.simulate(off, path="dense", **kw)
    assert np.abs(plain.positions - dense.positions).max() > 1.0  # the filter acted
    assert np.abs(dense.positions - sparse.positions).max() < 1e-2
    assert pair_distances(dense.positions[:, :n]).min() > \
        pair_distances(plain.positions[:, :n]).min()


def test_filter_acts_from_the_faults():
    s = encircle.Scenario(initial=np.zeros((3, 4)) + [[0, 0, 8, 0], [50, 0, 8, 0],
                                                      [0, 50, 8, 0]],
                          faults=Faults(faults=(Fault(uav=1, t=2.0, kind="stuck"),
                                                Fault(uav=2, t=1.0, kind="silent"),
                                                Fault(uav=3, t=3.0, kind="drop"))))
    t = np.arange(0.0, 5.0, 0.5)
    a = filter_acts(s, t)
    assert np.array_equal(a[:, 0], (t < 2.0).astype(float))
    assert np.array_equal(a[:, 1], np.ones_like(t))   # a silent UAV flies its own law
    assert np.array_equal(a[:, 2], (t < 3.0).astype(float))
    assert filter_acts(s.replace(faults=Faults()), t) is None


def test_conditions_the_filter_accepts_and_refuses():
    init = np.array([[0.0, 0.0, 8.0, 0.0], [100.0, 0.0, 8.0, 0.0]])
    cbf = Safety(filter="cbf")
    encircle.Scenario(initial=init, comm=Comm(period=0.1), safety=cbf)
    encircle.Scenario(initial=init, faults=Faults(faults=(Fault(uav=1, t=1.0),)),
                      safety=cbf)
    encircle.Scenario(initial=init, observer="fractional",
                      controller=encircle.FractionalPower(speed_source="observer"), safety=cbf)
    encircle.Scenario(initial=init, noise=MeasurementNoise(position_std=1.0, period=0.2,
                                                           feedback="measured"), safety=cbf)
    with pytest.raises(ValidationError, match="safety.filter.*sample_period"):
        encircle.Scenario(initial=init, controller=encircle.FractionalPower(sample_period=0.1),
                          safety=cbf)


def test_filter_on_perceived_states_keeps_its_distance_to_the_noise():
    """With measured feedback (1 m position, 0.01 rad heading noise at 5 Hz) the filter
    works in each UAV's perceived frame: no start comes closer than d by more than 1 %
    (the noise's share), where without it many pass within metres."""
    d = 10.0
    starts = _starts(60, 21, d)
    noise = MeasurementNoise(position_std=1.0, heading_std=0.01, period=0.2,
                             feedback="measured")
    law = encircle.FractionalPower(tau=-0.1)
    kw = dict(t_end=40.0, rtol=1e-6, atol=1e-6, t_sample=0.02)
    plain = encircle.simulate_many([encircle.Scenario(initial=x, controller=law, noise=noise)
                                    for x in starts], **kw)
    assert sum(_closest(r, 4) < 0.5 * d for r in plain) >= 5
    safe = encircle.simulate_many([encircle.Scenario(initial=x, controller=law, noise=noise,
                                                     safety=Safety(filter="cbf"))
                                   for x in starts], **kw)
    assert min(_closest(r, 4) for r in safe) >= 0.99 * d
