"""``encircle explore``: the page's callbacks in-process (settings -> figures and metrics, the
exported scenario file, bad input), its HTTP round trip, and the CLI command.

Oracles nobody here wrote into the page: the Python API (``paper_scenario`` + ``simulate``)
for the metrics the page shows, ``encircle run`` / ``encircle validate`` for the exported
file and the error messages, ``tomllib`` for the TOML writer, brute force for decimation.
The real-browser test is in ``test_explore_browser.py``.
"""

import contextlib
import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("dash")
pytest.importorskip("plotly")

from encircle import Result, paper_scenario, simulate  # noqa: E402
from encircle.cli import main  # noqa: E402
from encircle.io.scenario_file import load_scenario, scenario_from_dict  # noqa: E402
from encircle.explore import make_app, settings as S  # noqa: E402
from encircle.explore.app import Server  # noqa: E402
from encircle.explore.callbacks import compute, update_request  # noqa: E402
from encircle.explore.export import figure_png, result_netcdf, scenario_toml, to_toml  # noqa: E402
from encircle.explore.figures import MAX_POINTS, decode, minmax_indices, uniform_indices  # noqa: E402
from encircle.explore.runner import Runner  # noqa: E402
from encircle.run.simulation import simulate_file  # noqa: E402

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
TOL = dict(rtol=1e-6, atol=1e-6)


@pytest.fixture(scope="module")
def app():
    return make_app()


@pytest.fixture(scope="module")
def runner():
    return Runner()


@pytest.fixture(scope="module")
def values(app):
    return dict(app.encircle["values"])


def _metrics(page, run=0):
    return {r["name"]: r["values"][run] for r in page.metrics}


def _same(a, b):
    """Equal, or both undefined (NaN on the page, null in strict-JSON metrics.json)."""
    nan = (lambda x: x is None or (isinstance(x, float) and math.isnan(x)))
    return a == b or (nan(a) and nan(b))


# ----------------------------------------------------------------------- settings -> views
def test_tau_changes_views_and_metrics_as_the_api_computes_them(values, runner):
    pages = {tau: compute(dict(values, tau=tau), False, S.PAPER_BASE, runner) for tau in (-0.2, 0.2)}
    for tau, page in pages.items():
        assert not page.errors, page.errors
        ref = simulate(paper_scenario("A", tau), t_end=60.0, **TOL).metrics()
        shown = _metrics(page)
        assert set(shown) == set(ref) - {"speed_est_time", "speed_est_rms", "speed_est_max"}
        assert all(_same(shown[k], ref[k]) for k in shown), (tau, shown, ref)
    a, b = pages[-0.2], pages[0.2]
    for key in ("traj", "inputs", "errors", "lambda2"):
        ya, yb = decode(a.figs[key]["data"][0]["y"]), decode(b.figs[key]["data"][0]["y"])
        assert ya.shape != yb.shape or not np.allclose(ya, yb), key
    assert _metrics(a)["peak_dv"] != _metrics(b)["peak_dv"]
    assert not np.allclose(decode(a.scrub["runs"][0]["pos"]), decode(b.scrub["runs"][0]["pos"]))


def test_figures_are_decimated_and_keep_the_peaks(values, runner):
    page = compute(dict(values, tau=-0.2, t_end=150.0), False, S.PAPER_BASE, runner)
    res = page.results[0]
    assert res.t.size == 1501
    for fig in page.figs.values():
        for tr in fig["data"]:
            assert decode(tr["x"]).size <= MAX_POINTS
    # inputs: traces 0, 2, 4, 6 are v' of the four UAVs, 1, 3, 5, 7 phi'
    tr = page.figs["inputs"]["data"]
    dv = max(np.abs(decode(tr[2 * k]["y"])).max() for k in range(4))
    dphi = max(np.abs(decode(tr[2 * k + 1]["y"])).max() for k in range(4))
    m = _metrics(page)
    assert dv == pytest.approx(m["peak_dv"], rel=1e-6)  # float32 on the wire
    assert dphi == pytest.approx(m["peak_dphi"], rel=1e-6)
    lam = decode(page.figs["lambda2"]["data"][0]["y"])
    assert lam.max() == pytest.approx(res.lambda2.max(), rel=1e-6)
    assert lam.min() == pytest.approx(res.lambda2.min(), rel=1e-6)
    # the cursor grid: uniform, first and last sample, positions exact (float64)
    t = decode(page.scrub["t"])
    assert t.size <= MAX_POINTS and t[0] == 0.0 and t[-1] == 150.0
    pos = decode(page.scrub["runs"][0]["pos"]).reshape(t.size, 5, 2)
    idx = uniform_indices(res.t.size)
    np.testing.assert_array_equal(pos, res.positions[idx])


@pytest.mark.parametrize("T", [5, 400, 401, 1501, 6001])
def test_minmax_indices_keep_every_bucket_extreme(T):
    rng = np.random.default_rng(T)
    y = np.cumsum(rng.standard_normal(T))
    idx = minmax_indices(y, 400)
    assert idx.size <= 400 and np.all(np.diff(idx) > 0)
    assert idx[0] == 0 and idx[-1] == T - 1
    assert y.argmax() in idx and y.argmin() in idx
    if T > 400:  # brute force: every bucket's min and max is kept
        w = -(-T // 199)
        for s in range(0, T, w):
            seg = y[s:s + w]
            assert s + seg.argmax() in idx and s + seg.argmin() in idx


def test_compare_mode_runs_b_with_its_controller(values, runner):
    page = compute(dict(values, tau=-0.2, tau_b=0.2, k2_b=2.0), True, S.PAPER_BASE, runner)
    assert not page.errors and len(page.results) == 2
    a, b = page.tables
    assert a["controller"]["tau"] == -0.2 and b["controller"]["tau"] == 0.2
    assert b["controller"]["k2"] == 2.0 and a["controller"]["k2"] == 1.6
    ref = simulate(paper_scenario("A", 0.2, k2=2.0), t_end=60.0, **TOL).metrics()
    assert all(_same(v, ref[k]) for k, v in _metrics(page, 1).items())
    traj = page.figs["traj"]["data"]
    dashed = [tr for tr in traj if tr["line"].get("dash") == "dash"
              and tr.get("legendgroup", "").startswith("uav")]
    assert len(dashed) == 4  # B's four UAVs
    # one legend entry per UAV (A's and B's lines in its group), the target, the two styles
    shown = [tr["name"] for tr in traj if tr.get("showlegend", True)]
    assert shown == ["uav1", "uav2", "uav3", "uav4", "target", "A: solid", "B: dashed"]
    assert len(page.scrub["runs"]) == 2 and page.scrub["compare"]


# ----------------------------------------------------------------------- export
CASES = {
    "default": {},
    "random, circle, observer, noise": dict(initial="random", n=5, seed=3, target="circle",
                                            observer="fractional", position_std=0.5,
                                            heading_std=0.01, t_end=30.0),
    "set B, unicycle, previous": dict(initial="B", target="paper-unicycle", tau=0.1,
                                      neighbour_accel="previous", tolerance=1e-7, R=250.0),
}


@pytest.mark.parametrize("case", list(CASES))
def test_exported_scenario_runs_in_encircle_run_and_reproduces_the_metrics(case, values, runner,
                                                                             tmp_path, capsys):
    page = compute(dict(values, **CASES[case]), False, S.PAPER_BASE, runner)
    assert not page.errors, page.errors
    text = scenario_toml(page.tables[0])
    assert tomllib.loads(text) == page.tables[0]
    scenario_from_dict(tomllib.loads(text))  # what the brief asks the dict to pass
    f = tmp_path / "explore-A.toml"
    f.write_text(text)
    assert main(["run", str(f), "--out", str(tmp_path / "run"), "--no-plots", "--quiet"]) == 0
    ran = json.loads((tmp_path / "run" / "metrics.json").read_text())["metrics"]
    shown = _metrics(page)
    assert all(_same(shown[k], ran[k]) for k in shown), (shown, ran)


def test_exported_b_and_file_round_trip(values, runner, tmp_path):
    page = compute(dict(values, tau_b=0.3), True, S.PAPER_BASE, runner)
    f = tmp_path / "b.toml"
    f.write_text(scenario_toml(page.tables[1]))
    m = simulate_file(load_scenario(f)).metrics()
    assert all(_same(v, m[k]) for k, v in _metrics(page, 1).items())


def test_png_and_netcdf_exports(values, runner, tmp_path):
    page = compute(values, False, S.PAPER_BASE, runner)
    png = figure_png(page.results[0])
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    nc = tmp_path / "r.nc"
    nc.write_bytes(result_netcdf(page.results[0]))
    back = Result.load(nc)
    np.testing.assert_array_equal(back.positions, page.results[0].positions)
    assert back.metrics()["convergence_time"] == _metrics(page)["convergence_time"]


def test_to_toml_round_trips_tricky_values():
    d = {"name": 'a "quoted" \\ name ü', "t_end": 1e-300, "x": -0.0, "big": 1.7976931348623157e308,
         "inf": float("inf"), "ninf": float("-inf"), "flag": True, "n": 3,
         "rows": [[1.0, 2.5], [3.0, -4.0]], "empty": [],
         "initial": {"n": 4, "x": {"uniform": [-1.0, 1.0]}, "relative_to": "target"},
         "a-b": {"key with space": 1}}
    back = tomllib.loads(to_toml(d))
    assert back == d and math.copysign(1, back["x"]) == -1


def test_file_knobs_reproduce_the_file(runner):
    for name in ("circle-6uav.toml", "paper-A.toml"):
        app = make_app(EXAMPLES / name)
        vals = app.encircle["values"]
        assert vals["initial"] == ("random" if name.startswith("circle") else "file")
        page = compute(vals, False, app.encircle["base"], runner)
        assert not page.errors, page.errors
        ref = simulate_file(load_scenario(EXAMPLES / name)).metrics()
        assert all(_same(v, ref[k]) for k, v in _metrics(page).items()), name


# ----------------------------------------------------------------------- bad input
#: (knob, page value, the same key as --set of encircle validate)
BAD = [("tau", -0.7, "controller.tau=-0.7"), ("R", 0, "graph.R=0"), ("k1", -1, "controller.k1=-1"),
       ("sigma", -2.5, "graph.sigma=-2.5"), ("t_end", -5, "t_end=-5"),
       ("position_std", -1, "noise.position_std=-1"), ("tau", None, 'controller.tau=""')]


@pytest.mark.parametrize("knob,value,override", BAD)
def test_bad_input_gives_the_cli_message_next_to_the_control(knob, value, override, values,
                                                             runner, capsys):
    page = compute(dict(values, **{knob: value}), False, S.PAPER_BASE, runner)
    assert page.figs is None and page.results == []
    f = EXAMPLES / "paper-A.toml"
    assert main(["validate", str(f), "--set", override]) == 2
    line = capsys.readouterr().err.strip()
    assert line == f"{f}: {page.errors[knob]}"
    assert set(page.errors) == {knob}


def test_every_bad_control_gets_its_message(values, runner):
    page = compute(dict(values, tau=-0.7, R=0, n=0, initial="random"), False, S.PAPER_BASE, runner)
    assert page.errors == {
        "tau": "controller.tau = -0.7 is out of range: must be a finite number > -0.5 and <= 5",
        "R": "graph.R = 0.0 is out of range: must be a finite number > 0 and <= 1e+07",
        "n": "initial.n = 0 is out of range: must be an integer >= 1"}
    page = compute(dict(values, tau_b=-0.9), True, S.PAPER_BASE, runner)
    assert page.errors == {"tau_b": "controller.tau = -0.9 is out of range: must be a finite "
                                    "number > -0.5 and <= 5"}


def test_a_run_too_long_to_draw_is_refused_not_attempted(values, runner):
    n = runner.simulations
    page = compute(dict(values, t_end=1e6), False, S.PAPER_BASE, runner)
    # refused before anything runs: beyond the horizon limit (encircle.model.limits)
    assert page.errors["t_end"].startswith("t_end = 1000000.0 is out of range")
    assert runner.simulations == n


def test_http_round_trip_and_the_server_survives_bad_input(app, values):
    client = app.server.test_client()
    bad = client.post("/_dash-update-component", json=update_request(app, dict(values, tau=-0.7)))
    assert bad.status_code == 200
    resp = bad.get_json()["response"]
    assert resp['{"knob":"tau","type":"msg"}']["children"] == \
        "controller.tau = -0.7 is out of range: must be a finite number > -0.5 and <= 5"
    assert "figs" not in resp  # the last good views stay
    good = client.post("/_dash-update-component", json=update_request(app, dict(values, tau=0.3)))
    resp = good.get_json()["response"]
    assert good.status_code == 200 and resp['{"knob":"tau","type":"msg"}']["children"] == ""
    assert len(resp["figs"]["data"]["traj"]["data"]) == 5
    assert resp["status"]["className"] == "status"


#: a value out of the allowed range, for every knob that is not a drop-down (a new knob
#: must add its own: test_every_knob_has_an_out_of_range_case)
OUT_OF_RANGE = {"tau": -0.7, "k1": -1.0, "k2": 0.0, "R": 0.0, "sigma": -1.0, "seed": -1,
                "n": 0, "t_end": -5.0, "position_std": -1.0, "heading_std": -1.0,
                "lambda2_every": 0, "comm_period": -0.1, "latency": -1.0, "jitter": -0.5,
                "loss": 1.5, "comm_seed": -1, "wind_x": 2e4, "wind_y": -2e4, "gust_std": -1.0,
                "gust_tau": 0.0, "wind_seed": -1, "safety_radius": -1.0,
                "speed_std": -1.0, "target_position_std": -1.0, "target_velocity_std": -0.5,
                "target_period": 0.0, "target_latency": -1.0, "v_min": 0.0, "v_max": 2e4,
                "max_accel": 0.0, "max_turn_rate": -1.0, "max_bank": 2.0,
                "max_roll_rate": 0.0, "sample_period": 0.0,
                "tau_b": -0.9, "k1_b": 0.0, "k2_b": -1.0}
#: bad texts of the text knobs (the fault list): its form, then values the scenario refuses
BAD_TEXTS = {"faults": [("a boolean", True), ("a number", 3.0), ("a list", ["1@2 drop"]),
                        ("malformed", "3@"), ("non-numeric", "x@y drop"),
                        ("out of range", "0@10 drop"), ("a negative time", "1@-5 drop"),
                        ("unknown kind", "1@5 boom"), ("beyond n", "9@5 drop"),
                        ("twice a UAV", "1@5 drop; 1@8 stuck"), ("after t_end", "1@99 drop")],
             "orbit_rate": [("a boolean", True), ("a list", [0.1]), ("a table", {"x": 1}),
                            ("non-numeric", "fast"), ("out of range", "2e4"),
                            ("not finite", "inf")]}


def _bad_cases():
    """(knob, kind of bad value, value) for every knob of the registry."""
    cases = []
    for k in S.all_knobs():
        if k.kind == "text":
            cases += [(k.id, what, v) for what, v in BAD_TEXTS[k.id]]
        elif k.kind == "choice":
            cases += [(k.id, "unknown choice", "bogus"), (k.id, "empty", None),
                      (k.id, "empty string", ""), (k.id, "a table", {"kind": "linear"}),
                      (k.id, "a list", [k.options[0][0]])]
            # a number where a name belongs; for the tolerance, a number it does not offer
            # and a text that is not a number (the 500 of issue 29)
            cases += [(k.id, "out of range", 2.0), (k.id, "non-numeric", "1e-6x")] \
                if k.id == "tolerance" else [(k.id, "non-numeric", 3.0)]
        else:
            # an empty field of a limit or an optional key is its default (no limit,
            # omitted: test_explore_fixed_wing), not a bad value
            empty = [] if k.id in S.BLANK_DEFAULTS else [(k.id, "empty", None)]
            cases += [(k.id, "non-numeric", "abc"), *empty,
                      (k.id, "a boolean", True), (k.id, "a list", [1.0])]
            if k.id in OUT_OF_RANGE:
                cases.append((k.id, "out of range", OUT_OF_RANGE[k.id]))
    return cases


BAD_CASES = _bad_cases()


def _context(knob):
    """What makes ``knob`` count: random states for seed and n, compare mode for B's."""
    ctx = {"initial": "random"} if knob in ("seed", "n") else {}
    return ctx, knob in {k.id for k in S.COMPARE_KNOBS}


def test_every_knob_has_an_out_of_range_case():
    assert {k.id for k in S.all_knobs() if k.kind not in ("choice", "text")} == set(OUT_OF_RANGE)
    assert {k.id for k in S.all_knobs() if k.kind == "text"} == set(BAD_TEXTS)


@pytest.mark.parametrize("knob,kind,value", BAD_CASES, ids=[f"{k}-{w}" for k, w, _ in BAD_CASES])
def test_every_bad_knob_value_is_answered_beside_its_field_and_nothing_runs(
        knob, kind, value, values, runner, app):
    ctx, compare = _context(knob)
    n = runner.simulations
    page = compute(dict(values, **ctx, **{knob: value}), compare, S.PAPER_BASE, runner)
    assert set(page.errors) == {knob}, page.errors  # beside that field, and only there
    msg = page.errors[knob]
    name = next(k for k in S.all_knobs() if k.id == knob).key.split(".")[-1].split("[")[0]
    assert name in msg and ("out of range" in msg or "wrong type" in msg or "is empty" in msg)
    assert page.figs is None and page.results == [] and runner.simulations == n
    # the same through the page's HTTP callback: 200, the message in the field's element
    resp = app.server.test_client().post(
        "/_dash-update-component", json=update_request(app, dict(values, **ctx, **{knob: value}),
                                                       compare, changed=(knob,)))
    assert resp.status_code == 200
    out = resp.get_json()["response"]
    shown = {json.loads(i)["knob"]: v["children"] for i, v in out.items() if '"msg"' in i}
    assert shown[knob] == msg and not any(v for k, v in shown.items() if k != knob)
    assert "figs" not in out and out["status"]["className"] == "status bad"


def test_a_bad_choice_is_never_replaced_by_a_default(values):
    """Issue 29: an unknown initial state or target ran set A and the paper's target."""
    for knob in ("initial", "target", "tolerance", "observer", "neighbour_accel"):
        # the controls scenario_dict reads itself raise; the others are the file's keys,
        # which scenario_from_dict reports (and check_choices before it, on the page)
        with pytest.raises(ValueError) if knob in ("initial", "target", "tolerance") \
                else contextlib.nullcontext():
            S.scenario_dict(dict(values, **{knob: "bogus"}))
        assert set(S.check_choices(dict(values, **{knob: "bogus"}))) == {knob}
    with pytest.raises(ValueError, match=r"initial = 'C' is out of range: must be one of 'A', "
                                         r"'B', 'random'"):
        S.scenario_dict(dict(values, initial="C"))
    with pytest.raises(ValueError, match="tolerance = 'x' is out of range"):
        S.scenario_dict(dict(values, tolerance="x"))
    assert S.check_choices(dict(values, target="moon")) == {"target": (
        "target = 'moon' is out of range: must be one of 'paper-cartesian', 'paper-unicycle', "
        "'constant', 'circle'")}
    # "file" is a choice only when the page explores a file
    assert set(S.check_choices(dict(values, initial="file"))) == {"initial"}


def test_a_files_choices_are_offered_and_accepted(tmp_path, runner):
    """A file's tolerance that is not a preset is offered (and runs), "file" is a choice."""
    f = tmp_path / "s.toml"
    f.write_text((EXAMPLES / "paper-A.toml").read_text() + "\n")
    base = S.base_from_file(f)
    base = dict(base, t_end=5.0, integrator={"method": "adaptive", "rtol": 1e-10, "atol": 1e-10})
    vals = S.knob_defaults(base, has_file=True)
    assert vals["tolerance"] == 1e-10 and vals["initial"] == "file" and vals["target"] == "file"
    tol = next(k for k in S.KNOBS if k.id == "tolerance")
    assert (1e-10, "1e-10 (the file's)") in S.knob_choices(tol, 1e-10, True)
    page = compute(vals, False, base, runner)
    assert not page.errors, page.errors
    assert page.tables[0]["integrator"]["rtol"] == 1e-10
    page = compute(dict(vals, tolerance=1e-11), False, base, runner)
    assert set(page.errors) == {"tolerance"}


# ----------------------------------------------------------------------- CLI and server
def test_cli_explore_errors_are_one_line(tmp_path, capsys):
    assert main(["explore", str(tmp_path / "missing.toml")]) == 2
    assert capsys.readouterr().err.strip() == f"{tmp_path / 'missing.toml'}: file not found"
    assert main(["explore", "--port", "70000"]) == 2
    assert "--port 70000 must be within [0, 65535]" in capsys.readouterr().err
    assert main(["explore", str(EXAMPLES / "tau-sweep.toml")]) == 2
    assert "encircle explore takes a scenario file" in capsys.readouterr().err


def test_server_binds_loopback_only_and_serves_the_page(app):
    import urllib.request

    srv = Server(app, 0).start()
    try:
        assert srv._srv.server_address[0] == "127.0.0.1"
        with urllib.request.urlopen(srv.url, timeout=10) as r:
            assert r.status == 200 and b"encircle explore" in r.read()
    finally:
        srv.stop()
