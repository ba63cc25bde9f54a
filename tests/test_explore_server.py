"""``encircle explore`` never stalls, and draws large swarms as swarms (issue 29).

* A run the cost model (:mod:`encircle.explore.cost`) estimates beyond the page's budget is
  refused at once beside the control its cost comes from, nothing simulated; ticked "long
  runs in the background", it runs in the background worker instead, with a cancel.
* While a long run computes, the real server on 127.0.0.1 answers a second tab: the page,
  a validation message, a short run (test: the HTTP round trips, timed).
* Above 64 UAVs the views are the swarm's statistics and the cursor's data is bounded, per
  change, whatever n (test: JSON sizes of a synthetic 1024- and 4096-UAV run, and a real
  70-UAV run through the page against numpy's quantiles).

Traffic goes to 127.0.0.1 only; every wait is bounded and the long run is cancelled.
"""

import http.client
import json
import os
import threading
import time
from types import SimpleNamespace

import numpy as np
import pytest

pytest.importorskip("dash")

from encircle import paper_scenario, simulate  # noqa: E402
from encircle.explore import cost as C, make_app, settings as S  # noqa: E402
from encircle.explore.app import Server  # noqa: E402
from encircle.explore.callbacks import compute, update_request  # noqa: E402
from encircle.explore.figures import (SUBTITLE_MAX, SWARM_SCRUB_BYTES, TITLE_MAX,  # noqa: E402
                                      decode, figures, minmax_indices, scrub_data)
from encircle.explore.runner import Runner  # noqa: E402

TOL = dict(rtol=1e-6, atol=1e-6)


@pytest.fixture(scope="module")
def runner():
    r = Runner()
    yield r
    r.close()


@pytest.fixture(scope="module")
def values():
    return S.knob_defaults(S.PAPER_BASE)


def _metrics(page, run=0):
    return {r["name"]: r["values"][run] for r in page.metrics}


def _until_done(fn, timeout=120.0):
    """Call ``fn(poll)`` (a compute) until its page is not pending (bounded)."""
    t0 = time.monotonic()
    page = fn(False)
    while page.pending:
        assert time.monotonic() - t0 < timeout, page.status
        time.sleep(0.3)
        page = fn(True)
    return page


# ----------------------------------------------------------------------- the cost model
def test_a_huge_run_is_refused_at_once_beside_n_and_nothing_runs(values, runner, app_client):
    n0 = runner.simulations
    t0 = time.perf_counter()
    page = compute(dict(values, initial="random", n=4096, seed=0), False, S.PAPER_BASE, runner)
    assert time.perf_counter() - t0 < 3.0  # the estimate, not the run (over 3 minutes)
    assert set(page.errors) == {"n"} and runner.simulations == n0
    msg = page.errors["n"]
    assert msg.startswith("estimated ") and " h to simulate (4096 UAVs over 60 s, large-swarm " \
                                               "path" in msg
    assert "more than the page's 1 s a change and its 15 min in the background" in msg
    assert "Fits: ≤ " in msg and "export the scenario for encircle run" in msg
    # the same through HTTP: 200, the message beside the field
    app, client = app_client
    resp = client.post("/_dash-update-component", json=update_request(
        app, dict(values, initial="random", n=4096, seed=0), changed=("n",)))
    out = resp.get_json()["response"]
    assert resp.status_code == 200 and out['{"knob":"n","type":"msg"}']["children"] == msg
    assert "figs" not in out


@pytest.fixture(scope="module")
def app_client():
    app = make_app()
    yield app, app.server.test_client()
    app.encircle["runner"].close()


def test_the_message_goes_beside_the_control_the_cost_comes_from(values, runner):
    # the fractional observer in the loop: thousands of small steps
    page = compute(dict(values, initial="random", n=32, observer="fractional",
                        speed_source="observer"), False, S.PAPER_BASE, runner)
    assert set(page.errors) == {"speed_source"}, page.errors
    assert "The observer in the loop (fractional) takes many small steps" in page.errors["speed_source"]
    # messages every millisecond: their instants cut the steps
    page = compute(dict(values, comm_period=0.001), False, S.PAPER_BASE, runner, budget=1e-3)
    assert set(page.errors) == {"comm_period"}, page.errors
    # a long horizon of a small swarm
    page = compute(dict(values, t_end=4000.0), False, S.PAPER_BASE, runner, budget=0.05)
    assert set(page.errors) == {"t_end"} and "t_end ≤ " in page.errors["t_end"]
    # the large-swarm path's lambda_2 after the run: computing it less often fits
    page = compute(dict(values, initial="random", n=70, seed=0), False, S.PAPER_BASE, runner)
    assert set(page.errors) == {"lambda2_every"}, page.errors
    assert "λ₂ at every k-th sample with k = " in page.errors["lambda2_every"]


def test_the_estimate_grows_with_the_work():
    def est(**kw):
        v = dict(S.knob_defaults(S.PAPER_BASE), initial="random", seed=1, **kw)
        return C.estimate(S.validate(S.scenario_dict(v)).spec).seconds

    assert est(n=8) < est(n=16) < est(n=32) < est(n=56)
    assert est(n=16, t_end=30.0) < est(n=16) < est(n=16, t_end=150.0)
    assert est(n=16) < est(n=16, comm_period=0.1) < est(n=16, comm_period=0.01)
    assert est(n=100) < est(n=100, lambda2_every=1) * 1.0001
    assert est(n=100, lambda2_every=10) < est(n=100)
    assert C.machine_factor([]) == 1.0
    assert C.machine_factor([(0.1, 1.0)] * 3) == 3.0 and C.machine_factor([(1.0, 0.1)]) == 0.5
    assert C.machine_factor([(0.01, 1.0)]) == 1.0  # too short to tell


def test_ticked_background_runs_what_the_budget_refuses(values, runner):
    kw = dict(values, tau=0.05)
    page = compute(kw, False, S.PAPER_BASE, runner, budget=1e-6)
    assert set(page.errors) == {"t_end"}
    page = _until_done(lambda poll: compute(kw, False, S.PAPER_BASE, runner, background=True,
                                            poll=poll, budget=1e-6))
    assert not page.errors, page.errors
    ref = simulate(paper_scenario("A", 0.05), t_end=60.0, **TOL).metrics()
    assert all(v == ref[k] or (np.isnan(v) and np.isnan(ref[k])) for k, v in _metrics(page).items())
    assert "background" in runner.pids()


# ----------------------------------------------------------------------- never stalls
def _post(port, body: dict, timeout=60.0):
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=timeout)
    try:
        t0 = time.perf_counter()
        conn.request("POST", "/_dash-update-component", body=json.dumps(body),
                     headers={"Content-Type": "application/json"})
        r = conn.getresponse()
        data = r.read()
        return r.status, json.loads(data)["response"], time.perf_counter() - t0
    finally:
        conn.close()


def _get(port, path="/", timeout=60.0):
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=timeout)
    try:
        t0 = time.perf_counter()
        conn.request("GET", path)
        r = conn.getresponse()
        data = r.read()
        return r.status, data, time.perf_counter() - t0
    finally:
        conn.close()


def _cancel_request():
    return {"output": "cancel-note.children",
            "outputs": {"id": "cancel-note", "property": "children"},
            "inputs": [{"id": "cancel", "property": "n_clicks", "value": 1}],
            "changedPropIds": ["cancel.n_clicks"], "state": []}


def _alive(pid) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def test_a_second_tab_is_served_while_a_long_run_computes_and_the_run_cancels():
    app = make_app()
    runner = app.encircle["runner"]
    srv = Server(app, 0).start()
    try:
        port, vals = srv.port, dict(app.encircle["values"])
        # warm the interactive worker (its first run loads the engine's code)
        t0 = time.monotonic()
        body = update_request(app, dict(vals, tau=0.15))
        status, out, _ = _post(port, body)
        while out["status"]["className"] == "status busy":
            assert time.monotonic() - t0 < 120
            time.sleep(0.3)
            status, out, _ = _post(port, update_request(app, dict(vals, tau=0.15), poll=True))
        assert "figs" in out
        # one tab asks for a long run in the background: about 10 s of 56 UAVs over 3000 s
        long = dict(vals, initial="random", n=56, seed=2, t_end=3000.0)
        assert 5.0 < C.estimate(S.validate(S.scenario_dict(long)).spec).seconds < C.MAX_BACKGROUND
        first = []
        tab1 = threading.Thread(target=lambda: first.append(_post(port, update_request(
            app, long, changed=("n",), background=True))))
        tab1.start()
        t0 = time.monotonic()
        while runner.busy() != ["background"]:
            assert time.monotonic() - t0 < 30, runner.busy()
            time.sleep(0.05)
        # a second tab: the page, a bad value, a short run, all while the long run computes
        status, html, dt = _get(port)
        assert status == 200 and b"encircle explore" in html and dt < 1.0, dt
        status, out, dt = _post(port, update_request(app, dict(vals, tau=-0.7)))
        assert status == 200 and dt < 1.0, dt
        assert out['{"knob":"tau","type":"msg"}']["children"].startswith("controller.tau = -0.7")
        status, out, dt = _post(port, update_request(app, dict(vals, tau=0.25)))
        assert status == 200 and "figs" in out and dt < 3.0, (dt, out["status"])
        assert runner.busy() == ["background"]  # the long run was computing all along
        tab1.join(timeout=30)
        assert first and first[0][1]["status"]["className"] == "status busy"
        assert first[0][1]["status"]["children"].startswith("computing in the background: ")
        assert first[0][1]["poll"]["disabled"] is False and first[0][1]["cancel"]["style"] == {}
        # cancel: the worker process is killed, the page says so and stops asking
        pid = runner.pids()["background"]
        status, out, dt = _post(port, _cancel_request())
        assert status == 200 and out["cancel-note"]["children"] == "cancelling…" and dt < 5.0
        status, out, _ = _post(port, update_request(app, long, background=True, poll=True))
        assert out["status"]["children"] == "cancelled: change a control to run again"
        assert out["poll"]["disabled"] is True
        t0 = time.monotonic()
        while _alive(pid) and time.monotonic() - t0 < 10:
            time.sleep(0.1)
        assert not _alive(pid) and runner.busy() == []
    finally:
        srv.stop()


def test_a_request_waiting_for_a_busy_worker_is_pending_within_its_wait(values):
    runner = Runner(wait=1.0)
    try:
        long = dict(values, initial="random", n=56, seed=3, t_end=2000.0)
        _until_done(lambda poll: compute(dict(values, tau=0.11), False, S.PAPER_BASE, runner,
                                         poll=poll))  # the worker is up
        th = threading.Thread(target=lambda: compute(long, False, S.PAPER_BASE, runner,
                                                     budget=1e9))
        th.start()
        t0 = time.monotonic()
        while runner.busy() != ["interactive"]:
            assert time.monotonic() - t0 < 30
            time.sleep(0.05)
        t0 = time.perf_counter()
        page = compute(dict(values, tau=0.12), False, S.PAPER_BASE, runner)
        assert page.pending and page.status.startswith("waiting for another run to finish (")
        assert time.perf_counter() - t0 < 2.5
        assert runner.cancel()
        th.join(timeout=30)
        page = _until_done(lambda poll: compute(dict(values, tau=0.12), False, S.PAPER_BASE,
                                                runner, poll=poll))
        assert not page.errors, page.errors
    finally:
        runner.close()


# ----------------------------------------------------------------------- swarms
def _fake(n: int, T: int = 601, seed: int = 0) -> SimpleNamespace:
    """A run's arrays for the figures (random, the right shapes; nothing simulated)."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 60.0, T)
    pos = rng.normal(0, 300, (T, n + 1, 2))
    err = np.abs(rng.lognormal(0, 2, (T, n)))
    err[T // 2:, 0] = np.nan  # a dropped UAV
    return SimpleNamespace(t=t, positions=pos, speeds=rng.uniform(5, 25, (T, n + 1)),
                           headings=rng.normal(0, 1, (T, n + 1)), inputs=rng.normal(0, 1, (T, n, 2)),
                           lambda2=rng.uniform(0, 1, T), formation_error=err,
                           offsets=rng.normal(0, 100, (n, 2)), speed_estimates=None,
                           params={"R": 300.0, "sigma": 10.0}, n=n)


def _json_bytes(results) -> int:
    return len(json.dumps(figures(results))) + len(json.dumps(scrub_data(results)))


@pytest.mark.parametrize("n", [1024, 4096])
def test_a_swarms_json_per_change_is_bounded_whatever_n(n):
    one, two = [_fake(n)], [_fake(n), _fake(n, seed=1)]
    # the cursor's data in base64 (frames, slots), the views' statistics, whatever n
    bound = SWARM_SCRUB_BYTES * 4 / 3 + 250_000
    assert _json_bytes(one) < bound and _json_bytes(two) < bound
    figs = figures(one)
    # no trace and no legend entry per UAV: the same views for 100 UAVs
    small = figures([_fake(100)])
    assert {k: len(v["data"]) for k, v in figs.items()} == {k: len(v["data"]) for k, v in small.items()}
    for fig in figs.values():
        assert sum(tr.get("showlegend", True) for tr in fig["data"]) <= 5


def test_titles_are_short_enough_to_clear_the_toolbar(values, runner):
    page = compute(dict(values, observer="fractional"), True, S.PAPER_BASE, runner)
    for figs in (page.figs, figures([_fake(1024), _fake(4096, seed=1)]),
                 figures([_fake(100)])):
        for key, fig in figs.items():
            title = fig["layout"]["title"]
            assert len(title["text"]) <= TITLE_MAX, (key, title["text"])
            assert len(title.get("subtitle", {}).get("text", "")) <= SUBTITLE_MAX, (key, title)


def test_the_swarm_statistics_are_numpys_quantiles():
    res = _fake(200)
    errors = figures([res])["errors"]["data"]
    med = next(tr for tr in errors if tr.get("name") == "median")
    want = np.nanpercentile(np.maximum(res.formation_error, 1e-6), 50, axis=1)
    # the median's own decimation keeps its extremes: compare on its times (float32)
    k = np.abs(res.t[None, :] - decode(med["x"])[:, None]).argmin(axis=1)
    np.testing.assert_array_equal(k, minmax_indices(want))
    np.testing.assert_allclose(decode(med["y"]), want[k].astype(np.float32), rtol=1e-6)
    top = next(tr for tr in errors if tr.get("name") == "max")
    assert decode(top["y"]).max() == pytest.approx(np.nanmax(res.formation_error), rel=1e-6)


def test_a_swarm_runs_through_the_page_drawn_as_a_swarm(values, app_client):
    app, client = app_client
    v = dict(values, initial="random", n=70, seed=0, t_end=5.0)
    body = update_request(app, v, changed=("n",))
    t0 = time.monotonic()
    resp = client.post("/_dash-update-component", json=body)
    out = resp.get_json()["response"]
    while out["status"]["className"] == "status busy":
        assert time.monotonic() - t0 < 300, out["status"]
        time.sleep(0.3)
        out = client.post("/_dash-update-component",
                          json=update_request(app, v, poll=True)).get_json()["response"]
    assert out["status"]["className"] == "status", out["status"]
    figs, scrub = out["figs"]["data"], out["scrub"]["data"]
    assert scrub["swarm"] and scrub["runs"][0]["n"] == 70
    assert figs["traj"]["layout"]["title"]["text"] == "Swarm of 70 UAVs at the cursor"
    assert any(tr.get("marker", {}).get("showscale") for tr in figs["traj"]["data"])
    # the cursor's errors (bytes over log10 in [lo, hi]) are the run's
    res = app.encircle["runner"].cached([S.validate(S.scenario_dict(v))])[0]
    K = decode(scrub["t"]).size
    codes = decode(scrub["runs"][0]["err"]).reshape(K, 70)
    lo, hi = scrub["lo"], scrub["hi"]
    idx = np.searchsorted(res.t, decode(scrub["t"]))
    want = np.log10(np.maximum(res.formation_error[idx], 1e-6))
    got = lo + (hi - lo) * codes / 254
    inside = (want >= lo) & (want <= hi)
    assert np.abs(got - want)[inside].max() <= (hi - lo) / 254 / 2 + 1e-9
    rel = decode(scrub["runs"][0]["rel"]).reshape(K, 70, 2)
    np.testing.assert_allclose(rel, (res.positions[idx, :-1] - res.positions[idx, -1:]),
                               rtol=1e-6, atol=1e-3)
