"""Lost messages and the law's power under held messages (encircle.measure.linear_margin): the
age of the message in use against a Monte-Carlo of the comm model's own draws, and the steady
offsets behind a target at 10 m/s against simulations of the paper's set A."""

from __future__ import annotations

import numpy as np
import pytest

import encircle
from encircle.errors import ValidationError
from encircle.measure import linear_margin as lm
from encircle.model.comm import delivered
from encircle.model.targets import ConstantVelocity
from encircle.paper.scenarios import paper_scenario

V = (10.0, 0.0)


def _lags(loss, jitter, period, reads=12000, links=((0, 1), (1, 0), (2, 3))):
    """The lag ``m - k`` of the newest message in the inbox at read ``m``, from the comm
    model's own delivery draws (independent of the engine and of the formula)."""
    out = []
    for i, j in links:
        for m in range(40, 40 + reads):
            k = m
            while not delivered(11, k, i, j, m, loss, jitter, period):
                k -= 1
            out.append(m - k)
    return np.array(out)


@pytest.mark.parametrize("loss,jitter", [(0.1, 0.0), (0.3, 0.0), (0.5, 0.0), (0.3, 0.25)])
def test_missed_reads_against_the_comm_draws(loss, jitter):
    T = 0.1
    K = _lags(loss, jitter, T)
    want = lm.missed_reads(T, loss, jitter)
    if jitter == 0.0:
        assert want == pytest.approx(loss / (1.0 - loss), rel=1e-12)
    assert K.mean() == pytest.approx(want, abs=0.02 + 0.03 * want)
    pmf = lm.read_lag_pmf(T, loss, jitter)
    assert pmf.sum() == pytest.approx(1.0, abs=1e-12)
    hist = np.bincount(K, minlength=len(pmf))[:5] / len(K)
    assert hist == pytest.approx(pmf[:5], abs=0.02)


def test_ages_closed_forms():
    L, T, p = 0.2, 0.1, 0.3
    assert lm.expected_age(L, T, p) == pytest.approx(L + T / 2 + T * p / (1 - p), rel=1e-12)
    held, sent = lm.power_mean_ages(L, T, 1.0, p)
    assert held == pytest.approx(lm.expected_age(L, T, p), rel=1e-12)
    assert sent == pytest.approx(lm.broadcast_age(L, T) + T * p / (1 - p), rel=1e-12)
    # the alpha-power mean against a plain Monte-Carlo of the ages L + T (u + K)
    rng = np.random.default_rng(3)
    a = L + T * (rng.random(400000) + rng.geometric(1 - p, 400000) - 1)
    for alpha in (0.6, 1.4):
        held, _ = lm.power_mean_ages(L, T, alpha, p)
        assert held == pytest.approx(np.mean(a**alpha) ** (1 / alpha), rel=2e-3)
        assert (held > lm.expected_age(L, T, p)) == (alpha > 1.0)  # Jensen


def _offset(tau, loss, latency=0.2, t_end=120.0, t_from=40.0):
    sc = paper_scenario("A", tau=tau, **{"comm.period": 0.1, "comm.latency": latency,
                                         "comm.loss": loss, "target": ConstantVelocity(V)})
    r = encircle.simulate(sc, t_end=t_end)
    P = np.asarray(sc.formation.offsets)
    e = r.positions[:, :-1, :] - P[None] - r.positions[:, -1:, :]
    return e[r.t > t_from].mean(axis=0), sc


@pytest.mark.parametrize("loss", [0.1, 0.3, 0.5])
def test_hold_offset_under_loss_against_simulation(loss):
    """tau = 0: the exact sampled-hold offset at the ages lengthened by period * loss / (1 -
    loss), within 2 % of the mean along-track offset over the UAVs and 40-120 s."""
    m, sc = _offset(0.0, loss)
    want = lm.hold_offset(sc, V, loss=loss)[:, 0].mean()
    assert m[:, 0].mean() == pytest.approx(want, rel=0.02)
    assert m[:, 0].mean() < lm.hold_offset(sc, V)[:, 0].mean()  # loss adds to the offset


@pytest.mark.parametrize("tau", [-0.2, 0.2])
def test_power_balance_against_simulation(tau):
    """tau != 0, half the messages lost: the quasi-static balance with the ages' power means
    within 1.5 % of the simulated mean along-track offset, the offset beyond tau = 0's for
    tau > 0 and short of it for tau < 0 (the paper's square: (1 - beta) / beta < 1)."""
    m, sc = _offset(tau, 0.5)
    sim = m[:, 0].mean()
    want = lm.balance_offset(sc, V, loss=0.5)
    assert sim == pytest.approx(want[:, 0].mean(), rel=0.015)
    assert np.abs(m[:, 0] - want[:, 0]).max() < 0.05 * abs(sim)  # each UAV
    lin = lm.hold_offset(sc, V, loss=0.5)[:, 0].mean()
    assert (sim < lin) == (tau > 0.0)


def test_uniform_balance_closed_form():
    """The square's closed form against the balance solved with the weights moving, at a
    speed where they barely move, and against hold_offset at tau = 0."""
    for tau in (-0.2, 0.0, 0.3):
        sc = paper_scenario("A", tau=tau, **{"comm.period": 0.1, "comm.latency": 0.5,
                                             "comm.loss": 0.2})
        v = (1e-3, 0.0)
        u = lm.uniform_balance_offset(sc, v, loss=0.2)
        b = lm.balance_offset(sc, v, loss=0.2)
        assert b[:, 0] == pytest.approx(np.full(4, u[0]), rel=1e-4)
        assert u[1] == 0.0
        if tau == 0.0:
            assert u[0] == pytest.approx(lm.hold_offset(sc, v, loss=0.2)[0, 0], rel=1e-12)
        # homogeneous: the offset is proportional to the speed at every tau
        assert lm.uniform_balance_offset(sc, (3e-3, 0.0), loss=0.2)[0] == pytest.approx(
            3.0 * u[0], rel=1e-12)


def test_bad_input():
    with pytest.raises(ValidationError, match="comm.loss"):
        lm.missed_reads(0.1, 1.0)
    with pytest.raises(ValidationError, match="comm.period"):
        lm.expected_age(0.1, 0.0)
    with pytest.raises(ValidationError, match="alpha"):
        lm.power_mean_ages(0.1, 0.1, 0.0)
