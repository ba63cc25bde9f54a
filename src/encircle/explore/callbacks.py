"""The page's behaviour: what a change of the controls computes, and the Dash wiring.

One server callback (:func:`compute`) turns the controls into runs and everything drawn from
them; it is the round trip ``benchmarks/bench_explore.py`` times. It validates the controls
(messages beside them), estimates the runs' cost (:mod:`encircle.explore.cost`: beyond the
page's budget a run is refused beside the control its cost comes from, or, asked to, runs in
the background) and has the runner's worker process simulate them; a run still computing
after a few seconds is *pending*: the page says so, shows a cancel button and asks again
every :data:`POLL_MS` ms. The time cursor is a client-side callback (:data:`CURSOR_JS`):
scrubbing redraws the agents, live links and time lines in the browser from data the server
sent once, with no request. Exports are server callbacks that reuse the cached runs (the
scenario file needs no run at all).

The trajectories' frame (``view``: the world, or the target's, turning with a rotating
formation's slots) is an input of the main callback: changing it redraws the cached runs.
A run the model refuses only as it starts (``formation.orbit_rate = "auto"`` when no rate
fits, an orbit with faults) gets that message beside the control of its key, and the status
line says what ``simulate`` warns about the slots (slower than ``uav.v_min``, ...).
"""

from __future__ import annotations

import re
import traceback
import warnings
from dataclasses import dataclass, field

import numpy as np

from encircle.measure.metrics import METRIC_DOCS
from encircle.model.orbit import warn_infeasible
from encircle.explore import cost as C
from encircle.explore import settings as S
from encircle.explore.figures import FIGURE_KEYS, check_view, figures, scrub_data
from encircle.explore.runner import Cancelled, Pending, RunFailed
from encircle.explore.layout import POLL_MS, fmt, metrics_table

__all__ = ["Page", "MAX_SAMPLES", "POLL_MS", "check", "compute", "metric_rows", "register",
           "update_request", "json_id", "CURSOR_JS", "SYNC_JS", "fmt"]


_OBSERVER_METRICS = ("speed_est_time", "speed_est_rms", "speed_est_max")


@dataclass
class Page:
    """What one change of the controls produces.

    ``errors``: ``{knob id: message}`` (``"_"``: not about one knob); when it is not empty,
    nothing ran and the figures are None (the page keeps showing the last good run).
    ``pending``: the run is still computing (the page asks again, :data:`POLL_MS`).
    """

    figs: dict | None = None
    scrub: dict | None = None
    metrics: list = field(default_factory=list)
    errors: dict = field(default_factory=dict)
    status: str = ""
    pending: bool = False
    t_end: float | None = None
    results: list = field(default_factory=list)
    tables: list = field(default_factory=list)


def metric_rows(results) -> list[dict]:
    """``[{"name", "doc", "values": [float per run]}]``, observer rows only with an observer."""
    ms = [r.metrics() for r in results]
    has_obs = any(r.speed_estimates is not None for r in results)
    rows = []
    for name in ms[0]:
        if name in _OBSERVER_METRICS and not has_obs:
            continue
        rows.append({"name": name, "doc": METRIC_DOCS.get(name, ""),
                     "values": [float(m[name]) for m in ms]})
    return rows


def _check_all(values: dict, base: dict, compare: bool) -> tuple[list, dict]:
    """Validate A (and B); on failure, also each knob alone (on the file's own values), so
    that every bad control gets its message, not only the first.

    A choice the drop-down does not offer (an unknown initial state or target, a
    tolerance that is not a number, an empty choice) is a message on its control first; the
    rest of the controls are then checked with the starting value in its place, only to
    find their own messages (nothing runs while there is a message).
    """
    has_file = base is not S.PAPER_BASE
    good = S.knob_defaults(base, has_file=has_file)
    own = S.KNOBS + S.REAL_CONDITIONS_KNOBS
    errors = S.check_choices(values, own + (S.COMPARE_KNOBS if compare else ()), base, has_file)
    errors.update(S.check_numbers(values))
    errors.update(S.check_texts(values))
    values = {k: good.get(k, v) if k in errors else v for k, v in values.items()}
    a = S.validate(S.scenario_dict(values, base))
    checked = [a]
    for k, msg in a.errors.items():
        errors.setdefault(k, msg)
    if compare:
        b = S.validate(S.compare_dict(values, base), S.COMPARE_KNOBS)
        checked.append(b)
        for k, msg in b.errors.items():
            errors.setdefault(k, msg)
    if errors:
        for k in own:
            if k.id in errors or k.id not in values or _same(values[k.id], good.get(k.id)):
                continue
            alone = {**good, k.id: values[k.id]}
            if k.key.startswith("initial."):  # seed and n count only with random states
                alone["initial"] = values.get("initial", good["initial"])
            for kid, msg in S.validate(S.scenario_dict(alone, base)).errors.items():
                errors.setdefault(kid, msg)
    return checked, errors


def _same(a, b) -> bool:
    """``a == b``, False where comparing fails (a request can carry any JSON value)."""
    try:
        return bool(a == b)
    except Exception:  # noqa: BLE001 - an odd value from a request is not the default
        return False


#: most output samples per run the page simulates and draws (a longer run: ``encircle run``)
MAX_SAMPLES = 50_000


def _check_size(spec) -> dict:
    from encircle.run.simulation import sample_times

    T = sample_times(spec.t_end, spec.t_sample).size
    if T > MAX_SAMPLES:
        return {"t_end": f"t_end = {spec.t_end:g} gives {T} output samples: the page draws at most "
                         f"{MAX_SAMPLES} (shorten it, or run the file with encircle run)"}
    return {}


def check(values: dict, compare: bool, base: dict) -> tuple[list, dict]:
    """The validated tables of A (and B), or messages by knob id (nothing runs): what an
    export of the scenario file needs, and the first half of :func:`compute`."""
    try:
        checked, errors = _check_all(values, base, compare)
        if not errors:
            errors = _check_size(checked[0].spec)
    except Exception as e:  # noqa: BLE001 - a value no check foresaw: a message, never a 500
        traceback.print_exc()
        return [], {"_": f"cannot check these settings: {type(e).__name__}: {e} (please report it)"}
    return checked, errors


def _refusal(est, total: float, budget: float, factor: float, background: bool,
             has_n: bool) -> dict:
    """``{knob id: message}`` refusing a run estimated at ``total`` seconds (``est``: the
    costliest run's estimate), beside the control the cost comes from most, with what would
    fit and how to run it anyway; empty when it may run."""
    if total <= budget or (background and total <= C.MAX_BACKGROUND):
        return {}
    f = est.feats
    kid = C.culprit(est)
    if kid == "n" and not has_n:
        kid = "initial"  # the file's (or a set's) states: no n to turn down
    what = (f"{f['n']} UAVs over {f['t_end']:g} s" + (", large-swarm path" if f["sparse"] else "")
            + f", ≈{est.steps:.0f} steps")
    limit = (f"the page's {budget:g} s a change" if total <= C.MAX_BACKGROUND else
             f"the page's {budget:g} s a change and its {C.describe(C.MAX_BACKGROUND)} in the "
             "background")
    fit = C.fits(est, budget, factor)
    options = []
    every = C.lambda2_every_fit(est, budget, factor) if kid == "lambda2_every" else None
    if every:
        options.append(f"λ₂ at every k-th sample with k = {every}")
    if 1 <= fit["n"] < f["n"]:
        options.append(f"≤ {fit['n']} UAVs")
    if fit["t_end"] >= 1:
        options.append(f"t_end ≤ {fit['t_end']:.0f} s")
    if f["method"] == "adaptive" and (f["rtol"] or 1e-6) < 1e-6 \
            and C.seconds_with(est, factor, rtol=1e-6) <= budget:
        options.append("rtol = atol = 1e-6 (integrator)")
    hint = {"speed_source": " The observer in the loop (fractional) takes many small steps: "
                            "the true speeds or a linear observer take far fewer.",
            "comm_period": " Each broadcast and read cuts the integrator's steps: a longer "
                           "period takes fewer.",
            "gust_std": " Gusts cut the steps at every sample of their table.",
            "feedback": " Measured feedback cuts the steps at every sample of the noise it "
                        "reads (noise.period).",
            "speed_std": " A noisy GPS speed cuts the steps at every sample of its noise "
                         "(noise.period).",
            "sample_period": " The zero-order hold cuts the steps at every control sample: "
                             "a longer period takes fewer."}.get(kid, "")
    msg = (f"estimated {C.describe(total)} to simulate ({what}), more than {limit}."
           + hint + (f" Fits: {', '.join(options)}." if options else "")
           + (" Or tick \"long runs in the background\", or" if total <= C.MAX_BACKGROUND
              else " Or") + " export the scenario for encircle run.")
    return {kid: msg}


def _pending_status(p: Pending, lane: str, estimate: float) -> str:
    """What the page says about a run still computing (:class:`~encircle.explore.runner.Pending`)."""
    so_far = C.describe(p.seconds)
    if p.waiting:
        return f"waiting for another run to finish ({so_far} so far): cancel it, or wait"
    what = "in the background" if lane == "background" else ""
    msg = f"computing{' ' + what if what else ''}: {so_far} of an estimated {C.describe(estimate)}"
    if p.first:
        msg += (" (a fresh worker's first run of this kind also loads the engine's code for it, "
                "or compiles it when the on-disk cache is cold: up to a few minutes)")
    return msg


def compute(values: dict, compare: bool, base: dict, runner, background: bool = False,
            poll: bool = False, budget: float = C.BUDGET, view: str = "world") -> Page:
    """Controls -> runs -> figures, cursor data and metrics (the main callback).

    Parameters
    ----------
    values : dict
        ``{knob id: value}`` as the page holds them.
    compare : bool
        Also run setting B (:func:`encircle.explore.settings.compare_dict`).
    base : dict
        The scenario table the knobs apply to (a file's, or ``PAPER_BASE``).
    runner : Runner
    background : bool
        Run what is estimated beyond ``budget`` in the background worker (up to
        :data:`encircle.explore.cost.MAX_BACKGROUND`) instead of refusing it.
    poll : bool
        The page asks again about a run in progress: wait for it only briefly.
    budget : float
        Seconds a run may take at once (:data:`encircle.explore.cost.BUDGET`): a run
        estimated beyond is refused beside the control its cost comes from most.
    view : {"world", "target"}
        The frame the trajectories are drawn in (:data:`encircle.explore.figures.VIEWS`):
        as flown, or the target's, turning with a rotating formation's slots.
    """
    try:
        view = check_view(view)
    except ValueError as e:
        return Page(errors={"_": str(e)}, status=f"not drawn: {e}")
    checked, errors = check(values, compare, base)
    if errors:
        return Page(errors=errors, status="not run: " + "; ".join(
            f"{msg}" for msg in dict.fromkeys(errors.values())))
    results = runner.cached(checked)
    total, fresh = 0.0, results is None
    if fresh:
        try:
            factor = C.machine_factor(runner.timings)
            ests = [C.estimate(c.spec, factor) for c in checked]
        except Exception as e:  # noqa: BLE001 - the estimate must not take the page down
            traceback.print_exc()
            return Page(errors={"_": f"cannot estimate this run: {type(e).__name__}: {e}"},
                        status=f"not run: cannot estimate this run: {e}")
        total = sum(e.seconds for e in ests)
        worst = max(ests, key=lambda e: e.seconds)
        errors = _refusal(worst, total, budget, factor, background,
                          has_n=values.get("initial") == "random")
        if errors:
            return Page(errors=errors, status="not run: " + next(iter(errors.values())))
        lane = "background" if total > budget else "interactive"
        try:
            results = runner.run(checked, wait=0.5 if poll else None, lane=lane,
                                 estimate=total, path=C.engine_path(checked[0].spec))
        except Pending as p:
            return Page(pending=True, status=_pending_status(p, lane, total))
        except Cancelled:
            return Page(errors={"_": "cancelled: change a control to run again"},
                        status="cancelled: change a control to run again")
        except RunFailed as e:
            kid, msg = _run_refusal(str(e))
            if kid is not None:  # the model refused it as the run started: beside its control
                return Page(errors={kid: msg}, status=f"not run: {msg}")
            return Page(errors={"_": f"simulation failed: {e}"}, status=f"simulation failed: {e}")
        except Exception as e:  # noqa: BLE001 - the server must not die; say what happened
            traceback.print_exc()
            return Page(errors={"_": f"simulation failed: {type(e).__name__}: {e}"},
                        status=f"simulation failed: {type(e).__name__}: {e}")
    bad = [r for r in results if not (np.all(np.isfinite(r.positions)) and np.all(np.isfinite(r.inputs)))]
    if bad:  # never draw NaN as a result
        msg = "the run diverged (non-finite states); try a tighter tolerance or other gains"
        return Page(errors={"_": msg}, status=msg)
    r0, spec = results[0], checked[0].spec
    info = r0.integrator
    tol = f"rtol {info['rtol']:g}" if "rtol" in info else f"dt {info.get('dt', '?')}"
    status = (f"{spec.scenario.n} UAVs, {spec.t_end:g} s, {info.get('method')} ({tol}, "
              f"{info.get('steps')} steps)" + (" · compare A (solid) vs B (dashed)" if compare else "")
              + (f" · simulated in {C.describe(runner.last_seconds)} (estimated "
                 f"{C.describe(total)})" if fresh and runner.last_seconds else " · from the cache"))
    warn = [f"{'AB'[i]}: the integrator hit its step limit" for i, r in enumerate(results)
            if r.integrator.get("limited")]
    warn += _infeasible_slots(spec, r0)
    if warn:
        status += " · " + "; ".join(warn)
    return Page(figs=figures(results, view=view), scrub=scrub_data(results, view=view),
                metrics=metric_rows(results),
                status=status, t_end=spec.t_end, results=results,
                tables=[c.data for c in checked])


def _infeasible_slots(spec, result) -> list[str]:
    """What ``simulate`` warns about the run's slots (the worker's warnings reach no page):
    fixed or rotating slots slower than ``uav.v_min``, faster than ``uav.v_max``, turning
    tighter than the airframe allows (:func:`encircle.model.orbit.warn_infeasible`, at the
    rate the run flew: ``"auto"`` as chosen)."""
    s = spec.scenario
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # said in the status line instead
        try:
            return warn_infeasible(s.formation, s.target, s.uav, spec.t_end, result.orbit_rate)
        except Exception:  # noqa: BLE001 - a warning's check must not take the page down
            traceback.print_exc()
            return []


#: a worker's message of a :class:`~encircle.errors.ValidationError` raised as the run
#: started (``formation.orbit_rate = 'auto'`` no rate fits, an orbit with faults): its key
_REFUSED = re.compile(r"^ValidationError: ([A-Za-z_][\w.]*(?:\[\d+\])?[\w.]*) = ")


def _run_refusal(message: str) -> tuple[str | None, str]:
    """``(knob id, message)`` of a run the model refused when it started (the simulation's
    own :class:`~encircle.errors.ValidationError`, not a file's check), or ``(None, message)``."""
    m = _REFUSED.match(message)
    if not m:
        return None, message
    return S.knob_of_key(m.group(1)), message[len("ValidationError: "):]


# ------------------------------------------------------------------------ client side
#: slider <-> number field of one knob: the field is the knob's value (it accepts anything,
#: so bad values reach validation); the slider follows it when it is in range
SYNC_JS = """
function(slider, field, lo, hi) {
    const nu = window.dash_clientside.no_update;
    const trig = window.dash_clientside.callback_context.triggered;
    const fromSlider = trig.length && trig[0].prop_id.indexOf('"slider"') >= 0;
    if (fromSlider) { return [nu, slider]; }
    if (typeof field === 'number' && isFinite(field) && field >= lo && field <= hi) {
        return [field, nu];
    }
    return [nu, nu];
}
"""

#: the time cursor: agents, live links (eqn:adj, shaded by weight), desired slots and time
#: lines at the scrubbed time, drawn in the browser. A swarm (``scrub.swarm``) is drawn
#: relative to the target, each UAV a dot coloured by its formation error, the links (found
#: on a grid of cells of side R: O(n d), not O(n^2)) as one trace of at most
#: ``scrub.max_links`` of them (every k-th), the cursor's line giving all of their count.
#: Decoded arrays are kept while the data stays the same (scrubbing decodes nothing).
CURSOR_JS = """
function(figs, scrub, t) {
    const nu = window.dash_clientside.no_update;
    if (!figs || !scrub) { return [nu, nu, nu, nu, nu, nu]; }
    const memo = window.encircleScrub = (window.encircleScrub && window.encircleScrub.scrub === scrub)
        ? window.encircleScrub : {scrub: scrub, arrays: new Map()};
    const dec = function(o) {
        if (memo.arrays.has(o)) { return memo.arrays.get(o); }
        const s = atob(o.bdata), b = new Uint8Array(s.length);
        for (let i = 0; i < s.length; i++) { b[i] = s.charCodeAt(i); }
        const a = o.dtype === 'u1' ? b : o.dtype === 'f8' ? new Float64Array(b.buffer)
            : new Float32Array(b.buffer);
        memo.arrays.set(o, a);
        return a;
    };
    const ts = dec(scrub.t);
    let k = 0;
    for (let i = 1; i < ts.length; i++) {
        if (Math.abs(ts[i] - t) < Math.abs(ts[k] - t)) { k = i; }
    }
    const tk = ts[k];
    const traj = Object.assign({}, figs.traj);
    traj.data = figs.traj.data.slice();
    const info = [];
    if (scrub.swarm) {
        const lo = scrub.lo, hi = scrub.hi;
        scrub.runs.forEach(function(run, ri) {
            const rel = dec(run.rel), err = dec(run.err), off = dec(run.offsets),
                  lam = dec(run.lambda2), n = run.n, o = k * n * 2, oe = k * n, R = run.R;
            // agents 0..n-1 the UAVs drawn, n the target (at the origin): links as eqn:adj
            const x = new Array(n + 1), y = new Array(n + 1), c = new Array(n), cells = new Map();
            let alive = 0;
            for (let i = 0; i <= n; i++) {
                const e = i < n ? err[oe + i] : 0;
                if (e === 255) { x[i] = null; y[i] = null; c[i] = null; continue; }
                x[i] = i < n ? rel[o + 2 * i] : 0; y[i] = i < n ? rel[o + 2 * i + 1] : 0;
                if (i < n) { c[i] = lo + (hi - lo) * e / 254; alive++; }
                const key = Math.floor(x[i] / R) + ',' + Math.floor(y[i] / R);
                if (!cells.has(key)) { cells.set(key, []); }
                cells.get(key).push(i);
            }
            const pairs = function(visit) {
                for (let i = 0; i <= n; i++) {
                    if (x[i] === null) { continue; }
                    const cx = Math.floor(x[i] / R), cy = Math.floor(y[i] / R);
                    for (let dx = -1; dx <= 1; dx++) {
                        for (let dy = -1; dy <= 1; dy++) {
                            const cell = cells.get((cx + dx) + ',' + (cy + dy));
                            if (!cell) { continue; }
                            for (const j of cell) {
                                if (j > i && Math.hypot(x[i] - x[j], y[i] - y[j]) <= R) { visit(i, j); }
                            }
                        }
                    }
                }
            };
            let links = 0;
            pairs(function() { links++; });
            const every = Math.max(1, Math.ceil(links / scrub.max_links));
            const lx = [], ly = [];
            let m = 0;
            pairs(function(i, j) {
                if (m++ % every === 0) { lx.push(x[i], x[j], null); ly.push(y[i], y[j], null); }
            });
            traj.data.push({type: 'scatter', mode: 'lines', x: lx, y: ly, hoverinfo: 'skip',
                showlegend: false, line: {color: 'rgba(40,100,200,0.4)', width: 0.7, dash: run.dash}});
            const size = n <= 256 ? 6 : n <= 1024 ? 4.5 : 3;
            if (ri === 0) {
                // the slots P_i(t) = Rot(orbit t) P_i(0) (run.orbit 0: fixed, or the target's frame)
                const sx = [], sy = [], co = Math.cos(run.orbit * tk), so = Math.sin(run.orbit * tk);
                for (let i = 0; i < n; i++) {
                    const ox = off[2 * i], oy = off[2 * i + 1];
                    sx.push(run.orbit ? co * ox - so * oy : ox); sy.push(run.orbit ? so * ox + co * oy : oy);
                }
                traj.data.push({type: 'scatter', mode: 'markers', x: sx, y: sy, showlegend: false,
                    hoverinfo: 'skip', marker: {symbol: 'circle-open', size: size + 2,
                    color: '#c8c8c8', line: {width: 0.8}}});
            }
            traj.data.push({type: 'scatter', mode: 'markers', x: x.slice(0, n), y: y.slice(0, n),
                showlegend: false, name: run.label, hoverinfo: 'x+y+name', marker: {size: size, color: c,
                cmin: lo, cmax: hi, colorscale: scrub.colorscale,
                symbol: run.dash === 'solid' ? 'circle' : 'square'}});
            info.push((scrub.compare ? run.label + ': ' : '') + alive + ' UAVs'
                      + (run.n_all > n ? ' drawn of ' + run.n_all : '') + ', ' + links + ' links'
                      + (run.n_all > n ? ' among them' : '')
                      + (every > 1 ? ' (' + Math.ceil(links / every) + ' drawn)' : '')
                      + ', λ₂ = ' + lam[k].toPrecision(4));
        });
        traj.data.push({type: 'scatter', mode: 'markers', x: [0], y: [0], name: 'target',
            showlegend: false, marker: {symbol: 'star', size: 14, color: 'black'}});
    } else {
        scrub.runs.forEach(function(run) {
            const pos = dec(run.pos), lam = dec(run.lambda2), m = run.m, n = m - 1, o = k * m * 2;
            const X = function(i) { return pos[o + 2 * i]; }, Y = function(i) { return pos[o + 2 * i + 1]; };
            // a dropped UAV is no longer part of the graph: neither it nor its links drawn
            const gone = function(i) { return i < n && run.drop && run.drop[i] !== null && tk >= run.drop[i]; };
            const bins = [[[], []], [[], []], [[], []], [[], []]];
            let links = 0;
            for (let i = 0; i < m; i++) {
                if (gone(i)) { continue; }
                for (let j = i + 1; j < m; j++) {
                    if (gone(j)) { continue; }
                    const r = Math.hypot(X(i) - X(j), Y(i) - Y(j));
                    if (r <= run.R) {
                        const b = Math.min(3, Math.floor(4 * (1 - r / run.R)));
                        bins[b][0].push(X(i), X(j), null);
                        bins[b][1].push(Y(i), Y(j), null);
                        links++;
                    }
                }
            }
            bins.forEach(function(bn, b) {
                traj.data.push({type: 'scatter', mode: 'lines', x: bn[0], y: bn[1], hoverinfo: 'skip',
                    showlegend: false, line: {color: 'rgba(40,100,200,' + (0.2 + 0.25 * b) + ')',
                    width: 0.8 + 0.7 * b, dash: run.dash}});
            });
            const sx = [], sy = [], ux = [], uy = [];
            // the slots P_i(t) = Rot(orbit t) P_i(0) about the target (run.orbit 0: fixed slots,
            // or the target's frame, where they stand still)
            const co = Math.cos(run.orbit * tk), so = Math.sin(run.orbit * tk);
            for (let i = 0; i < n; i++) {
                const ox = run.offsets[i][0], oy = run.offsets[i][1];
                sx.push(X(n) + (run.orbit ? co * ox - so * oy : ox));
                sy.push(Y(n) + (run.orbit ? so * ox + co * oy : oy));
                ux.push(gone(i) ? null : X(i)); uy.push(gone(i) ? null : Y(i));
            }
            traj.data.push({type: 'scatter', mode: 'markers', x: sx, y: sy, showlegend: false,
                hoverinfo: 'skip', marker: {symbol: 'circle-open', size: 11, color: run.colors,
                line: {width: 1.2}}});
            traj.data.push({type: 'scatter', mode: 'markers', x: ux, y: uy, showlegend: false,
                name: run.label, hoverinfo: 'x+y+name', marker: {size: 9, color: run.colors,
                symbol: run.dash === 'solid' ? 'circle' : 'square', line: {color: 'white', width: 1}}});
            if (run === scrub.runs[0]) {
                traj.data.push({type: 'scatter', mode: 'markers', x: [X(n)], y: [Y(n)], name: 'target',
                    showlegend: false, marker: {symbol: 'star', size: 14, color: 'black'}});
            }
            info.push((scrub.compare ? run.label + ': ' : '') + links + ' links, λ₂ = '
                      + lam[k].toPrecision(4));
        });
    }
    const vline = {type: 'line', xref: 'x', yref: 'paper', x0: tk, x1: tk, y0: 0, y1: 1,
                   line: {color: '#666', width: 1, dash: 'dot'}};
    const withLine = function(f) {
        const g = Object.assign({}, f);
        g.layout = Object.assign({}, f.layout, {shapes: [vline]});
        return g;
    };
    return [traj, withLine(figs.inputs), withLine(figs.speeds), withLine(figs.errors),
            withLine(figs.lambda2), 't = ' + tk.toFixed(1) + ' s · ' + info.join(' · ')];
}
"""


# ------------------------------------------------------------------------ wiring
def register(app, base: dict, runner, budget: float = C.BUDGET) -> None:
    """Attach the callbacks to ``app`` (built by :func:`encircle.explore.layout.layout`);
    ``budget``: seconds a run may take at once (:func:`compute`)."""
    from dash import ALL, MATCH, Input, Output, State, ctx, dcc, no_update

    from encircle.explore.export import figure_png, result_netcdf, scenario_toml

    knob = {"type": "knob", "knob": ALL}

    app.clientside_callback(
        SYNC_JS,
        Output({"type": "slider", "knob": MATCH}, "value"),
        Output({"type": "knob", "knob": MATCH}, "value"),
        Input({"type": "slider", "knob": MATCH}, "value"),
        Input({"type": "knob", "knob": MATCH}, "value"),
        State({"type": "slider", "knob": MATCH}, "min"),
        State({"type": "slider", "knob": MATCH}, "max"),
        prevent_initial_call=True)

    # seed and n apply to random initial states only
    app.clientside_callback(
        "function(init) { const off = init !== 'random'; return [off, off]; }",
        Output({"type": "knob", "knob": "seed"}, "disabled"),
        Output({"type": "knob", "knob": "n"}, "disabled"),
        Input({"type": "knob", "knob": "initial"}, "value"))
    # the observer's output frame applies to an observer only (settings.scenario_dict)
    app.clientside_callback(
        "function(obs) { return obs === 'none'; }",
        Output({"type": "knob", "knob": "observer_frame"}, "disabled"),
        Input({"type": "knob", "knob": "observer"}, "value"))

    def _values():
        knobs = next(s for s in ctx.states_list if isinstance(s, list))
        return {i["id"]["knob"]: i.get("value") for i in knobs}

    @app.callback(
        Output("figs", "data"), Output("scrub", "data"), Output("metrics", "children"),
        Output({"type": "msg", "knob": ALL}, "children"), Output("status", "children"),
        Output("status", "className"), Output("time", "max"), Output("time", "marks"),
        Output("poll", "disabled"), Output("cancel", "style"),
        Input(knob, "value"), Input("compare", "value"), Input("background", "value"),
        Input("view", "value"), Input("poll", "n_intervals"))
    def update(vals, compare, background, view, _ticks):
        values = {i["id"]["knob"]: i.get("value") for i in ctx.inputs_list[0]}
        msg_ids = [o["id"]["knob"] for o in ctx.outputs_list[3]]
        page = compute(values, bool(compare), base, runner, background=bool(background),
                       poll=ctx.triggered_id == "poll", budget=budget, view=view)
        msgs = [page.errors.get(k, "") for k in msg_ids]
        if page.pending:  # ask again in a second; the cancel button shows
            return (no_update, no_update, no_update, msgs, page.status, "status busy",
                    no_update, no_update, False, {})
        if page.errors:
            return (no_update, no_update, no_update, msgs, page.status, "status bad",
                    no_update, no_update, True, {"display": "none"})
        te = page.t_end
        marks = {float(x): f"{x:.3g} s" for x in np.linspace(0, te, 7)}
        return (page.figs, page.scrub, metrics_table(page.metrics, bool(compare)), msgs,
                page.status, "status", te, marks, True, {"display": "none"})

    @app.callback(Output("cancel-note", "children"), Input("cancel", "n_clicks"),
                  prevent_initial_call=True)
    def cancel(n):
        return "cancelling…" if n and runner.cancel() else ""

    app.clientside_callback(
        CURSOR_JS,
        *[Output(f"fig-{k}", "figure") for k in FIGURE_KEYS], Output("cursor", "children"),
        Input("figs", "data"), Input("scrub", "data"), Input("time", "value"))

    def _export(which, compare, background, kind):
        values = _values()
        both = bool(compare) or which == "B"
        i = 1 if which == "B" else 0
        stem = f"explore-{'AB'[i]}"
        if kind == "toml":  # the table alone: a run the page refuses exports too
            checked, errors = check(values, both, base)
            if errors:
                return no_update, "cannot export: " + "; ".join(dict.fromkeys(errors.values()))
            return dcc.send_string(scenario_toml(checked[i].data), f"{stem}.toml"), ""
        page = compute(values, both, base, runner, background=bool(background), budget=budget)
        if page.errors or page.pending:
            return no_update, "cannot export: " + page.status
        if kind == "png":
            return dcc.send_bytes(figure_png(page.results[i]), f"{stem}.png"), ""
        return dcc.send_bytes(result_netcdf(page.results[i]), f"{stem}.nc"), ""

    for kind in ("toml", "png", "nc"):
        def cb(n, which, compare, background, *_states, kind=kind):
            if not n:
                return no_update, no_update
            try:
                return _export(which, compare, background, kind)
            except Exception as e:  # noqa: BLE001 - the server must not die
                traceback.print_exc()
                return no_update, f"export failed: {type(e).__name__}: {e}"

        app.callback(Output(f"download-{kind}", "data"), Output(f"export-msg-{kind}", "children"),
                     Input(f"export-{kind}", "n_clicks"), State("export-which", "value"),
                     State("compare", "value"), State("background", "value"), State(knob, "value"),
                     prevent_initial_call=True)(cb)


def _ids(app, kind: str) -> list:
    return [c.id for c in app.layout._traverse()
            if isinstance(getattr(c, "id", None), dict) and c.id.get("type") == kind]


def update_request(app, values: dict, compare: bool = False, changed=("tau",),
                   background: bool = False, poll: bool = False, view: str = "world") -> dict:
    """The JSON body a browser POSTs to ``/_dash-update-component`` for the main callback
    when the knobs hold ``values`` (the tests and the benchmark send it as the page does).

    Parameters
    ----------
    app : dash.Dash
        From :func:`encircle.explore.make_app`.
    values : dict
        ``{knob id: value}``; every knob of the page must be given.
    compare : bool
    changed : sequence of str
        The knobs the request reports as changed.
    background : bool
        "long runs in the background" ticked.
    poll : bool
        The request is the page asking again about a run in progress (``changed`` is
        then ignored).
    view : str
        The trajectories' frame (:data:`~encircle.explore.figures.VIEWS`).
    """
    output = next(k for k in app.callback_map if k.startswith("..figs.data..."))
    msgs = [{"id": i, "property": "children"} for i in _ids(app, "msg")]
    knobs = [{"id": i, "property": "value", "value": values[i["knob"]]} for i in _ids(app, "knob")]
    outs = [{"id": "figs", "property": "data"}, {"id": "scrub", "property": "data"},
            {"id": "metrics", "property": "children"}, msgs,
            {"id": "status", "property": "children"}, {"id": "status", "property": "className"},
            {"id": "time", "property": "max"}, {"id": "time", "property": "marks"},
            {"id": "poll", "property": "disabled"}, {"id": "cancel", "property": "style"}]
    changed_ids = ["poll.n_intervals"] if poll else \
        [json_id({"type": "knob", "knob": c}) + ".value" for c in changed]
    return {"output": output, "outputs": outs,
            "inputs": [knobs, {"id": "compare", "property": "value",
                               "value": ["on"] if compare else []},
                       {"id": "background", "property": "value",
                        "value": ["on"] if background else []},
                       {"id": "view", "property": "value", "value": view},
                       {"id": "poll", "property": "n_intervals", "value": 1 if poll else 0}],
            "changedPropIds": changed_ids, "state": []}


def json_id(i: dict) -> str:
    """A pattern id as Dash writes it in ``prop_id`` (sorted keys, no spaces)."""
    import json

    return json.dumps(i, sort_keys=True, separators=(",", ":"))
