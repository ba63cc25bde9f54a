"""The airframe's limits: a bank-angle limit (turn rate ``g tan(max_bank) / v``), a roll-rate
limit on the held bank command, and the metrics of time on each limit and the peak roll rate.

Oracles: the closed form ``g tan(phi_max) / v`` of a coordinated level turn at each sample's
own speed; a plain numpy transcription of the metrics' definitions (written here, not the
package's); the per-run metrics for the batch path.
"""

import math
from pathlib import Path

import numpy as np
import pytest

import encircle
from encircle.errors import ValidationError
from encircle.measure.metrics import METRICS
from encircle.run.batch_metrics import simulate_metrics

G = 9.80665
BANK = math.radians(30.0)

#: the hard turn's target stands still: its fixed slot is slower than v_min, which a run warns
#: about (the limits, not the formation, are under test here)
pytestmark = pytest.mark.filterwarnings("ignore:fixed slots")


def hard_turn(v0, **kw):
    """One UAV 100 m out, flying away from a target that stands at the origin (heard at any
    distance): the law demands a hard turn back. A tiny ``max_accel`` keeps the speed at
    ``v0``."""
    return encircle.Scenario(initial=[[0.0, 100.0, v0, 0.5 * math.pi]],
                             formation=encircle.Formation.regular(1, delta=50.0),
                             target=encircle.ConstantVelocity(velocity=(0.0, 0.0)),
                             graph=encircle.Graph(target_link="broadcast"),
                             uav=encircle.UAVModel(v_min=5.0, v_max=30.0, max_accel=1e-6,
                                                   **kw), name=f"turn {v0}")


def closed_form(v, bank=BANK):
    return G * math.tan(bank) / v


@pytest.mark.parametrize("v0", [8.0, 12.0, 18.0, 25.0])
def test_bank_limited_turn_rate_is_g_tan_bank_over_v(v0):
    r = encircle.simulate(hard_turn(v0, max_bank=BANK), t_end=20.0, t_sample=0.05)
    v, dphi = r.speeds[:, 0], np.abs(r.inputs[:, 0, 1])
    lim = G * np.tan(BANK) / v
    assert np.all(dphi <= lim * (1 + 1e-12))
    on = dphi >= lim * (1 - 1e-12)
    assert on.mean() > 0.1  # the law asks more: the limit acts for a good part of the turn
    np.testing.assert_allclose(dphi[on], lim[on], rtol=1e-13)
    assert dphi.max() == pytest.approx(closed_form(v0), rel=1e-5)  # v stays at v0
    # the same run without the limit turns harder: the limit is what bounds it
    free = encircle.simulate(hard_turn(v0), t_end=20.0, t_sample=0.05)
    assert np.abs(free.inputs[:, 0, 1]).max() > 2 * closed_form(v0)


def test_a_tighter_turn_rate_limit_wins_over_the_bank():
    cap = 0.5 * closed_form(12.0)
    r = encircle.simulate(hard_turn(12.0, max_bank=BANK, max_turn_rate=cap), t_end=10.0)
    assert np.abs(r.inputs[..., 1]).max() == pytest.approx(cap, rel=1e-12)


def paper_a(**kw):
    return encircle.paper_scenario("A", -0.1).replace(max_bank=BANK, **kw)


@pytest.mark.parametrize("case", ["dense", "sparse", "rk4", "held", "conditions",
                                  "sparse_conditions", "safety_filter",
                                  "sparse_safety_filter"])
def test_every_engine_path_applies_the_bank_limit(case):
    kw, run = {}, {}
    if case.startswith("sparse"):
        run["path"] = "sparse"
        case = case.removeprefix("sparse_")
    if case == "rk4":
        run.update(method="rk4", dt=0.01)
    elif case == "held":
        kw["sample_period"] = 0.1
    elif case == "conditions":
        kw["comm"] = encircle.Comm(period=0.1, latency=0.1)
    elif case == "safety_filter":
        kw["safety"] = encircle.Safety(filter="cbf")
    r = encircle.simulate(paper_a(**kw), t_end=30.0, t_sample=0.05, **run)
    v, dphi = r.speeds[:, :-1], np.abs(r.inputs[..., 1])
    lim = G * np.tan(BANK) / v
    assert np.all(dphi <= lim * (1 + 1e-12)), case
    assert np.mean(dphi >= lim * (1 - 1e-9)) > 0.02, case
    assert r.metrics()["time_on_turn_limit"] > 0.02


def test_no_bank_limit_is_bit_for_bit_the_default_run(tmp_path):
    base = encircle.paper_scenario("A", -0.1)
    f = tmp_path / "s.toml"
    f.write_text('initial = [[18.2249, 71.4778, 8.0, 0.0], [-11.6509, 97.6854, 8.5, 0.7854]]\n'
                 "[uav]\nmax_bank = inf\nmax_roll_rate = inf\n")
    uav = encircle.load_scenario(f).scenario.uav
    assert uav.max_bank == uav.max_roll_rate == math.inf
    f.write_text('initial = [[18.2249, 71.4778, 8.0, 0.0], [-11.6509, 97.6854, 8.5, 0.7854]]\n'
                 "[uav]\nmax_bank = 0.5236\nmax_roll_rate = 0.35\n"
                 "[controller]\nsample_period = 0.1\n")
    uav = encircle.load_scenario(f).scenario.uav
    assert (uav.max_bank, uav.max_roll_rate) == (0.5236, 0.35)
    off = base.replace(max_bank=math.inf, max_roll_rate=math.inf)
    for kw in ({}, {"sample_period": 0.1}):
        a = encircle.simulate(base.replace(**kw), t_end=40.0)
        b = encircle.simulate(off.replace(**kw), t_end=40.0)
        for x, y in ((a.positions, b.positions), (a.speeds, b.speeds), (a.inputs, b.inputs)):
            assert np.array_equal(x, y)
    # and the paper's numbers of docs/getting-started.md, which the engine printed before the
    # limits existed
    m = encircle.simulate(base, t_end=150.0).metrics()
    assert f"{m['peak_dphi']:g}" == "13.2272" and f"{m['final_error']:g}" == "6.50862e-12"


def test_limits_are_validated():
    for bad in (0.0, -0.1, 0.5 * math.pi, 2.0, math.nan):
        with pytest.raises(ValidationError, match="uav.max_bank"):
            encircle.UAVModel(max_bank=bad)
    with pytest.raises(ValidationError, match="uav.max_roll_rate"):
        encircle.UAVModel(max_roll_rate=0.0)
    # a roll-rate limit needs a control period: it acts on the held bank command
    with pytest.raises(ValidationError, match="uav.max_roll_rate.*controller.sample_period"):
        encircle.paper_scenario("A", -0.1).replace(max_roll_rate=0.5)
    encircle.paper_scenario("A", -0.1).replace(max_roll_rate=0.5, sample_period=0.1)


def bank_of(r):
    return np.arctan(r.speeds[:, :-1] * r.inputs[..., 1] / G)


def test_roll_rate_limit_bounds_the_bank_command_step():
    roll, ts = math.radians(30.0), 0.1
    # a small |v'| keeps the bank's drift between samples (the held phi' at a changing
    # speed) below 2 % of the limit
    s = paper_a(sample_period=ts, max_accel=0.05)
    limited = encircle.simulate(s.replace(max_roll_rate=roll), t_end=40.0, t_sample=ts)
    free = encircle.simulate(s, t_end=40.0, t_sample=ts)
    step = np.abs(np.diff(bank_of(limited), axis=0))
    assert step.max() <= roll * ts * 1.02
    assert step.max() >= roll * ts * 0.9  # the limit acts
    assert np.abs(np.diff(bank_of(free), axis=0)).max() > 3 * roll * ts
    m, mf = limited.metrics(), free.metrics()
    assert m["peak_roll_rate"] == pytest.approx(step.max() / ts, rel=1e-12)
    assert m["peak_roll_rate"] <= roll * 1.02 < mf["peak_roll_rate"] / 3
    # the bank never passes its own limit either
    assert np.abs(bank_of(limited)).max() <= BANK * (1 + 1e-9)


def oracle(r, ts=0.0):
    """The airframe metrics transcribed from their documentation, with plain loops."""
    t, v, u = r.t, r.speeds[:, :-1], r.inputs
    p = r.params
    mt = math.inf if p["max_turn_rate"] is None else p["max_turn_rate"]
    mb = math.inf if p["max_bank"] is None else p["max_bank"]
    ma = math.inf if p["max_accel"] is None else p["max_accel"]
    T, n = v.shape
    turn, accel, roll = 0.0, 0.0, 0.0
    for i in range(n):
        on_t = np.zeros(T)
        on_a = np.zeros(T)
        for k in range(T):
            lim = mt
            if mb < math.pi / 2:
                lim = min(mt, G * math.tan(mb) / v[k, i])
            on_t[k] = math.isfinite(lim) and abs(u[k, i, 1]) >= (1 - 1e-9) * lim
            on_a[k] = math.isfinite(ma) and abs(u[k, i, 0]) >= (1 - 1e-9) * ma
        dur = t[-1] - t[0]
        turn = max(turn, sum((on_t[k] + on_t[k + 1]) / 2 * (t[k + 1] - t[k])
                             for k in range(T - 1)) / dur)
        accel = max(accel, sum((on_a[k] + on_a[k + 1]) / 2 * (t[k + 1] - t[k])
                               for k in range(T - 1)) / dur)
        for k in range(T - 1):
            b0 = math.atan(v[k, i] * u[k, i, 1] / G)
            b1 = math.atan(v[k + 1, i] * u[k + 1, i, 1] / G)
            roll = max(roll, abs(b1 - b0) / max(t[k + 1] - t[k], ts))
    return {"time_on_turn_limit": turn, "time_on_accel_limit": accel, "peak_roll_rate": roll}


@pytest.mark.parametrize("kw,ts", [({}, 0.0), ({"max_accel": 2.0, "max_turn_rate": 0.6}, 0.0),
                                   ({"sample_period": 0.1, "max_roll_rate": 0.5,
                                     "max_accel": 3.0}, 0.1)])
def test_metrics_against_a_numpy_transcription(kw, ts):
    r = encircle.simulate(paper_a(**kw), t_end=30.0, t_sample=0.05)
    got, want = r.metrics(), oracle(r, ts)
    for k, w in want.items():
        assert got[k] == pytest.approx(w, rel=1e-12, abs=1e-15), k
        assert k in METRICS and METRICS[k].description
    assert got["time_on_turn_limit"] > 0.0
    if "max_accel" in kw:
        assert got["time_on_accel_limit"] > 0.0
    # no limit at all: never on one
    m0 = encircle.simulate(encircle.paper_scenario("A", -0.1), t_end=10.0).metrics()
    assert m0["time_on_turn_limit"] == m0["time_on_accel_limit"] == 0.0


def test_batch_path_equals_result_metrics():
    base = encircle.paper_scenario("A", -0.1)
    scen = [base, paper_a(max_accel=2.0), paper_a(sample_period=0.1, max_roll_rate=0.5),
            paper_a(max_turn_rate=0.4, comm=encircle.Comm(period=0.1)),
            encircle.paper_scenario("B", 0.0).replace(max_bank=math.radians(20.0))]
    got, runs = simulate_metrics(scen, t_end=30.0)
    for j, run in enumerate(runs):
        m = run.result().metrics()
        for k in METRICS:
            assert (got[k][j] == m[k]) or (np.isnan(got[k][j]) and np.isnan(m[k])), (j, k)
    assert got["time_on_turn_limit"][0] == 0.0 and got["time_on_turn_limit"][1] > 0.0
    assert got["time_on_accel_limit"][1] > 0.0


def test_the_model_page_numbers():
    """docs/model.md, "Airframe limits": set A at tau = -0.1, 30 degree bank, 0.1 s period."""
    page = " ".join((Path(__file__).resolve().parents[1] / "docs" / "model.md")
                    .read_text(encoding="utf-8").split())
    s = paper_a(sample_period=0.1)
    free = encircle.simulate(s, t_end=150.0, t_sample=0.1).metrics()
    lim = encircle.simulate(s.replace(max_roll_rate=math.radians(30.0)), t_end=150.0,
                            t_sample=0.1).metrics()
    a, b = math.degrees(free["peak_roll_rate"]), math.degrees(lim["peak_roll_rate"])
    assert f"asks for roll rates up to {a:.0f}°/s" in page
    assert f"with `max_roll_rate` at 30°/s its peak is {b:.0f}°/s" in page
    assert lim["final_error"] < 1e-2  # it still forms
