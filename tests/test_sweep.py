"""Sweeps: expansion, seeds, the resumable store (killed with SIGKILL and resumed), local
pool vs in-process vs Dask (a real LocalCluster on loopback, one worker killed mid-sweep)."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import encircle
from encircle.io.checking import ConfigError
from encircle.studies.sweep import SweepError, compute_chunk, load_sweep, run_sweep
from encircle.studies.sweep.store import TIMING_COLUMNS

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
ENCIRCLE = str(Path(sys.executable).with_name("encircle"))

SMALL = """
[sweep]
name = "small"
chunk_size = 3

[scenario]
t_end = 4.0
initial = [[18.2249, 71.4778, 8.0, 0.0], [-11.6509, 97.6854, 8.5, 0.7854],
           [-1.4301, 133.4849, 9.0, 1.5708], [3.8123, 103.1, 9.5, 2.3562]]
integrator = {rtol = 1e-6, atol = 1e-6, t_sample = 0.1}

[grid]
"controller.tau" = [-0.1, 0.1]
n = [3, 4]

[random]
count = 3
seed = 5
x = [-100.0, 100.0]
y = [-100.0, 100.0]
v = [5.0, 10.0]
"""

# slow enough per run (fixed-step RK4 at 1 ms) to kill the process between chunks
SLOW = """
[sweep]
name = "slow"
chunk_size = 1

[scenario]
t_end = 10.0
initial = [[18.2249, 71.4778, 8.0, 0.0], [-11.6509, 97.6854, 8.5, 0.7854],
           [-1.4301, 133.4849, 9.0, 1.5708], [3.8123, 103.1, 9.5, 2.3562]]
integrator = {method = "rk4", dt = 0.001, t_sample = 0.5}

[grid]
"controller.tau" = [-0.1, 0.0]

[random]
count = 8
seed = 11
x = [-100.0, 100.0]
y = [-100.0, 100.0]
v = [5.0, 10.0]
"""


def sweep_file(tmp_path, text=SMALL, name="sw.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def read_table(out):
    return pd.read_parquet(Path(out) / "summary.parquet"), (Path(out) / "summary.csv").read_text()


def untimed_csv(text):
    """A summary's CSV text without its timing columns (the last two: numbers, unquoted)."""
    assert text.splitlines()[0].endswith("," + ",".join(TIMING_COLUMNS))
    return "\n".join(line.rsplit(",", len(TIMING_COLUMNS))[0] for line in text.splitlines())


def assert_same_tables(a_out, b_out):
    """Equal summaries, byte for byte, but for the timing columns (each run's time)."""
    (a, acsv), (b, bcsv) = read_table(a_out), read_table(b_out)
    assert list(a.columns[-2:]) == list(TIMING_COLUMNS)
    assert (a[list(TIMING_COLUMNS)] > 0).all().all() and (b[list(TIMING_COLUMNS)] > 0).all().all()
    pd.testing.assert_frame_equal(a.drop(columns=list(TIMING_COLUMNS)),
                                  b.drop(columns=list(TIMING_COLUMNS)), check_exact=True)
    assert untimed_csv(acsv) == untimed_csv(bcsv)


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    return load_sweep(sweep_file(tmp_path_factory.mktemp("small")))


@pytest.fixture(scope="module")
def reference(small, tmp_path_factory):
    """The small sweep run uninterrupted, in this process (parallel kernel)."""
    out = tmp_path_factory.mktemp("ref")
    run_sweep(small, out, workers=1, progress=False)
    return out


def test_expansion_order_parameters_and_seeds(small):
    assert small.n_runs == 12 and small.n_points == 4 and small.count == 3
    p = small.parameters()
    assert list(p.columns) == ["run", "point", "sample", "seed", "controller.tau", "n"]
    np.testing.assert_array_equal(p["run"], np.arange(12))
    np.testing.assert_array_equal(p["point"], np.repeat(np.arange(4), 3))
    np.testing.assert_array_equal(p["sample"], np.tile(np.arange(3), 4))
    assert (p["seed"] == 5).all()
    np.testing.assert_array_equal(p["controller.tau"], np.repeat([-0.1, 0.1], 6))
    np.testing.assert_array_equal(p["n"], np.tile(np.repeat([3, 4], 3), 2))
    for run in (0, 5, 11):
        spec = small.run_spec(run)
        row = p.iloc[run].to_dict()
        row = {k: (v.item() if hasattr(v, "item") else v) for k, v in row.items()}
        assert spec.scenario.n == row["n"] and spec.scenario.controller.tau == row["controller.tau"]
        assert spec.scenario.formation.n == row["n"]  # formation rebuilt for n
        # the run's initial state is draw `sample` of SeedSequence(seed): regenerable alone
        rng = np.random.default_rng(np.random.SeedSequence(5).spawn(3)[int(row["sample"])])
        n = int(row["n"])
        xy = np.column_stack([rng.uniform(-100, 100, n), rng.uniform(-100, 100, n)])
        np.testing.assert_array_equal(spec.scenario.initial[:, :2], xy)  # target at origin at t=0
    # common random numbers: the same draw at every tau
    np.testing.assert_array_equal(small.run_spec(1).scenario.initial, small.run_spec(7).scenario.initial)


def test_rows_equal_single_runs(small, reference):
    table, _ = read_table(reference)
    for run in (0, 10):
        spec = small.run_spec(run)
        m = encircle.simulate(spec.scenario, **spec.simulate_kwargs()).metrics()
        for k, v in m.items():
            np.testing.assert_equal(table.loc[run, k], v)
    assert table["limited"].dtype == bool and not table["limited"].any()
    assert set(encircle.measure.metrics.METRIC_DOCS) <= set(table.columns)


def test_chunking_and_execution_do_not_change_results(small, reference, tmp_path):
    out = tmp_path / "pool"
    s2 = load_sweep(sweep_file(tmp_path), chunk_size=5)
    assert s2.hash == small.hash  # chunking is not part of the definition
    run_sweep(s2, out, workers=2, progress=False)  # process pool, serial kernel
    assert_same_tables(reference, out)


def test_resume_skips_done_runs_and_refuses_another_definition(small, reference, tmp_path):
    out = tmp_path / "store"
    seen = []
    run_sweep(small, out, workers=1, progress=False)
    chunks = sorted((out / "chunks").glob("chunk-*.parquet"))
    assert len(chunks) == 4
    for c in chunks[1:3]:
        c.unlink()
    (out / "summary.parquet").unlink()
    (out / "chunks" / ".tmp-999-chunk-x.parquet").write_bytes(b"half a file")
    run_sweep(small, out, workers=1, progress=False, on_chunk=lambda d, n: seen.append(d))
    assert seen == [9, 12]  # only the 6 missing runs were computed
    assert not list((out / "chunks").glob(".tmp-*"))
    assert_same_tables(reference, out)
    man = json.loads((out / "manifest.json").read_text())
    assert man["hash"] == small.hash and man["runs"] == 12
    changed = load_sweep(sweep_file(tmp_path, SMALL.replace("seed = 5", "seed = 6"), "other.toml"))
    with pytest.raises(SweepError, match="different sweep definition"):
        run_sweep(changed, out, workers=1, progress=False)
    run_sweep(changed, out, workers=1, progress=False, overwrite=True)
    assert json.loads((out / "manifest.json").read_text())["hash"] == changed.hash


def test_save_results_and_rerun_missing_results(tmp_path):
    sw = load_sweep(sweep_file(tmp_path, SMALL.replace('n = [3, 4]', 'n = [3]')), save_results=True)
    out = tmp_path / "store"
    table = run_sweep(sw, out, workers=1, progress=False)
    files = sorted((out / "results").glob("run-*.nc"))
    assert [f.name for f in files] == [f"run-{r:07d}.nc" for r in range(6)]
    res = encircle.Result.load(files[4])
    assert res.metrics()["final_error"] == table.loc[4, "final_error"]
    files[4].unlink()
    seen = []
    run_sweep(sw, out, workers=1, progress=False, on_chunk=lambda d, n: seen.append(d))
    assert seen == [6] and (out / "results" / "run-0000004.nc").exists()


def test_compute_chunk_is_pure(small):
    a = compute_chunk(small.definition, [7, 2, 11])
    b = compute_chunk(small.definition, [2], parallel=True)
    np.testing.assert_array_equal(a["run"], [7, 2, 11])
    assert a["results"] is None
    for k in a:
        if k != "results" and k not in TIMING_COLUMNS:
            np.testing.assert_array_equal(a[k][1:2], b[k])
    assert (a["wall_time"] > 0).all() and np.ptp(a["wall_time"]) == 0  # the chunk's, evenly


def test_lock_keeps_two_writers_apart(small, tmp_path):
    import fcntl

    out = tmp_path / "locked"
    out.mkdir()
    fd = os.open(out / ".lock", os.O_RDWR | os.O_CREAT)
    fcntl.flock(fd, fcntl.LOCK_EX)
    try:
        with pytest.raises(SweepError, match="another encircle sweep"):
            run_sweep(small, out, workers=1, progress=False)
    finally:
        os.close(fd)


def test_killed_sweep_resumes_to_identical_table(tmp_path):
    f = sweep_file(tmp_path, SLOW)
    out = tmp_path / "killed"
    cmd = [ENCIRCLE, "sweep", str(f), "--out", str(out), "--quiet"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None:
        if len(list((out / "chunks").glob("chunk-*.parquet"))) >= 3:
            break
        time.sleep(0.01)
    assert proc.poll() is None, "the sweep finished before it could be killed"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done = len(list((out / "chunks").glob("chunk-*.parquet")))
    assert 3 <= done < 16
    # the summary of the runs finished before the kill, with their grid values
    part = pd.read_parquet(out / "summary.parquet")
    assert 1 <= len(part) <= done and list(part["run"]) == sorted(part["run"])
    assert part["controller.tau"].notna().all() and part["final_error"].notna().all()
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    ref = tmp_path / "uninterrupted"
    run_sweep(load_sweep(f), ref, workers=1, progress=False)
    assert_same_tables(ref, out)


# ---------------------------------------------------------------------------- Dask
@pytest.fixture(scope="module")
def cluster():
    distributed = pytest.importorskip("dask.distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as cl, \
            distributed.Client(cl) as client:
        yield cl, client


def test_dask_equals_local(cluster, small, reference, tmp_path):
    cl, client = cluster
    out = tmp_path / "dask"
    run_sweep(small, out, scheduler=cl.scheduler_address, progress=False)
    assert_same_tables(reference, out)


def test_dask_worker_killed_mid_sweep_loses_nothing(cluster, tmp_path):
    cl, client = cluster
    client.wait_for_workers(2, timeout=60)
    sw = load_sweep(sweep_file(tmp_path, SLOW))
    pids = client.run(os.getpid)
    killed = []

    def kill_one(done, total):
        if not killed:  # a worker with a task in flight
            busy = [w for w, keys in client.processing().items() if keys]
            pid = pids[busy[0]] if busy else sorted(pids.values())[0]
            os.kill(pid, signal.SIGKILL)
            killed.append(pid)

    out = tmp_path / "dask-killed"
    table = run_sweep(sw, out, client=client, progress=False, on_chunk=kill_one)
    assert killed and len(table) == sw.n_runs
    ref = tmp_path / "local"
    run_sweep(sw, ref, workers=2, progress=False)
    assert_same_tables(ref, out)


def test_unreachable_scheduler_is_one_line_error(small, tmp_path):
    with pytest.raises(SweepError, match="cannot connect to the Dask scheduler at tcp://127.0.0.1:9"):
        run_sweep(small, tmp_path / "x", scheduler="tcp://127.0.0.1:9", progress=False,
                  connect_timeout=1.0)


@pytest.mark.parametrize("reply", ["http", "silent"])
def test_a_server_that_is_not_a_scheduler_is_one_line_error(small, tmp_path, reply):
    # an HTTP server's reply read as a Dask frame length was a MemoryError; a server that
    # never answers hung the handshake past the connect timeout
    import socket
    import threading
    import time

    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen()
    conns = []

    def serve():
        while True:
            try:
                c, _ = srv.accept()
            except OSError:
                return
            conns.append(c)
            if reply == "http":
                c.sendall(b"HTTP/1.1 400 Bad Request\r\nContent-Length: 0\r\n\r\n" * 4)

    threading.Thread(target=serve, daemon=True).start()
    t0 = time.monotonic()
    try:
        with pytest.raises(SweepError, match="cannot connect to the Dask scheduler"):
            run_sweep(small, tmp_path / "x", scheduler=f"tcp://127.0.0.1:{srv.getsockname()[1]}",
                      progress=False, connect_timeout=1.0)
    finally:
        srv.close()
        for c in conns:
            c.close()
    assert time.monotonic() - t0 < 30.0


# ---------------------------------------------------------------------------- files
def test_grid_errors(tmp_path):
    cases = {
        'n = [3, 4]': None,
        '"controller.tau" = []': 'grid."controller.tau" = [] has no values: a grid key needs at least one',
        '"controller.tau" = -0.1': 'grid."controller.tau" = -0.1 has the wrong type: must be a list of values',
        '"controller.tau" = [0.0, -0.7]': 'grid."controller.tau"[1] = -0.7: controller.tau = -0.7 is out of '
                                          'range: must be a finite number > -0.5 and <= 5',
        '"controller.tua" = [1.0]': 'unknown key grid."controller.tua": a grid key is a scenario key path',
        '"uav.v_max" = [9.0]': 'grid."uav.v_max"[0] = 9.0: random.v = [5.0, 10.0] is out of range: must be '
                               'within [uav.v_min, uav.v_max] = [5, 9]',
        '"graph.R" = {linspace = [100.0, 300.0, 0]}': 'grid."graph.R".linspace = [100.0, 300.0, 0] has no points',
    }
    for grid, msg in cases.items():
        text = SMALL.split("[grid]")[0] + "[grid]\n" + grid + "\n" + "[random]" + SMALL.split("[random]")[1]
        f = sweep_file(tmp_path, text)
        if msg is None:
            assert load_sweep(f).n_runs == 6
            continue
        with pytest.raises(ConfigError) as e:
            load_sweep(f)
        assert str(e.value).startswith(f"{f}: {msg}"), str(e.value)
    lin = load_sweep(sweep_file(tmp_path, SMALL.replace('n = [3, 4]', '"graph.R" = {linspace = [200.0, 300.0, 3]}')))
    assert lin.definition["grid"][1] == ["graph.R", [200.0, 250.0, 300.0]]
    # unquoted dotted keys are nested TOML tables: the same grid
    bare = load_sweep(sweep_file(tmp_path, SMALL.replace('"controller.tau"', "controller.tau"), "bare.toml"))
    assert bare.grid_keys == ["controller.tau", "n"] and bare.n_runs == 12
    # n needs random initial states
    fixed = SMALL.split("[random]")[0]
    with pytest.raises(ConfigError, match=r"grid.n needs random initial states"):
        load_sweep(sweep_file(tmp_path, fixed))


def test_examples_validate_and_tau_sweep_runs(tmp_path):
    mc = load_sweep(EXAMPLES / "monte-carlo-1000.toml")
    assert mc.n_runs == 1000 and mc.count == 1000 and mc.n_points == 1
    s0 = mc.run_spec(0)
    assert s0.t_end == 100.0 and s0.rtol == 1e-6 and s0.atol == 1e-6
    assert s0.scenario.controller.tau == -0.1 and s0.scenario.n == 4
    init = np.stack([mc.run_spec(r).scenario.initial for r in range(50)])
    assert np.abs(init[..., :2]).max() <= 150.0 and init[..., 2].min() >= 5.0 and init[..., 2].max() <= 10.0
    small = load_sweep(EXAMPLES / "monte-carlo-1000.toml", ["random.count=4", "scenario.t_end=3.0"])
    assert run_sweep(small, tmp_path / "mc", progress=False).shape[0] == 4
    tau = load_sweep(EXAMPLES / "tau-sweep.toml")
    assert tau.n_runs == 40
    table = run_sweep(tau, tmp_path / "tau", progress=False)
    assert np.all(np.isfinite(table["final_error"])) and sorted(set(table["controller.tau"])) == \
        [-0.2, -0.1, 0.0, 0.1, 0.2]


def test_progress_bar_on_a_terminal_only(small, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True, raising=False)
    monkeypatch.setenv("COLUMNS", "120")
    run_sweep(small, tmp_path / "p", workers=1, progress=True)
    err = capsys.readouterr().err
    assert "12/12" in err and "runs/s" in err and "ETA" in err
    monkeypatch.setattr(sys.stderr, "isatty", lambda: False, raising=False)
    run_sweep(small, tmp_path / "q", workers=1, progress=True)
    assert capsys.readouterr().err == ""


def test_the_summary_is_rewritten_as_chunks_finish(small, reference, tmp_path, monkeypatch):
    """An interrupted sweep has a usable summary: the rows of the runs finished so far, with
    their grid values, each a prefix (in run order) of the finished sweep's; the chunk files
    carry the grid values too."""
    import encircle.studies.sweep.executor as ex

    monkeypatch.setattr(ex, "SUMMARY_EVERY", 0.0)
    monkeypatch.setattr(ex, "SUMMARY_SHARE", 1e9)  # after every chunk
    out = tmp_path / "live"
    seen = []

    def look(done, total):
        if done < total:
            seen.append(pd.read_parquet(out / "summary.parquet"))

    run_sweep(small, out, workers=1, progress=False, on_chunk=look)
    final, _ = read_table(reference)
    assert [len(t) for t in seen] == [3, 6, 9]
    for t in seen:
        want = final.iloc[:len(t)].drop(columns=list(TIMING_COLUMNS))
        pd.testing.assert_frame_equal(t.drop(columns=list(TIMING_COLUMNS)), want, check_exact=True)
    for c in sorted((out / "chunks").glob("chunk-*.parquet")):
        t = pd.read_parquet(c)
        rows = final.set_index("run").loc[t["run"]]
        for col in ("point", "sample", "seed", "controller.tau", "n"):
            np.testing.assert_array_equal(t[col].to_numpy(), rows[col].to_numpy())
        assert (t["wall_time"] > 0).all() and (t["cpu_time"] > 0).all()
