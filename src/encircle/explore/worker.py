"""The explorer's worker process: simulates the page's runs, apart from its web server.

Started by :class:`encircle.explore.runner.Runner` as ``python -m encircle.explore.worker FD``,
``FD`` one end of a socket pair. It receives ``("run", job, tables)``, rebuilds each run from
its scenario table (:func:`encircle.io.scenario_file.scenario_from_dict`: the numbers are
those of ``encircle run`` on the exported file), simulates them (runs with the same horizon
and integrator in one batch) and answers ``("done", job, results, seconds, new_paths)``
(``new_paths``: the engine paths this process ran for the first time, whose code it loaded
or compiled) or ``("error", job, message)``. It stops at ``("stop",)``, when the server's
end closes, or when the server dies.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
import traceback

__all__ = ["worker_main", "main"]


def _quiet_child() -> None:
    """A worker leaves Ctrl-C to the server, dies on ``SIGTERM`` (the default action:
    nothing of the server's to clean up) and dies with the server: a watchdog thread ends
    the process once its parent has gone, even in the middle of a run. (Not
    ``PR_SET_PDEATHSIG``: that fires when the *thread* that started the worker ends, and
    the server starts it from a request's thread.)"""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    parent = os.getppid()

    def watch():
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(0)

    threading.Thread(target=watch, daemon=True, name="encircle-explore-watchdog").start()


def worker_main(conn) -> None:
    """The worker process: simulate each ``("run", job, tables)`` it receives, answer
    ``("done", job, results, seconds, new_paths)`` or ``("error", job, message)``; stop at
    ``("stop",)`` or when the server's end of the pipe closes."""
    _quiet_child()
    from encircle.explore.cost import engine_path
    from encircle.explore.settings import PAGE_FILE
    from encircle.io.scenario_file import scenario_from_dict
    from encircle.run.simulation import simulate_many

    seen: set = set()  # the engine paths this process has run (compiled or loaded)
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        if msg[0] != "run":
            return
        _, job, tables = msg
        try:
            t0 = time.perf_counter()
            specs = [scenario_from_dict(t, file=PAGE_FILE) for t in tables]
            groups: dict = {}
            for i, spec in enumerate(specs):
                groups.setdefault(spec.group_key(), (spec.simulate_kwargs(), []))[1].append(i)
            results: list = [None] * len(specs)
            for kw, idx in groups.values():
                for i, r in zip(idx, simulate_many([specs[i].scenario for i in idx], **kw)):
                    results[i] = r
            paths = {engine_path(spec) for spec in specs}
            new = sorted(paths - seen)
            seen |= paths
            reply = ("done", job, results, time.perf_counter() - t0, new)
        except Exception as e:  # noqa: BLE001 - said to the page, the worker lives on
            traceback.print_exc()
            reply = ("error", job, f"{type(e).__name__}: {e}")
        try:
            conn.send(reply)
        except (EOFError, OSError):
            return


def main(argv=None) -> None:
    """``python -m encircle.explore.worker FD``."""
    from multiprocessing.connection import Connection

    argv = sys.argv[1:] if argv is None else argv
    worker_main(Connection(int(argv[0])))


if __name__ == "__main__":
    main()
