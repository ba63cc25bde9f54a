"""The adaptive method's sliding band (``integrator.sliding_band``, issue 30): after
finite-time convergence a UAV's speed and heading errors count by the position error they
make within the step, so the chatter of ``sig(x)^a``, ``a < 1``, no longer sets the step.
The band acts on the integrated tail (``integrator.exact_tail = "integrated"``; the default
solves it exactly, tests/test_formation_tail.py).

Oracles: a tight reference (rtol = atol = 1e-12, the band off) for positions,."""

import numpy as np
import pytest

import encircle
from encircle.model.integrator import Adaptive

T_END = 60.0  # past convergence of every paper run (about 20 s), into the chattering tail


@pytest.fixture(scope="module")
def paper_runs():
    scen = encircle.paper_scenarios()
    ref = encircle.simulate_many(scen, t_end=T_END,
                                 method=Adaptive(rtol=1e-12, atol=1e-12, h_min=1e-9,
                                                 max_steps=5_000_000, sliding_band=0.0,
                                                 exact_tail="integrated"))
    return scen, ref


def _err(a, b):
    return np.abs(a.positions[:, :4] - b.positions[:, :4]).max()


BAND = 1e-5  # the band measured in docs/performance.md


def test_every_paper_run_within_budget_of_tight_reference(paper_runs):
    scen, ref = paper_runs
    res = encircle.simulate_many(scen, t_end=T_END,
                                 method=Adaptive(sliding_band=BAND, exact_tail="integrated"))
    assert res[0].integrator["sliding_band"] == BAND
    for s, a, b in zip(scen, res, ref):
        assert _err(a, b) <= 1e-4, s.name


def test_tail_error_is_bounded_by_band(paper_runs):
    # after convergence the position error is the numerical formation error, which the
    # band bounds: |e_i| + h |e_i'| <= band at both ends of every step it counts that way,
    # so between them (the dense output) within about the band (the reference: 1e-7)
    # (for a finite-time law, tau < 0, whose convergence annihilates the errors made in the
    # band; the asymptotic laws, tau >= 0, drift to a few bands: 4.7e-5 m at tau = 0.2)
    scen, ref = paper_runs
    band = 3e-5
    ft = [k for k, s in enumerate(scen) if s.controller.tau < 0.0]
    res = encircle.simulate_many([scen[k] for k in ft], t_end=T_END,
                                 method=Adaptive(sliding_band=band, exact_tail="integrated"))
    for s, a, b in zip([scen[k] for k in ft], res, [ref[k] for k in ft]):
        tail = a.t >= 30.0
        d = np.abs(a.positions[tail, :4] - b.positions[tail, :4]).max()
        assert d <= 1.5 * band, s.name


def test_band_off_by_default():
    assert Adaptive().sliding_band == 0.0


def test_band_cuts_steps_of_finite_time_runs(paper_runs):
    scen, _ = paper_runs
    ft = [s for s in scen if s.controller.tau == -0.2]
    on = encircle.simulate_many(ft, t_end=T_END,
                                method=Adaptive(sliding_band=BAND, exact_tail="integrated"))
    off = encircle.simulate_many(ft, t_end=T_END, method=Adaptive(exact_tail="integrated"))
    for a, b in zip(on, off):
        assert a.integrator["rhs_evaluations"] * 1.5 < b.integrator["rhs_evaluations"]
        assert not a.integrator["limited"]
