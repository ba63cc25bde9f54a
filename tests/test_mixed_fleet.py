"""Per-UAV limits (a mixed fleet): each limit of ``[uav]`` one number or one per UAV.

Oracles: the scalar run itself (a fleet whose lists hold one value everywhere flies the
scalar run bit for bit, on every engine path); the closed form ``g tan(bank_i) / v`` of a
coordinated level turn at each sample's own speed, UAV by UAV; a plain numpy transcription
of the input saturation (written here) on random states; a brute-force search of the orbit
rate over a grid of rates and orbit phases; the scalar airframe metrics of each UAV alone.
"""

import math
from pathlib import Path

import numpy as np
import pytest

import encircle
from encircle.errors import InfeasibleSlotsWarning, ValidationError
from encircle.io.scenario_file import load_scenario
from encircle.io.scenario_table import scenario_from_json, scenario_json, same_scenario
from encircle.measure.airframe import airframe_metrics, limit_fractions
from encircle.model.orbit import auto_orbit_rate
from encircle.run.simulation import evaluate_rhs

G = 9.80665
EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "mixed-fleet.toml"

pytestmark = pytest.mark.filterwarnings("ignore:fixed slots", "ignore:UAV")

#: 2 aircraft-like UAVs, 2 multirotor-like ones
FLEET = dict(v_min=[12.0, 12.0, 1.0, 1.0], v_max=[25.0, 25.0, 15.0, 15.0],
             max_accel=[2.0, 2.0, 4.0, 4.0], max_turn_rate=[math.inf, math.inf, 1.2, 1.2],
             max_bank=[0.5236, 0.5236, math.inf, math.inf])


def base(sample_period=None, **uav):
    """Four UAVs around a target at 8 m/s, every UAV starting within every bound below."""
    init = [[-150.0, 40.0, 13.0, 0.3], [60.0, -120.0, 14.0, 2.0],
            [30.0, 90.0, 13.5, -1.0], [-40.0, -60.0, 12.5, 2.8]]
    return encircle.Scenario(initial=init, formation=encircle.Formation.regular(4, delta=60.0),
                             target=encircle.ConstantVelocity(velocity=(8.0, 3.0)),
                             controller=encircle.FractionalPower(sample_period=sample_period),
                             uav=encircle.UAVModel(**uav), name="fleet")


def _arrays(r):
    return r.positions, r.speeds, r.headings, r.inputs


SCALAR = dict(v_min=5.0, v_max=25.0, max_accel=2.0, max_turn_rate=0.4, max_bank=0.5)


@pytest.mark.parametrize("kw", [dict(), dict(path="sparse"), dict(method="rk4"),
                                dict(roll=True)], ids=["dense", "sparse", "rk4", "roll"])
def test_lists_of_one_value_fly_the_scalar_run_bit_for_bit(kw):
    kw = dict(kw)
    extra, ts = {}, None
    if kw.pop("roll", False):  # the held input and the roll-rate limit
        extra, ts = dict(max_roll_rate=0.3), 0.1
    scalar = base(ts, **SCALAR, **extra)
    listed = base(ts, **{k: [v] * 4 for k, v in {**SCALAR, **extra}.items()})
    assert listed.uav.mixed and not scalar.uav.mixed
    a = encircle.simulate(scalar, t_end=15.0, **kw)
    b = encircle.simulate(listed, t_end=15.0, **kw)
    for x, y in zip(_arrays(a), _arrays(b)):
        assert np.array_equal(x, y)
    assert np.abs(a.inputs[..., 0]).max() == pytest.approx(2.0)  # the limits act


def test_lists_of_one_value_with_the_safety_filter_fly_the_scalar_run():
    s = base(**SCALAR).replace(safety=encircle.Safety(filter="cbf"))
    m = base(**{k: [v] * 4 for k, v in SCALAR.items()}).replace(
        safety=encircle.Safety(filter="cbf"))
    for x, y in zip(_arrays(encircle.simulate(s, t_end=10.0)),
                    _arrays(encircle.simulate(m, t_end=10.0))):
        assert np.array_equal(x, y)


def test_a_batch_of_uniform_and_mixed_runs_is_each_run_alone():
    runs = [base(**SCALAR), base(**FLEET)]
    many = encircle.simulate_many(runs, t_end=10.0)
    for s, r in zip(runs, many):
        for x, y in zip(_arrays(encircle.simulate(s, t_end=10.0)), _arrays(r)):
            assert np.array_equal(x, y)


def _own_limits(r, s):
    """Each UAV within its own bounds and limits (closed forms, per UAV)."""
    n = s.n
    vmin, vmax = np.array(FLEET["v_min"]), np.array(FLEET["v_max"])
    acc, turn = np.array(FLEET["max_accel"]), np.array(FLEET["max_turn_rate"])
    bank = np.array(FLEET["max_bank"])
    v = r.speeds[:, :n]
    assert np.all(v >= vmin * (1 - 1e-12)) and np.all(v <= vmax * (1 + 1e-12))
    assert np.all(np.abs(r.inputs[..., 0]) <= acc * (1 + 1e-12))
    with np.errstate(invalid="ignore"):
        lim = np.minimum(turn, np.where(bank < 0.5 * np.pi, G * np.tan(np.where(
            bank < 0.5 * np.pi, bank, 0.0)) / v, np.inf))
    dphi = np.abs(r.inputs[..., 1])
    assert np.all(dphi <= lim * (1 + 1e-12))
    return v, dphi, lim


@pytest.mark.parametrize("path", ["dense", "sparse"])
def test_each_uav_keeps_its_own_bounds_and_limits(path):
    s = base(**FLEET)
    r = encircle.simulate(s, t_end=40.0, t_sample=0.05, path=path)
    v, dphi, lim = _own_limits(r, s)
    # the limits act, each UAV's its own: the aircraft on g tan(bank) / v, the
    # multirotors on their turn rate and on their own, larger acceleration limit
    on = dphi >= lim * (1 - 1e-12)
    assert on[:, :2].any() and on[:, 2:].any()
    np.testing.assert_allclose(dphi[:, :2][on[:, :2]],
                               (G * math.tan(0.5236) / v[:, :2])[on[:, :2]], rtol=1e-12)
    assert np.abs(r.inputs[:, 2:, 0]).max() > 2.0 + 1e-9  # beyond the aircraft's limit
    assert np.any(v[:, :2] <= 12.0 * (1 + 1e-9))  # an aircraft flew on its own v_min


def test_saturation_against_a_numpy_transcription():
    rng = np.random.default_rng(4)
    n = 4
    wide = base()  # no limits: the law's raw input (v_min 5 is below every state below)
    mixed = base(**FLEET)
    vmin, vmax = np.array(FLEET["v_min"]), np.array(FLEET["v_max"])
    checked = 0
    for k in range(40):
        st = np.column_stack([rng.uniform(-300, 300, n), rng.uniform(-300, 300, n),
                              rng.uniform(vmin, vmax), rng.uniform(-np.pi, np.pi, n)])
        if k % 4 == 0:  # some on a bound
            st[:, 2] = np.where(rng.random(n) < 0.5, vmin, vmax)
        st[:, 2] = np.maximum(st[:, 2], 5.0 + 1e-9)  # within the raw run's own bounds
        _, raw = evaluate_rhs(wide, 1.0, st, path="dense")
        for path in ("dense", "sparse"):
            _, u = evaluate_rhs(mixed, 1.0, st, path=path)
            # the transcription: |v'| <= a_i, |phi'| <= min(w_i, g tan(b_i) / v), v' = 0 at
            # a bound while pushing out (encircle.model.dynamics, each UAV its own)
            v = st[:, 2]
            dv = np.clip(raw[:, 0], -np.array(FLEET["max_accel"]), FLEET["max_accel"])
            bank = np.array(FLEET["max_bank"])
            lim = np.array(FLEET["max_turn_rate"])
            fw = bank < 0.5 * np.pi
            lim = np.where(fw, np.minimum(lim, G * np.tan(np.where(fw, bank, 0.0)) / v), lim)
            dphi = np.clip(raw[:, 1], -lim, lim)
            dv = np.where(((v >= vmax) & (dv > 0)) | ((v <= vmin) & (dv < 0)), 0.0, dv)
            np.testing.assert_allclose(u[:, 0], dv, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(u[:, 1], dphi, rtol=1e-12, atol=1e-12)
            checked += int(np.sum(np.abs(raw[:, 0]) > np.array(FLEET["max_accel"])))
    assert checked > 10  # the limits acted on many of the states


def test_validation_names_the_field_and_the_index():
    with pytest.raises(ValidationError, match=r"uav\.v_max\[2\] = -1.0 .*> 0"):
        encircle.UAVModel(v_max=[25.0, 25.0, -1.0, 15.0])
    with pytest.raises(ValidationError, match=r"uav\.max_bank\[1\] .*< 1.5708"):
        encircle.UAVModel(max_bank=[0.5, 2.0])
    with pytest.raises(ValidationError, match=r"uav\.v_min\[1\] = 30.0 .*< uav\.v_max\[1\] = 25"):
        encircle.UAVModel(v_min=[5.0, 30.0], v_max=[25.0, 25.0])
    # a list of the wrong length names both lengths
    with pytest.raises(ValidationError, match=r"uav\.v_min .*n = 4 .*it has 3"):
        base(v_min=[5.0, 5.0, 5.0])
    with pytest.raises(ValidationError, match=r"uav\.v_min has 2, uav\.v_max has 3"):
        encircle.UAVModel(v_min=[5.0, 5.0], v_max=[20.0, 20.0, 20.0])
    # the initial speeds are checked against each UAV's own bounds
    with pytest.raises(ValidationError, match=r"initial\[3\]\.v .*uav\.v_min\[3\], "
                                              r"uav\.v_max\[3\]\] = \[13, 20\]"):
        base(v_min=[5.0, 5.0, 5.0, 13.0], v_max=20.0)
    # a scalar limit is the scalar message, as before
    with pytest.raises(ValidationError, match=r"^uav\.v_min = 30.0 is out of range: must be < "
                                              r"uav\.v_max = 25$"):
        encircle.UAVModel(v_min=30.0, v_max=25.0)


def test_sweeps_and_replace_of_a_scalar_limit_keep_working():
    s = base(**FLEET)
    t = s.replace(max_accel=3.0)  # one number again, for every UAV
    assert t.uav.max_accel == 3.0 and t.uav.mixed  # (the other lists stay)
    assert base().replace(v_max=30.0).uav.v_max == 30.0


def test_file_and_json_round_trip(tmp_path):
    s = load_scenario(EXAMPLE).scenario
    assert s.uav.mixed and s.uav.max_turn_rate[0] == math.inf
    back = scenario_from_json(scenario_json(s))
    assert same_scenario(back, s) and back.uav == s.uav
    # a saved result loads back the same per-UAV limits
    r = encircle.simulate(s, t_end=2.0)
    r.save(tmp_path / "r.nc")
    loaded = encircle.Result.load(tmp_path / "r.nc")
    assert loaded.scenario.uav == s.uav
    assert loaded.params["max_bank"][3] is None  # no limit, as JSON writes it


def test_orbit_rate_of_a_mixed_fleet_against_a_brute_force_search():
    s = load_scenario(EXAMPLE).scenario
    off = s.formation.offsets
    r = np.hypot(off[:, 0], off[:, 1])
    vmin, vmax = s.uav.per_uav("v_min", 6), s.uav.per_uav("v_max", 6)
    got = auto_orbit_rate(r, [5.0], vmin, vmax)
    # brute force: the least rate on a fine grid at which every slot's speed |s + w r e|
    # stays within its own UAV's bounds at every phase
    th = np.linspace(0.0, 2 * np.pi, 721)
    ok_rates = []
    for w in np.linspace(0.0, 0.2, 20001):
        sp = np.hypot(5.0 - w * r[:, None] * np.sin(th), w * r[:, None] * np.cos(th))
        if np.all((sp >= vmin[:, None] - 1e-9) & (sp <= vmax[:, None] + 1e-9)):
            ok_rates.append(w)
            break
    assert ok_rates and got == pytest.approx(ok_rates[0], abs=1e-5)
    assert got == pytest.approx(17.0 / 200.0)  # (v_min + s) / r of the aircraft
    # a uniform fleet's rate is the scalar function's, bit for bit
    assert auto_orbit_rate(r, [5.0], np.full(6, 12.0), np.full(6, 25.0)) == \
        auto_orbit_rate(r, [5.0], 12.0, 25.0)


def test_airframe_metrics_per_uav_are_each_uav_alone():
    s = base(**FLEET)
    r = encircle.simulate(s, t_end=30.0, t_sample=0.05)
    v, u = r.speeds[:, :4], r.inputs
    turn, acc = limit_fractions(r.t, v, u, FLEET["max_accel"], FLEET["max_turn_rate"],
                                FLEET["max_bank"])
    for i in range(4):
        one = airframe_metrics(r.t, v[:, [i]], u[:, [i]], FLEET["max_accel"][i],
                               FLEET["max_turn_rate"][i], FLEET["max_bank"][i])
        assert turn[i] == pytest.approx(one["time_on_turn_limit"], abs=1e-15)
        assert acc[i] == pytest.approx(one["time_on_accel_limit"], abs=1e-15)
    m = encircle.metrics(r)
    assert m["time_on_turn_limit"] == pytest.approx(turn.max(), abs=1e-15)
    assert m["time_on_accel_limit"] == pytest.approx(acc.max(), abs=1e-15)
    assert turn.max() > 0 and acc.max() > 0


def test_batch_metrics_equal_the_result_metrics():
    from encircle.run.batch_metrics import simulate_metrics

    s = base(**FLEET)
    r = encircle.simulate(s, t_end=20.0)
    m = encircle.metrics(r)
    b, _ = simulate_metrics([s], t_end=20.0)
    for k in ("time_on_bound", "max_time_on_bound", "time_on_turn_limit",
              "time_on_accel_limit", "final_error"):
        assert b[k][0] == pytest.approx(m[k], rel=1e-12, abs=1e-12), k


def test_the_example_runs_and_plots(tmp_path):
    from encircle.cli import main

    assert main(["run", str(EXAMPLE), "--out", str(tmp_path), "--quiet",
                 "--set", "t_end=20"]) == 0
    assert any(tmp_path.glob("*.png"))


def test_each_uav_keeps_its_own_roll_rate_limit():
    roll, ts = math.radians(30.0), 0.1
    # the paper's set A, bank-limited, a small |v'| (the bank drifts little between
    # samples): UAVs 0 and 2 roll-rate limited, 1 and 3 not
    s = encircle.paper_scenario("A", -0.1).replace(
        max_bank=math.radians(30.0), sample_period=ts, max_accel=0.05,
        max_roll_rate=[roll, math.inf, roll, math.inf])
    r = encircle.simulate(s, t_end=40.0, t_sample=ts)
    step = np.abs(np.diff(np.arctan(r.speeds[:, :-1] * r.inputs[..., 1] / G), axis=0))
    assert step[:, [0, 2]].max() <= roll * ts * 1.02
    assert step[:, [0, 2]].max() >= roll * ts * 0.9  # the limit acts on them
    assert step[:, [1, 3]].max() > 3 * roll * ts  # and not on the others


@pytest.mark.parametrize("path", ["dense", "sparse"])
def test_the_real_conditions_law_keeps_each_uavs_own_limits(path):
    # messages every 0.1 s, 0.2 s late, 10 % lost: the real-conditions law
    s = base(**FLEET).replace(comm=encircle.Comm(period=0.1, latency=0.2, loss=0.1, seed=2))
    assert s.conditioned
    r = encircle.simulate(s, t_end=30.0, t_sample=0.05, path=path)
    _, dphi, lim = _own_limits(r, s)
    assert np.any(dphi[:, :2] >= lim[:, :2] * (1 - 1e-12))  # the aircraft's bank limit acts


def test_slot_warnings_name_the_uav_whose_limits_the_slot_exceeds():
    # the target at 14 m/s: fixed slots at 14 m/s are within the aircraft's [12, 25] and
    # beyond nobody's but the last UAV's v_max of 13 m/s
    init = [[-100.0, 0.0, 14.0, 0.0], [0.0, 100.0, 14.0, 0.0], [100.0, 0.0, 12.5, 0.0]]
    s = encircle.Scenario(initial=init, formation=encircle.Formation.regular(3, delta=60.0),
                          target=encircle.ConstantVelocity(velocity=(14.0, 0.0)),
                          uav=encircle.UAVModel(v_min=[12.0, 12.0, 1.0],
                                                v_max=[25.0, 25.0, 13.0]))
    with pytest.warns(InfeasibleSlotsWarning) as rec:
        encircle.simulate(s, t_end=1.0)
    said = [str(w.message) for w in rec]
    assert len(said) == 1 and said[0].startswith("UAV 3's slot") and "uav.v_max[2] = 13" in said[0]


def test_the_model_page_numbers():
    """docs/model.md, "A mixed fleet": time to formation, final error, time on the limits."""
    s = load_scenario(EXAMPLE).scenario
    r = encircle.simulate(s, t_end=200.0)
    m = encircle.metrics(r)
    assert m["convergence_time"] == pytest.approx(36.0, abs=0.05)
    assert m["final_error"] == pytest.approx(1.7e-6, rel=0.05)
    turn, acc = limit_fractions(r.t, r.speeds[:, :6], r.inputs, s.uav.max_accel,
                                s.uav.max_turn_rate, s.uav.max_bank)
    np.testing.assert_allclose(100 * turn, [4.4, 5.2, 6.5, 0.0, 0.6, 0.4], atol=0.05)
    np.testing.assert_allclose(100 * acc, [4.3, 7.3, 9.5, 0.7, 1.2, 1.4], atol=0.05)
    # seconds on a speed bound, UAV by UAV (as time_on_bound: both ends of an interval on it)
    v = r.speeds[:, :6]
    lo, hi = s.uav.per_uav("v_min", 6), s.uav.per_uav("v_max", 6)
    tol = 1e-6 * np.maximum(1.0, hi)
    on = (v <= lo + tol) | (v >= hi - tol)
    secs = ((on[1:] & on[:-1]) * np.diff(r.t)[:, None]).sum(axis=0)
    np.testing.assert_allclose(secs, [17.7, 12.1, 6.8, 2.2, 30.4, 16.1], atol=0.05)
    assert m["max_time_on_bound"] == pytest.approx(secs.max())
    late = r.t >= 40.0  # in formation: each UAV within its own bounds, on no limit
    v = r.speeds[late, :6]
    np.testing.assert_allclose(v.min(axis=0), [12.0] * 3 + [1.8] * 3, atol=1e-3)
    np.testing.assert_allclose(v.max(axis=0), [22.0] * 3 + [11.8] * 3, atol=1e-3)
