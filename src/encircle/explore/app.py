"""The Dash application and its local server.

:func:`make_app` builds the app for a scenario table (a file's, or the paper's);
:func:`serve` runs it on ``127.0.0.1`` only (the page runs simulations on request: it is a
local tool, not a service) with a threaded WSGI server that a caller can stop. The server
never simulates itself: its :class:`~encircle.explore.runner.Runner` sends the runs to
worker processes, so a run never holds up another tab's requests.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

from encircle.explore import settings as S
from encircle.explore.cost import BUDGET
from encircle.explore.runner import Runner

__all__ = ["make_app", "Server", "serve", "HOST", "WARM_SECONDS"]

#: the only address the server binds
HOST = "127.0.0.1"
#: how long ``make_app(warm=True)`` waits for the starting run (the page asks for it again
#: if it is still computing then)
WARM_SECONDS = 120.0


def make_app(file=None, base: dict | None = None, warm: bool = False, budget: float | None = None,
             runner: Runner | None = None):
    """The Dash app exploring scenario ``file`` (or the table ``base``; default the paper's
    set A, tau = -0.1, 60 s).

    A bad file raises :class:`encircle.io.checking.ConfigError` (the CLI prints its one line).
    The app's ``encircle`` attribute holds ``base``, the knob defaults and the runner.
    ``warm``: run the starting settings once now (starts the worker process, loads the
    compiled engine and fills the cache), so that the first page load is quick.
    ``budget``: the seconds a change may run at once (default
    :data:`encircle.explore.cost.BUDGET`); ``runner``: the :class:`Runner` to use (default
    a new one).
    """
    import dash

    from encircle.explore.callbacks import compute, register
    from encircle.explore.layout import index_string, layout

    has_file = file is not None
    if has_file:
        base = S.base_from_file(file)
    elif base is None:
        base = S.PAPER_BASE
    values = S.knob_defaults(base, has_file=has_file)
    app = dash.Dash(__name__, title="encircle explore", update_title=None,
                    serve_locally=True)
    app.index_string = index_string
    budget = BUDGET if budget is None else float(budget)
    app.layout = layout(values, has_file=has_file,
                        file_name=str(Path(file).name) if has_file else "", budget=budget)
    runner = Runner() if runner is None else runner
    register(app, base, runner, budget)
    app.encircle = {"base": base, "values": values, "runner": runner, "has_file": has_file,
                    "budget": budget}
    if warm:  # the worker's first run loads (or, cold, compiles) the engine: wait, bounded
        deadline = time.monotonic() + WARM_SECONDS
        page = compute(values, False, base, runner, budget=budget)
        while page.pending and time.monotonic() < deadline:
            page = compute(values, False, base, runner, poll=True, budget=budget)
    return app


class Server:
    """A running server: ``url``, ``port``; :meth:`stop` shuts it down.

    Parameters
    ----------
    app : dash.Dash
    port : int
        TCP port on 127.0.0.1 (0: any free port).
    quiet : bool
        Do not log every request (werkzeug's access log).
    """

    def __init__(self, app, port: int = 8050, quiet: bool = True):
        import logging

        from werkzeug.serving import make_server

        if quiet:
            logging.getLogger("werkzeug").setLevel(logging.WARNING)
        self.app = app
        self._srv = make_server(HOST, int(port), app.server, threaded=True)
        self.port = self._srv.server_port
        self.url = f"http://{HOST}:{self.port}/"
        self._thread: threading.Thread | None = None

    def serve_forever(self) -> None:
        """Serve in this thread until :meth:`stop` (or Ctrl-C)."""
        self._srv.serve_forever()

    def start(self) -> "Server":
        """Serve in a background thread; returns self."""
        self._thread = threading.Thread(target=self._srv.serve_forever, daemon=True,
                                        name="encircle-explore")
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop serving, close the socket and stop the app's worker processes."""
        self._srv.shutdown()
        self._srv.server_close()
        if self._thread is not None:
            self._thread.join(timeout=5)
        runner = getattr(self.app, "encircle", {}).get("runner")
        if runner is not None:
            runner.close()


def serve(app, port: int = 8050) -> Server:
    """A :class:`Server` for ``app`` on ``127.0.0.1:port``, not yet serving."""
    return Server(app, port)
