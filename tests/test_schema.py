"""One parameter schema: every consumer derives from the declarations, and the engine's
kernels are cached by a fingerprint of every numeric source."""

import json
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import encircle
from encircle.model import parameters as schema
from encircle.model import registry
from encircle.engine import layout as L

PKG = Path(encircle.__file__).resolve().parent


def _copy_package(tmp_path) -> Path:
    src = tmp_path / "src"
    shutil.copytree(PKG, src / "encircle", ignore=shutil.ignore_patterns("__pycache__"))
    return src


def _run(src: Path, code: str, tmp_path) -> dict:
    env = {"PYTHONPATH": str(src), "PATH": "/usr/bin:/bin", "HOME": str(tmp_path),
           "NUMBA_NUM_THREADS": "1"}
    out = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], env=env, text=True,
                         capture_output=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_a_new_field_is_configurable_sweepable_saved_documented_and_packed(tmp_path):
    src = _copy_package(tmp_path)
    dyn = src / "encircle" / "model" / "dynamics.py"
    text = dyn.read_text()
    anchor = "    def _check(self):"
    assert anchor in text
    dyn.write_text(text.replace(anchor, '    max_climb: float = param(3.0, unit="m/s", gt=0, '
                                'engine="MAXCLIMB", doc="climb-rate limit")\n\n' + anchor, 1))
    (tmp_path / "s.toml").write_text("initial = [[0.0, 0.0, 10.0, 0.0]]\n[uav]\nmax_climb = 4.0\n")
    (tmp_path / "bad.toml").write_text("initial = [[0.0, 0.0, 10.0, 0.0]]\n[uav]\nmax_climb = -1.0\n")
    (tmp_path / "w.toml").write_text('[scenario]\ninitial = [[0.0, 0.0, 10.0, 0.0]]\n'
                                     '[grid]\n"uav.max_climb" = [2.0, 5.0]\n')
    got = _run(src, f"""
        import json
        from encircle import paper_scenario
        from encircle.model import registry
        from encircle.io.checking import ConfigError
        from encircle.io.scenario_file import load_scenario
        from encircle.studies.sweep import load_sweep
        from encircle.engine import layout
        s = load_scenario({str(tmp_path / "s.toml")!r}).scenario
        try:
            load_scenario({str(tmp_path / "bad.toml")!r}); bad = ""
        except ConfigError as e:
            bad = str(e)
        sw = load_sweep({str(tmp_path / "w.toml")!r})
        swept = [sw._plan.run_spec(r).scenario.uav.max_climb for r in range(sw.n_runs)]
        row = [r for r in registry.parameter_table() if r["key"] == "uav.max_climb"]
        par = registry.pack_engine_params(s, layout.SLOTS, 0.01)
        print(json.dumps({{"value": s.uav.max_climb, "bad": bad, "swept": swept,
                          "replaced": paper_scenario("A", 0.0).replace(max_climb=6.0).uav.max_climb,
                          "saved": registry.scenario_params(s).get("max_climb"), "doc": row,
                          "slot": layout.SLOTS.get("MAXCLIMB"),
                          "packed": par[layout.SLOTS["MAXCLIMB"]]}}))
    """, tmp_path)
    assert got["value"] == 4.0
    assert "uav.max_climb = -1.0" in got["bad"] and "> 0" in got["bad"]
    assert got["swept"] == [2.0, 5.0]
    assert got["replaced"] == 6.0
    assert got["saved"] == 4.0
    assert got["doc"] and got["doc"][0]["unit"] == "m/s" and got["doc"][0]["doc"] == "climb-rate limit"
    assert got["slot"] is not None and got["packed"] == 4.0


def test_editing_a_compiled_helper_in_another_module_recompiles(tmp_path):
    """numba alone would keep running the old machine code of ``sig`` (inlined into the
    law's pair term from another file); the fingerprint-keyed cache recompiles."""
    src = _copy_package(tmp_path)
    code = """
        import json
        from encircle import FractionalPower
        from encircle.numerics import cache
        f = FractionalPower(tau=-0.2).pair_term([[3.0, -2.0]], [[1.0, 0.5]])
        print(json.dumps({"f": f.tolist(), "dir": str(cache.cache_dir())}))
    """
    first = _run(src, code, tmp_path)
    again = _run(src, code, tmp_path)  # loaded from the cache: same numbers, same folder
    assert again == first and any(Path(first["dir"]).rglob("*.nbi"))
    kernels = src / "encircle" / "numerics" / "kernels.py"
    text = kernels.read_text()
    assert "        return x ** a\n" in text
    kernels.write_text(text.replace("        return x ** a\n", "        return 2.0 * x ** a\n", 1))
    edited = _run(src, code, tmp_path)
    assert edited["dir"] != first["dir"]
    f0, f1 = np.array(first["f"]), np.array(edited["f"])
    assert not np.allclose(f0, f1)
    # only the positive differences changed, by the factor 2 on their signed-power parts
    k1, k2, a1, a2 = 1.0, 1.6, 0.6, 0.75
    np.testing.assert_allclose(f1[0, 0], 2 * k1 * 3.0 ** a1 + 2 * k2 * 1.0 ** a2)


def test_parameter_table_covers_every_component():
    keys = {r["key"] for r in registry.parameter_table()}
    for k in ("graph.R", "graph.sigma", "uav.v_min", "uav.max_turn_rate", "controller.tau",
              "controller.s_p", "controller.neighbour_accel", "controller.sample_period",
              "observer.tau_o", "noise.seed", "integrator.rtol", "integrator.dt"):
        assert k in keys, k
    assert all(r["allowed"] for r in registry.parameter_table())


def test_engine_slots_come_from_the_declarations():
    declared = {p.engine for _, cls in registry.component_classes()
                for _, p in schema.params_of(cls) if p.engine}
    assert declared.isdisjoint(registry.ENGINE_OWN_SLOTS)
    assert declared | set(registry.ENGINE_OWN_SLOTS) == set(L.SLOTS)
    assert sorted(L.SLOTS.values()) == list(range(L.NPAR))
    s = encircle.paper_scenario("A", 0.1).replace(R=250.0, observer="linear", v_max=30.0)
    par = registry.pack_engine_params(s, L.SLOTS, 0.01)
    assert par[L.RANGE] == 250.0 and par[L.VMAX] == 30.0 and par[L.OBS] == 1.0 and par[L.TAB_H] == 0.01


def test_replace_reaches_every_section_and_rejects_unknown_keys():
    s = encircle.paper_scenario("A", 0.0)
    t = s.replace(tau=0.2, R=250.0, v_min=4.0, **{"noise.seed": 3, "controller.k2": 2.0})
    assert (t.controller.tau, t.graph.R, t.uav.v_min, t.noise.seed, t.controller.k2) == \
        (0.2, 250.0, 4.0, 3, 2.0)
    with pytest.raises(encircle.ValidationError, match="graph.Q"):
        s.replace(**{"graph.Q": 1.0})
    with pytest.raises(encircle.ValidationError, match="wingspan"):
        s.replace(wingspan=1.0)
    with pytest.raises(encircle.ValidationError, match="controller.law"):
        s.replace(law="magic")


def test_replace_edits_a_section_given_by_its_spec_in_the_same_call():
    # the observer given by its name and one of its keys at once (an internal error before)
    s = encircle.paper_scenario("A", 0.0).replace(
        **{"observer": "fractional", "observer.frame": "local"})
    assert (s.observer.name, s.observer.frame) == ("fractional", "local")
    with pytest.raises(encircle.ValidationError, match="observer.wingspan"):
        s.replace(**{"observer": "linear", "observer.wingspan": 1.0})



def test_replace_takes_the_formation_keys_of_files():
    # formation.orbit_rate was refused although files take [formation] orbit_rate
    s = encircle.paper_scenario("A", -0.1)
    t = s.replace(**{"formation.orbit_rate": 0.05})
    assert t.formation.orbit_rate == 0.05 and s.formation.orbit_rate == 0.0
    np.testing.assert_array_equal(t.formation.offsets, s.formation.offsets)
    assert "formation.orbit_rate=0.05" in t.name
    assert s.replace(**{"formation.delta": 80.0}).formation.delta == 80.0
    both = s.replace(**{"formation.orbit_rate": "auto", "delta": 90.0})
    assert (both.formation.orbit_rate, both.formation.delta) == ("auto", 90.0)
    # slots given as offsets (a lattice) keep their offsets
    lat = s.replace(formation=encircle.Formation(4, offsets=[[0, 0], [50, 0], [0, 50], [50, 50]]))
    turned = lat.replace(**{"formation.orbit_rate": -0.02})
    np.testing.assert_array_equal(turned.formation.offsets, lat.formation.offsets)
    with pytest.raises(encircle.ValidationError, match="formation.orbit_rate"):
        s.replace(**{"formation.orbit_rate": 1e9})

def test_results_carry_the_declared_parameters():
    r = encircle.simulate(encircle.paper_scenario("A", -0.1), t_end=1.0)
    for name, _ in schema.params_of(type(r.scenario.controller)):
        assert name in r.params
    assert r.params["R"] == 300.0 and r.params["law"] == "fractional"


def test_a_fresh_process_loads_the_law_specialised_kernels_from_the_cache(tmp_path):
    """Kernels that take a law's pair term as an argument are cached under its stable
    identity: a second process finds them (its index gains no new entry) instead of
    compiling them again."""
    src = _copy_package(tmp_path)
    code = """
        import json
        import encircle
        from encircle.numerics import cache
        from encircle.run.simulation import evaluate_rhs
        s = encircle.paper_scenario("A", -0.1)
        d, u = evaluate_rhs(s, 1.0, s.initial)
        print(json.dumps({"u": u.tolist(), "dir": str(cache.cache_dir())}))
    """
    first = _run(src, code, tmp_path)

    def entries():
        import pickle

        (idx,) = Path(first["dir"]).rglob("swarm.evaluate-*.nbi")
        with open(idx, "rb") as fh:
            pickle.load(fh)
            return len(pickle.loads(fh.read())[1])
    n1 = entries()
    second = _run(src, code, tmp_path)
    assert second == first and entries() == n1 == 1
