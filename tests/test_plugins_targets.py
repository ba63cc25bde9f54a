"""Target motions from outside the package: ``[target] kind = "module:Class"`` in a scenario
file names a :class:`~encircle.model.targets.TargetMotion` subclass of a user's module (its
keyword arguments are the table's other keys), and a saved result of it loads back, its
scenario rebuilt, wherever that module is importable."""

import sys
import textwrap
import warnings

import numpy as np
import pytest

import encircle
from encircle.io.checking import ConfigError
from encircle.io.scenario_file import load_scenario
from encircle.io.scenario_table import scenario_to_table
from encircle.run.result import Result
from encircle.studies.sweep import load_sweep, run_sweep
from encircle.run.simulation import simulate_file

MODULE = "encircle_user_motions"

SOURCE = textwrap.dedent('''
    from dataclasses import dataclass

    import numpy as np

    from encircle.errors import check_real
    from encircle.model.targets import TargetMotion


    @dataclass(frozen=True)
    class Spiral(TargetMotion):
        """Outward spiral: radius r0 + growth * t (m), angular rate w (rad/s)."""

        r0: float = 100.0
        growth: float = 2.0
        w: float = 0.05
        center: tuple = (0.0, 0.0)

        def __post_init__(self):
            check_real("target.r0", self.r0, gt=0)
            check_real("target.growth", self.growth, ge=0)
            check_real("target.w", self.w)

        def sample(self, t):
            t = np.asarray(t, dtype=float)
            r, dr = self.r0 + self.growth * t, self.growth
            c, s = np.cos(self.w * t), np.sin(self.w * t)
            p = np.stack([r * c, r * s], -1) + np.asarray(self.center, float)
            v = np.stack([dr * c - r * self.w * s, dr * s + r * self.w * c], -1)
            a = np.stack([-2 * dr * self.w * s - r * self.w**2 * c,
                          2 * dr * self.w * c - r * self.w**2 * s], -1)
            return p, v, a


    class NotAMotion:
        pass
''')

ROWS = "initial = [[18.2, 71.5, 8.0, 0.0], [-11.7, 97.7, 8.5, 0.8], [-1.4, 133.5, 9.0, 1.6]]\n"
SCENARIO = ROWS + f"""t_end = 5.0
[target]
kind = "{MODULE}:Spiral"
r0 = 120.0
w = 0.04
center = [10.0, -5.0]
[integrator]
rtol = 1e-6
atol = 1e-6
"""


@pytest.fixture
def user_module(tmp_path, monkeypatch):
    """The user's module, importable from a folder on sys.path (forgotten afterwards)."""
    folder = tmp_path / "user"
    folder.mkdir()
    (folder / f"{MODULE}.py").write_text(SOURCE)
    monkeypatch.syspath_prepend(str(folder))
    sys.modules.pop(MODULE, None)
    yield folder
    sys.modules.pop(MODULE, None)


def write(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_a_scenario_file_names_a_motion_of_a_users_module(tmp_path, user_module):
    spec = load_scenario(write(tmp_path, SCENARIO))
    tgt = spec.scenario.target
    mod = sys.modules[MODULE]
    assert type(tgt) is mod.Spiral
    assert (tgt.r0, tgt.growth, tgt.w, tuple(tgt.center)) == (120.0, 2.0, 0.04, (10.0, -5.0))
    # the file's run is the API's run, bit for bit
    api = spec.scenario.replace(target=mod.Spiral(r0=120.0, w=0.04, center=(10.0, -5.0)))
    a = simulate_file(spec)
    b = encircle.simulate(api, t_end=5.0, rtol=1e-6, atol=1e-6)
    np.testing.assert_array_equal(a.positions, b.positions)
    p, _, _ = api.target.sample(a.t)  # the last agent is the target, on the spiral
    np.testing.assert_allclose(a.positions[:, -1, :], p, rtol=0, atol=1e-6)


def test_saved_result_loads_with_its_scenario_rebuilt(tmp_path, user_module):
    spec = load_scenario(write(tmp_path, SCENARIO))
    res = simulate_file(spec)
    table = scenario_to_table(spec.scenario)
    assert table["target"] == {"kind": f"{MODULE}:Spiral", "r0": 120.0, "growth": 2.0,
                               "w": 0.04, "center": [10.0, -5.0]}
    path = tmp_path / "run.nc"
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the scenario is saved, not dropped with a warning
        res.save(path)
    back = Result.load(path)
    assert back.scenario is not None
    tgt = back.scenario.target
    assert type(tgt).__name__ == "Spiral" and type(tgt).__module__ == MODULE
    assert (tgt.r0, tgt.growth, tgt.w) == (120.0, 2.0, 0.04)
    np.testing.assert_array_equal(back.positions, res.positions)
    again = encircle.simulate(back.scenario, t_end=5.0, rtol=1e-6, atol=1e-6)
    np.testing.assert_array_equal(again.positions, res.positions)


def test_saved_result_without_the_module_loads_without_its_scenario(tmp_path, user_module,
                                                                     monkeypatch):
    res = simulate_file(load_scenario(write(tmp_path, SCENARIO)))
    path = tmp_path / "run.nc"
    res.save(path)
    monkeypatch.setattr(sys, "path", [p for p in sys.path if p != str(user_module)])
    sys.modules.pop(MODULE, None)
    with pytest.warns(UserWarning, match=MODULE):
        back = Result.load(path)
    assert back.scenario is None
    np.testing.assert_array_equal(back.positions, res.positions)


def test_a_missing_module_is_an_error_naming_target_kind_and_the_module(tmp_path):
    f = write(tmp_path, ROWS + '[target]\nkind = "no_such_motions_module:Spiral"\nr0 = 1.0\n')
    with pytest.raises(ConfigError) as e:
        load_scenario(f)
    msg = str(e.value)
    assert msg == (f"{f}: target.kind = 'no_such_motions_module:Spiral' is out of range: must "
                   "be a target motion in an importable module (module 'no_such_motions_module' "
                   "is not importable: is it installed, or on PYTHONPATH?)")
    assert e.value.key == "target.kind"


@pytest.mark.parametrize("table,message", [
    (f'kind = "{MODULE}:Spirale"', f"target.kind = '{MODULE}:Spirale' is out of range: must be a "
     f"subclass of encircle.model.targets.TargetMotion ('Spirale' in module '{MODULE}' is "
     "not found)"),
    (f'kind = "{MODULE}:NotAMotion"', f"target.kind = '{MODULE}:NotAMotion' is out of range: "
     "must be a subclass of encircle.model.targets.TargetMotion ('NotAMotion' in module "
     f"'{MODULE}' is a type)"),
    (f'kind = "{MODULE}:Spiral"\nradius = 3.0', "unknown key target.radius: allowed here: "
     "center, growth, kind, r0, w"),
    (f'kind = "{MODULE}:Spiral"\nr0 = -1.0', "target.r0 = -1.0 is out of range: must be a "
     "finite number > 0"),
])
def test_a_bad_motion_is_a_one_line_error(tmp_path, user_module, table, message):
    f = write(tmp_path, ROWS + "[target]\n" + table + "\n")
    with pytest.raises(ConfigError) as e:
        load_scenario(f)
    assert str(e.value) == f"{f}: {message}"


def test_a_sweep_over_users_motions(tmp_path, user_module):
    f = write(tmp_path, "[sweep]\nchunk_size = 2\n[scenario]\n" + ROWS + "t_end = 2.0\n[grid]\n"
              f'"target" = [{{kind = "{MODULE}:Spiral", r0 = 100.0}}, '
              f'{{kind = "{MODULE}:Spiral", r0 = 150.0}}]\n', "sw.toml")
    sw = load_sweep(f)
    assert [sw.run_spec(r).scenario.target.r0 for r in range(2)] == [100.0, 150.0]
    table = run_sweep(sw, tmp_path / "out", workers=1, progress=False, as_frame=False)
    assert list(table["run"]) == [0, 1] and np.isfinite(table["final_error"]).all()
