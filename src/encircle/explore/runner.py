"""Validated tables -> results, simulated in worker processes, with a small cache.

The web server never simulates itself. Each run goes to a **worker process** (one for the
page's interactive runs, a second one, started on demand, for long runs the page was asked
to compute in the background), so that

* the server's threads keep answering (the page, other tabs, validation, the cache) while a
  run computes, however long it takes: the engine's compiled loop releases the GIL, but
  compiling a path the first time (real conditions, the large-swarm law: about a minute
  each when the on-disk cache is cold) and the large-swarm path's ``lambda_2`` in Python do
  not;
* a run can be **cancelled**: the worker is killed (``SIGKILL``) and a fresh one started for
  the next run (a thread running compiled code cannot be stopped).

A worker is ``python -m encircle.explore.worker`` (:mod:`encircle.explore.worker`) on one
end of a socket pair; requests and results travel pickled over it.

A request waits for its run at most ``wait`` seconds; a run still computing then is
:class:`Pending` (the page says so, offers to cancel, and asks again every second: the
results land in the cache when the worker sends them, whether or not a request waits).
A worker serves one run at a time; a request for another while it is busy waits for it, then
is :class:`Pending` too. The last few results are kept by their table (canonical JSON), so an
export, toggling compare mode or asking again does not simulate again.

The worker rebuilds each run from its table (:func:`encircle.io.scenario_file.scenario_from_dict`,
deterministic: a random start is seeded), so its numbers are those of ``encircle run`` on the
exported file.
"""

from __future__ import annotations

import contextlib
import os
import socket
import subprocess
import sys
import threading
import time
from collections import OrderedDict
from multiprocessing.connection import Connection
from pathlib import Path

from encircle.io.canonical import canonical_json

__all__ = ["Runner", "Pending", "RunFailed", "Cancelled", "LANES"]

#: the worker processes: interactive runs, and long runs asked for in the background
LANES = ("interactive", "background")


class Pending(Exception):
    """The run is still computing (or waiting for the worker): ask again later.

    Attributes
    ----------
    seconds : float
        How long it (or the run it waits for) has been computing.
    waiting : bool
        It waits for another run to finish first.
    first : bool
        It is its worker's first run of its engine path (which loads, or compiles, the
        path's code first).
    """

    def __init__(self, message: str, seconds: float = 0.0, waiting: bool = False,
                 first: bool = False):
        super().__init__(message)
        self.seconds, self.waiting, self.first = seconds, waiting, first


class RunFailed(Exception):
    """The worker could not run it (its message says why)."""


class Cancelled(Exception):
    """The run was cancelled (:meth:`Runner.cancel`)."""


class _Job:
    """One batch of tables sent to a worker."""

    def __init__(self, keys: tuple, tables: list, estimate: float, path: str):
        self.keys, self.tables, self.estimate, self.path = keys, tables, estimate, path
        self.started = time.monotonic()
        self.done = threading.Event()
        self.error: str | None = None
        self.cancelled = self.consumed = self.counted = self.first = False
        self.seconds = 0.0
        self.todo = 0
        self.new_paths: list = []


class _Lane:
    """One worker process, its current job and the thread that reads its answers."""

    def __init__(self, name: str, on_done):
        self.name = name
        self._on_done = on_done
        self.proc = None
        self.conn = None
        self.job: _Job | None = None
        self.jobs = 0
        #: the engine paths this lane's worker has run (a new worker knows none)
        self.paths: set = set()

    def busy(self) -> bool:
        return self.job is not None and not self.job.done.is_set()

    def start(self) -> None:
        # a fresh interpreter (not fork: the server has threads; not multiprocessing's
        # spawn, which would import the caller's __main__ again) on one end of a socket pair
        import encircle

        ours, theirs = socket.socketpair()
        env = dict(os.environ)
        root = str(Path(encircle.__file__).resolve().parents[1])  # the encircle we run
        env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
        proc = subprocess.Popen([sys.executable, "-m", "encircle.explore.worker",
                                 str(theirs.fileno())], pass_fds=(theirs.fileno(),), env=env,
                                stdin=subprocess.DEVNULL, close_fds=True)
        theirs.close()
        conn = Connection(ours.detach())
        self.proc, self.conn = proc, conn
        threading.Thread(target=self._read, args=(proc, conn), daemon=True,
                         name=f"encircle-explore-{self.name}-reader").start()

    def submit(self, job: _Job) -> None:
        if self.proc is None or self.proc.poll() is not None:
            self.start()
            self.paths = set()
        self.jobs += 1
        self.job = job
        self.conn.send(("run", id(job), job.tables))

    def _read(self, proc, conn) -> None:
        while True:
            try:
                msg = conn.recv()
            except (EOFError, OSError):  # killed (cancel) or died
                job = self.job
                if job is not None and not job.done.is_set() and self.proc is proc:
                    job.error = job.error or f"the worker process stopped (exit code {proc.poll()})"
                    job.done.set()
                return
            job = self.job
            if job is None or msg[1] != id(job):
                continue  # an answer to a job given up meanwhile
            if msg[0] == "done":
                self._on_done(job, msg[2])
                job.seconds, job.new_paths = msg[3], msg[4]
            else:
                job.error = msg[2]
            job.done.set()

    def kill(self) -> None:
        proc, conn = self.proc, self.conn
        self.proc = self.conn = None
        if proc is not None:
            with contextlib.suppress(Exception):
                proc.kill()
                proc.wait(timeout=5)
        if conn is not None:
            with contextlib.suppress(Exception):
                conn.close()


class Runner:
    """Simulate validated scenario tables in worker processes (cached, one run at a time
    per worker, cancellable).

    Parameters
    ----------
    cache_size : int
        How many results to keep.
    wait : float
        Seconds a request waits for its run before it is :class:`Pending`.

    Attributes
    ----------
    last_seconds : float
        The last run's time in its worker (0 when it came from the cache).
    simulations : int
        Runs simulated so far.
    """

    def __init__(self, cache_size: int = 16, wait: float = 4.0):
        self.cache_size = int(cache_size)
        self.wait = float(wait)
        self._cache: OrderedDict = OrderedDict()
        self._lock = threading.Lock()
        self._lanes = {name: _Lane(name, self._store) for name in LANES}
        self.last_seconds = 0.0
        self.simulations = 0
        #: (estimated, measured) seconds of recent runs on paths already loaded
        self.timings: list = []

    # ------------------------------------------------------------------ cache
    def _store(self, job: _Job, results) -> None:
        with self._lock:
            for k, r in zip(job.keys, results):
                self._cache[k] = r
            while len(self._cache) > self.cache_size:
                self._cache.popitem(last=False)

    def cached(self, checked) -> list | None:
        """The results of ``checked`` if every one is in the cache, else None."""
        keys = [canonical_json(c.data) for c in checked]
        with self._lock:
            if not all(k in self._cache for k in keys):
                return None
            for k in keys:
                self._cache.move_to_end(k)
            return [self._cache[k] for k in keys]

    # ------------------------------------------------------------------ runs
    def run(self, checked, wait: float | None = None, lane: str = "interactive",
            estimate: float = 0.0, path: str = "") -> list:
        """Results of ``checked`` (a list of :class:`~encircle.explore.settings.Checked`
        holding run specs), in order; the runs not in the cache go to the worker ``lane``
        in one batch (those with the same horizon and integrator in one engine call).

        Parameters
        ----------
        checked : list of Checked
        wait : float, optional
            Seconds to wait (default :attr:`wait`).
        lane : {"interactive", "background"}
        estimate : float
            The cost model's seconds (:mod:`encircle.explore.cost`), recorded beside the
            measured ones (:attr:`timings`).
        path : str
            The engine path the runs take (:func:`encircle.explore.cost.engine_path`): a
            path the worker has not run yet loads or compiles first, which a
            :class:`Pending` message says.

        Raises
        ------
        Pending
            Still computing after ``wait`` seconds, or the worker is busy with another run.
        RunFailed, Cancelled
        """
        wait = self.wait if wait is None else float(wait)
        deadline = time.monotonic() + wait
        keys = tuple(canonical_json(c.data) for c in checked)
        ln = self._lanes[lane]
        while True:
            with self._lock:
                if all(k in self._cache for k in keys):
                    return self._hit(keys)
                job = ln.job
                if job is not None and job.keys == keys and not job.consumed:
                    mine = True  # already computing (a poll, another tab): wait for it
                elif ln.busy():
                    mine = False
                else:
                    job = _Job(keys, [c.data for c in checked], estimate, path)
                    job.todo = sum(k not in self._cache for k in keys)
                    job.first = bool(path) and path not in ln.paths
                    ln.submit(job)
                    mine = True
            left = deadline - time.monotonic()
            if not mine:  # the worker is busy with another run: wait for it, then ours
                if left <= 0 or not job.done.wait(left):
                    raise Pending(f"waiting for another run to finish ({_age(job)} so far)",
                                  time.monotonic() - job.started, waiting=True)
                continue
            if not job.done.wait(max(0.0, left)):
                raise Pending(f"computing for {_age(job)}", time.monotonic() - job.started,
                              first=job.first)
            with self._lock:
                job.consumed = True
                if job.cancelled:
                    raise Cancelled("cancelled")
                if job.error is not None:
                    raise RunFailed(job.error)
                if not job.counted:
                    job.counted = True
                    self.simulations += job.todo
                    self.last_seconds = job.seconds
                    ln.paths.update(job.new_paths)
                    if not job.new_paths and job.estimate > 0:
                        self.timings = (self.timings + [(job.estimate, job.seconds)])[-10:]
                if all(k in self._cache for k in keys):
                    return self._hit(keys)
            # evicted meanwhile by other runs (a small cache): run it again

    def _hit(self, keys) -> list:
        for k in keys:
            self._cache.move_to_end(k)
        return [self._cache[k] for k in keys]

    def busy(self) -> list[str]:
        """The lanes computing now."""
        return [name for name, ln in self._lanes.items() if ln.busy()]

    def cancel(self) -> bool:
        """Cancel the runs computing now (their workers are killed; the next run starts a
        fresh one). True if one was."""
        hit = False
        with self._lock:
            for ln in self._lanes.values():
                if ln.busy():
                    job = ln.job
                    job.cancelled = True
                    job.error = "cancelled"
                    ln.kill()
                    job.done.set()
                    hit = True
        return hit

    def close(self) -> None:
        """Stop the worker processes."""
        with self._lock:
            for ln in self._lanes.values():
                if ln.job is not None and not ln.job.done.is_set():
                    ln.job.cancelled = ln.job.consumed = True
                    ln.job.done.set()
                ln.kill()

    def pids(self) -> dict:
        """``{lane: pid}`` of the running workers."""
        return {name: ln.proc.pid for name, ln in self._lanes.items()
                if ln.proc is not None and ln.proc.poll() is None}


def _age(job: _Job) -> str:
    return f"{time.monotonic() - job.started:.0f} s"
