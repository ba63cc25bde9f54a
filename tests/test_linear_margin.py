"""The linearised loop under messages (encircle.measure.linear_margin): python-control's delay
margins against closed forms, the predicted onset of instability and the held messages'
offset against simulations of the paper's set A at tau = 0."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

import encircle
from encircle.errors import ValidationError
from encircle.measure import linear_margin as lm
from encircle.model.targets import ConstantVelocity
from encircle.paper.scenarios import paper_scenario

K1, K2 = 1.0, 1.6  # the paper's gains


@pytest.mark.parametrize("k1,k2", [(1.0, 1.6), (0.5, 3.0), (4.0, 0.3)])
def test_second_order_margin_closed_form_and_python_control(k1, k2):
    wc = lm.second_order_crossover(k1, k2)
    assert wc**4 == pytest.approx(k1 * k1 + k2 * k2 * wc * wc, rel=1e-12)
    # |L(j wc)| = 1 and the phase there, evaluated directly (independent of the formula)
    L = (k1 + 1j * k2 * wc) / (-(wc**2))
    assert abs(L) == pytest.approx(1.0, rel=1e-12)
    pm = math.pi + np.angle(L)
    assert lm.second_order_delay_margin(k1, k2) == pytest.approx(pm / wc, rel=1e-12)
    # python-control on the loop transfer function
    assert lm.delay_margin(lm.second_order_loop(k1, k2)) == pytest.approx(
        lm.second_order_delay_margin(k1, k2), rel=1e-6)


def test_second_order_margin_is_where_the_delayed_loop_goes_unstable():
    """A Pade approximant of the delay: the closed loop's poles cross the imaginary axis at
    the closed-form margin (independent of the margin computation)."""
    a_star = lm.second_order_delay_margin(K1, K2)

    def max_real(a):
        num, den = control.pade(a, 8)
        cl = control.feedback(lm.second_order_loop(K1, K2) * control.tf(num, den), 1)
        return max(np.real(control.poles(cl)))

    assert max_real(0.97 * a_star) < 0.0 < max_real(1.03 * a_star)


def test_paper_formation_modes():
    J, beta = lm.formation_jacobi(paper_scenario("A", tau=0.0))
    # square of radius 100 m, R = 300, sigma = 10: weights exp(-sigma r / R)
    w = lambda r: math.exp(-10.0 * r / 300.0)  # noqa: E731
    d = w(100.0) + 2 * w(100.0 * math.sqrt(2)) + w(200.0)
    assert beta == pytest.approx(np.full(4, w(100.0) / d))
    lams = lm.mode_gains(paper_scenario("A", tau=0.0))
    # circulant: lambda_k = (2 w_side cos(pi k / 2) + w_diag cos(pi k)) / d
    want = sorted((2 * w(100 * math.sqrt(2)) * math.cos(math.pi * k / 2)
                   + w(200.0) * math.cos(math.pi * k)) / d for k in range(4))
    assert lams == pytest.approx(want, abs=1e-12)


def test_held_messages_never_lose_stability_linearly():
    lams = lm.mode_gains(paper_scenario("A", tau=0.0))
    for lam in lams:  # Q = P: the loop is the constant -lambda, |lambda| < 1
        assert lm.delay_margin(lm.mode_loop(K1, K2, lam)) == math.inf
    assert lm.onset_age(K1, K2, lams) == math.inf


def test_extrapolated_onset_closed_form_and_python_control():
    lams = lm.mode_gains(paper_scenario("A", tau=0.0))
    want = min(lm.neutral_onset_age(K1, K2, lam) for lam in lams)
    lam = lams[np.argmax(np.abs(lams))]
    q2 = 1.0 + K2 * want + K1 * want**2 / 2.0
    assert abs(lam) * q2 == pytest.approx(1.0, rel=1e-12)
    assert lm.onset_age(K1, K2, lams, extrapolate=True) == pytest.approx(want, abs=2e-4)


def _worst_errors(latency, period=0.1, t_end=100.0):
    sc = paper_scenario("A", tau=0.0, **{"comm.period": period, "comm.latency": latency,
                                         "comm.hold": "extrapolate",
                                         "target": ConstantVelocity((10.0, 0.0))})
    r = encircle.simulate(sc, t_end=t_end)
    P = np.asarray(sc.formation.offsets)
    e = r.positions[:, :-1, :] - P[None] - r.positions[:, -1:, :]

    def swing(w):  # the errors' largest distance from their mean over the window
        return np.linalg.norm(e[w] - e[w].mean(axis=0), axis=-1).max()

    return swing((r.t > 40) & (r.t <= 60)), swing(r.t > t_end - 20)


def test_linear_onset_against_the_simulated_one():
    """The linear onset (the mean age latency + period / 2 at the neutral onset, 0.855 s of
    latency at period 0.1 s) within 0.05 s of latency of the simulated one, behind a target
    at constant velocity (which the extrapolation follows without error): 0.05 s below it
    the oscillation decays, 0.05 s above it it does not (the speed bounds keep it finite)."""
    T = 0.1
    lams = lm.mode_gains(paper_scenario("A", tau=0.0))
    onset = lm.onset_age(K1, K2, lams, extrapolate=True) - T / 2.0
    assert 0.8 < onset < 0.9
    early, late = _worst_errors(round(onset - 0.05, 3), T)
    assert late < 0.1 * early
    early, late = _worst_errors(round(onset + 0.05, 3), T)
    assert late > 0.01 and late > 0.5 * early


@pytest.mark.parametrize("period,latency", [(0.1, 0.0), (0.1, 1.0), (0.5, 0.5)])
def test_hold_offset_against_simulation(period, latency):
    """The mean along-track offset over the UAVs and the last 20 s of a run behind a target
    at 10 m/s, against the exact sampled-hold formula within 3 % (the rest: the weights move
    with the offset) and with no cross-track offset."""
    sc = paper_scenario("A", tau=0.0, **{"comm.period": period, "comm.latency": latency,
                                         "target": ConstantVelocity((10.0, 0.0))})
    r = encircle.simulate(sc, t_end=120.0)
    P = np.asarray(sc.formation.offsets)
    e = r.positions[:, :-1, :] - P[None] - r.positions[:, -1:, :]
    m = e[r.t > 100.0].mean(axis=0)
    want = lm.hold_offset(sc, (10.0, 0.0))
    assert np.all(want[:, 0] < 0.0)  # trailing
    assert m[:, 0].mean() == pytest.approx(want[:, 0].mean(), rel=0.03)
    assert np.abs(m[:, 1]).max() < 1e-6
    if latency == 0.0:  # the zero-order hold's mean age alone misses the messages' p''
        approx = lm.hold_offset(sc, (10.0, 0.0), exact=False)
        assert m[:, 0].mean() != pytest.approx(approx[:, 0].mean(), rel=0.1)


def test_bad_input():
    with pytest.raises(ValidationError, match="k2"):
        lm.second_order_delay_margin(1.0, 0.0)
    with pytest.raises(ValidationError, match="lambda"):
        lm.mode_loop(K1, K2, 1.0)
    with pytest.raises(ValidationError, match="comm.period"):
        lm.broadcast_age(0.1, 0.0)
