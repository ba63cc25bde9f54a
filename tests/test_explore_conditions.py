"""``encircle explore``'s real-conditions controls (issue 28 item 5): the speed source, the
messages, the wind, the faults.

Oracles nobody here wrote into the page: the model's declarations
(:func:`encircle.model.registry.parameter_table`) for the knobs' units, bounds and choices,
``encircle run`` on the exported file for the numbers the page shows, ``encircle validate``
for the messages, and the Python API (``Scenario.replace`` + ``simulate``) for what each
condition does to a run.
"""

import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("dash")

from encircle import paper_scenario, simulate  # noqa: E402
from encircle.cli import main  # noqa: E402
from encircle.run.simulation import simulate_file  # noqa: E402
from encircle.explore import make_app, settings as S  # noqa: E402
from encircle.explore.callbacks import compute  # noqa: E402
from encircle.explore.export import scenario_toml  # noqa: E402
from encircle.explore.runner import Runner  # noqa: E402
from encircle.io.scenario_file import load_scenario  # noqa: E402
from encircle.model.faults import FAULT_KINDS, RESLOT  # noqa: E402
from encircle.model.registry import parameter_table  # noqa: E402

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


def _same(a, b):
    nan = (lambda x: x is None or (isinstance(x, float) and math.isnan(x)))
    return a == b or (nan(a) and nan(b))


def _row(key):
    return next(r for r in parameter_table() if r["key"] == key)


# ----------------------------------------------------------------------- the registry
def test_each_conditions_knob_takes_unit_bounds_and_choices_from_the_model():
    ids = {k.id for k in S.REAL_CONDITIONS_KNOBS}
    assert ids == {"speed_source", "comm_period", "latency", "jitter", "loss", "hold",
                   "comm_seed", "wind_x", "wind_y", "gust_std", "gust_tau", "wind_seed",
                   "faults", "reslot", "safety_filter", "safety_radius",
                   # measured feedback and the flyable-formation options (test_explore_fixed_wing)
                   "speed_std", "observer_frame", "feedback", "target_position_std",
                   "target_velocity_std", "target_period", "target_latency", "orbit_rate",
                   "v_min", "v_max", "max_accel", "max_turn_rate", "max_bank", "max_roll_rate",
                   "sample_period"}
    for k in S.REAL_CONDITIONS_KNOBS:
        if k.key in ("faults", "formation.reslot", "formation.orbit_rate"):
            continue  # not a component's declared parameter: the model's constants below
        key = k.key.split("[")[0]
        row = _row(key)
        if row["unit"]:
            assert f"({row['unit']})" in k.label, k.id
        assert row["doc"] in k.help, k.id
        p = S.declared(key)
        if k.kind == "choice":
            assert [v for v, _ in k.options] == list(p.choices), k.id
        else:
            one = row["allowed"].split(", or a list")[0]  # a list's one number
            assert one in k.help, (k.id, one, k.help)
            assert k.integer == (row["type"] == "int"), k.id
        if k.kind == "slider":  # the slider never offers what the model refuses
            lo = p.ge if p.ge is not None else p.gt
            hi = p.le if p.le is not None else p.lt
            assert (lo is None or k.lo >= lo) and (hi is None or k.hi <= hi), k.id
    reslot = next(k for k in S.REAL_CONDITIONS_KNOBS if k.id == "reslot")
    assert [v for v, _ in reslot.options] == list(RESLOT)
    assert all(kind in S.FAULTS_HELP for kind in FAULT_KINDS)
    loss = next(k for k in S.REAL_CONDITIONS_KNOBS if k.id == "loss")
    assert (loss.lo, loss.hi) == (0.0, 1.0)  # comm.loss's declared [0, 1]


def test_the_ideal_page_writes_no_conditions(values):
    d = S.scenario_dict(values)
    assert not {"comm", "wind", "faults"} & set(d)
    assert "reslot" not in d["formation"] and "speed_source" not in d["controller"]
    assert "lambda2_every" not in d["integrator"]
    assert d == S.scenario_dict(S.knob_defaults(d))


def test_faults_text_round_trips():
    text = " 3 @ 40 drop;1@20.5   stuck , 2@7 silent;;"
    faults = S.parse_faults(text)
    assert faults == [{"uav": 3, "t": 40.0, "kind": "drop"}, {"uav": 1, "t": 20.5, "kind": "stuck"},
                      {"uav": 2, "t": 7.0, "kind": "silent"}]
    assert S.parse_faults(S.format_faults(faults)) == faults
    assert S.parse_faults("4@1") == [{"uav": 4, "t": 1.0, "kind": "drop"}]
    assert S.parse_faults("") == S.parse_faults(None) == []
    for bad in ("3@", "@4 drop", "x@y", "3@4 drop extra", True, 3):
        with pytest.raises(ValueError, match="faults = "):
            S.parse_faults(bad)


# ----------------------------------------------------------------------- runs and exports
#: each condition through its knobs, and the same through the API (the oracle)
CONDITIONS = {
    "messages": (dict(comm_period=0.1, latency=0.2, jitter=0.05, loss=0.2, hold="extrapolate",
                      comm_seed=3),
                 {"comm.period": 0.1, "comm.latency": 0.2, "comm.jitter": 0.05, "comm.loss": 0.2,
                  "comm.hold": "extrapolate", "comm.seed": 3}),
    "wind and gusts": (dict(wind_x=3.0, wind_y=-2.0, gust_std=1.0, gust_tau=1.5, wind_seed=4),
                       {"wind.velocity": (3.0, -2.0), "wind.gust_std": 1.0,
                        "wind.gust_tau": 1.5, "wind.seed": 4}),
    "faults": (dict(faults="3@20 drop; 1@10 stuck; 2@30 silent", reslot="redistribute"), None),
    "observer in the loop": (dict(observer="linear", speed_source="observer"), None),
}


@pytest.mark.parametrize("case", list(CONDITIONS))
def test_conditions_change_the_run_as_the_api_and_the_export_reproduces_it(
        case, values, runner, tmp_path):
    knobs, api = CONDITIONS[case]
    ideal = compute(values, False, S.PAPER_BASE, runner)
    page = compute(dict(values, **knobs), False, S.PAPER_BASE, runner)
    assert not page.errors, page.errors
    shown = _metrics(page)
    assert shown != _metrics(ideal)
    if api is not None:  # the API's own run of the same conditions
        ref = simulate(paper_scenario("A", -0.1).replace(**api), t_end=60.0, **TOL).metrics()
        assert all(_same(v, ref[k]) for k, v in shown.items()), (shown, ref)
    # the exported file, run by encircle run, gives the page's numbers to the last bit
    text = scenario_toml(page.tables[0])
    assert tomllib.loads(text) == page.tables[0]
    f = tmp_path / "explore-A.toml"
    f.write_text(text)
    assert main(["run", str(f), "--out", str(tmp_path / "run"), "--no-plots", "--quiet"]) == 0
    ran = json.loads((tmp_path / "run" / "metrics.json").read_text())["metrics"]
    assert all(_same(shown[k], ran[k]) for k in shown), (shown, ran)


def test_faults_reach_the_runs_events(values, runner):
    page = compute(dict(values, faults="3@20 drop; 1@10 stuck"), False, S.PAPER_BASE, runner)
    res = page.results[0]
    assert res.params["faults"] == [{"uav": 1, "t": 10.0, "kind": "stuck"},
                                    {"uav": 3, "t": 20.0, "kind": "drop"}]
    assert np.all(np.isnan(res.formation_error[res.t >= 20.5, 2]))  # dropped: no error


def test_a_files_conditions_start_the_knobs_there(tmp_path, runner):
    f = tmp_path / "cond.toml"
    f.write_text((Path(__file__).resolve().parents[1] / "examples" / "paper-A.toml").read_text()
                 + """
[comm]
period = 0.2
latency = 0.4
loss = 0.1

[wind]
velocity = [2, 1]

[[faults]]
uav = 2
t = 30.0
kind = "silent"
""")
    app = make_app(f, runner=runner)
    vals = app.encircle["values"]
    assert (vals["comm_period"], vals["latency"], vals["loss"], vals["jitter"]) == (0.2, 0.4, 0.1, 0.0)
    assert (vals["wind_x"], vals["wind_y"], vals["faults"]) == (2, 1, "2@30 silent")
    page = compute(vals, False, app.encircle["base"], runner)
    assert not page.errors, page.errors
    ref = simulate_file(load_scenario(f)).metrics()
    assert all(_same(v, ref[k]) for k, v in _metrics(page).items())


# ----------------------------------------------------------------------- messages
#: (knob values, the knob that shows the message, the same as encircle validate --set)
MESSAGES = [
    (dict(latency=0.1), "latency", "comm.latency=0.1"),
    (dict(speed_source="observer"), "speed_source", 'controller.speed_source="observer"'),
    (dict(wind_y="abc"), "wind_y", 'wind.velocity=[0.0, "abc"]'),
    (dict(wind_x=1e5), "wind_x", "wind.velocity=[100000.0, 0.0]"),
    (dict(faults="9@5 drop"), "faults", 'faults=[{uav = 9, t = 5.0, kind = "drop"}]'),
    (dict(faults="1@5 boom"), "faults", 'faults=[{uav = 1, t = 5.0, kind = "boom"}]'),
    (dict(comm_period=1e-7), "comm_period", ("comm.period=1e-7", "t_end=60")),
]


@pytest.mark.parametrize("knobs,knob,override", MESSAGES)
def test_a_bad_condition_gets_the_clis_message_beside_its_field(knobs, knob, override, values,
                                                                runner, capsys):
    n = runner.simulations
    page = compute(dict(values, **knobs), False, S.PAPER_BASE, runner)
    assert set(page.errors) == {knob} and runner.simulations == n
    f = Path(__file__).resolve().parents[1] / "examples" / "paper-A.toml"
    sets = [x for o in ((override,) if isinstance(override, str) else override) for x in ("--set", o)]
    assert main(["validate", str(f), *sets]) == 2
    line = capsys.readouterr().err.strip().splitlines()[0]
    assert line == f"{f}: {page.errors[knob]}"


def test_the_safety_knobs_reach_the_scenario_and_an_ideal_table_holds_none(values):
    """The explorer's safety section: the filter and the distance it keeps are written to the
    scenario table as the file keys ``safety.filter`` and ``uav.safety_radius``; left at the
    defaults, the table has no ``[safety]`` section (the paper's run, unchanged)."""
    assert "safety" not in S.scenario_dict(values, S.PAPER_BASE)
    d = S.scenario_dict(dict(values, safety_filter="cbf", safety_radius=20.0), S.PAPER_BASE)
    assert d["safety"] == {"filter": "cbf"} and d["uav"]["safety_radius"] == 20.0
    back = S.knob_defaults(d)
    assert (back["safety_filter"], back["safety_radius"]) == ("cbf", 20.0)
