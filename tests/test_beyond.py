"""The report's "beyond the paper" section: its scenarios, its run store, its numbers."""

import numpy as np
import pytest

import encircle
from encircle.io.scenario_file import load_scenario
from encircle.outputs.report.beyond import (
    BeyondSettings,
    beyond_specs,
    jacobi_radius,
    lattice_scenario,
    run_beyond,
    settled_time,
)
from encircle.outputs.report.store import RunStore
from encircle.io.scenario_table import same_scenario
from encircle.outputs.swarm_plots import marker_area, slot_spacing


def test_the_section_runs_the_example_file_scenario():
    """The 1024-UAV run is examples/lattice-1024.toml's scenario (which needs no file)."""
    assert same_scenario(lattice_scenario(1024), load_scenario("examples/lattice-1024.toml").scenario)


def test_one_round_of_messages_is_the_previous_mode():
    kw = dict(t_end=3.0, t_sample=0.5, rtol=1e-6, atol=1e-6)
    a = encircle.simulate(lattice_scenario(16, mode="previous"), **kw)
    b = encircle.simulate(lattice_scenario(16, mode="rounds", rounds=1), **kw)
    np.testing.assert_array_equal(a.positions, b.positions)


def test_jacobi_radius_against_power_iteration():
    """rho(D^-1 A) by numpy's eigenvalues against the decay rate of the Jacobi iteration
    itself (x <- D^-1 A x), written out here."""
    from encircle.model.graph import weights

    off = encircle.Formation.lattice(30, 120.0).offsets
    rho = jacobi_radius(off, 300.0, 10.0)
    W = weights(np.vstack([off, [[0.0, 0.0]]]), 300.0, 10.0)
    J = W[:30, :30] / W[:30].sum(axis=1)[:, None]
    x = np.random.default_rng(1).normal(size=30)
    for _ in range(400):
        y = J @ x
        x = y / np.linalg.norm(y)
    assert np.linalg.norm(J @ x) == pytest.approx(rho, rel=1e-6)
    assert 0 < rho < 1             # the target's links make D^-1 A strictly sub-stochastic


def test_settled_time_ignores_a_crossing_at_the_end():
    class R:
        t = np.linspace(0.0, 10.0, 11)
        formation_error = np.ones((11, 2)) * 5.0

    R.formation_error[-1] = 0.1              # below 1 m only at the last sample
    assert np.isnan(settled_time(R, 1.0))
    R.formation_error[6:] = 0.1              # below from t = 6 s: 40 % of the run
    assert settled_time(R, 1.0) == 6.0


def test_marker_size_follows_the_spacing_on_the_page():
    off = encircle.Formation.lattice(100, 120.0).offsets
    assert slot_spacing(off) == pytest.approx(120.0)
    assert marker_area(1024, 10.0) == pytest.approx((0.45 * 10.0) ** 2)
    assert marker_area(1024, 1.0) == 1.5 ** 2 and marker_area(4, 100.0) == 9.0 ** 2
    assert marker_area(1024) < marker_area(16) <= 81.0


def test_store_keeps_runs_and_reuses_only_matching_ones(tmp_path):
    kw = dict(t_end=2.0, t_sample=0.5, rtol=1e-6, atol=1e-6)
    st = RunStore(tmp_path, **kw)
    s = lattice_scenario(16)
    a = st.get("a", s)
    assert st.simulated == ["a"] and (tmp_path / "a.nc").is_file()
    assert set(st.timings()["a"]) == {"cpu_seconds", "wall_seconds"}
    st2 = RunStore(tmp_path, **kw)                       # a later call: loads it
    b = st2.get("a", s)
    assert st2.loaded == ["a"] and st2.simulated == []
    np.testing.assert_array_equal(a.positions, b.positions)
    st2.get("a", lattice_scenario(16, seed=1))           # another scenario: simulated again
    assert st2.simulated == ["a"]
    RunStore(tmp_path, **{**kw, "t_end": 3.0}).get("a", s)   # another horizon: likewise
    assert encircle.Result.load(tmp_path / "a.nc").t[-1] == 3.0
    (tmp_path / "a.nc").write_bytes(b"damaged")           # a damaged file: simulated again
    st3 = RunStore(tmp_path, **kw)
    st3.get("a", s)
    assert st3.simulated == ["a"] and not list(tmp_path.glob("*.tmp"))


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    d = tmp_path_factory.mktemp("beyond")
    return run_beyond(d, BeyondSettings.quick(), threshold=1.0), d


def test_quick_section_data_and_captions_come_from_the_runs(quick):
    bx, d = quick
    s = bx.settings
    assert bx.big.n == s.n and list(bx.scaling["n"].values) == sorted(set(s.ns) | {s.n})
    r16 = encircle.Result.load(d / "lattice-n16-seed0.nc")
    row = bx.scaling.sel(n=16)
    assert float(row["final_error"]) == r16.formation_error[-1].max()
    assert float(row["lambda2_final"]) == r16.lambda2[-1]
    assert bx.rounds["final_error"].shape == (len(s.rounds_ns), len(s.rounds_ms))
    specs = beyond_specs(bx)
    assert [sp.label for sp in specs] == ["Figure B1", "Figure B2", "Figure B3", "Figure B4",
                                          "Figure B5"]
    assert bx.chebyshev["final_error"].shape == bx.rounds["final_error"].shape
    assert "Chebyshev" in specs[4].caption
    assert all(sp.section == "beyond" for sp in specs)
    tc = settled_time(bx.big, 1.0)
    assert f"from t = {tc:g} s" in specs[0].caption
    rho = float(bx.rounds["jacobi_radius"].values[0])
    assert f"ρ = {rho:.4g}" in specs[3].caption
    for sp in specs:                                      # every figure draws
        fig = sp.figure()
        assert fig.axes and sp.data() is not None
    ctx = bx.context()
    assert ctx["runs"] == (len(set(s.ns) | {s.n}) + len(s.rounds_ns) * (len(s.rounds_ms) + 1)
                           + len(s.rounds_ns) * len(s.rounds_ms))  # and the Chebyshev grid
    assert ctx["simulated"] == ctx["runs"]


def test_rerun_loads_everything(quick):
    bx, d = quick
    again = run_beyond(d, bx.settings, threshold=1.0)
    assert again.context()["simulated"] == 0
    np.testing.assert_array_equal(again.big.positions, bx.big.positions)


def test_ideal_lambda2_against_networkx():
    import networkx as nx

    from encircle.model.graph import weights
    from encircle.outputs.report.beyond import ideal_lambda2

    off = encircle.Formation.lattice(40, 120.0).offsets
    W = weights(np.vstack([off, [[0.0, 0.0]]]), 300.0, 10.0)
    G = nx.from_numpy_array(W)
    want = nx.algebraic_connectivity(G, weight="weight", tol=1e-12, method="lanczos")
    assert ideal_lambda2(off, 300.0, 10.0) == pytest.approx(want, rel=1e-8)
