"""The speed observer's frame (``observer.frame``): the paper's output ``z = x cos phi + y sin
phi`` takes the map's origin, so its heading noise enters multiplied by the distance from it;
the local frame re-centres each UAV's origin on its measured position (engine.observer_frame)
and gives the same errors at any coordinates."""

from dataclasses import replace

import numpy as np
import pytest

import encircle
from encircle import MeasurementNoise, Observer, ValidationError, simulate
from encircle.io.checking import ConfigError
from encircle.io.scenario_file import load_scenario
from encircle.model.observers import observer_coordinates
from encircle.model.targets import FromCallable, PaperManeuver

T_END = 60.0
FAR = 20000.0  # m: the whole scenario moved this far along the diagonal
_TARGET = PaperManeuver("cartesian")


def _scenario(d, frame, kind="fractional", heading_std=0.01, loop=False):
    """Paper set A, moved by ``d`` metres along the diagonal (UAVs and target alike), with a
    heading noise of ``heading_std`` rad at 5 Hz."""
    o = np.array([d, d]) / np.sqrt(2.0)

    def moved(t):
        p, v, a = _TARGET.sample(t)
        return p + o, v, a

    s = encircle.paper_scenario("A", -0.1)
    init = s.initial.copy()
    init[:, :2] += o
    obs = Observer.fractional(frame=frame) if kind == "fractional" else Observer.linear(frame=frame)
    s = s.replace(initial=init, target=FromCallable(moved, derivatives=True), observer=obs,
                  noise=MeasurementNoise(heading_std=heading_std, period=0.2, seed=1))
    if loop:
        s = s.replace(controller=replace(s.controller, speed_source="observer"))
    return s


def _rms(d, frame, method="rk4", **kw):
    r = simulate(_scenario(d, frame, **kw), t_end=T_END, method=method)
    return r.observer_stats(t_from=20.0)["rms_all"], r


def test_the_default_frame_is_the_papers_and_bad_frames_are_refused():
    assert Observer.fractional().frame == "paper"
    assert encircle.paper_scenario("A", -0.1, observer="fractional").observer.frame == "paper"
    with pytest.raises(ValidationError, match="observer.frame"):
        Observer(0.0, frame="body")


@pytest.mark.parametrize("loop", [False, True], ids=["ride-along", "in-loop"])
def test_translating_by_20_km_leaves_the_local_errors_and_changes_the_papers(loop):
    # fixed step: the plant's steps do not depend on the coordinates (the adaptive method's
    # error control scales with |x|, which moves the plant's steps, see the next test)
    p0, _ = _rms(0.0, "paper", loop=loop)
    p20, _ = _rms(FAR, "paper", loop=loop)
    l0, r0 = _rms(0.0, "local", loop=loop)
    l20, r20 = _rms(FAR, "local", loop=loop)
    # the paper's frame: heading noise x distance from the origin
    assert p20 > 3.0 * p0, (p0, p20)
    # the local frame: the same errors, to rounding, sample by sample
    assert l20 == pytest.approx(l0, rel=1e-6), (l0, l20)
    e0, e20 = r0.speed_estimation_error(), r20.speed_estimation_error()
    assert np.max(np.abs(e0 - e20)) < 1e-6
    # and far below the paper's even at the map's origin (set A is ~100 m from it)
    assert l0 < 0.1 * p0


def test_translation_under_the_adaptive_method_and_the_large_swarm_path():
    p0, _ = _rms(0.0, "paper", method="adaptive")
    p20, _ = _rms(FAR, "paper", method="adaptive")
    l0, _ = _rms(0.0, "local", method="adaptive")
    l20, _ = _rms(FAR, "local", method="adaptive")
    assert p20 > 3.0 * p0
    # the plant's own steps move with the coordinates (rtol |x|): equal to well within 1 %
    assert l20 == pytest.approx(l0, rel=1e-2)
    # the large-swarm path runs the same observer (forced at n = 4)
    for d in (0.0, FAR):
        rd = simulate(_scenario(d, "local"), t_end=20.0, method="rk4", path="dense")
        rs = simulate(_scenario(d, "local"), t_end=20.0, method="rk4", path="sparse")
        np.testing.assert_allclose(rs.speed_estimates, rd.speed_estimates, atol=1e-7)


def test_without_noise_the_local_frame_is_the_papers_observer():
    # the same observer in exact arithmetic: the linear one's estimates agree to the
    # integrator's accuracy (the adaptive method's ride-along observer); the paper frame's
    # integration error on z - zh grows with |p| (5e-8 m/s here at set A, 2e-6 at 1 km)
    for d, tol in ((0.0, 1e-6), (1000.0, 1e-5)):
        rp = simulate(_scenario(d, "paper", kind="linear", heading_std=0.0), t_end=T_END)
        rl = simulate(_scenario(d, "local", kind="linear", heading_std=0.0), t_end=T_END)
        assert np.max(np.abs(rp.speed_estimates - rl.speed_estimates)) < tol
        assert np.max(np.abs(rl.speed_estimation_error()[rl.t > 20.0])) < 1e-3  # converged
    # the fractional one is not Lipschitz at zero error: rounding and truncation differences
    # between the two frames reach its chatter, whose floor the paper's frame also raises
    # with the distance from the origin (the integrator's error on z - zh scales with |p|)
    rp = simulate(_scenario(0.0, "paper", heading_std=0.0), t_end=T_END)
    rl = simulate(_scenario(0.0, "local", heading_std=0.0), t_end=T_END)
    assert np.max(np.abs(rp.speed_estimates - rl.speed_estimates)) < 5e-4
    fp = simulate(_scenario(FAR, "paper", heading_std=0.0), t_end=T_END).observer_stats(20.0)
    fl = simulate(_scenario(FAR, "local", heading_std=0.0), t_end=T_END).observer_stats(20.0)
    assert fl["rms_all"] < rl.observer_stats(20.0)["rms_all"] * 1.1
    assert fp["rms_all"] > 1.5 * rp.observer_stats(20.0)["rms_all"]


def test_z_dot_is_v_plus_w_about_any_fixed_origin():
    # the local frame's kinematics against finite differences of a simulated run (numpy only)
    r = simulate(encircle.paper_scenario("B", 0.1), t_end=20.0, t_sample=0.001)
    x, y = r.positions[:, :4, 0], r.positions[:, :4, 1]
    phi, v = r.headings[:, :4], r.speeds[:, :4]
    for ox, oy in ((0.0, 0.0), (-3000.0, 12000.0)):
        z, w = observer_coordinates(x, y, phi, r.inputs[..., 1], ox, oy)
        err = np.abs((z[2:] - z[:-2]) / 0.002 - (v + w)[1:-1])
        assert np.median(err) < 1e-4 * (1.0 + np.hypot(ox, oy) / 100.0)
    # a re-centring moves z by -(o' - o) . (cos phi, sin phi) (what zh is shifted by)
    z0, _ = observer_coordinates(x, y, phi, 0.0)
    z1, _ = observer_coordinates(x, y, phi, 0.0, 10.0, -4.0)
    np.testing.assert_allclose(z0 - z1, 10.0 * np.cos(phi) - 4.0 * np.sin(phi), atol=1e-9)


def _write(tmp_path, text):
    p = tmp_path / "s.toml"
    p.write_text('initial = [[0.0, 50.0, 8.0, 0.0], [30.0, 60.0, 8.0, 1.0]]\n' + text)
    return p


def test_the_frame_is_read_from_scenario_files(tmp_path):
    spec = load_scenario(_write(tmp_path, '[observer]\nkind = "fractional"\nframe = "local"\n'))
    assert spec.scenario.observer.frame == "local"
    spec = load_scenario(_write(tmp_path, '[observer]\nkind = "linear"\n'))
    assert spec.scenario.observer.frame == "paper"
    with pytest.raises(ConfigError, match=r"observer.frame = 'body' is out of range: must be "
                                          r"one of 'paper', 'local'"):
        load_scenario(_write(tmp_path, '[observer]\nkind = "linear"\nframe = "body"\n'))


def test_the_errata_numbers_are_what_the_runs_give():
    # decision 10 quotes these runs (adaptive method, 150 s, errors from 20 s)
    from encircle.paper.errata import decision

    d = decision("observer-origin")
    text = " ".join((d.problem + " " + d.decision).split())
    got = {}
    for frame in ("paper", "local"):
        for off in (0.0, FAR):
            r = simulate(_scenario(off, frame), t_end=150.0)
            got[frame, off] = r.observer_stats(t_from=20.0)["rms_all"]
    for key in (("paper", 0.0), ("paper", FAR), ("local", 0.0), ("local", FAR)):
        assert f"{got[key]:.3g} m/s" in text or f"({got[key]:.3g} m/s" in text, (key, got[key])
