"""Animations: frame subsampling, the GIF written from a saved result, the live edges drawn
per frame, and clear errors (no ffmpeg for MP4, unknown format, not a result file)."""

import shutil

import numpy as np
import pytest
from PIL import Image

import encircle
from encircle.animate import AnimationError, _Scene, animate, animation, frame_indices
from encircle.cli import main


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
        np.testing.assert_array_equal(sc.dots.get_offsets(), res.positions[k])
    anim = animation(res, frames=3)
    assert anim._fig is not None


def test_errors(saved, tmp_path, capsys):
    res, path = saved
    with pytest.raises(AnimationError, match="unknown animation format '.avi'"):
        animate(res, tmp_path / "x.avi")
    with pytest.raises(AnimationError, match="frames = 1 is out of range"):
        animate(res, tmp_path / "x.gif", frames=1)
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
