"""One truth for a run's metrics under real conditions, and a dropped UAV leaves the graph.

The batch path the sweeps, tunes and robust studies use (:mod:`encircle.run.batch_metrics`)
gives the numbers of ``Result.metrics()`` under every condition (drops, reslots, silent and
stuck UAVs, messages, wind, the observer in the loop, combinations), and a one-point sweep
gives ``encircle run``'s. ``lambda_2`` is that of the UAVs still flying and the target
(networkx on the survivors' graph), 0 once every UAV dropped out; the connectivity events
are the survivors'.
"""

import json
import re
import subprocess
import sys
from pathlib import Path

import networkx as nx
import numpy as np
import pytest

import encircle
from encircle.measure.metrics import METRICS
from encircle.model.comm import Comm
from encircle.model.faults import Fault, Faults, fault_table
from encircle.model.integrator import RK4
from encircle.model.targets import ConstantVelocity
from encircle.model.wind import Wind
from encircle.run.batch_metrics import simulate_metrics

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
ENCIRCLE = str(Path(sys.executable).with_name("encircle"))
T_END = 25.0


def _faults(*fs, reslot="none"):
    return Faults(faults=tuple(Fault(uav=u, t=t, kind=k) for u, t, k in fs), reslot=reslot)


def _nine():
    """Nine UAVs (beyond the metrics kernel's 7 and the in-loop Jacobi's 7 agents)."""
    rng = np.random.default_rng(3)
    xy = rng.uniform(-150, 150, (9, 2)) + [0.0, 100.0]
    init = np.column_stack([xy, rng.uniform(6, 24, 9), rng.uniform(-np.pi, np.pi, 9)])
    return encircle.Scenario(initial=init, formation=encircle.Formation(n=9, delta=80.0))


def _conditions():
    a = encircle.paper_scenario("A", -0.1)
    msgs = Comm(period=0.1, latency=0.15, jitter=0.05, loss=0.2, seed=3)
    wind = Wind(velocity=(2.0, -1.0), gust_std=1.0, gust_tau=2.0, seed=7)
    obs = a.replace(observer="linear", speed_source="observer")
    nine = _nine()
    return {
        "no fault": a,
        "drop": a.replace(faults=_faults((1, 5.0, "drop"))),
        "drop, reslot": a.replace(faults=_faults((2, 6.0, "drop"), reslot="redistribute")),
        "silent": a.replace(faults=_faults((3, 4.0, "silent"))),
        "stuck": a.replace(faults=_faults((4, 7.0, "stuck"))),
        "messages": a.replace(comm=msgs),
        "wind": a.replace(wind=wind),
        "observer in the loop": obs,
        "all dropped": a.replace(faults=_faults((1, 3.0, "drop"), (2, 6.0, "drop"),
                                                (3, 9.0, "drop"), (4, 12.0, "drop"))),
        "drop, reslot, stuck, messages, wind": a.replace(
            faults=_faults((1, 5.0, "drop"), (3, 8.0, "stuck"), reslot="redistribute"),
            comm=Comm(period=0.1, latency=0.1, loss=0.1, seed=2, hold="extrapolate"),
            wind=wind),
        "observer, silent, messages, wind": obs.replace(
            faults=_faults((2, 3.0, "silent")), comm=msgs, wind=Wind(velocity=(1.0, 1.0))),
        "observer, drop": obs.replace(faults=_faults((4, 10.0, "drop"))),
        "nine, two drops, reslot": nine.replace(
            faults=_faults((2, 4.0, "drop"), (7, 9.0, "drop"), (5, 6.0, "silent"),
                           reslot="redistribute")),
    }


CONDITIONS = _conditions()


def _assert_same(batch: dict, ref: list, names):
    for k in METRICS:
        got = np.asarray(batch[k], float)
        want = np.array([m[k] for m in ref], float)
        for i, name in enumerate(names):
            np.testing.assert_allclose(got[i], want[i], rtol=1e-12, atol=0, equal_nan=True,
                                       err_msg=f"{name}: {k}")


def _final_error_numpy(r):
    """The largest survivor's formation error at the end, from the positions alone: each
    UAV against the slot it holds at the end (the last offsets of the reslot policy)."""
    s = r.scenario
    off = s.faults.offsets_over_time(s.formation.offsets)[-1][1]
    gone = {f.uav - 1 for f in s.faults.faults if f.kind == "drop" and f.t <= r.t[-1]}
    keep = [i for i in range(s.n) if i not in gone]
    p = r.positions[-1]
    return float(np.max(np.hypot(*(p[keep] - p[-1] - off[keep]).T)))


@pytest.fixture(scope="module")
def adaptive_runs():
    names = list(CONDITIONS)
    scen = [CONDITIONS[k] for k in names]
    results = [encircle.simulate(s, t_end=T_END, t_sample=0.1) for s in scen]
    batch, _ = simulate_metrics(scen, t_end=T_END, t_sample=0.1)
    return names, results, batch


def test_batch_metrics_equal_result_metrics_under_every_condition(adaptive_runs):
    names, results, batch = adaptive_runs
    _assert_same(batch, [r.metrics() for r in results], names)
    # the conditions are what the metrics count: the survivors' error, at their slots
    for name, r in zip(names, results):
        m = r.metrics()
        if name == "all dropped":
            assert np.isnan(m["convergence_time"]) and np.isnan(m["final_error"])
            assert m["lambda2_final"] == 0.0
        else:
            np.testing.assert_allclose(m["final_error"], _final_error_numpy(r), rtol=1e-9)
    i = names.index("drop")
    assert batch["final_error"][i] < 1e-2 and np.isfinite(batch["convergence_time"][i])


def test_batch_metrics_equal_result_metrics_under_rk4():
    names = ["drop, reslot", "all dropped", "drop, reslot, stuck, messages, wind",
             "nine, two drops, reslot"]
    scen = [CONDITIONS[k] for k in names]
    meth = RK4(dt=0.01)
    ref = [encircle.simulate(s, t_end=15.0, method=meth, t_sample=0.1).metrics() for s in scen]
    batch, _ = simulate_metrics(scen, t_end=15.0, method=meth, t_sample=0.1)
    _assert_same(batch, ref, names)


def test_dropped_uavs_have_no_connectivity_events(adaptive_runs):
    names, results, batch = adaptive_runs
    for name, r in zip(names, results):
        drops = {f.uav: f.t for f in r.scenario.faults.faults if f.kind == "drop"}
        for e in r.events:
            if e["event"] in ("lost", "regained") and e["uav"] in drops:
                assert e["time"] < drops[e["uav"]], (name, e)
    i = names.index("drop")
    assert batch["disconnections"][i] == 0.0  # was 1: the drop itself counted as a loss


def test_a_survivor_that_loses_its_relay_is_the_event():
    # UAV 2 reaches the target only through UAV 1 (450 m > R from the target, 250 m from
    # UAV 1): when UAV 1 drops, UAV 2 loses its path; UAV 1 has no event
    init = np.array([[0.0, 200.0, 10.0, 0.0], [0.0, 450.0, 10.0, np.pi]])
    s = encircle.Scenario(initial=init, formation=encircle.Formation(2, 50.0),
                          target=ConstantVelocity((0.0, 0.0)), graph=encircle.Graph(300.0, 10.0),
                          faults=_faults((1, 1.0, "drop")))
    r = encircle.simulate(s, t_end=6.0)
    links = [e for e in r.events if e["event"] in ("lost", "regained")]
    assert links and {e["uav"] for e in links} == {2}
    assert links[0]["event"] == "lost" and links[0]["time"] == pytest.approx(1.0, abs=1e-9)
    # networkx: at the drop UAV 2 is not connected to the target without UAV 1
    k = int(np.argmin(np.abs(r.t - 1.0)))
    assert not nx.has_path(_survivor_graph(r, k, [1]), 1, "target")
    assert simulate_metrics([s], t_end=6.0)[0]["disconnections"][0] == float(
        sum(e["event"] == "lost" for e in links))


def _survivor_graph(r, k, alive):
    """networkx graph of the UAVs ``alive`` (0-based) and the target at sample ``k``, with
    the paper's weights ``exp(-sigma r / R)`` within ``R`` (``eqn:adj``)."""
    R, sigma = r.scenario.graph.R, r.scenario.graph.sigma
    p = r.positions[k]
    nodes = list(alive) + ["target"]
    where = {i: p[i] for i in alive} | {"target": p[-1]}
    G = nx.Graph()
    G.add_nodes_from(nodes)
    for a in range(len(nodes)):
        for b in range(a + 1, len(nodes)):
            d = float(np.hypot(*(where[nodes[a]] - where[nodes[b]])))
            if d <= R:
                G.add_edge(nodes[a], nodes[b], weight=np.exp(-sigma * d / R))
    return G


def _lambda2_networkx(r, k, alive):
    G = _survivor_graph(r, k, alive)
    if G.number_of_nodes() < 2:
        return 0.0  # the target alone
    L = nx.laplacian_matrix(G, nodelist=list(alive) + ["target"], weight="weight").toarray()
    return float(np.linalg.eigvalsh(L)[1])


@pytest.mark.parametrize("case", ["paper A, adaptive", "nine, rk4"])
def test_lambda2_is_that_of_the_uavs_still_flying(case):
    if case == "paper A, adaptive":
        s = encircle.paper_scenario("A", -0.1)
        times, meth = (5.0, 10.0, 15.0, 20.0), "adaptive"
    else:
        s = _nine()
        times, meth = (2.0, 4.0, 6.0, 8.0, 10.0, 12.0, 14.0, 16.0, 18.0), RK4(dt=0.01)
    s = s.replace(faults=_faults(*[(i + 1, t, "drop") for i, t in enumerate(times)]))
    r = encircle.simulate(s, t_end=times[-1] + 5.0, method=meth, t_sample=0.1)
    ref = np.empty(r.t.size)
    with_all = np.empty(r.t.size)
    for k, t in enumerate(r.t):
        alive = [i for i in range(s.n) if not t >= times[i]]  # dropped from t_drop on
        ref[k] = _lambda2_networkx(r, k, alive)
        with_all[k] = _lambda2_networkx(r, k, range(s.n))
    np.testing.assert_allclose(r.lambda2, ref, rtol=0, atol=1e-13 * 2 * (s.n + 1))
    gone = r.t >= times[-1]
    assert np.all(r.lambda2[gone] == 0.0) and r.metrics()["lambda2_final"] == 0.0
    assert np.abs(with_all - ref)[~gone].max() > 1e-3  # the dropped UAVs mattered


@pytest.mark.parametrize("n", [1, 3, 4, 7, 9])
def test_lambda2_flying_equals_a_dense_eigensolver_of_the_survivors(n):
    from encircle.engine.conditions import lambda2_flying
    from encircle.engine.layout import NPAR, RANGE, SIGMA, TLINK
    from encircle.engine.rhs import lambda2_space

    rng = np.random.default_rng(10 + n)
    par = np.zeros(NPAR)
    par[RANGE], par[SIGMA] = 300.0, 10.0
    for trial in range(40):
        par[TLINK] = float(trial % 2)  # the broadcast target's floor, every other trial
        floor = np.exp(-10.0) if par[TLINK] > 0 else 0.0
        y = np.zeros((n, 6))
        y[:, :2] = rng.uniform(-250, 250, (n, 2))
        tgt = np.zeros(6)
        tgt[:2] = rng.uniform(-50, 50, 2)
        drop_t = rng.uniform(0, 10, n)
        fs = _faults(*[(i + 1, float(drop_t[i]), "drop") for i in range(n)])
        ft = fault_table(fs, np.zeros((n, 2)))
        L = lambda2_space(n)
        for t in np.sort(np.r_[drop_t, rng.uniform(0, 10, 3), 11.0]):
            alive = np.flatnonzero(~(t >= drop_t))
            P = np.vstack([y[alive, :2], tgt[:2]])
            d = np.hypot(*(P[:, None] - P[None]).transpose(2, 0, 1))
            A = np.where(d <= 300.0, np.exp(-10.0 * d / 300.0), 0.0)
            np.fill_diagonal(A, 0.0)
            A[-1, :-1] = A[:-1, -1] = np.maximum(A[:-1, -1], floor)
            want = np.linalg.eigvalsh(np.diag(A.sum(1)) - A)[1] if alive.size else 0.0
            got = lambda2_flying(float(t), y, tgt, par, ft, L)
            assert got == pytest.approx(want, abs=1e-13 * 2 * (n + 1)), (trial, t, alive)


def test_one_point_sweep_equals_encircle_run_for_a_drop(tmp_path):
    text = (EXAMPLES / "paper-A.toml").read_text()
    text = re.sub(r"(?m)^t_end = .*$", "t_end = 20.0", text)
    (tmp_path / "drop.toml").write_text(text + '\n[[faults]]\nuav = 1\nt = 5.0\nkind = "drop"\n')
    (tmp_path / "sweep.toml").write_text('[sweep]\nname = "drop"\nbase = "drop.toml"\n'
                                         '[grid]\n"controller.tau" = [-0.1]\n')
    subprocess.run([ENCIRCLE, "run", str(tmp_path / "drop.toml"), "--out",
                    str(tmp_path / "run"), "--no-plots", "-q"], check=True)
    ran = json.loads((tmp_path / "run" / "metrics.json").read_text())["metrics"]
    sw = encircle.load_sweep(tmp_path / "sweep.toml")
    table = encircle.run_sweep(sw, tmp_path / "store", workers=1, progress=False)
    assert len(table) == 1
    for k in METRICS:
        want = np.nan if ran[k] is None else ran[k]
        np.testing.assert_allclose(float(table[k].iloc[0]), want, rtol=1e-12, atol=0,
                                   equal_nan=True, err_msg=k)
    # the survivors converged (the defect: NaN and 13.98 m against UAV 1's slot)
    assert np.isfinite(ran["convergence_time"]) and ran["final_error"] < 1e-2
    assert ran["disconnections"] == 0


def test_offset_metrics_under_every_condition_and_window(adaptive_runs):
    """The offset metrics (encircle.measure.metrics.offset_metrics) on both paths with a
    window other than the default; a drop leaves the survivors' centre, at the slots they
    hold (a reslot's), measured; every UAV dropped leaves nothing to measure."""
    from encircle.measure.metrics import OFFSET_METRICS

    names, results, _ = adaptive_runs
    scen = [CONDITIONS[k] for k in names]
    batch, _ = simulate_metrics(scen, t_end=T_END, t_sample=0.1, window=7.5)
    ref = [r.metrics(window=7.5) for r in results]
    _assert_same(batch, ref, names)
    for name, m in zip(names, ref):
        if name == "all dropped":
            assert all(np.isnan(m[k]) for k in OFFSET_METRICS)
        else:
            assert all(np.isfinite(m[k]) for k in OFFSET_METRICS), name
    # the survivors' centre at the last sample, from the positions and the reslot's slots
    r = results[names.index("drop, reslot")]
    s = r.scenario
    off = s.faults.offsets_over_time(s.formation.offsets)[-1][1]
    keep = [i for i in range(s.n) if i != 1]
    d = (r.positions[-1, keep] - r.positions[-1, -1] - off[keep]).mean(axis=0)
    short = r.metrics(window=1e-9)  # a window of the last sample alone
    u = np.array([np.cos(r.headings[-1, -1]), np.sin(r.headings[-1, -1])])
    np.testing.assert_allclose(short["offset_along"], d @ u, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(short["offset_cross"], d[1] * u[0] - d[0] * u[1], rtol=1e-9,
                               atol=1e-12)
