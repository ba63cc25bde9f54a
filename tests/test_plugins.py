"""Control laws from outside the package: a law in the user's own module, named
``"module:Class"`` in scenario, sweep and tune files, runs in the compiled engine, and a saved
result of it loads with its scenario.

The outside law here is the built-in bounded consensus written again in a temporary module
(same pair term, other name and class), so every run of it must equal the built-in law's run
bit for bit: that shows the engine ran the user's compiled term, not a stand-in.
"""

from __future__ import annotations

import textwrap
import uuid

import numpy as np
import pytest

import encircle
from encircle import BoundedConsensus
from encircle.model.registry import law_class, law_name

LAW_SOURCE = '''
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numba import njit

from encircle import ControlLaw
from encircle.model.parameters import param


@njit(cache=False, inline="always")
def _pair(dpx, dpy, dvx, dvy, lp):
    return (lp[0] * np.tanh(dpx * lp[1]) + lp[2] * np.tanh(dvx * lp[3]),
            lp[0] * np.tanh(dpy * lp[1]) + lp[2] * np.tanh(dvy * lp[3]))


@dataclass(frozen=True)
class Saturated(ControlLaw):
    law: ClassVar[str] = "saturated"
    pair: ClassVar[object] = _pair

    k1: float = param(1.0, gt=0, doc="position gain")
    k2: float = param(1.6, gt=0, doc="velocity gain")
    s_p: float = param(20.0, unit="m", gt=0, doc="position scale")
    s_v: float = param(5.0, unit="m/s", gt=0, doc="velocity scale")

    def pack(self):
        return np.array([self.k1 * self.s_p, 1.0 / self.s_p, self.k2 * self.s_v, 1.0 / self.s_v])
'''


@pytest.fixture()
def mylaws(tmp_path, monkeypatch):
    """A fresh module holding the law ``Saturated``, importable here and in subprocesses."""
    name = f"mylaws_{uuid.uuid4().hex[:8]}"
    (tmp_path / f"{name}.py").write_text(textwrap.dedent(LAW_SOURCE))
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("PYTHONPATH", str(tmp_path))
    return name


def _scenario_file(tmp_path, law: str, k1: float = 1.0) -> str:
    p = tmp_path / "scenario.toml"
    p.write_text(textwrap.dedent(f"""
        name = "plug-in"
        t_end = 20.0
        initial = [[18.2249, 71.4778, 8.0, 0.0], [-11.6509, 97.6854, 8.5, 0.7854],
                   [-1.4301, 133.4849, 9.0, 1.5708], [3.8123, 103.1, 9.5, 2.3562]]
        [formation]
        delta = 100.0
        [controller]
        law = "{law}"
        k1 = {k1}
        s_p = 30.0
        [integrator]
        method = "adaptive"
        rtol = 1e-6
        atol = 1e-6
        t_sample = 0.5
    """))
    return str(p)


def test_the_law_resolves_by_module_and_class(mylaws):
    cls = law_class(f"{mylaws}:Saturated")
    assert cls.__name__ == "Saturated" and issubclass(cls, encircle.ControlLaw)
    assert law_name(cls(k1=2.0)) == f"{mylaws}:Saturated"
    assert law_name(BoundedConsensus()) == "bounded"


def test_a_scenario_file_runs_the_outside_law_in_the_engine(tmp_path, mylaws):
    s_out = encircle.load_scenario(_scenario_file(tmp_path, f"{mylaws}:Saturated", 1.3))
    s_in = encircle.load_scenario(_scenario_file(tmp_path, "bounded", 1.3))
    assert type(s_out.scenario.controller).__module__ == mylaws
    r_out = encircle.simulate(s_out.scenario, **s_out.simulate_kwargs())
    r_in = encircle.simulate(s_in.scenario, **s_in.simulate_kwargs())
    np.testing.assert_array_equal(r_out.positions, r_in.positions)
    assert np.abs(r_out.positions[-1] - r_out.positions[0]).max() > 1.0  # it moved


def test_a_saved_result_loads_with_its_outside_law(tmp_path, mylaws, monkeypatch):
    spec = encircle.load_scenario(_scenario_file(tmp_path, f"{mylaws}:Saturated"))
    r = encircle.simulate(spec.scenario, t_end=10.0, t_sample=0.5)
    path = tmp_path / "run.nc"
    r.save(path)
    back = encircle.Result.load(path)
    assert back.scenario is not None
    assert type(back.scenario.controller).__name__ == "Saturated"
    assert back.params["law"] == f"{mylaws}:Saturated"
    again = encircle.simulate(back.scenario, t_end=10.0, t_sample=0.5)
    np.testing.assert_array_equal(again.positions, r.positions)


def test_a_missing_module_is_named(tmp_path):
    with pytest.raises(ValueError, match="nomodule_zz9"):
        encircle.load_scenario(_scenario_file(tmp_path, "nomodule_zz9:Law"))
    with pytest.raises(ValueError, match="controller.law"):
        law_class("nomodule_zz9:Law")
    with pytest.raises(ValueError, match="ControlLaw"):
        law_class("numpy:ndarray")   # importable, but not a law


def test_a_result_whose_law_module_is_gone_says_so(tmp_path, mylaws, monkeypatch):
    import sys

    from encircle.model.laws import registry

    spec = encircle.load_scenario(_scenario_file(tmp_path, f"{mylaws}:Saturated"))
    path = tmp_path / "run.nc"
    encircle.simulate(spec.scenario, t_end=5.0, t_sample=0.5).save(path)
    (tmp_path / f"{mylaws}.py").unlink()
    monkeypatch.delitem(sys.modules, mylaws)
    monkeypatch.setattr(registry, "_EXTERNAL", {})
    with pytest.warns(UserWarning, match=mylaws):
        back = encircle.Result.load(path)
    assert back.scenario is None and back.params["law"] == f"{mylaws}:Saturated"


def test_a_sweep_file_sweeps_the_outside_law(tmp_path, mylaws):
    base = _scenario_file(tmp_path, f"{mylaws}:Saturated")
    sweep = tmp_path / "sweep.toml"
    sweep.write_text(textwrap.dedent(f"""
        [sweep]
        name = "plug-in-sweep"
        base = "{base}"
        [grid]
        "controller.k1" = [0.5, 2.0]
        "controller.law" = ["{mylaws}:Saturated", "bounded"]
    """))
    table = encircle.run_sweep(encircle.load_sweep(str(sweep)), tmp_path / "store",
                               workers=1, progress=False)
    assert len(table) == 4
    for k1 in (0.5, 2.0):
        rows = table[table["controller.k1"] == k1]
        assert set(rows["controller.law"]) == {f"{mylaws}:Saturated", "bounded"}
        # the outside law is the bounded law again: the same numbers
        assert rows["final_error"].nunique() == 1, rows


def test_a_tune_file_tunes_the_outside_law(tmp_path, mylaws):
    base = _scenario_file(tmp_path, f"{mylaws}:Saturated")
    tune = tmp_path / "tune.toml"
    tune.write_text(textwrap.dedent(f"""
        [base]
        file = "{base}"
        [base.random]
        count = 3
        seed = 0
        x = [-100.0, 100.0]
        y = [0.0, 150.0]
        v = [5.0, 10.0]
        [space]
        "controller.k1" = [0.2, 3.0]
        "controller.s_p" = [5.0, 60.0]
        [[objectives]]
        metric = "final_error"
        statistic = "max"
        [tune]
        trials = 4
        seed = 0
    """))
    pareto = encircle.tune(str(tune), tmp_path / "tune-out", workers=1, progress=False)
    assert len(pareto) >= 1
    assert (tmp_path / "tune-out" / "pareto.csv").exists()
    best = tmp_path / "tune-out" / "best" / "1.toml"    # the best point as a scenario file
    assert f'law = "{mylaws}:Saturated"' in best.read_text()
    assert encircle.load_scenario(best).scenario.controller.law == "saturated"
