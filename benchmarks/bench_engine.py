"""W1: the paper's ten runs (sets A and B x five tau, 150 s, sampled every 0.1 s), several
ways, measured in one run on this machine, with each way's accuracy against a tight
reference: encircle (its finite-time tails solved exactly, the default, and integrated), a
plain compiled adaptive Dormand-Prince on the same model (``plain_dopri.py``: issue 30's
baseline), a numpy per-agent RK4 loop and scipy's ``solve_ivp``.

    python benchmarks/bench_engine.py [--quick]

Prints a table of wall times, ratios and worst position errors, then the time of a fresh
process's first ``simulate``. ``--quick`` times the numpy RK4 baseline over 15 s (scaled).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time

import numpy as np

import encircle
from encircle.model.integrator import Adaptive
from encircle.paper.reference import ReferenceModel

sys.path.insert(0, str(__import__("pathlib").Path(__file__).resolve().parent))
from plain_dopri import run_all as plain_dopri  # noqa: E402  (this folder's baseline)

T_END = 150.0


def best_of(fn, repeats):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def fresh_process_first_simulate() -> tuple[float, float]:
    code = ("import time; t0 = time.perf_counter(); import encircle; t1 = time.perf_counter(); "
            "encircle.simulate(encircle.paper_scenario('A', -0.1)); t2 = time.perf_counter(); "
            "print(t1 - t0, t2 - t1)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    imp, first = map(float, out.stdout.split())
    return imp, first


def observer_in_the_loop():
    """Set A (tau = -0.1) with the fractional observer in the loop (``speed_source =
    "observer"``), 150 s at the defaults, best of 5, against the same run with the true
    speeds measured in the same process, and its worst position error against fixed-step
    RK4 at dt = 1e-4 s (which agrees with dt = 2e-4 s to about 1e-5 m)."""
    from encircle.model.integrator import RK4

    s = encircle.paper_scenario("A", -0.1)
    loop = s.replace(**{"observer": "fractional", "controller.speed_source": "observer"})
    ts = np.round(np.arange(0.0, T_END + 1e-9, 0.5), 10)
    encircle.simulate(loop, t_end=1.0)
    t_ideal, _ = best_of(lambda: encircle.simulate(s, t_end=T_END, t_sample=ts), 5)
    t_loop, r = best_of(lambda: encircle.simulate(loop, t_end=T_END, t_sample=ts), 5)
    ref = encircle.simulate(loop, t_end=T_END, t_sample=ts, method=RK4(dt=1e-4))
    err = np.abs(r.positions - ref.positions).max()
    info = r.integrator
    print(f"\nobserver in the loop (fractional), set A, {T_END:g} s, defaults: {t_loop:.3f} s "
          f"({t_loop / t_ideal:.1f}x the true-speed run's {t_ideal:.3f} s), {info['steps']} steps,"
          f" limited: {info['limited']}, max |dp| against RK4 dt = 1e-4: {err:.1e} m")
    ok = t_loop <= 0.05 and err <= 1e-4 and not info["limited"]
    print(f"target (issue 30): <= 0.05 s, not limited, <= 1e-4 m: {'met' if ok else 'MISSED'}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="time the numpy RK4 loop over 15 s only")
    args = ap.parse_args(argv)
    scen = encircle.paper_scenarios()
    ts = np.round(np.arange(0.0, T_END + 1e-9, 0.1), 10)

    print("W1: 10 paper runs x 150 s, output every 0.1 s")
    ref = encircle.simulate_many(scen, t_end=T_END, method=Adaptive(rtol=1e-12, atol=1e-12, h_min=1e-9,
                                                                     max_steps=5_000_000,
                                                                     sliding_band=0.0,
                                                                     exact_tail="integrated"))
    ref_pos = np.stack([r.positions[:, :4] for r in ref])

    encircle.simulate_many(scen, t_end=T_END)  # load the compiled kernels
    t_enc, res = best_of(lambda: encircle.simulate_many(scen, t_end=T_END), 5)
    err_enc = np.abs(np.stack([r.positions[:, :4] for r in res]) - ref_pos).max()
    t_ser, _ = best_of(lambda: encircle.simulate_many(scen, t_end=T_END, parallel=False), 3)
    # the finite-time tails integrated as they are (integrator.exact_tail = "integrated")
    integ = Adaptive(exact_tail="integrated")
    encircle.simulate_many(scen, t_end=T_END, method=integ)
    t_int, res_int = best_of(lambda: encircle.simulate_many(scen, t_end=T_END, method=integ), 5)
    err_int = np.abs(np.stack([r.positions[:, :4] for r in res_int]) - ref_pos).max()
    # issue 30's baseline: a plain compiled adaptive Dormand-Prince, rtol = atol = 1e-9
    plain_dopri(scen, T_END, ts)  # compile (cached) and load
    t_plain, (pos_plain, steps_plain) = best_of(lambda: plain_dopri(scen, T_END, ts), 5)
    err_plain = np.abs(pos_plain - ref_pos).max()
    # the same with the sliding band (integrator.sliding_band = 1e-5 m; default 0: every
    # state's error against rtol and atol, also after finite-time convergence)
    slid = Adaptive(sliding_band=1e-5, exact_tail="integrated")
    encircle.simulate_many(scen, t_end=T_END, method=slid)
    t_slid, res_slid = best_of(lambda: encircle.simulate_many(scen, t_end=T_END, method=slid), 5)
    err_slid = np.abs(np.stack([r.positions[:, :4] for r in res_slid]) - ref_pos).max()

    # numpy per-agent loop, fixed RK4 dt = 0.01: one run (set A, tau = -0.1), scaled by ten
    m = ReferenceModel(encircle.paper_scenario("A", -0.1))
    horizon = 15.0 if args.quick else T_END
    t0 = time.perf_counter()
    Y = m.rk4(horizon, dt=0.01, t_sample=ts[ts <= horizon + 1e-9])
    t_np = (time.perf_counter() - t0) * (T_END / horizon) * 10
    err_np = np.abs(Y[:, :, :2] - ref_pos[1, : Y.shape[0]]).max()

    # scipy solve_ivp RK45 rtol = atol = 1e-6 on the numpy right-hand side, all ten runs
    t0 = time.perf_counter()
    err_sp = 0.0
    for k, s in enumerate(scen):
        Ys = ReferenceModel(s).solve_ivp(T_END, rtol=1e-6, atol=1e-6, t_sample=ts)
        err_sp = max(err_sp, np.abs(Ys[:, :, :2] - ref_pos[k]).max())
    t_sp = time.perf_counter() - t0

    info = res[0].integrator
    rows = [
        (f"encircle ({info['method']}, rtol=atol={info['rtol']:g}), 2 cores", t_enc, err_enc),
        ("encircle, same, one core", t_ser, err_enc),
        ("encircle, tails integrated (exact_tail = \"integrated\"), 2 cores", t_int, err_int),
        ("encircle, tails integrated, sliding_band = 1e-5 m, 2 cores", t_slid, err_slid),
        ("plain compiled Dormand-Prince, rtol=atol=1e-9, 2 cores", t_plain, err_plain),
        (f"numpy per-agent loop, RK4 dt=0.01 ({'15 s' if args.quick else '1 run'} scaled)", t_np, err_np),
        ("scipy solve_ivp RK45 rtol=atol=1e-6, numpy rhs", t_sp, err_sp),
    ]
    print(f"{'way':62s} {'seconds':>9s} {'x encircle':>11s} {'max |dp| (m)':>13s}")
    for name, t, e in rows:
        print(f"{name:62s} {t:9.3f} {t / t_enc:11.1f} {e:13.2e}")
    print(f"targets: encircle <= 0.12 s warm ({'met' if t_enc <= 0.12 else 'MISSED'}); "
          f">= 20x faster than solve_ivp ({t_sp / t_enc:.0f}x: {'met' if t_sp / t_enc >= 20 else 'MISSED'}); "
          f"positions within 1e-4 m of the reference ({'met' if err_enc <= 1e-4 else 'MISSED'})")
    steps = [r.integrator["steps"] for r in res]
    tail = [r.integrator["tail_steps"] for r in res]
    steps_int = [r.integrator["steps"] for r in res_int]
    steps_slid = [r.integrator["steps"] for r in res_slid]
    evals = sum(r.integrator["rhs_evaluations"] for r in res)
    evals_int = sum(r.integrator["rhs_evaluations"] for r in res_int)
    evals_slid = sum(r.integrator["rhs_evaluations"] for r in res_slid)
    print(f"steps per run: {steps} ({tail} on the exact tail); tails integrated: {steps_int}; "
          f"with the sliding band: {steps_slid}; plain Dormand-Prince: {steps_plain.tolist()}")
    print(f"evaluations: {evals}; tails integrated {evals_int}; sliding band {evals_slid}")
    for name, t, e in (("defaults", t_enc, err_enc), ("tails integrated", t_int, err_int)):
        ok = t <= 0.045 and e <= 1e-4
        print(f"target (issue 30): W1 <= 0.045 s at <= 1e-4 m, {name}: {t:.3f} s, {e:.1e} m "
              f"({'met' if ok else 'MISSED'}); against the plain Dormand-Prince of this run "
              f"({t_plain:.3f} s): {t / t_plain:.2f}x (the issue's 0.045 / 0.062 s: <= 0.73x, "
              f"{'met' if t / t_plain <= 0.73 and e <= 1e-4 else 'MISSED'})")
    observer_in_the_loop()
    imp, first = fresh_process_first_simulate()
    print(f"fresh process: import encircle {imp:.2f} s, first simulate {first:.2f} s "
          f"(target: first simulate < 1 s: {'met' if first < 1 else 'MISSED'})")


if __name__ == "__main__":
    main()
