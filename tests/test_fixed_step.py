"""The one fixed-step RK4 helper against closed forms: the harmonic oscillator and its
fourth-order convergence, and output times that are not multiples of the step."""

import numpy as np
from numba import njit

from encircle.numerics.fixed_step import rk4


@njit
def _oscillator(x, p, out):
    # x'' = -w^2 x
    out[0] = x[1]
    out[1] = -p[0] ** 2 * x[0]


def _error(dt, w=2.0, t_end=3.0):
    t = np.linspace(0.0, t_end, 7)
    x = rk4(_oscillator, np.array([1.0, 0.0]), t, dt, np.array([w]))
    exact = np.stack([np.cos(w * t), -w * np.sin(w * t)], -1)
    return np.abs(x - exact).max(), x


def test_rk4_matches_the_closed_form_to_fourth_order():
    e1, x = _error(0.01)
    e2, _ = _error(0.005)
    assert x.shape == (7, 2) and e1 < 1e-7
    assert 14.0 < e1 / e2 < 18.0          # halving the step divides the error by 2^4


def test_rk4_uneven_output_times_and_repeats():
    t = np.array([0.0, 0.013, 0.013, 0.5, 1.7])
    x = rk4(_oscillator, np.array([1.0, 0.0]), t, 1e-3, np.array([1.0]))
    np.testing.assert_allclose(x[:, 0], np.cos(t), atol=1e-12)
    np.testing.assert_array_equal(x[1], x[2])
