"""Changes on top of a file, the same wherever they are made (issue 29): ``--set``, a sweep's
``[scenario]`` on its base, a tune's ``[base.scenario]``, a study's axis values, a grid's
values. A table that switches its kind (``controller.law``, ``integrator.method``,
``formation.kind``) drops the keys the new kind does not take; any key can be taken back
(``--unset``, ``unset = [...]``), so a table can be replaced whole; a quoted dotted key is
a path everywhere; and every keyword of :func:`encircle.simulate` that shapes a run is a
key of the files."""

import inspect

import pytest

from encircle.cli import main
from encircle.io.checking import ConfigError
from encircle.io.scenario_file import SCENARIO_KEYS, load_scenario
from encircle.io.sections import INTEGRATOR_KEYS
from encircle.run.simulation import simulate, simulate_many
from encircle.studies.robustness import load_study
from encircle.studies.sweep import load_sweep
from encircle.studies.tune import load_tune
from encircle.run.simulation import simulate_file

ROWS = ("initial = [[18.2249, 71.4778, 8.0, 0.0], [-11.6509, 97.6854, 8.5, 0.7854], "
        "[-1.4301, 133.4849, 9.0, 1.5708], [3.8123, 103.1, 9.5, 2.3562]]")
BASE = f"""t_end = 5.0
{ROWS}

[formation]
delta = 80.0

[controller]
tau = -0.1
k1 = 1.2

[integrator]
rtol = 1e-6
atol = 1e-6
t_sample = 0.2
"""

#: each kind switch -> (the change as a TOML table, the check of the scenario it gives)
SWITCHES = {
    "law": ('controller = {law = "bounded"}',
            lambda s: type(s.scenario.controller).__name__ == "BoundedConsensus"
            and s.scenario.controller.k1 == 1.2),
    "method": ('integrator = {method = "rk4", dt = 0.02}',
               lambda s: s.method == "rk4" and s.dt == 0.02 and s.rtol is None
               and s.t_sample == 0.2),
    "formation": ('formation = {kind = "lattice", spacing = 50.0}',
                  lambda s: abs(s.scenario.formation.delta - 50.0) < 1e-9),
}


@pytest.fixture
def base(tmp_path):
    f = tmp_path / "base.toml"
    f.write_text(BASE)
    return f


def as_set(change):
    """``controller = {law = "bounded"}`` as ``--set`` strings, key by key."""
    import tomllib

    (sec, table), = tomllib.loads(change).items()
    from encircle.io.tomlio import value

    return [f"{sec}.{k}={value(v)}" for k, v in table.items()]


@pytest.mark.parametrize("switch", list(SWITCHES))
def test_a_kind_switch_drops_the_keys_the_new_kind_does_not_take_everywhere(
        switch, base, tmp_path):
    change, ok = SWITCHES[switch]
    # --set on a scenario file: key by key, or the table at once
    assert ok(load_scenario(base, as_set(change)))
    assert ok(load_scenario(base, [change.replace(" = ", "=", 1)]))
    # a sweep's [scenario] on its base, and --set scenario.X on the sweep
    sw = tmp_path / "sw.toml"
    sw.write_text(f'[sweep]\nbase = "base.toml"\n\n[scenario]\n{change}\n')
    assert ok(load_sweep(sw).run_spec(0))
    sw2 = tmp_path / "sw2.toml"
    sw2.write_text('[sweep]\nbase = "base.toml"\n')
    assert ok(load_sweep(sw2, [f"scenario.{s}" for s in as_set(change)]).run_spec(0))
    # a tune's [base.scenario] on its file
    tu = tmp_path / "tune.toml"
    tu.write_text(f'[base]\nfile = "base.toml"\n\n[base.scenario]\n{change}\n\n[space]\n'
                  '"uav.v_max" = [20.0, 25.0]\n\n[[objectives]]\nmetric = "final_error"\n'
                  'statistic = "mean"\n')
    assert ok(load_tune(tu).base.run_spec(0))


def test_a_grid_an_axis_and_a_space_switch_kinds_too(base, tmp_path):
    sw = tmp_path / "sw.toml"
    sw.write_text('[sweep]\nbase = "base.toml"\n\n[grid]\n"controller.law" = ["fractional", "bounded"]\n'
                  '"integrator.method" = ["adaptive", "rk4"]\n')
    s = load_sweep(sw)
    assert [(type(s.run_spec(r).scenario.controller).__name__, s.run_spec(r).method)
            for r in range(4)] == [("FractionalPower", "adaptive"), ("FractionalPower", "rk4"),
                                   ("BoundedConsensus", "adaptive"), ("BoundedConsensus", "rk4")]
    assert s.run_spec(1).rtol is None and s.run_spec(0).rtol == 1e-6
    st = tmp_path / "study.toml"
    st.write_text('[study]\nbase = "base.toml"\ntaus = [-0.1, 0.1]\n\n[axes]\n'
                  '"integrator.method" = ["adaptive", "rk4"]\n')
    study = load_study(st)
    assert study.axes["integrator.method"][1][1].run_spec(0).method == "rk4"
    tu = tmp_path / "tune.toml"
    tu.write_text('[base]\nfile = "base.toml"\n\n[space]\n"controller.law" = ["fractional", "bounded"]\n'
                  '\n[[objectives]]\nmetric = "final_error"\nstatistic = "mean"\n')
    p = load_tune(tu)
    assert "tau" not in p.scenario_dict({"controller.law": "bounded"})["controller"]


def test_unset_takes_keys_back_on_the_command_line_and_in_files(base, tmp_path, capsys):
    # a scenario file: --unset, then --set (a whole table replaced)
    s = load_scenario(base, ["integrator.method=\"rk4\""], ["integrator"])
    assert s.method == "rk4" and s.t_sample is None
    assert load_scenario(base, unset=["controller.tau"]).scenario.controller.tau == 0.0
    with pytest.raises(ConfigError, match=r"--unset graph.R: .* has no key graph.R"):
        load_scenario(base, unset=["graph.R"])
    # a sweep file: [scenario] unset, and --unset scenario.KEY reaching the base
    sw = tmp_path / "sw.toml"
    sw.write_text('[sweep]\nbase = "base.toml"\n\n[scenario]\nunset = ["integrator", "controller.tau"]\n'
                  'integrator = {method = "rk4"}\n')
    spec = load_sweep(sw).run_spec(0)
    assert spec.method == "rk4" and spec.t_sample is None and spec.dt is None
    assert spec.scenario.controller.tau == 0.0 and spec.scenario.controller.k1 == 1.2
    sw2 = tmp_path / "sw2.toml"
    sw2.write_text('[sweep]\nbase = "base.toml"\n\n[scenario]\ncontroller.k1 = 2.0\n')
    spec = load_sweep(sw2, unset=["scenario.controller"]).run_spec(0)
    assert spec.scenario.controller.k1 == 1.0 and spec.scenario.controller.tau == 0.0
    with pytest.raises(ConfigError, match=r"scenario.unset\[0\] = 'controler.tau' is not a "
                                          "scenario key path"):
        load_sweep(sw, ['scenario.unset=["controler.tau"]'])
    # a tune file: [base.scenario] unset, and --unset base.scenario.KEY
    tu = tmp_path / "tune.toml"
    tu.write_text('[base]\nfile = "base.toml"\n\n[base.scenario]\nunset = ["integrator.rtol"]\n\n'
                  '[space]\n"uav.v_max" = [20.0, 25.0]\n\n[[objectives]]\nmetric = "final_error"\n'
                  'statistic = "mean"\n')
    p = load_tune(tu, unset=["base.scenario.integrator.atol"])
    assert p.base.run_spec(0).rtol is None and p.base.run_spec(0).atol is None
    # the command line: one line, exit 2, for a key that is not there
    assert main(["validate", str(base), "--unset", "comm.loss"]) == 2
    assert capsys.readouterr().err.strip() == f"{base}: --unset comm.loss: {base} has no key comm.loss"
    assert main(["validate", str(base), "--unset", "integrator", "--set",
                 'integrator={method="rk4", dt=0.02}']) == 0
    assert "rk4 integrator" in capsys.readouterr().out


def test_a_sweep_over_a_tune_base_composes_both_unsets(base, tmp_path):
    sw = tmp_path / "sw.toml"
    sw.write_text('[sweep]\nbase = "base.toml"\n\n[scenario]\nunset = ["controller.tau"]\n'
                  'integrator.rtol = 1e-5\n\n[random]\ncount = 2\nn = 4\n')
    tu = tmp_path / "tune.toml"
    tu.write_text('[base]\nfile = "sw.toml"\n\n[base.scenario]\nunset = ["integrator.rtol"]\n\n'
                  '[space]\n"uav.v_max" = [20.0, 25.0]\n\n[[objectives]]\nmetric = "final_error"\n'
                  'statistic = "mean"\n')
    spec = load_tune(tu).base.run_spec(1)
    # the sweep's unset (tau) and the tune's (rtol: the sweep's own value and the base's)
    assert spec.scenario.controller.tau == 0.0 and spec.rtol is None and spec.atol == 1e-6


@pytest.mark.parametrize("where", ["sweep", "tune", "study"])
def test_a_quoted_dotted_key_in_scenario_is_a_path(where, base, tmp_path):
    texts = {
        "sweep": '[sweep]\nbase = "base.toml"\n\n[scenario]\n{}\n',
        "tune": '[base]\nfile = "base.toml"\n\n[base.scenario]\n{}\n\n[space]\n'
                '"uav.v_max" = [20.0, 25.0]\n\n[[objectives]]\nmetric = "final_error"\n'
                'statistic = "mean"\n',
        "study": '[study]\nbase = "base.toml"\ntaus = [-0.1, 0.1]\n\n[scenario]\n{}\n\n[axes]\n'
                 '"noise.position_std" = [0.0, 0.5]\n'}
    load = {"sweep": lambda f: load_sweep(f).run_spec(0),
            "tune": lambda f: load_tune(f).base.run_spec(0),
            "study": lambda f: load_study(f).axes["noise.position_std"][0][1].run_spec(0)}[where]
    f = tmp_path / f"{where}.toml"
    for change in ('"target.speed" = 15.0', "target.speed = 15.0",
                   '"target.speed" = 15.0\n"controller.k2" = 1.1'):
        f.write_text(texts[where].format(change))
        spec = load(f)
        assert spec.scenario.target.speed == 15.0 and spec.scenario.controller.k1 == 1.2
    f.write_text(texts[where].format('"target.speed" = 15.0\ntarget.speed = 16.0'))
    with pytest.raises(ConfigError, match="target.speed"):
        load(f)


def test_every_keyword_of_simulate_that_shapes_a_run_is_a_file_key(base):
    # parallel spreads a run over the cores and progress watches it; neither changes anything
    # in it: not a file's business
    for fn in (simulate, simulate_many):
        kw = set(inspect.signature(fn).parameters) - {"scenario", "scenarios", "parallel",
                                                      "progress"}
        file_keys = {"t_end", "observer"} | {"method", *INTEGRATOR_KEYS}
        assert kw <= file_keys, kw - file_keys
        assert {"t_end", "observer"} <= set(SCENARIO_KEYS)
    spec = load_scenario(base, ["integrator.lambda2_every=5", 'integrator.path="sparse"'])
    kw = spec.simulate_kwargs()
    assert kw["lambda2_every"] == 5 and kw["path"] == "sparse"
    assert set(kw) | {"parallel", "progress", "dt", "rtol", "atol", "observer"} >= \
        set(inspect.signature(simulate).parameters) - {"scenario"}
    assert spec.group_key() != load_scenario(base).group_key()
    for bad, msg in [("integrator.path=\"fast\"", "integrator.path = 'fast' is out of range: "
                                                   "must be one of 'auto', 'dense', 'sparse'"),
                     ("integrator.lambda2_every=0", "integrator.lambda2_every = 0 is out of "
                                                    "range: must be an integer >= 1")]:
        with pytest.raises(ConfigError, match=msg):
            load_scenario(base, [bad])
    # and they reach the engine: the sparse path computes lambda_2 at every 5th sample only
    # and holds it in between
    every = {k: simulate_file(load_scenario(base, ["t_end=1.0", 'integrator.path="sparse"',
                                                   f"integrator.lambda2_every={k}"]),
                              parallel=False)
             for k in (1, 5)}
    held, full = every[5].lambda2, every[1].lambda2
    assert held.shape == (6,) and (held[:5] == held[0]).all() and held[5] == full[5]
    assert not (full[:5] == full[0]).all()


def test_every_option_of_a_formation_is_a_file_key(tmp_path):
    """``Formation.rings(stagger=...)`` was reachable from Python only."""
    import numpy as np

    from encircle.model.formation import Formation
    from encircle.io.sections import FORMATION_KEYS

    for kind, fn in (("rings", Formation.rings), ("lattice", Formation.lattice)):
        assert set(inspect.signature(fn).parameters) - {"n"} <= set(FORMATION_KEYS[kind])
    f = tmp_path / "rings.toml"
    f.write_text('[initial]\nn = 20\nrelative_to = "slots"\n\n[formation]\nkind = "rings"\n'
                 "spacing = 50.0\nstagger = false\n")
    got = load_scenario(f).scenario.formation.offsets
    np.testing.assert_array_equal(got, Formation.rings(20, 50.0, stagger=False).offsets)
    assert not np.array_equal(got, Formation.rings(20, 50.0).offsets)
    f.write_text(f.read_text().replace("stagger = false", "stagger = 1"))
    with pytest.raises(ConfigError, match="formation.stagger = 1 has the wrong type: must be true or false"):
        load_scenario(f)
