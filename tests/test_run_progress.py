"""A long single run reports its progress (issue 29): ``simulate(progress=)`` calls back with
the simulated time reached while the compiled loop runs in its own thread, on both engine
paths, and changes nothing in the run; ``encircle run`` announces a long run's estimate."""

import numpy as np
import pytest

from encircle import paper_scenario, simulate
from encircle.cli import main
from encircle.io.tomlio import to_toml
from encircle.run import simulation


@pytest.mark.parametrize("path", ["dense", "sparse"])
def test_progress_reports_the_time_reached_and_changes_nothing(monkeypatch, path):
    monkeypatch.setattr(simulation, "PROGRESS_EVERY", 0.002)  # many reports in a short run
    s = paper_scenario("A", tau=-0.2)
    seen = []
    res = simulate(s, t_end=60.0, path=path, progress=seen.append)
    ref = simulate(s, t_end=60.0, path=path)
    assert np.array_equal(res.positions, ref.positions)
    assert np.array_equal(res.inputs, ref.inputs)
    assert res.integrator["steps"] == ref.integrator["steps"]
    assert seen[-1] == 60.0 and len(seen) >= 2
    assert all(a <= b for a, b in zip(seen, seen[1:]))  # never backwards
    assert all(0.0 <= t <= 60.0 for t in seen)


def test_progress_sees_an_engine_error_raised_in_the_caller(monkeypatch):
    def broken(*args, **kwargs):
        raise ZeroDivisionError("planted")

    monkeypatch.setattr(simulation, "run_method", broken)
    seen = []
    res = simulate(paper_scenario("A"), t_end=5.0, progress=seen.append)
    # as without progress: the engine's error makes a failed run, never a hang
    assert res.integrator.get("engine_error") == "ZeroDivisionError"
    assert np.isnan(res.positions[:, :4]).all()  # the UAVs' (the last row: the target)


def test_cli_announces_a_long_run(tmp_path, capsys, monkeypatch):
    from encircle import cli

    monkeypatch.setattr(cli, "ANNOUNCE_SECONDS", 0.0)
    f = tmp_path / "run.toml"
    f.write_text(to_toml({"t_end": 2.0, "initial": [[18.2249, 71.4778, 8.0, 0.0],
                                                     [-11.6509, 97.6854, 8.5, 0.7854],
                                                     [-1.4301, 133.4849, 9.0, 1.5708],
                                                     [3.8123, 103.1, 9.5, 2.3562]]}))
    assert main(["run", str(f), "--out", str(tmp_path / "o"), "--no-plots"]) == 0
    err = capsys.readouterr().err
    assert "estimated to take about" in err and "4 UAVs over 2 s" in err
    assert main(["run", str(f), "--out", str(tmp_path / "o"), "--no-plots", "-q"]) == 0
    assert "estimated" not in capsys.readouterr().err
