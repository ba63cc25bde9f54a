"""``encircle explore``'s flyable-formation controls: the standoff orbit
(``formation.orbit_rate``) and the trajectories in the target's frame, the airframe limits
(``[uav]``, ``controller.sample_period``), the observer's frame, measured feedback and the
GPS speed.

Oracles nobody here wrote into the page: the model's declarations
(:func:`encircle.explore.settings.declared`) for units and bounds, ``encircle validate`` and
``simulate`` for the messages, ``simulate_file(load_scenario(...))`` for the metrics, and a plain
numpy rotation for the target's frame.
"""

import copy
import math
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("dash")

from encircle.cli import main  # noqa: E402
from encircle.run.simulation import simulate_file  # noqa: E402
from encircle.explore import make_app, settings as S  # noqa: E402
from encircle.explore.callbacks import compute, update_request  # noqa: E402
from encircle.explore.figures import (  # noqa: E402
    SUBTITLE_MAX, TITLE_MAX, VIEWS, decode, figures, uniform_indices)
from encircle.explore.runner import Runner  # noqa: E402
from encircle.io.scenario_file import load_scenario, scenario_from_dict  # noqa: E402

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


@pytest.fixture(scope="module")
def runner():
    r = Runner()
    yield r
    r.close()


@pytest.fixture(scope="module")
def values():
    return S.knob_defaults(S.PAPER_BASE)


@pytest.fixture(scope="module")
def app(runner):
    return make_app(runner=runner)


def _knob(kid):
    return next(k for k in S.all_knobs() if k.id == kid)


def _get(d, key):
    for part in key.split("."):
        d = d[part]
    return d


# ----------------------------------------------------------------------- knobs -> file keys
#: knob values -> the scenario-file keys they write, and the API's value each becomes
WRITES = {
    "orbit rate": (dict(orbit_rate="0.1"), {"formation.orbit_rate": 0.1},
                   lambda s: s.formation.orbit_rate == 0.1),
    "orbit auto": (dict(orbit_rate=" auto "), {"formation.orbit_rate": "auto"},
                   lambda s: s.formation.orbit_rate == "auto"),
    "bank": (dict(max_bank=0.5236, max_accel=2.0), {"uav.max_bank": 0.5236, "uav.max_accel": 2.0},
             lambda s: (s.uav.max_bank, s.uav.max_accel) == (0.5236, 2.0)),
    "roll rate": (dict(max_roll_rate=0.5, sample_period=0.1),
                  {"uav.max_roll_rate": 0.5, "controller.sample_period": 0.1},
                  lambda s: (s.uav.max_roll_rate, s.controller.sample_period) == (0.5, 0.1)),
    "airspeed": (dict(v_min=6.0, v_max=20.0, max_turn_rate=0.3),
                 {"uav.v_min": 6.0, "uav.v_max": 20.0, "uav.max_turn_rate": 0.3},
                 lambda s: (s.uav.v_min, s.uav.v_max, s.uav.max_turn_rate) == (6.0, 20.0, 0.3)),
    "observer frame": (dict(observer="linear", observer_frame="local"),
                       {"observer": {"kind": "linear", "frame": "local"}},
                       lambda s: (s.observer.tau_o, s.observer.frame) == (0.0, "local")),
    "measured": (dict(feedback="measured", target_position_std=2.0, target_velocity_std=0.5,
                      target_period=0.5, target_latency=0.2),
                 {"noise.feedback": "measured", "noise.target_position_std": 2.0,
                  "noise.target_velocity_std": 0.5, "noise.target_period": 0.5,
                  "noise.target_latency": 0.2},
                 lambda s: (s.noise.measured, s.noise.target_period, s.noise.target_latency)
                 == (True, 0.5, 0.2)),
    "gps": (dict(speed_source="gps", speed_std=0.3),
            {"controller.speed_source": "gps", "noise.speed_std": 0.3},
            lambda s: (s.controller.speed_source, s.noise.speed_std) == ("gps", 0.3)),
}


@pytest.mark.parametrize("case", list(WRITES))
def test_each_knob_writes_the_models_own_key(case, values):
    knobs, keys, api = WRITES[case]
    d = S.scenario_dict(dict(values, **knobs))
    for key, v in keys.items():
        assert (d[key] if "." not in key else _get(d, key)) == v, key
    assert api(scenario_from_dict(copy.deepcopy(d)).scenario)  # what the run gets
    back = S.knob_defaults(d)  # the page starts there again on the exported file
    assert S.scenario_dict(back) == d


def test_the_defaults_leave_the_papers_table_as_it_was(values):
    d = S.scenario_dict(values)
    assert {k: v for k, v in d.items() if k != "name"} == \
        {k: v for k, v in S.PAPER_BASE.items() if k != "name"}
    # an empty field of a limit is no limit, of an optional key its absence
    for kid in ("max_bank", "max_roll_rate", "max_accel", "max_turn_rate", "sample_period",
                "target_period"):
        assert values[kid] is None and kid in S.BLANK_DEFAULTS
        assert S.scenario_dict(dict(values, **{kid: ""})) == d
    assert values["orbit_rate"] == "0" and S.scenario_dict(dict(values, orbit_rate="")) == d
    # the frame applies to an observer only (the page disables it without one)
    assert S.scenario_dict(dict(values, observer_frame="local")) == d


def test_clearing_a_files_limit_writes_no_limit_and_drops_an_optional_key(values):
    base = copy.deepcopy(S.PAPER_BASE)
    base["uav"].update(max_bank=0.5, max_roll_rate=1.0)
    base["controller"]["sample_period"] = 0.1
    start = S.knob_defaults(base)
    assert (start["max_bank"], start["max_roll_rate"], start["sample_period"]) == (0.5, 1.0, 0.1)
    d = S.scenario_dict(dict(start, max_bank=None, max_roll_rate=None, sample_period=None), base)
    assert d["uav"]["max_bank"] == math.inf and d["uav"]["max_roll_rate"] == math.inf
    assert "sample_period" not in d["controller"]
    spec = scenario_from_dict(d)
    assert spec.scenario.uav.max_bank == math.inf and spec.scenario.controller.sample_period is None


def test_each_knob_takes_its_unit_and_bounds_from_the_declaration():
    for kid, key in (("max_bank", "uav.max_bank"), ("max_roll_rate", "uav.max_roll_rate"),
                     ("sample_period", "controller.sample_period"),
                     ("target_period", "noise.target_period"), ("speed_std", "noise.speed_std")):
        k, p = _knob(kid), S.declared(key)
        assert k.key == key and f"({p.unit})" in k.label and p.allowed() in k.help
    assert _knob("max_bank").label.endswith("(rad)")  # the file's unit, not degrees
    assert "controller.sample_period" in _knob("max_roll_rate").help
    assert [v for v, _ in _knob("feedback").options] == list(S.declared("noise.feedback").choices)
    assert [v for v, _ in _knob("observer_frame").options] == \
        list(S.declared("observer.frame").choices)
    assert "gps" in [v for v, _ in _knob("speed_source").options]
    sections = {k.section for k in S.REAL_CONDITIONS_KNOBS if k.id in (
        "max_bank", "max_roll_rate", "sample_period", "v_min")}
    assert sections == {"airframe"} and _knob("orbit_rate").section == "formation"


# ----------------------------------------------------------------------- messages
#: (knob values, the knob that shows the message, the same as encircle validate --set)
MESSAGES = [
    (dict(max_roll_rate=0.5), "max_roll_rate", "uav.max_roll_rate=0.5"),
    (dict(max_bank=1.6), "max_bank", "uav.max_bank=1.6"),
    (dict(target_latency=0.5), "target_latency", "noise.target_latency=0.5"),
    (dict(target_period=1.0), "target_period", "noise.target_period=1.0"),
    (dict(orbit_rate="fast"), "orbit_rate", 'formation.orbit_rate="fast"'),
    (dict(orbit_rate="2e4"), "orbit_rate", "formation.orbit_rate=2e4"),
]


@pytest.mark.parametrize("knobs,knob,override", MESSAGES)
def test_a_bad_setting_gets_the_clis_message_beside_its_field(knobs, knob, override, values,
                                                              runner, capsys):
    n = runner.simulations
    page = compute(dict(values, **knobs), False, S.PAPER_BASE, runner)
    assert set(page.errors) == {knob} and runner.simulations == n
    f = EXAMPLES / "paper-A.toml"
    assert main(["validate", str(f), "--set", override]) == 2
    line = capsys.readouterr().err.strip().splitlines()[0]
    assert line == f"{f}: {page.errors[knob]}"


def test_a_run_the_model_refuses_as_it_starts_is_reported_beside_its_control(values, runner):
    from encircle import simulate

    page = compute(dict(values, orbit_rate="0.1", faults="1@20 drop"), False, S.PAPER_BASE,
                   runner)
    assert set(page.errors) == {"orbit_rate"} and page.figs is None
    spec = scenario_from_dict(S.scenario_dict(dict(values, orbit_rate="0.1", faults="1@20 drop")))
    with pytest.raises(ValueError) as e:  # the API's own refusal, word for word
        simulate(spec.scenario, t_end=spec.t_end)
    assert page.errors["orbit_rate"] == str(e.value)


# ----------------------------------------------------------------------- the target's frame
def test_the_target_frame_view_draws_the_positions_turned_with_the_slots(values, runner):
    rate = 0.1
    world = compute(dict(values, orbit_rate=str(rate)), False, S.PAPER_BASE, runner)
    page = compute(dict(values, orbit_rate=str(rate)), False, S.PAPER_BASE, runner,
                   view="target")
    assert not page.errors, page.errors
    res = page.results[0]
    assert res.orbit_rate == rate
    # plain numpy: relative to the target, turned by -rate t
    rel = res.positions[:, :-1, :] - res.positions[:, -1:, :]
    th = -rate * res.t
    c, s = np.cos(th)[:, None], np.sin(th)[:, None]
    Q = np.stack([c * rel[..., 0] - s * rel[..., 1], s * rel[..., 0] + c * rel[..., 1]], -1)
    # there the slots stand still: each UAV's distance to its slot P_i(0) is its error
    np.testing.assert_allclose(np.hypot(*(Q - res.offsets).transpose(2, 0, 1)),
                               res.formation_error, rtol=1e-9, atol=1e-9)
    idx = uniform_indices(len(res.t))
    traces = page.figs["traj"]["data"]
    for k in range(res.n):
        tr = next(t for t in traces if t["name"] == f"uav{k + 1}")
        np.testing.assert_allclose(decode(tr["x"]), Q[idx, k, 0], rtol=1e-6, atol=1e-3)  # f4
        np.testing.assert_allclose(decode(tr["y"]), Q[idx, k, 1], rtol=1e-6, atol=1e-3)
        w = next(t for t in world.figs["traj"]["data"] if t["name"] == f"uav{k + 1}")
        np.testing.assert_allclose(decode(w["x"]), res.positions[idx, k, 0], rtol=1e-6, atol=1e-3)
    tgt = next(t for t in traces if t["name"] == "target")
    assert (tgt["x"], tgt["y"]) == ([0.0], [0.0])
    title = page.figs["traj"]["layout"]["title"]
    assert title["text"] == "In the target's frame" and f"{rate:g} rad/s" in title["subtitle"]["text"]
    assert len(title["text"]) <= TITLE_MAX and len(title["subtitle"]["text"]) <= SUBTITLE_MAX
    # the cursor's data: the same frame in full precision, slots not turned there; in the
    # world view the cursor turns them at the orbit's rate
    run = page.scrub["runs"][0]
    pos = decode(run["pos"]).reshape(len(idx), res.n + 1, 2)
    np.testing.assert_allclose(pos[:, :-1], Q[idx], rtol=1e-12, atol=1e-9)
    assert np.all(pos[:, -1] == 0.0)
    assert run["orbit"] == 0.0 and world.scrub["runs"][0]["orbit"] == rate
    # the time views do not depend on the frame
    assert page.figs["errors"] == world.figs["errors"] and page.metrics == world.metrics


def test_a_bad_view_is_a_message_not_a_failure(values, runner):
    page = compute(values, False, S.PAPER_BASE, runner, view="sideways")
    assert page.figs is None and "view" in page.errors["_"] and set(VIEWS) == {"world", "target"}


# ----------------------------------------------------------------------- runs and the page
def test_a_standoff_orbit_file_runs_on_the_page_as_encircle_run(runner):
    f = EXAMPLES / "standoff-orbit.toml"
    app = make_app(f, runner=runner)
    vals = app.encircle["values"]
    assert (vals["orbit_rate"], vals["max_bank"], vals["v_min"]) == ("auto", 0.5236, 12.0)
    page = compute(vals, False, app.encircle["base"], runner, background=True, view="target")
    while page.pending:
        page = compute(vals, False, app.encircle["base"], runner, background=True, poll=True,
                       view="target")
    assert not page.errors, page.errors
    shown = {r["name"]: r["values"][0] for r in page.metrics}
    ref = simulate_file(load_scenario(f)).metrics()
    for name in ("time_on_turn_limit", "time_on_accel_limit", "peak_roll_rate",
                 "time_in_formation"):
        assert name in shown
    assert all(v == ref[k] or (math.isnan(v) and math.isnan(ref[k])) for k, v in shown.items())


def test_the_page_has_the_sections_and_the_view_over_http(app, values):
    from encircle.explore.callbacks import json_id

    ids = {c.id for c in app.layout._traverse() if isinstance(getattr(c, "id", None), str)}
    assert {"sec-formation", "sec-airframe", "sec-feedback", "view"} <= ids
    client = app.server.test_client()
    resp = client.post("/_dash-update-component", json=update_request(
        app, dict(values, orbit_rate="0.1"), changed=("orbit_rate",), view="target"))
    assert resp.status_code == 200
    out = resp.get_json()["response"]
    assert out["figs"]["data"]["traj"]["layout"]["title"]["text"] == "In the target's frame"
    assert json_id({"type": "knob", "knob": "max_bank"})  # a knob of the page


def test_the_status_says_what_simulate_warns_about_the_slots(values, runner):
    from encircle import simulate
    from encircle.errors import InfeasibleSlotsWarning

    page = compute(dict(values, orbit_rate="0.1"), False, S.PAPER_BASE, runner)
    spec = scenario_from_dict(S.scenario_dict(dict(values, orbit_rate="0.1")))
    with pytest.warns(InfeasibleSlotsWarning) as w:  # the API's own warning
        simulate(spec.scenario, t_end=spec.t_end, rtol=1e-6, atol=1e-6)
    assert str(w[0].message) in page.status
    assert "uav.v_min" not in compute(values, False, S.PAPER_BASE, runner).status


def test_a_swarm_in_the_target_frame_is_turned_with_the_slots():
    """Above 64 UAVs the cursor's data holds the positions relative to the target (float32):
    in the target's frame turned by -rate t (numpy), in the world view as flown, the slots
    then turned by the cursor at the rate."""
    from types import SimpleNamespace

    from encircle.explore.figures import scrub_data

    rng = np.random.default_rng(3)
    n, T, rate = 80, 301, 0.05
    t = np.linspace(0.0, 30.0, T)
    res = SimpleNamespace(t=t, positions=rng.normal(0, 300, (T, n + 1, 2)),
                          speeds=rng.uniform(5, 25, (T, n + 1)), headings=rng.normal(0, 1, (T, n + 1)),
                          inputs=rng.normal(0, 1, (T, n, 2)), lambda2=rng.uniform(0, 1, T),
                          formation_error=np.abs(rng.lognormal(0, 2, (T, n))),
                          offsets=rng.normal(0, 100, (n, 2)), speed_estimates=None,
                          params={"R": 300.0, "sigma": 10.0}, n=n, orbit_rate=rate)
    world, target = scrub_data([res]), scrub_data([res], view="target")
    idx = uniform_indices(T)  # 301 samples: all of them
    rel = res.positions[idx, :-1] - res.positions[idx, -1:]
    c, s = np.cos(-rate * t[idx])[:, None], np.sin(-rate * t[idx])[:, None]
    q = np.stack([c * rel[..., 0] - s * rel[..., 1], s * rel[..., 0] + c * rel[..., 1]], -1)
    k = len(decode(world["t"]))
    got = decode(target["runs"][0]["rel"]).reshape(k, n, 2)
    frames = np.searchsorted(t, decode(target["t"]))
    np.testing.assert_allclose(got, q[frames], rtol=1e-6, atol=1e-3)  # float32
    np.testing.assert_allclose(decode(world["runs"][0]["rel"]).reshape(k, n, 2), rel[frames],
                               rtol=1e-6, atol=1e-3)
    assert (world["runs"][0]["orbit"], target["runs"][0]["orbit"]) == (rate, 0.0)
    title = figures([res], view="target")["traj"]["layout"]["title"]
    assert f"{rate:g} rad/s" in title["subtitle"]["text"]
    assert len(title["subtitle"]["text"]) <= SUBTITLE_MAX
