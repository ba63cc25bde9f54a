"""The metrics that see a steady offset (``window_rms_error``, ``time_in_formation``,
``offset_along``, ``offset_cross``, ``offset_radial``) against a closed form and a dense numpy
transcription.

Closed form (derived here, not taken from encircle): under a constant wind ``w`` and the
linear law (``tau = 0``, ``eqn:controllerCJ`` with ``alpha1 = alpha2 = 1``), a target at
constant velocity ``v_t``, the steady state has every UAV at ground velocity ``v_t``, so its
measured (air-relative) velocity is ``v_t - w``; UAV-UAV terms vanish for a rigid shift ``e``
of the formation, and the target term ``k1 e + k2 (v_t - w - v_t) = 0`` gives
``e = (k2 / k1) w``. In the target's frame (unit ``u = v_t / |v_t|``, left normal ``n``):
along ``= e . u``, cross ``= e . n``; each UAV's error is ``|e|``.
"""

import numpy as np
import pytest

import encircle
from encircle.measure.metrics import OFFSET_METRICS, held_slots
from encircle.model.targets import ConstantVelocity
from encircle.model.wind import Wind
from encircle.run.batch_metrics import simulate_metrics

W = np.array([2.0, -1.0])


def _windy(v_t):
    a = encircle.paper_scenario("A", 0.0)
    return a.replace(wind=Wind(velocity=tuple(W)), target=ConstantVelocity(tuple(v_t)))


@pytest.fixture(scope="module")
def windy_runs():
    vts = [(12.0, 0.0), (0.0, 12.0), (-6.0, 6.0)]
    scen = [_windy(v) for v in vts]
    res = [encircle.simulate(s, t_end=120.0, t_sample=0.1) for s in scen]
    batch, _ = simulate_metrics(scen, t_end=120.0, t_sample=0.1)
    return vts, res, batch


def test_constant_wind_offset_has_the_closed_form(windy_runs):
    vts, res, batch = windy_runs
    for i, (v_t, r) in enumerate(zip(vts, res)):
        k1, k2 = r.params["k1"], r.params["k2"]
        e = (k2 / k1) * W
        u = np.asarray(v_t) / np.hypot(*v_t)
        nrm = np.array([-u[1], u[0]])
        m = r.metrics()
        assert m["offset_along"] == pytest.approx(e @ u, abs=1e-6), v_t
        assert m["offset_cross"] == pytest.approx(e @ nrm, abs=1e-6), v_t
        assert m["window_rms_error"] == pytest.approx(np.hypot(*e), abs=1e-6)
        # radial: each UAV's distance from the target beyond its slot's, for the shift e
        off = r.offsets
        want = np.mean(np.hypot(*(off + e).T) - np.hypot(*off.T))
        assert m["offset_radial"] == pytest.approx(want, abs=1e-6)
        # the error sits above 1 m to the end: never "in formation" once settled
        assert m["time_in_formation"] < 0.05 and np.isnan(m["convergence_time"])
        for k in OFFSET_METRICS:  # the batch path: the same numbers
            assert batch[k][i] == m[k], k


def _dense(r, threshold, window):
    """The offset metrics from the Result's arrays with np.trapezoid (no reslot, no drops)."""
    t, e = r.t, r.formation_error.max(axis=1)
    sel = t >= t[-1] - window
    tw = t[sel]
    rms = np.sqrt(np.trapezoid(e[sel] ** 2, tw) / (tw[-1] - tw[0]))
    frac = np.trapezoid((e < threshold).astype(float), t) / (t[-1] - t[0])
    d = (r.positions[:, :-1] - r.positions[:, -1:] - r.offsets).mean(axis=1)  # (T, 2)
    _, v_t, _ = r.scenario.target.sample(t)
    u = v_t / np.hypot(v_t[:, 0], v_t[:, 1])[:, None]
    along = np.trapezoid(np.sum(d * u, axis=1)[sel], tw) / (tw[-1] - tw[0])
    cross = np.trapezoid((d[:, 1] * u[:, 0] - d[:, 0] * u[:, 1])[sel], tw) / (tw[-1] - tw[0])
    return rms, frac, along, cross


@pytest.mark.parametrize("window", [5.0, 20.0, 1000.0])
def test_offset_metrics_equal_a_dense_transcription(window):
    a = encircle.paper_scenario("B", 0.1)  # a manoeuvring target: the frame turns
    r = encircle.simulate(a, t_end=40.0, t_sample=0.1)
    m = r.metrics(threshold=2.0, window=window)
    rms, frac, along, cross = _dense(r, 2.0, window)
    assert m["window_rms_error"] == pytest.approx(rms, rel=1e-10)
    assert m["time_in_formation"] == pytest.approx(frac, rel=1e-10)
    assert 0.0 < frac < 1.0
    assert m["offset_along"] == pytest.approx(along, rel=1e-9, abs=1e-12)
    assert m["offset_cross"] == pytest.approx(cross, rel=1e-9, abs=1e-12)
    got, _ = simulate_metrics([a], t_end=40.0, t_sample=0.1, threshold=2.0, window=window)
    for k in OFFSET_METRICS:
        assert got[k][0] == m[k], k


def test_held_slots_follow_the_reslot():
    from encircle.model.faults import Fault, Faults

    off = encircle.Formation(n=4, delta=80.0).offsets
    fs = Faults(faults=(Fault(uav=2, t=5.0, kind="drop"),), reslot="redistribute")
    t = np.linspace(0.0, 10.0, 11)
    rec = [{"uav": 2, "t": 5.0, "kind": "drop"}]
    sl = held_slots(t, off, rec, "redistribute")
    new = fs.offsets_over_time(off)[1][1]
    assert np.array_equal(sl[t < 5.0], np.broadcast_to(off, (5, 4, 2)))
    assert np.array_equal(sl[t >= 5.0], np.broadcast_to(new, (6, 4, 2)))
    assert not np.allclose(new, off)
    assert np.array_equal(held_slots(t, off, rec, "none"), np.broadcast_to(off, (11, 4, 2)))


def test_window_must_be_positive():
    r = encircle.simulate(encircle.paper_scenario("A", 0.0), t_end=2.0)
    with pytest.raises(ValueError, match="window"):
        r.metrics(window=0.0)
