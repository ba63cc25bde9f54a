"""Animations: frame placement (even and time-warped), the camera, the GIF written from a saved
result with the static figures' colours, the live edges drawn per frame, many UAVs, and clear
errors (bad options, NaN results, no ffmpeg for MP4, unknown format, not a result file)."""

import shutil

import numpy as np
import pytest
from PIL import Image

import encircle
from encircle.outputs.animate import (
    MAX_LINK_UAVS,
    AnimationError,
    _Scene,
    animate,
    animation,
    camera,
    change_measure,
    frame_indices,
    gif_palette,
)
from encircle.cli import main
from encircle.errors import ValidationError
from encircle.run.result import Result
from encircle.outputs.style import UAV_COLORS, agent_names


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    res = encircle.simulate(encircle.paper_scenario("B", -0.1), t_end=6.0)
    path = tmp_path_factory.mktemp("anim") / "result.nc"
    res.save(path)
    return res, path


def test_frame_indices():
    np.testing.assert_array_equal(frame_indices(5, 150), np.arange(5))
    idx = frame_indices(1501, 150)
    assert len(idx) == 150 and idx[0] == 0 and idx[-1] == 1500 and np.all(np.diff(idx) > 0)


def test_gif_from_the_command_line(saved, tmp_path, capsys):
    _, path = saved
    out = tmp_path / "run.gif"
    assert main(["animate", str(path), "--out", str(out), "--frames", "8", "--fps", "5"]) == 0
    with Image.open(out) as im:
        assert im.n_frames == 8 and im.size == (800, 368)
        assert im.info["duration"] == 200
        first = np.asarray(im.convert("RGB")).copy()
        im.seek(7)
        last = np.asarray(im.convert("RGB"))
    assert np.abs(first.astype(int) - last).sum() > 0  # things move


def test_scene_draws_exactly_the_live_edges(saved):
    res, _ = saved
    sc = _Scene(res, frames=4, dpi=50, trail=5.0)
    for f in range(len(sc.idx)):
        sc.draw(f)
        k = sc.idx[f]
        A = encircle.Graph(res.params["R"], res.params["sigma"]).weights(res.positions[k])
        live = A[np.triu_indices(res.n + 1, 1)]
        assert len(sc.edges.get_segments()) == int((live > 0).sum())
        np.testing.assert_allclose(sc.edges.get_array(), live[live > 0])
        np.testing.assert_array_equal(sc.dots.get_offsets(), res.positions[k, :res.n])
        np.testing.assert_array_equal(sc.star.get_offsets(), res.positions[k, res.n:])
        # the camera frames every agent
        lo, hi = sc.ax.get_xlim(), sc.ax.get_ylim()
        assert np.all(res.positions[k, :, 0] > lo[0]) and np.all(res.positions[k, :, 0] < lo[1])
        assert np.all(res.positions[k, :, 1] > hi[0]) and np.all(res.positions[k, :, 1] < hi[1])
    anim = animation(res, frames=3)
    assert anim._fig is not None


def test_errors(saved, tmp_path, capsys):
    res, path = saved
    with pytest.raises(AnimationError, match="unknown animation format '.avi'"):
        animate(res, tmp_path / "x.avi")
    with pytest.raises(ValidationError, match="frames = 1 is out of range"):
        animate(res, tmp_path / "x.gif", frames=1)
    for kw, field in ((dict(fps=0), "fps"), (dict(dpi=2.5), "dpi"), (dict(trail=float("nan")), "trail"),
                      (dict(view="side"), "view"), (dict(warp="log"), "warp")):
        with pytest.raises(ValidationError, match=f"^{field} = "):
            animate(res, tmp_path / "x.gif", **kw)
    for argv, field in ((["--fps", "0"], "fps"), (["--frames", "1"], "frames"),
                        (["--trail", "nan"], "trail")):
        assert main(["animate", str(path), "--out", str(tmp_path / "y.gif"), *argv]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and f"{field} = " in err and "Traceback" not in err
    assert main(["animate", str(path), "--view", "side"]) == 2
    assert "invalid choice" in capsys.readouterr().err
    if shutil.which("ffmpeg") is None:
        assert main(["animate", str(path), "--out", str(tmp_path / "x.mp4")]) == 2
        assert capsys.readouterr().err == (f"encircle animate: {tmp_path / 'x.mp4'}: writing .mp4 needs "
                                           "ffmpeg, which is not installed here; write a .gif instead\n")
    else:  # pragma: no cover - machines with ffmpeg
        assert main(["animate", str(path), "--out", str(tmp_path / "x.mp4"), "--frames", "4"]) == 0
    bogus = tmp_path / "bogus.nc"
    bogus.write_text("not netcdf")
    assert main(["animate", str(bogus)]) == 2
    assert capsys.readouterr().err.startswith(f"{bogus}: not a result file written by encircle run")
    assert main(["animate", str(tmp_path / "none.nc")]) == 2
    assert capsys.readouterr().err == f"{tmp_path / 'none.nc'}: file not found\n"


def test_nan_result_is_refused(saved, tmp_path, capsys):
    res, _ = saved
    bad = Result(**{**{k: getattr(res, k) for k in ("t", "speeds", "headings", "inputs", "lambda2",
                                                    "formation_error", "offsets")},
                    "positions": res.positions.copy(), "params": res.params})
    bad.positions[-3:, 0] = np.nan
    with pytest.raises(ValidationError, match="result.positions"):
        animate(bad, tmp_path / "nan.gif")
    path = tmp_path / "nan.nc"
    bad.save(path)
    assert main(["animate", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "the run diverged (non-finite states): nothing to animate" in err


def test_warped_frames_are_dense_in_the_transient():
    # a measure that changes only in the first tenth: most frames go there
    T = 1001
    s = np.concatenate([np.linspace(0, 0.9, 100), np.linspace(0.9, 1.0, T - 100)])
    idx = frame_indices(T, 50, s)
    assert idx[0] == 0 and idx[-1] == T - 1 and np.all(np.diff(idx) > 0)
    assert np.sum(idx < 100) >= 40
    with pytest.raises(ValidationError, match="measure"):
        frame_indices(T, 50, s[::-1])


def test_change_measure_and_the_camera(saved):
    res, _ = saved
    m = change_measure(res)
    assert m.shape == res.t.shape and m[0] == 0 and m[-1] == pytest.approx(1.0)
    assert np.all(np.diff(m) >= 0)
    # a run converging in its first sixth: that sixth gets more than half of the frames
    syn = _synthetic(8, 601, 60.0, rate=1.0)
    ms = change_measure(syn)
    assert ms[100] > 0.5
    idx = frame_indices(601, 60, ms)
    assert np.sum(idx <= 100) > 30 and np.sum(idx > 100) >= 10
    P = res.positions[::10]
    for view in ("fit", "target", "world"):
        c, h = camera(P, view)
        assert c.shape == (len(P), 2) and h.shape == (len(P),)
        assert np.all(np.abs(P - c[:, None]).max(axis=(1, 2)) <= h)
    c, _ = camera(P, "target")
    np.testing.assert_array_equal(c, P[:, -1])
    c, h = camera(P, "world")
    assert np.ptp(h) == 0 and np.ptp(c, axis=0).max() == 0


def test_fixed_palette_keeps_every_uav_colour(saved, tmp_path):
    from matplotlib.colors import to_rgb

    pal = np.array(gif_palette()).reshape(-1, 3)
    assert pal.shape == (256, 3)
    for c in UAV_COLORS:
        rgb = np.round(255 * np.array(to_rgb(c))).astype(int)
        assert np.any(np.all(pal == rgb, axis=1)), c
    # every UAV's exact colour is in the written frames (none merged into another)
    res, _ = saved
    out = animate(res, tmp_path / "c.gif", frames=3, dpi=60)
    with Image.open(out) as im:
        im.seek(2)
        px = np.asarray(im.convert("RGB")).reshape(-1, 3)
    for i in range(res.n):
        rgb = np.round(255 * np.array(to_rgb(UAV_COLORS[i]))).astype(int)
        assert np.any(np.all(px == rgb, axis=1)), f"uav{i + 1}"


def _synthetic(n, T, t_end, rate=1.0):
    """n UAVs converging exponentially (rate 1/s) onto a circle around a target at 10 m/s."""
    t = np.linspace(0.0, t_end, T)
    ang = 2 * np.pi * np.arange(1, n + 1) / n
    off = 200.0 * np.stack([np.cos(ang), np.sin(ang)], -1)
    p0 = np.random.default_rng(1).uniform(-300, 300, (n, 2))
    tgt = np.stack([10 * t, np.zeros(T)], -1)
    P = tgt[:, None] + off + np.exp(-rate * t)[:, None, None] * (p0 - off)
    return Result(t=t, positions=np.concatenate([P, tgt[:, None]], axis=1),
                  speeds=np.full((T, n + 1), 10.0), headings=np.zeros((T, n + 1)),
                  inputs=np.zeros((T, n, 2)), lambda2=0.1 + 0.1 * np.exp(-rate * t),
                  formation_error=np.linalg.norm(P - tgt[:, None] - off, axis=-1), offsets=off,
                  params={"R": 300.0, "sigma": 10.0})


def test_many_uavs_stay_readable():
    n = MAX_LINK_UAVS + 36
    res = _synthetic(n, 41, 4.0)
    sc = _Scene(res, frames=5, dpi=40, trail=2.0)
    sc.draw(2)
    assert sc.edges is None and sc.ax.get_legend() is None
    assert sc.dots.get_sizes().max() < 28 and "links not drawn" in sc.label.get_text()
    assert agent_names(n)[-1] == "target"


def _lattice(n, T=21, t_end=4.0):
    """n UAVs converging exponentially onto a hexagonal lattice around a moving target."""
    t = np.linspace(0.0, t_end, T)
    off = encircle.Formation.lattice(n, 120.0).offsets
    p0 = off + np.random.default_rng(2).uniform(-30, 30, (n, 2))
    tgt = np.stack([10 * t, np.zeros(T)], -1)
    P = tgt[:, None] + off + np.exp(-t)[:, None, None] * (p0 - off)
    return Result(t=t, positions=np.concatenate([P, tgt[:, None]], axis=1),
                  speeds=np.full((T, n + 1), 10.0), headings=np.zeros((T, n + 1)),
                  inputs=np.zeros((T, n, 2)), lambda2=1e-3 + 1e-4 * (1 - np.exp(-t)),
                  formation_error=np.linalg.norm(P - tgt[:, None] - off, axis=-1), offsets=off,
                  params={"R": 300.0, "sigma": 10.0, "name": f"lattice-{n}"})


def test_a_swarm_is_coloured_by_its_formation_error():
    from encircle.outputs.animate import MAX_TRAIL_UAVS, _ERROR_FLOOR

    res = _lattice(MAX_TRAIL_UAVS + 44)
    sc = _Scene(res, frames=6, dpi=40, trail=20.0, view="target")
    for f in (0, 3):
        sc.draw(f)
        k = sc.idx[f]
        np.testing.assert_array_equal(sc.dots.get_array(),
                                      np.maximum(res.formation_error[k], _ERROR_FLOOR))
    assert sc.trails is None and sc.edges is None and sc.ax.get_legend() is None
    assert len(sc.fig.axes) == 4                    # swarm, colour bar, lambda_2, errors
    assert sc.axe is not None and sc.axe.get_yscale() == "log"     # the errors' panel
    lo, hi = sc.axl.get_ylim()                       # lambda_2 on the range of its data
    assert lo > 0.9e-3 and hi < 1.2e-3
    assert "colour: formation error" in sc.fig._suptitle.get_text()
    # dots sized by the slots' spacing on screen: smaller for a larger swarm, never merged
    big = _Scene(_lattice(1024, T=5), frames=3, dpi=40, trail=20.0)
    d_pt = np.sqrt(big.dots.get_sizes()[0])
    spacing_pt = 120.0 * 0.45 * 10 * 72 / (2 * np.median(big.half))
    assert d_pt < spacing_pt and d_pt < np.sqrt(sc.dots.get_sizes()[0])


def test_palette_holds_the_swarm_error_colours():
    from matplotlib.colors import to_rgb

    from encircle.outputs.style import SWARM_ERROR_CMAP

    pal = np.array(gif_palette()).reshape(-1, 3)
    for x in (0.0, 1.0):
        rgb = np.round(255 * np.array(to_rgb(SWARM_ERROR_CMAP(x)))).astype(int)
        assert np.any(np.all(pal == rgb, axis=1))
