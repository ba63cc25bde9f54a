"""Benchmark: a slider move in ``encircle explore`` (four UAVs, 60 s), the real HTTP round trip.

Starts the app in this process on a free loopback port (a server thread), then POSTs the
main callback's request (``/_dash-update-component``, the body the browser sends, see
``encircle.explore.callbacks.update_request``) for a new ``tau`` each time (so every request
simulates: nothing comes from the cache), and reads the whole reply. The requirement is
<= 150 ms a move. Baselines measured in the same run:

* ``simulate``: the bare compiled run of the same scenario (the floor of any round trip);
* ``naive``: what a plain implementation would do in-process, with no HTTP at all:
  simulate, then build the five views as ``plotly.graph_objects`` figures of every sample
  and serialise them (no decimation, no typed arrays).

Usage: ``python benchmarks/bench_explore.py [--repeats N]``
"""

from __future__ import annotations

import argparse
import http.client
import json
import statistics
import time

import numpy as np

from encircle import paper_scenario, simulate
from encircle.explore import make_app
from encircle.explore.app import Server
from encircle.explore.callbacks import update_request

TOL = dict(rtol=1e-6, atol=1e-6)


def taus(k: int) -> list[float]:
    """``k`` distinct values of tau over [-0.2, 0.2] (every request misses the cache)."""
    return [float(x) for x in np.round(np.linspace(-0.2, 0.2, k), 6)]


def stats(ts) -> str:
    ms = np.asarray(ts) * 1e3
    return (f"median {np.median(ms):6.1f} ms   p95 {np.percentile(ms, 95):6.1f} ms   "
            f"max {ms.max():6.1f} ms   (n = {ms.size})")


def post(conn, path, body: bytes) -> tuple[float, int]:
    t0 = time.perf_counter()
    conn.request("POST", path, body=body, headers={"Content-Type": "application/json"})
    r = conn.getresponse()
    data = r.read()
    dt = time.perf_counter() - t0
    if r.status != 200:
        raise RuntimeError(f"HTTP {r.status}: {data[:300]!r}")
    resp = json.loads(data)["response"]
    if resp["status"]["className"] != "status":
        raise RuntimeError(f"the page reported: {resp['status']['children']}")
    return dt, len(data)


def naive(tau: float) -> float:
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    t0 = time.perf_counter()
    r = simulate(paper_scenario("A", tau), t_end=60.0, **TOL)
    figs = [go.Figure(), make_subplots(rows=2, cols=1), make_subplots(rows=2, cols=1),
            go.Figure(), go.Figure()]
    for k in range(r.n + 1):
        figs[0].add_trace(go.Scatter(x=r.positions[:, k, 0], y=r.positions[:, k, 1]))
    for k in range(r.n):
        for j in range(2):
            figs[1].add_trace(go.Scatter(x=r.t, y=r.inputs[:, k, j]), row=j + 1, col=1)
        figs[2].add_trace(go.Scatter(x=r.t, y=r.speeds[:, k]), row=1, col=1)
        figs[2].add_trace(go.Scatter(x=r.t, y=r.headings[:, k]), row=2, col=1)
        figs[3].add_trace(go.Scatter(x=r.t, y=r.formation_error[:, k]))
    figs[4].add_trace(go.Scatter(x=r.t, y=r.lambda2))
    figs[3].update_yaxes(type="log")
    payload = "[" + ",".join(f.to_json() for f in figs) + "]"
    r.metrics()
    assert len(payload) > 0
    return time.perf_counter() - t0


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=41, help="slider moves per series")
    args = ap.parse_args(argv)
    app = make_app(warm=True)
    values = dict(app.encircle["values"])
    srv = Server(app, 0).start()
    conn = http.client.HTTPConnection("127.0.0.1", srv.port, timeout=30)
    path = "/_dash-update-component"
    try:
        ks = taus(args.repeats)
        for tau in ks[:3]:  # warm-up: first dispatches, the parallel pool
            simulate(paper_scenario("A", tau), t_end=60.0, **TOL)
            naive(tau)
        app.encircle["runner"]._cache.clear()
        t_sim = []
        for tau in ks:
            t0 = time.perf_counter()
            simulate(paper_scenario("A", tau + 1e-7), t_end=60.0, **TOL)
            t_sim.append(time.perf_counter() - t0)
        t_naive = [naive(tau + 2e-7) for tau in ks]
        t_http, sizes = [], []
        for tau in ks:
            body = json.dumps(update_request(app, dict(values, tau=tau))).encode()
            dt, size = post(conn, path, body)
            t_http.append(dt)
            sizes.append(size)
        t_cmp = []
        for tau in ks:
            body = json.dumps(update_request(app, dict(values, tau=tau + 3e-7, tau_b=round(-tau + 4e-7, 9)), compare=True,
                                             changed=("tau",))).encode()
            t_cmp.append(post(conn, path, body)[0])
        sims = app.encircle["runner"].simulations
    finally:
        conn.close()
        srv.stop()
    print("encircle explore: slider move on tau, paper set A, 4 UAVs, 60 s, rtol = atol = 1e-6")
    print(f"  baseline simulate (in-process)         {stats(t_sim)}")
    print(f"  baseline naive: simulate + go.Figure   {stats(t_naive)}")
    print(f"  HTTP round trip, one setting           {stats(t_http)}   "
          f"reply {statistics.median(sizes) / 1e3:.0f} kB")
    print(f"  HTTP round trip, compare A vs B        {stats(t_cmp)}")
    print(f"  engine runs done by the page: {sims} (every request simulated)")
    p95 = float(np.percentile(t_http, 95)) * 1e3
    print(f"requirement <= 150 ms a move: {'met' if p95 <= 150 else 'NOT met'} at p95 "
          f"({p95:.0f} ms); round trip / bare simulate = "
          f"{np.median(t_http) / np.median(t_sim):.1f}x, naive / bare simulate = "
          f"{np.median(t_naive) / np.median(t_sim):.1f}x")


if __name__ == "__main__":
    main()
