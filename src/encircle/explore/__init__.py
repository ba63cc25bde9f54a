"""``encircle explore``: the controller family, live in a browser.

A local web page with the controls of a scenario (``tau``, the gains, the initial set, the
target's motion, ``R``, ``sigma``, the neighbour-acceleration mode, the observer and its
noise, the real conditions: speed source, messages, wind, faults), the views of the run
(trajectories with the live links at a scrubbed time, inputs, speeds and headings, errors on
a log axis, ``lambda_2(t)``; above 64 UAVs the swarm's statistics and its dots coloured by
formation error), its metrics, a compare mode overlaying a second setting, and exports (a
scenario file ``encircle run`` accepts, the run's figure as PNG, the run as NetCDF). Runs
are simulated in worker processes, after a cost estimate: the page never stalls.

Why Dash (over Panel/Bokeh, the other maintained Python options)
----------------------------------------------------------------
* Maintained and plain: Dash (Plotly, MIT) is released often, installs from PyPI with no
  Node tool chain, and serves its JavaScript bundles itself, so the page works offline.
* Callbacks are pure Python functions of component values: the page's logic
  (:func:`encircle.explore.callbacks.compute`) is unit-tested without a browser, and
  client-side callbacks (plain JavaScript strings) cover what must not wait for the server
  (scrubbing the time cursor).
* Every server update is one stateless HTTP request (``POST /_dash-update-component``
  carrying the controls' values; the reply is JSON). Nothing lives in a per-session
  process: the round trip is easy to test (Flask's test client), to benchmark
  (``benchmarks/bench_explore.py`` times the real HTTP call) and to reason about. Panel and
  Bokeh keep a live Python document per browser tab over a websocket; powerful, but state
  on the server, harder to drive from a test, and a heavier server.
* Plotly figures accept compact typed arrays, so a decimated run (<= 400 points a trace)
  travels in a few tens of kB.

Modules: :mod:`.settings` (knobs -> scenario table -> validation), :mod:`.cost` (a run's
time, estimated before it runs), :mod:`.figures` (runs -> plotly figures), :mod:`.runner`
(cached simulation in worker processes, cancellable) and :mod:`.worker` (the worker
process), :mod:`.callbacks` (the main callback and the wiring), :mod:`.layout` (the page),
:mod:`.export` (TOML, PNG, NetCDF), :mod:`.app` (the app and its local server).
"""

from encircle.explore.app import HOST, Server, make_app, serve
from encircle.explore.callbacks import compute
from encircle.explore.settings import KNOBS, REAL_CONDITIONS_KNOBS, scenario_dict

__all__ = ["HOST", "KNOBS", "REAL_CONDITIONS_KNOBS", "Server", "compute", "make_app",
           "scenario_dict", "serve"]
