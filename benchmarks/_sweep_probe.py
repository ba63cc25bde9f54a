"""The W2 command (``encircle sweep FILE --out DIR --quiet``) with timestamps: run by
``bench_sweep.py`` as ``python _sweep_probe.py RECORD -- sweep FILE --out DIR --quiet`` in a
fresh process; appends one JSON line per event to RECORD (the parent's and the forked
workers'), wall-clock times from ``time.time()`` (one clock across the processes).

Only the benchmark patches anything (wrappers that time a call and pass it on): the code
timed is the command's own. The events:

* ``start``: the probe's first line (after the interpreter's start-up); ``imported``: the
  command's modules imported (``encircle.cli`` and what ``encircle sweep`` imports);
* ``fork``: the first chunk submitted to the pool (the workers are forked then);
* in each worker: ``init`` (``worker_init``), then per chunk ``chunk`` with its kernel time
  (the compiled loops, numba's cache loading left out), numba's loading of compiled code
  from its cache (``Dispatcher.compile``, first calls only), the engine's Python around the
  loops (scenarios, tables, the outputs' checks), and the metrics;
* in the parent: ``write`` (``Store.write_chunk``), ``summary`` (``Store.summary``, partial
  or final), ``shutdown`` (``ProcessPoolExecutor.shutdown``), ``end`` (the command returned).
"""

import time

T_START = time.time()

import json  # noqa: E402
import os  # noqa: E402
import sys  # noqa: E402

RECORD = sys.argv[1]
ARGS = sys.argv[3:]


def note(event, **kw):
    with open(RECORD, "a") as f:
        f.write(json.dumps({"event": event, "pid": os.getpid(), "t": time.time(), **kw}) + "\n")


def timed(owner, name, event=None, box=None, key=None):
    """Wrap ``owner.name``: note ``event`` with the call's start and seconds, and/or add the
    seconds to ``box[key]``."""
    fn = getattr(owner, name)

    def wrapper(*a, **kw):
        t0 = time.time()
        try:
            return fn(*a, **kw)
        finally:
            dt = time.time() - t0
            if box is not None:
                box[key] = box.get(key, 0.0) + dt
            if event is not None:
                note(event, t0=t0, s=dt)

    setattr(owner, name, wrapper)
    return fn


def main():
    note("start", t0=T_START)
    import encircle.cli as cli
    import encircle.studies.sweep  # noqa: F401 - what cmd_sweep imports
    note("imported")

    from concurrent.futures import ProcessPoolExecutor

    import numba.core.dispatcher as nd

    import encircle.engine.batch as eb
    import encircle.studies.sweep.executor as ex
    from encircle.studies.sweep.store import Store

    box = {}
    # numba: compiled code loaded from the cache on a first call (outermost calls only)
    depth = [0]
    compile_ = nd.Dispatcher.compile

    def compile_timed(self, sig):
        depth[0] += 1
        t0 = time.time()
        try:
            return compile_(self, sig)
        finally:
            depth[0] -= 1
            if depth[0] == 0:
                box["numba_load"] = box.get("numba_load", 0.0) + time.time() - t0

    nd.Dispatcher.compile = compile_timed
    for k in ("_dopri_runs", "_rk4_runs"):  # the compiled loops, less any loading inside
        loop = getattr(eb, k)

        def loop_timed(*a, _loop=loop):
            t0, l0 = time.time(), box.get("numba_load", 0.0)
            try:
                return _loop(*a)
            finally:
                box["kernel"] = (box.get("kernel", 0.0) + time.time() - t0
                                 - (box.get("numba_load", 0.0) - l0))

        setattr(eb, k, loop_timed)
    import encircle.run.batch_metrics as bm
    timed(bm, "batch_metrics", box=box, key="metrics")

    chunk = ex.compute_chunk

    def compute_chunk(*a, **kw):
        box.clear()
        t0 = time.time()
        out = chunk(*a, **kw)
        s = time.time() - t0
        load, kernel = box.get("numba_load", 0.0), box.get("kernel", 0.0)
        metrics = box.get("metrics", 0.0)
        note("chunk", t0=t0, s=s, runs=len(a[1]), kernel=kernel, numba_load=load,
             metrics=metrics, engine_python=s - kernel - load - metrics)
        return out

    # pickled by reference, as the original: the name now finds this wrapper
    compute_chunk.__module__, compute_chunk.__qualname__ = ex.__name__, "compute_chunk"
    ex.compute_chunk = compute_chunk
    init = ex.worker_init

    def worker_init():
        note("init")
        init()

    ex.worker_init = worker_init
    timed(Store, "write_chunk", "write")
    summary = Store.summary

    def summary_timed(self, partial=False):
        t0 = time.time()
        try:
            return summary(self, partial)
        finally:
            note("summary", t0=t0, s=time.time() - t0, partial=partial)

    Store.summary = summary_timed
    submit = ProcessPoolExecutor.submit
    forked = []

    def submit_noted(self, *a, **kw):
        if not forked:
            forked.append(1)
            note("fork")
        return submit(self, *a, **kw)

    ProcessPoolExecutor.submit = submit_noted
    timed(ProcessPoolExecutor, "shutdown", "shutdown")
    status = cli.main(ARGS)
    note("end")
    return status


if __name__ == "__main__":
    import gc

    status = main()
    gc.freeze()  # as encircle.cli.console
    sys.exit(status)
