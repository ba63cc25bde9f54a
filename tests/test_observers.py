"""Tests of encircle.model.observers against independent references.

References: the matrix exponential of the linear error dynamics, a finely integrated
unicycle trajectory (scipy, tight tolerances) differentiated by central differences, and
hand-computed statistics.
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from encircle.errors import ValidationError
from encircle.model.observers import (
    FRACTIONAL_TAU_O,
    Observer,
    ObserverExample,
    estimation_stats,
    make_observer,
    observer_coordinates,
    observer_correction,
    observer_example,
)


@pytest.fixture(scope="module")
def runs():
    return {k: observer_example(k, t_end=20.0, dt=1e-3) for k in ("linear", "fractional")}


# ------------------------------------------------------------------ the family

def test_observer_family():
    lin = Observer.linear()
    frac = Observer.fractional(l1=2.0, l2=3.0)
    assert lin.powers == (1.0, 1.0) and lin.name == "linear" and not lin.is_finite_time
    assert frac.powers == pytest.approx((0.6, 0.2))          # eqn:nonlinObsv: 3/5, 1/5
    assert frac.tau_o == FRACTIONAL_TAU_O and frac.is_finite_time
    assert (frac.l1, frac.l2) == (2.0, 3.0)
    assert Observer(-0.2).name == "tau_o=-0.2"
    assert make_observer("linear") == lin
    assert make_observer("fractional") == Observer.fractional()
    assert make_observer(frac) is frac
    assert make_observer(None) is None
    with pytest.raises(AttributeError):
        lin.l1 = 5.0                                        # frozen


@pytest.mark.parametrize("obs", [Observer.linear(1.5, 0.5), Observer.fractional(2.0, 3.0),
                                 Observer(-0.1, 0.7, 0.9)])
def test_kernel_matches_numpy(obs):
    e = np.array([-3.0, -0.2, -1e-9, 0.0, 1e-9, 0.4, 5.0])
    c1, c2 = obs.correction(e)
    p1, p2 = obs.powers
    np.testing.assert_allclose(c1, obs.l1 * np.sign(e) * np.abs(e) ** p1, rtol=1e-14)
    np.testing.assert_allclose(c2, obs.l2 * np.sign(e) * np.abs(e) ** p2, rtol=1e-14)
    for k, ek in enumerate(e):
        k1, k2 = observer_correction(ek, obs.tau_o, obs.l1, obs.l2)
        assert k1 == pytest.approx(c1[k], rel=1e-14, abs=0)
        assert k2 == pytest.approx(c2[k], rel=1e-14, abs=0)


@pytest.mark.parametrize("kwargs,field", [
    ({"tau_o": -0.5}, "tau_o"), ({"tau_o": 0.1}, "tau_o"), ({"tau_o": float("nan")}, "tau_o"),
    ({"tau_o": -0.4, "l1": 0.0}, "l1"), ({"tau_o": -0.4, "l1": -1.0}, "l1"),
    ({"tau_o": -0.4, "l2": float("nan")}, "l2"), ({"tau_o": 0.0, "l2": float("inf")}, "l2"),
    ({"tau_o": -0.4, "l1": float("nan")}, "l1"),
])
def test_observer_validation(kwargs, field):
    with pytest.raises(ValidationError, match=field) as info:
        Observer(**kwargs)
    assert info.value.field == "observer." + field


@pytest.mark.parametrize("spec", ["quadratic", "Linear", 3, 0.0, ("linear",)])
def test_make_observer_rejects(spec):
    with pytest.raises(ValidationError, match="observer"):
        make_observer(spec)


def test_example_validation():
    with pytest.raises(ValidationError, match="kind"):
        observer_example("quadratic")
    with pytest.raises(ValidationError, match="t_end"):
        observer_example("linear", t_end=0.0)
    with pytest.raises(ValidationError, match="dt"):
        observer_example("linear", t_end=1.0, dt=-1e-3)
    with pytest.raises(ValidationError, match="dt"):
        observer_example("linear", t_end=1.0, dt=2.0)


# ------------------------------------------------------------------ the paper's example

def test_example_shapes_and_start(runs):
    for kind, ex in runs.items():
        assert isinstance(ex, ObserverExample) and ex.kind == kind
        T = ex.t.shape[0]
        assert T == 20001 and ex.t[-1] == pytest.approx(20.0)
        assert ex.states.shape == ex.estimates.shape == ex.error.shape == (T, 2)
        np.testing.assert_array_equal(ex.states[0], [1.0, -1.0])
        np.testing.assert_array_equal(ex.estimates[0], [-1.0, 1.0])
        assert ex.integrator == "rk4" and ex.dt == pytest.approx(1e-3)
    # the plant is the same in both runs
    np.testing.assert_allclose(runs["linear"].states, runs["fractional"].states, atol=0)


def test_linear_example_matches_matrix_exponential(runs):
    # eqn:linObsv with eqn:exmpDynm: e' = [[-1, 1], [-2, -1]] e, e(0) = [2, -2]
    ex = runs["linear"]
    A = np.array([[-1.0, 1.0], [-2.0, -1.0]])
    idx = np.arange(0, ex.t.size, 500)
    ref = np.array([expm(A * tk) @ [2.0, -2.0] for tk in ex.t[idx]])
    np.testing.assert_allclose(ex.error[idx], ref, atol=1e-11)
    plant = np.array([expm(np.array([[0, 1], [-1, -1.0]]) * tk) @ [1.0, -1.0]
                      for tk in ex.t[idx]])
    np.testing.assert_allclose(ex.states[idx], plant, atol=1e-11)


def test_linear_error_decays_exponentially(runs):
    ex = runs["linear"]
    m = ex.max_abs_error
    sel = (ex.t >= 2.0) & (ex.t <= 14.0)
    y = np.log(m[sel])
    slope, icpt = np.polyfit(ex.t[sel], y, 1)
    fit = slope * ex.t[sel] + icpt
    r2 = 1 - np.sum((y - fit) ** 2) / np.sum((y - y.mean()) ** 2)
    print(f"linear observer: log|e| slope = {slope:.4f} (eigenvalues -1 +- i sqrt2), "
          f"R^2 = {r2:.4f}")
    assert r2 > 0.95
    assert slope == pytest.approx(-1.0, abs=0.05)        # real part of the eigenvalues
    # exponential: a factor 100 always costs about ln(100) / 1 = 4.6 s
    gap = ex.time_to(1e-4) - ex.time_to(1e-2)
    assert gap == pytest.approx(math.log(100.0), abs=0.3)


def test_fractional_error_reaches_zero_in_finite_time(runs):
    lin, frac = runs["linear"], runs["fractional"]
    thresholds = (1e-2, 1e-3, 1e-4)
    for ex in (lin, frac):
        print(f"{ex.kind:>10}: time_to " + ", ".join(
            f"{th:g} -> {ex.time_to(th):.3f} s" for th in thresholds)
            + f"; max-abs error at t_end = {ex.max_abs_error[-1]:.2e}, "
              f"|e1|, |e2| max over t > 5: {np.abs(ex.error[ex.t > 5]).max(axis=0)}")
    t_frac = [frac.time_to(th) for th in thresholds]
    t_lin = [lin.time_to(th) for th in thresholds]
    assert all(np.isfinite(t_frac)) and all(np.isfinite(t_lin))
    # finite time: once the error is small, the last two decades take a fraction of a
    # second (vs 4.6 s for the exponential observer), and it stays below 1e-4 after
    assert t_frac[2] - t_frac[0] < 0.5
    assert t_frac[2] < 5.0 and t_frac[2] < t_lin[0]
    after = frac.t > t_frac[2] + 0.5
    assert frac.max_abs_error[after].max() < 1e-5
    # the remaining error is RK4 chatter at the non-Lipschitz point, not an observer
    # property: ~3e-9 in y1 and ~4e-6 in y2 at dt = 1e-3
    assert np.abs(frac.error[after, 0]).max() < 1e-8
    # at t = 10 the linear error is still ~1e-4, far above the settled fractional one
    k10 = np.searchsorted(lin.t, 10.0)
    assert lin.max_abs_error[k10] > 1e-5
    assert lin.max_abs_error[k10] > 10 * frac.max_abs_error[after].max()
    # ...and the linear error stays above the fractional floor until about t = 15
    floor = frac.max_abs_error[after].max()
    t_cross = lin.time_to(floor)
    print(f"linear error falls below the fractional chatter floor {floor:.2e} "
          f"at t = {t_cross:.2f} s")
    assert t_cross > 12.0


def test_fractional_floor_is_numerical():
    # chatter of a homogeneous system of degree -0.4: |e2| ~ dt^(0.6/0.4) = dt^1.5
    floors = []
    for dt in (1e-3, 1e-4):
        ex = observer_example("fractional", t_end=8.0, dt=dt)
        floors.append(np.abs(ex.error[ex.t > 5.0, 1]).max())
    ratio = floors[0] / floors[1]
    assert 10 ** 1.2 < ratio < 10 ** 1.8, ratio


def test_time_to_semantics():
    t = np.arange(6.0)
    est = np.zeros((6, 2))
    states = np.array([[1.0, 0], [0.001, 0], [0.5, 0], [0.001, 0], [0.001, 0], [0.0, 0]])
    ex = ObserverExample(t=t, states=states, estimates=est, kind="x",
                         observer=Observer.linear())
    assert ex.time_to(0.01) == 3.0          # dips at t = 1 do not count
    assert ex.time_to(10.0) == 0.0
    assert math.isnan(ObserverExample(t=t, states=states[::-1], estimates=est, kind="x",
                                      observer=Observer.linear()).time_to(0.01))
    with pytest.raises(ValidationError, match="threshold"):
        ex.time_to(0.0)


# ------------------------------------------------------------------ UAV coordinates

def _v(t):
    return 12.0 + 3.0 * np.sin(0.4 * t)


def _phi(t):
    return 0.3 * t + 0.8 * np.sin(0.25 * t)


def _phidot(t):
    return 0.3 + 0.2 * np.cos(0.25 * t)


def test_z_dot_equals_v_plus_w():
    # eqn:model: x' = v cos phi, y' = v sin phi, from (40, -25)
    sol = solve_ivp(lambda t, s: [_v(t) * np.cos(_phi(t)), _v(t) * np.sin(_phi(t))],
                    (0.0, 30.0), [40.0, -25.0], method="DOP853", rtol=1e-13, atol=1e-11,
                    dense_output=True)
    h = 1e-3
    t = np.linspace(1.0, 29.0, 2801)

    def z_at(tt):
        x, y = sol.sol(tt)
        return observer_coordinates(x, y, _phi(tt), _phidot(tt))

    z_dot = (z_at(t + h)[0] - z_at(t - h)[0]) / (2 * h)
    z, w = z_at(t)
    assert z.shape == w.shape == t.shape
    err = np.abs(z_dot - (_v(t) + w))
    print(f"z' - (v + w): max {err.max():.2e} (|w| up to {np.abs(w).max():.1f})")
    assert err.max() < 1e-5
    # the form printed in eqn:stateTrnsfmEstm (y cos phi in z, phi' on one term of w)
    # does not satisfy it
    x, y = sol.sol(t)
    xp, yp = sol.sol(t + h)
    xm, ym = sol.sol(t - h)
    z_paper = lambda x, y, tt: x * np.cos(_phi(tt)) + y * np.cos(_phi(tt))  # noqa: E731
    w_paper = y * np.cos(_phi(t)) - x * np.sin(_phi(t)) * _phidot(t)
    zd_paper = (z_paper(xp, yp, t + h) - z_paper(xm, ym, t - h)) / (2 * h)
    assert np.abs(zd_paper - (_v(t) + w_paper)).max() > 1.0


def test_observer_coordinates_broadcast():
    z, w = observer_coordinates(np.ones((3, 4)), 2.0, np.zeros(4), 0.5)
    assert z.shape == w.shape == (3, 4)
    np.testing.assert_allclose(z, 1.0)
    np.testing.assert_allclose(w, 1.0)


# ------------------------------------------------------------------ statistics

def test_estimation_stats():
    t = np.linspace(0.0, 4.0, 5)
    true = np.array([[1.0, 2.0], [1.0, 2.0], [1.0, 2.0], [1.0, 2.0], [1.0, 2.0]])
    est = true - np.array([[9.0, 9.0], [9.0, 9.0], [1.0, -2.0], [-1.0, 2.0], [1.0, 2.0]])
    s = estimation_stats(true, est, t, t_from=2.0)
    assert s["n_samples"] == 3
    np.testing.assert_allclose(s["mean"], [1.0 / 3.0, 2.0 / 3.0])
    np.testing.assert_allclose(s["rms"], [1.0, 2.0])
    np.testing.assert_allclose(s["max_abs"], [1.0, 2.0])
    assert s["mean_all"] == pytest.approx(0.5)
    assert s["rms_all"] == pytest.approx(math.sqrt(2.5))
    assert s["max_abs_all"] == 2.0
    s1 = estimation_stats(true[:, 0], est[:, 0], t)
    assert s1["mean"].shape == (1,) and s1["n_samples"] == 5
    with pytest.raises(ValidationError, match="t_from"):
        estimation_stats(true, est, t, t_from=5.0)
    with pytest.raises(ValidationError, match="est"):
        estimation_stats(true, est[:3], t)
    with pytest.raises(ValidationError, match="true"):
        estimation_stats(true[:3], est, t)
