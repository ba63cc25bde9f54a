"""The robustness-study sweep files in examples/ load and build their runs."""

from pathlib import Path

import pytest

from encircle.sweep import load_sweep

EX = Path(__file__).resolve().parent.parent / "examples"


@pytest.mark.parametrize("name", ["robust-feedback.toml", "robust-wind.toml",
                                  "robust-comm.toml"])
def test_robustness_sweeps_load(name):
    s = load_sweep(EX / name)
    assert s.run_spec(0).scenario.controller.tau == -0.2
    if name == "robust-feedback.toml":  # 8 draws per point; the last grid key varies fastest
        assert [s.run_spec(k).scenario.controller.speed_source for k in (0, 32)] == ["true", "observer"]
        assert s.run_spec(8).scenario.noise.position_std == 0.5
    elif name == "robust-wind.toml":
        assert s.run_spec(8).scenario.wind.velocity == (0.0, 0.0)
        assert s.run_spec(16).scenario.wind.velocity == (3.0, 0.0)
        assert s.run_spec(8).scenario.wind.gust_std == 1.0
    else:
        c0, c1 = s.run_spec(0).scenario.comm, s.run_spec(8).scenario.comm
        assert (c0.period, c0.latency, c0.loss, c0.jitter) == (0.1, 0.0, 0.0, 0.05)
        assert c1.loss == 0.1 and s.run_spec(32).scenario.comm.latency == 0.2
        assert s.run_spec(4 * 5 * 8).scenario.controller.tau == -0.1
