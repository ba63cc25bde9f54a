"""``[random_faults]`` (issue 28 item 4): a fraction of the UAVs failing at random times,
drawn reproducibly, nested as the fraction grows, never on a UAV listed in ``[[faults]]``,
validated naming the key, and sweepable."""

import numpy as np
import pytest

from encircle.cli import main
from encircle.errors import ValidationError
from encircle.io.checking import ConfigError
from encircle.io.scenario_file import scenario_from_dict
from encircle.model.faults import random_faults
from encircle.studies.sweep import load_sweep

BASE = {"t_end": 40.0, "initial": {"n": 64, "seed": 0, "x": [-30.0, 30.0], "y": [-30.0, 30.0],
                                   "relative_to": "slots"},
        "formation": {"kind": "lattice", "spacing": 120.0}}


def test_draws_are_reproducible_nested_and_within_the_window():
    a = random_faults(200, 0.05, (10.0, 60.0), seed=4)
    assert a == random_faults(200, 0.05, (10.0, 60.0), seed=4)
    assert len(a) == 10 and len({f.uav for f in a}) == 10
    assert all(10.0 <= f.t <= 60.0 and 1 <= f.uav <= 200 and f.kind == "drop" for f in a)
    b = random_faults(200, 0.2, (10.0, 60.0), seed=4)
    assert set(a) <= set(b)  # the same UAVs fail at the same times, and more
    assert random_faults(200, 0.05, (10.0, 60.0), seed=5) != a
    assert random_faults(200, 0.0, (10.0, 60.0)) == ()
    assert len(random_faults(7, 1.0, (0.0, 1.0), kind="silent")) == 7


def test_listed_uavs_are_never_drawn():
    drawn = random_faults(10, 1.0, (0.0, 5.0), exclude=[3, 7])
    assert {f.uav for f in drawn} == set(range(1, 11)) - {3, 7}


@pytest.mark.parametrize("bad,key", [({"fraction": 1.5, "t": [0.0, 1.0]}, "random_faults.fraction"),
                                     ({"fraction": 0.1}, "random_faults.t"),
                                     ({"fraction": 0.1, "t": [5.0, 1.0]}, "random_faults.t"),
                                     ({"fraction": 0.1, "t": [1.0]}, "random_faults.t"),
                                     ({"fraction": 0.1, "t": [0.0, 1.0], "kind": "x"},
                                      "random_faults.kind"),
                                     ({"fraction": 0.1, "t": [0.0, 1.0], "seed": 1.0},
                                      "random_faults.seed"),
                                     ({"fraction": 0.1, "t": [0.0, 1.0], "when": 1},
                                      "random_faults.when")])
def test_bad_tables_name_the_key(bad, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        scenario_from_dict(dict(BASE, random_faults=bad))


@pytest.mark.parametrize("args,key", [((1.5, (0.0, 1.0)), "random_faults.fraction"),
                                      ((0.1, (2.0, 1.0)), "random_faults.t"),
                                      ((0.1, (0.0,)), "random_faults.t"),
                                      ((0.1, (0.0, 1.0), "x"), "random_faults.kind")])
def test_bad_arguments_name_the_key_in_python(args, key):
    with pytest.raises(ValidationError, match=key.replace(".", r"\.")):
        random_faults(64, *args)


def test_in_a_file_beside_listed_faults_and_past_the_horizon():
    spec = scenario_from_dict(dict(BASE, faults=[{"uav": 5, "t": 2.0}],
                                   random_faults={"fraction": 0.25, "t": [5.0, 30.0],
                                                  "seed": 2}))
    fs = spec.scenario.faults.faults
    assert len(fs) == 1 + 16 and sum(f.uav == 5 for f in fs) == 1
    with pytest.raises(ConfigError, match=r"random_faults\.t = \[5\.0, 30\.0\].*t_end = 10 s"):
        scenario_from_dict(dict(BASE, t_end=10.0, random_faults={"fraction": 0.5,
                                                                 "t": [5.0, 30.0]}))


def test_a_sweep_over_the_fraction(tmp_path):
    base = tmp_path / "base.toml"
    from encircle.io.tomlio import to_toml
    base.write_text(to_toml(BASE))
    f = tmp_path / "sweep.toml"
    f.write_text(to_toml({"sweep": {"base": "base.toml"},
                          "scenario": {"random_faults": {"t": [5.0, 30.0]}},
                          "grid": {"random_faults.fraction": [0.0, 0.1, 0.3]}}))
    sw = load_sweep(f)
    counts = sorted(len(sw.run_spec(k).scenario.faults.faults) for k in range(sw.n_runs))
    assert counts == [0, 6, 19]
    assert main(["validate", str(f)]) == 0
