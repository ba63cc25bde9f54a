"""batch_metrics: every metric of a batch, computed from the engine's arrays without
Results, equals ``Result.metrics()`` of each run exactly (the per-run path is the oracle),
including runs with an observer, close approaches, disconnections, speed bounds and an
unclean (diverged) run; the sweep task compute_chunk equals runs simulated alone."""

import numpy as np
import pytest

import encircle
from encircle import Controller, Formation, Graph, Safety, Scenario, UAVModel, simulate_many
from encircle.run.batch_metrics import EngineRun, batch_metrics, simulate_metrics
from encircle.measure.metrics import METRICS
from encircle.studies.sweep import compute_chunk
from encircle.studies.sweep.plan import plan_for
from encircle.model.targets import ConstantVelocity
from encircle.studies.tune import load_tune


def _cases():
    a = encircle.paper_scenario("A", -0.1)
    close = a.initial.copy()
    close[1, :2] = close[0, :2] + [3.0, 2.0]  # two UAVs start 3.6 m apart (< 10 m safety)
    far = a.initial.copy()
    far[3, :2] = [5000.0, 5000.0]  # out of range of everyone: held
    lost = Scenario(initial=np.array([[0.0, 280.0, 25.0, np.pi / 2], [0.0, 700.0, 10.0, -np.pi / 2]]),
                    formation=Formation(2, 50.0), target=ConstantVelocity((0.0, 0.0)),
                    graph=Graph(300.0, 10.0), controller=Controller(0.0, 1.0, 1.6),
                    uav=UAVModel(5.0, 25.0, max_turn_rate=0.1))
    obs = encircle.paper_scenario("B", 0.2, observer="fractional")
    alone = Scenario(initial=np.array([[0.0, 300.0, 24.0, 0.0]]), formation=Formation(1, 50.0),
                     target=ConstantVelocity((20.0, 0.0)), graph=Graph(400.0, 10.0),
                     controller=Controller(-0.1, 1.0, 1.6), uav=UAVModel(5.0, 25.0),
                     observer=obs.observer)  # one UAV: its (T, 1) arrays reduce as 1-D ones
    # two UAVs head-on whose limits leave the CBF filter no input: safety-slack episodes
    slack = Scenario(initial=np.array([[0.0, 0.0, 20.0, 0.0], [60.0, 3.0, 20.0, np.pi]]),
                     uav=UAVModel(max_accel=0.5, max_turn_rate=0.05),
                     formation=Formation(n=2, delta=200.0), safety=Safety(filter="cbf"))
    return [a, a.replace(controller=Controller(-0.3, 0.3, 1.6)),
            a.replace(initial=close), a.replace(initial=far), lost, obs,
            a.replace(uav=UAVModel(5.0, 10.5, safety_radius=0.0)), alone, slack]


def _same(a: dict, b: dict):
    assert list(a) == list(b) == list(METRICS)
    for k in METRICS:
        np.testing.assert_array_equal(np.asarray(a[k], float), np.asarray(b[k], float), err_msg=k)


@pytest.fixture(scope="module")
def cases():
    return _cases()


def test_batch_equals_per_run_metrics_exactly(cases):
    got, runs = simulate_metrics(cases, t_end=40.0, t_sample=0.1, parallel=False, threshold=1.0)
    ref = [r.metrics() for r in simulate_many(cases, t_end=40.0, t_sample=0.1, parallel=False)]
    _same(got, {k: [m[k] for m in ref] for k in METRICS})
    # the cases exercise what the metrics count
    assert got["close_approaches"][2] >= 1 and got["time_below_safety"][2] > 0
    assert got["disconnections"][4] >= 1
    assert np.isfinite(got["speed_est_rms"][5]) and np.isnan(got["speed_est_rms"][0])
    assert got["time_on_bound"][6] > 0
    assert got["time_on_bound"][7] > 0 and np.isfinite(got["speed_est_rms"][7])
    assert got["safety_violations"][8] >= 1 and not got["safety_violations"][:8].any()
    assert [r.info["steps"] for r in runs] == [r["steps"] for r in
                                               (x.integrator for x in simulate_many(
                                                   cases, t_end=40.0, t_sample=0.1, parallel=False))]


def test_threshold_and_explicit_output_times(cases):
    ts = np.concatenate([np.arange(0, 20, 0.25), [20.0]])
    got, _ = simulate_metrics(cases[:3], t_end=20.0, t_sample=ts, parallel=True, threshold=25.0)
    ref = [r.metrics(threshold=25.0) for r in simulate_many(cases[:3], t_end=20.0, t_sample=ts)]
    _same(got, {k: [m[k] for m in ref] for k in METRICS})


def test_unclean_run_takes_the_per_run_rules(cases):
    _, (run,) = simulate_metrics(cases[:1], t_end=5.0)
    states = run.states.copy()
    states[10:, 0, 0] = np.nan
    bad = EngineRun(run.scenario, run.t, states, run.inputs, run.lambda2, run.events,
                    dict(run.info, diverged=True))
    got = batch_metrics([run, bad])
    assert all(np.isnan(got[k][1]) for k in METRICS)
    assert got["peak_dv"][0] == run.result().metrics()["peak_dv"]


def test_a_target_speed_that_overflows_sends_its_run_down_the_per_run_path(cases, monkeypatch):
    """Finite target velocities whose norm overflows (components beyond 1e154) make a run
    unclean; the cheap bound in front of hypot must still catch them."""
    import encircle.run.batch_metrics as bm

    _, runs = simulate_metrics(cases[:2], t_end=5.0)
    sampled = bm._target_samples

    def huge(rs, t):
        P, VT = sampled(rs, t)
        VT[1, 3] = [1.5e308, 1.5e308]  # finite, |v_t| = inf
        return P, VT

    seen = []
    monkeypatch.setattr(bm, "_target_samples", huge)
    monkeypatch.setattr(bm, "metrics", lambda res, threshold, **kw: seen.append(res) or
                        {k: -1.0 for k in METRICS})
    got = batch_metrics(runs)
    assert len(seen) == 1 and got["peak_dv"][1] == -1.0
    assert got["peak_dv"][0] == runs[0].result().metrics()["peak_dv"]


def test_compute_chunk_equals_per_run_results():
    """The sweep's (and tune's) task against each run simulated alone and its
    Result.metrics(), on random starts of a tune problem's base: every metric equal."""
    p = load_tune({"base": {"scenario": {"t_end": 30.0, "initial": encircle.paper.scenarios.INITIAL_SETS["A"].tolist(),
                                         "integrator": {"rtol": 1e-5, "atol": 1e-5, "t_sample": 0.1}},
                            "random": {"count": 5, "seed": 3, "x": [-120.0, 120.0], "y": [-120.0, 120.0]}},
                   "space": {"controller.tau": [-0.3, 0.3]},
                   "objectives": [{"metric": "convergence_time", "statistic": "max"}]})
    d = p.definition({"controller.tau": -0.25})
    ids = [4, 0, 2]
    b = compute_chunk(d, ids, False, True, None)
    plan = plan_for(d)
    for row, run in enumerate(ids):
        spec = plan.run_spec(run)
        want = encircle.simulate(spec.scenario, **spec.simulate_kwargs()).metrics(
            threshold=float(d["threshold"]))
        for k, v in want.items():
            np.testing.assert_array_equal(b[k][row], v, err_msg=k)
        assert b["results"][row].metrics(threshold=float(d["threshold"])) == pytest.approx(
            want, nan_ok=True)


def test_batch_of_a_larger_swarm_takes_safety_run_by_run():
    """From _PAIRS_PER_RUN_N UAVs on the safety metrics are taken run by run: still equal to
    Result.metrics() (two UAVs start within the safety radius)."""
    from encircle.run.batch_metrics import _PAIRS_PER_RUN_N

    n = _PAIRS_PER_RUN_N + 4
    rng = np.random.default_rng(2)
    init = np.column_stack([rng.uniform(-300, 300, (n, 2)), rng.uniform(8, 12, n),
                            rng.uniform(-np.pi, np.pi, n)])
    init[1, :2] = init[0, :2] + [2.0, 1.0]
    s = Scenario(initial=init, formation=Formation.rings(n, 60.0), target=ConstantVelocity((5.0, 0.0)),
                 graph=Graph(300.0, 10.0), controller=Controller(-0.1, 1.0, 1.6),
                 uav=UAVModel(5.0, 25.0, safety_radius=10.0))
    got, runs = simulate_metrics([s, s.replace(tau=0.1)], t_end=10.0, rtol=1e-6, atol=1e-6)
    want = [r.result().metrics() for r in runs]
    _same(got, {k: [w[k] for w in want] for k in METRICS})
    assert got["close_approaches"][0] >= 1


def test_the_kernels_pairwise_sum_is_numpys():
    """metrics_kernel sums series as numpy's add.reduce does (pairwise), bit for bit; also
    after a reload from the on-disk cache, in a fresh process (a recursive form crashed
    there)."""
    import subprocess
    import sys

    code = ("import numpy as np\n"
            "from encircle.measure.metrics_kernel import _pairwise\n"
            "rng = np.random.default_rng(1)\n"
            "bad = 0\n"
            "for n in list(range(0, 300)) + [1000, 1001, 4000, 12345]:\n"
            "    a = rng.normal(size=max(n, 1)) * 10.0 ** rng.integers(-8, 8, size=max(n, 1))\n"
            "    bad += int(_pairwise(a, 0, n) != np.add.reduce(a[:n]))\n"
            "print(bad)\n")
    for _ in range(2):  # the second loads what the first compiled
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                             timeout=600)
        assert out.returncode == 0, out.stderr[-2000:]
        assert out.stdout.strip() == "0"


@pytest.mark.parametrize("n", range(1, 8))
def test_the_kernel_equals_the_numpy_batch_on_random_arrays(n):
    """metrics_kernel against the whole-array numpy path (itself checked against the per-run
    metrics above) on random arrays for every n the kernel serves: irregular output times,
    speeds on and off the bounds at random, pairs below the safety radius, an observer."""
    from types import SimpleNamespace

    from encircle.run.batch_metrics import _clean_metrics, _numpy_metrics

    rng = np.random.default_rng(n)
    R, T = 5, 2000
    t = np.concatenate([[0.0], np.sort(rng.uniform(0.0, 70.0, T - 2)), [70.0]])
    Y = rng.normal(0.0, 30.0, (R, T, n, 6))
    Y[..., 2] = np.where(rng.random((R, T, n)) < 0.8, rng.choice([5.0, 25.0], (R, T, n)),
                         rng.uniform(5.0, 25.0, (R, T, n)))
    Y[..., 5] = Y[..., 2] + rng.normal(0.0, 1e-3, (R, T, n))
    U = rng.normal(0.0, 2.0, (R, T, n, 2))
    lam = rng.uniform(0.0, 1.0, (R, T))
    err = rng.uniform(0.0, 2.0, (R, T, n)) * np.linspace(3.0, 0.1, T)[None, :, None]
    runs = [SimpleNamespace(
        scenario=SimpleNamespace(uav=SimpleNamespace(v_min=5.0, v_max=25.0,
                                                     safety_radius=(20.0 if r % 2 else 0.0)),
                                 observer=(object() if r < 2 else None)),
        events=np.array([[1.0, 0.0, 0.0]]) if r == 3 else np.zeros((0, 3))) for r in range(R)]
    got = _clean_metrics(runs, t, Y, U, lam, err, 1.0)
    want = _numpy_metrics(runs, t, Y, U, lam, err, 1.0)
    assert set(got) == set(want)
    for k in want:
        np.testing.assert_array_equal(got[k], want[k], err_msg=k)
    assert want["time_on_bound"].min() > 0 and np.isfinite(want["speed_est_rms"][:2]).all()
    if n > 1:
        assert want["close_approaches"][1] >= 1
