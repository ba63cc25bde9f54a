"""Control laws as plug-ins: the second law (bounded consensus) against a plain numpy
transcription written here, its limits, and the registry."""

import numpy as np
import pytest

import encircle
from encircle import BoundedConsensus, FractionalPower, Formation, Graph, Scenario
from encircle.model.registry import LAWS
from encircle.model.laws import ControlLaw
from encircle.paper.reference import ReferenceModel
from encircle.run.simulation import evaluate_rhs
from encircle.model.targets import Circle


def _bounded_term(k1, k2, s_p, s_v):
    """The bounded-consensus pair term, transcribed from its definition (numpy only)."""
    def term(dp, dv):
        return k1 * s_p * np.tanh(np.asarray(dp) / s_p) + k2 * s_v * np.tanh(np.asarray(dv) / s_v)
    return term


def _random_scenario(rng, controller):
    n = int(rng.integers(2, 7))
    R = float(rng.uniform(150, 400))
    target = Circle(radius=300.0, speed=12.0)
    t = float(rng.uniform(0, 50))
    p_t = target.sample(np.array([t]))[0][0]
    init = np.column_stack([p_t + rng.uniform(-0.8 * R, 0.8 * R, (n, 2)), rng.uniform(6, 24, n),
                            rng.uniform(-np.pi, np.pi, n)])
    s = Scenario(initial=init, formation=Formation(n, float(rng.uniform(50, 150))), target=target,
                 graph=Graph(R, float(rng.uniform(0, 12))), controller=controller)
    return s, t


@pytest.mark.parametrize("seed", range(12))
def test_bounded_law_matches_numpy_transcription(seed):
    rng = np.random.default_rng(100 + seed)
    law = BoundedConsensus(k1=float(rng.uniform(0.2, 3)), k2=float(rng.uniform(0.2, 3)),
                           s_p=float(rng.uniform(5, 80)), s_v=float(rng.uniform(1, 10)))
    s, t = _random_scenario(rng, law)
    _, u = evaluate_rhs(s, t, s.initial, tab_h=1e-3)
    u_ref = ReferenceModel(s, term=_bounded_term(law.k1, law.k2, law.s_p, law.s_v)).inputs(
        t, s.initial.ravel())
    if np.all(u_ref == 0):
        np.testing.assert_array_equal(u, 0.0)
    else:
        err = np.abs(u - u_ref).max(axis=0) / np.abs(u_ref).max(axis=0)
        assert np.all(err < 1e-10), err


def test_transcription_check_can_fail():
    rng = np.random.default_rng(7)
    law = BoundedConsensus(s_p=10.0, s_v=2.0)
    s, t = _random_scenario(rng, law)
    _, u = evaluate_rhs(s, t, s.initial, tab_h=1e-3)
    u_ref = ReferenceModel(s, term=_bounded_term(law.k1, law.k2, 11.0, 2.0)).inputs(t, s.initial.ravel())
    assert np.abs(u - u_ref).max() > 1e-6


def test_bounded_law_tends_to_the_linear_law_for_large_scales():
    s = encircle.paper_scenario("A", 0.0)
    _, u_lin = evaluate_rhs(s, 2.0, s.initial)
    # the largest scales declared (controller.s_p, s_v <= 1e6)
    big = s.replace(controller=BoundedConsensus(k1=1.0, k2=1.6, s_p=1e6, s_v=1e6))
    _, u_b = evaluate_rhs(big, 2.0, big.initial)
    np.testing.assert_allclose(u_b, u_lin, rtol=1e-6, atol=1e-9)


def test_bounded_pair_term_is_bounded():
    law = BoundedConsensus(k1=1.0, k2=2.0, s_p=10.0, s_v=3.0)
    f = law.pair_term(np.array([[1e6, -1e6]]), np.array([[1e6, 1e6]]))
    # each component saturates at k1 s_p + k2 s_v when both differences agree in sign
    np.testing.assert_allclose(f, [[1.0 * 10.0 + 2.0 * 3.0, -1.0 * 10.0 + 2.0 * 3.0]])


@pytest.mark.parametrize("name", sorted(LAWS))
def test_every_registered_law_is_odd_and_finite(name):
    LAWS[name]().check_pair()


def test_a_law_whose_pair_is_not_odd_is_caught():
    from numba import njit

    @njit
    def bad(dpx, dpy, dvx, dvy, lp):
        return dpx * dpx, dpy

    class Bad(FractionalPower):
        pair = bad
    with pytest.raises(AssertionError, match="not odd"):
        Bad().check_pair()


def test_bounded_law_runs_and_forms_the_square():
    s = encircle.paper_scenario("A", 0.0).replace(law="bounded", s_p=50.0, s_v=10.0)
    assert isinstance(s.controller, BoundedConsensus) and s.controller.k2 == 1.6
    r = encircle.simulate(s, t_end=150.0)
    assert r.params["law"] == "bounded" and r.params["s_p"] == 50.0
    assert r.formation_error[-1].max() < 1e-2
    # bounded pull: smaller peak acceleration than the linear law from the same start
    r0 = encircle.simulate(encircle.paper_scenario("A", 0.0), t_end=150.0)
    assert r.metrics()["peak_dv"] < r0.metrics()["peak_dv"]


def test_laws_mixed_in_one_batch_equal_single_runs():
    a = encircle.paper_scenario("A", -0.1)
    b = a.replace(law="bounded")
    rs = encircle.simulate_many([a, b, a], t_end=20.0)
    for s, r in zip((a, b), rs[:2]):
        np.testing.assert_array_equal(r.positions, encircle.simulate(s, t_end=20.0).positions)
    np.testing.assert_array_equal(rs[0].positions, rs[2].positions)


def test_law_from_files_and_errors(tmp_path):
    from encircle.io.checking import ConfigError
    from encircle.io.scenario_file import load_scenario

    f = tmp_path / "b.toml"
    f.write_text('initial = [[0.0, 0.0, 10.0, 0.0]]\n[controller]\nlaw = "bounded"\ns_p = 30.0\n')
    spec = load_scenario(f)
    assert isinstance(spec.scenario.controller, BoundedConsensus) and spec.scenario.controller.s_p == 30.0
    f.write_text('initial = [[0.0, 0.0, 10.0, 0.0]]\n[controller]\nlaw = "bounded"\ntau = 0.1\n')
    with pytest.raises(ConfigError, match="unknown key controller.tau"):
        load_scenario(f)
    f.write_text('initial = [[0.0, 0.0, 10.0, 0.0]]\n[controller]\nlaw = "magic"\n')
    with pytest.raises(ConfigError, match="controller.law = 'magic'"):
        load_scenario(f)
    f.write_text('initial = [[0.0, 0.0, 10.0, 0.0]]\n[controller]\nlaw = "bounded"\ns_v = -1.0\n')
    with pytest.raises(ConfigError, match=r"controller.s_v = -1.0 .*> 0"):
        load_scenario(f)


def test_base_class_is_abstract():
    assert issubclass(BoundedConsensus, ControlLaw)
    with pytest.raises(NotImplementedError):
        ControlLaw().pack()
