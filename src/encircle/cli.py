"""The ``encircle`` command: run, sweep, tune, robust, validate, reproduce, animate, explore.

Every error a user can cause (a missing or malformed file, a bad value, a bad option, a
store that belongs to another sweep, an unreachable scheduler) is printed as one line on
stderr, with exit status 2 and no traceback. ``--traceback`` (anywhere on the command
line, as ``--version``) shows the traceback instead; a usage error (an unknown command or
option, a missing argument, a bad choice) is always one line, naming the problem and the
help to read (``see 'encircle COMMAND --help'``).
"""

from __future__ import annotations

import argparse
import math
import sys
import warnings
from pathlib import Path

from encircle._version import __version__

__all__ = ["main", "console", "build_parser", "standard_plots", "CLIError", "GLOBAL_OPTIONS"]


class CLIError(Exception):
    """A user-facing failure of a command: printed as one line, exit status 2."""


def _usage_error(prog: str, message: str) -> CLIError:
    """A usage error as one line: ``prog: message (see 'prog --help')``."""
    return CLIError(f"{prog}: {message} (see '{prog} --help')")


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (``prog: message (see 'prog --help')``), status 2.

    argparse prints its usage block and exits; here every usage error is a
    :class:`CLIError`, one line naming the problem and the help of the (sub)command it is
    about. An unrecognized argument names the subcommand, not ``encircle`` (argparse hands
    a subcommand's leftovers up to the top parser, which would name itself).
    """

    def error(self, message):
        raise _usage_error(self.prog, message)

    def parse_args(self, args=None, namespace=None):
        ns, extra = self.parse_known_args(args, namespace)
        if extra:
            cmd = getattr(ns, "command", None)
            prog = f"{self.prog} {cmd}" if cmd else self.prog
            raise _usage_error(prog, "unrecognized arguments: " + " ".join(extra))
        return ns


class _CommandParser(_Parser):
    """A subcommand's parser: options may also come between its positional arguments.

    argparse's plain parsing stops a positional list at the first option, so that
    ``encircle validate a.toml --traceback b.toml`` (or ``-q`` there) would leave ``b.toml``
    unrecognized; intermixed parsing reads the options first, then the positionals.
    """

    _inner = False  # parse_known_intermixed_args calls parse_known_args itself (twice)

    def parse_known_args(self, args=None, namespace=None):
        if self._inner:
            return super().parse_known_args(args, namespace)
        self._inner = True
        try:
            return self.parse_known_intermixed_args(args, namespace)
        finally:
            self._inner = False


_FMT = argparse.RawDescriptionHelpFormatter

#: the options of ``encircle`` itself, accepted anywhere on the line: before or after the
#: subcommand and its arguments (argparse alone takes a top parser's options only before
#: the subcommand, and ``encircle validate X --traceback`` would be a usage error)
GLOBAL_OPTIONS = ("--traceback", "--version")


def _global_options() -> argparse.ArgumentParser:
    """The parent parser of the top parser and every subcommand: :data:`GLOBAL_OPTIONS`.

    ``--traceback`` defaults to SUPPRESS so that a subcommand's parser, which does not see
    a flag given before the subcommand, does not reset it to False.
    """
    g = argparse.ArgumentParser(add_help=False)
    opts = g.add_argument_group("global options (anywhere on the command line)")
    opts.add_argument("--version", action="version", version=f"encircle {__version__}",
                      help="print the version and exit")
    opts.add_argument("--traceback", action="store_true", default=argparse.SUPPRESS,
                      help="show the traceback of an error instead of its one line")
    return g


def build_parser() -> argparse.ArgumentParser:
    """The argparse parser of the ``encircle`` command and its subcommands."""
    glob = _global_options()
    p = _Parser(prog="encircle", formatter_class=_FMT, parents=[glob],
                description="Decentralized multi-UAV encirclement of a moving target: run "
                            "scenario files, parameter sweeps and Monte Carlo batches, and "
                            "reproduce the paper.",
                epilog="examples:\n"
                       "  encircle validate examples/paper-A.toml\n"
                       "  encircle run examples/paper-A.toml --out out/paper-A\n"
                       "  encircle sweep examples/tau-sweep.toml --out out/tau-sweep\n"
                       "  encircle tune examples/tune-smooth.toml --out out/tune-smooth\n"
                       "  encircle animate out/paper-A/result.nc --out paper-A.gif\n"
                       "  encircle reproduce --out out\n"
                       "run 'encircle COMMAND --help' for a command's options")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_CommandParser)

    def add(name, help, epilog):
        return sub.add_parser(name, help=help, description=help, epilog="example:\n" + epilog,
                              formatter_class=_FMT, parents=[glob])

    sets = dict(action="append", default=[], metavar="KEY=VALUE",
                help="override a key of FILE (a TOML key and value), e.g. --set t_end=20 "
                     "in a scenario file, --set scenario.t_end=20 or --set random.count=10 in "
                     "a sweep file; tables merge key by key (a new controller.law, "
                     "integrator.method or formation.kind drops the keys it does not take); "
                     "repeatable")
    unsets = dict(action="append", default=[], metavar="KEY",
                  help="take KEY out of FILE before the --set changes, e.g. --unset "
                       "integrator.rtol; in a sweep file --unset scenario.KEY takes KEY out "
                       "of the base scenario too; replace a table: --unset integrator --set "
                       "'integrator={method=\"rk4\", dt=0.02}'; repeatable")

    r = add("run", "Simulate one scenario file: write result.nc (NetCDF), metrics.json and the "
                   "standard plots.",
            "  encircle run examples/paper-A.toml --out out/paper-A --set t_end=60")
    r.add_argument("file", metavar="FILE", help="scenario file (TOML)")
    r.add_argument("-o", "--out", metavar="DIR", help="output directory (default: out/<FILE stem>)")
    r.add_argument("--set", dest="overrides", **sets)
    r.add_argument("--unset", dest="unset", **unsets)
    r.add_argument("--no-plots", action="store_true", help="skip the plots")
    r.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors and warnings")

    s = add("sweep", "Run a sweep file (grid and/or random initial states) into a resumable "
                     "store: summary.parquet and summary.csv, one row per run.",
            "  encircle sweep examples/tau-sweep.toml --out out/tau-sweep\n"
            "  encircle sweep examples/monte-carlo-1000.toml --scheduler tcp://10.0.0.5:8786\n"
            "rerunning the same command after a crash resumes where it stopped")
    s.add_argument("file", metavar="FILE", help="sweep file (TOML)")
    s.add_argument("-o", "--out", metavar="DIR", help="store directory (default: out/<FILE stem>)")
    s.add_argument("--scheduler", metavar="ADDRESS",
                   help="Dask distributed scheduler address (default: this machine's cores)")
    s.add_argument("-j", "--jobs", "--workers", dest="workers", type=int, metavar="N",
                   help="local worker processes (default: one per core; 1: this process)")
    s.add_argument("--chunk-size", type=int, metavar="K", help="runs per chunk (overrides the file)")
    s.add_argument("--save-results", action="store_true", default=None,
                   help="also write every run's full result to DIR/results/")
    s.add_argument("--overwrite", action="store_true",
                   help="discard what DIR holds (also a store of a different sweep) first")
    s.add_argument("--set", dest="overrides", **sets)
    s.add_argument("--unset", dest="unset", **unsets)
    s.add_argument("-q", "--quiet", action="store_true", help="no progress bar, no summary line")

    t = add("tune", "Choose tau and the gains (any scenario keys) for a mission's requirements: "
                    "objectives and constraints over random starts (resumable).",
            "  encircle tune examples/tune-smooth.toml --out out/tune-smooth\n"
            "rerunning the same command after a crash resumes the study")
    t.add_argument("file", metavar="FILE", help="tune file (TOML)")
    t.add_argument("-o", "--out", metavar="DIR", help="output directory (default: out/<FILE stem>)")
    t.add_argument("--trials", type=int, metavar="N", help="total trials (overrides the file)")
    t.add_argument("--scheduler", metavar="ADDRESS", help="Dask distributed scheduler address")
    t.add_argument("-j", "--workers", type=int, metavar="N",
                   help="local worker processes (default: this process, the engine's threads "
                        "over the cores; N >= 2: a pool of N processes)")
    t.add_argument("--overwrite", action="store_true", help="discard what DIR holds first")
    t.add_argument("--set", dest="overrides", **sets)
    t.add_argument("--unset", dest="unset", **unsets)
    t.add_argument("-q", "--quiet", action="store_true", help="no progress bar, no summary")

    b = add("robust", "Robustness study: the formation and the paper's claims when one "
                      "condition at a time departs from the ideal run, for each tau, over "
                      "random starts (resumable).",
            "  encircle robust examples/robust-study.toml --out out/robust-study\n"
            "rerunning the same command after a crash resumes it")
    b.add_argument("file", metavar="FILE", help="study file (TOML)")
    b.add_argument("-o", "--out", metavar="DIR", help="output directory (default: out/<FILE stem>)")
    b.add_argument("--scheduler", metavar="ADDRESS",
                   help="Dask distributed scheduler address (default: this machine's cores)")
    b.add_argument("-j", "--workers", type=int, metavar="N",
                   help="local worker processes (default: one per core; 1: this process)")
    b.add_argument("--overwrite", action="store_true", help="discard what DIR holds first")
    b.add_argument("-q", "--quiet", action="store_true", help="no progress bar, no summary line")

    v = add("validate", "Check scenario, sweep or tune files without running them.",
            "  encircle validate examples/*.toml")
    v.add_argument("files", nargs="+", metavar="FILE", help="scenario, sweep, tune or study files (TOML)")
    v.add_argument("--set", dest="overrides", **sets)
    v.add_argument("--unset", dest="unset", **unsets)
    v.add_argument("-q", "--quiet", action="store_true",
                   help="print only the errors (one line each, every error of every file)")

    rp = add("reproduce", "Regenerate the paper's figures and the report of measured claims.",
             "  encircle reproduce --out out")
    rp.add_argument("-o", "--out", metavar="DIR", default="out", help="output directory (default: out)")
    rp.add_argument("-j", "--jobs", dest="workers", type=int, metavar="N",
                    help="worker processes for the sweeps behind the figures (default: one per core)")
    rp.add_argument("--no-beyond", action="store_true",
                    help="skip the 'beyond the paper' section (a 1024-UAV run and two studies "
                         "of large swarms, about a minute on two cores)")
    rp.add_argument("--starts", type=int, metavar="N", default=20,
                    help="random starts (each at every tau) of the claims' paired verdicts "
                         "(default 20; 0 skips them)")
    rp.add_argument("-q", "--quiet", action="store_true", help="no progress output")

    a = add("animate", "Animate a saved result: trajectories, live graph edges shaded by weight, "
                       "and lambda_2(t) beside them (GIF, or MP4 where ffmpeg exists); a swarm "
                       "of more than 64 UAVs is coloured by formation error, with the errors "
                       "under lambda_2.",
            "  encircle animate out/paper-A/result.nc --out paper-A.gif --frames 100 --fps 15")
    a.add_argument("result", metavar="RESULT", help="a result file written by encircle run (NetCDF)")
    a.add_argument("-o", "--out", metavar="FILE", help="FILE.gif or FILE.mp4 (default: RESULT with .gif)")
    a.add_argument("--fps", type=int, default=15, help="frames per second (default 15)")
    a.add_argument("--frames", type=int, default=150,
                   help="at most this many frames (default 150)")
    a.add_argument("--dpi", type=int, default=80, help="resolution (default 80)")
    a.add_argument("--view", choices=("fit", "target", "world", "orbit"), default="fit",
                   help="camera: follow the formation (fit, default), centre on the target, "
                        "the whole path (world), or the target's frame turning with a "
                        "rotating formation's slots (orbit)")
    a.add_argument("--warp", choices=("change", "linear"), default="change",
                   help="frames dense where things change (default) or even in time")
    a.add_argument("--trail", type=float, default=20.0,
                   help="seconds of path drawn behind each agent (default 20)")
    a.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")

    e = add("explore", "Explore a scenario live in the browser: sliders for tau, the gains, R, "
                       "sigma, ...; trajectories with live links, inputs, errors, lambda_2(t), "
                       "metrics, a compare mode, exports. Serves on 127.0.0.1 only.",
            "  encircle explore\n  encircle explore examples/circle-6uav.toml --port 8051")
    e.add_argument("file", nargs="?", metavar="FILE",
                   help="scenario file to start from (default: the paper's set A, 60 s)")
    e.add_argument("--port", type=int, default=8050, help="TCP port (default 8050; 0: any free port)")
    return p


def main(argv=None) -> int:
    """Entry point of the ``encircle`` console script; returns (and exits with) the status.

    A usage error is one line on stderr and status 2, with or without ``--traceback``
    (the flag is about errors of the command, not of its command line).
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        args = build_parser().parse_args(argv)
        if args.command is None:
            raise _usage_error("encircle", "a COMMAND is required")
    except SystemExit as e:  # --help / --version
        return e.code if isinstance(e.code, int) else 0
    except CLIError as e:  # the line as it is: no module of a command is imported for it
        print(" ".join(str(e).split()), file=sys.stderr)
        return 2
    tb = getattr(args, "traceback", False)
    shown = warnings.formatwarning
    if not tb:  # a warning is one line, as an error is (not a file:line and its source)
        warnings.formatwarning = _warning_line
    try:
        return _main(args, tb)
    finally:
        warnings.formatwarning = shown


def console():
    """The ``encircle`` console script and ``python -m encircle``: :func:`main`, then exit.

    Before the exit every object is frozen out of the garbage collector (``gc.freeze``):
    the interpreter's shutdown otherwise runs full collections over every object the
    imports made, 0.1-0.2 s of each command here, for nothing (the process is ending; its
    objects are still released by reference counting). Only for the process's last step:
    :func:`main` itself, called from Python, leaves the collector alone.
    """
    import gc

    status = main()
    gc.freeze()
    sys.exit(status)


def _main(args, tb) -> int:
    try:
        status = _COMMANDS[args.command](args)
    except SystemExit as e:
        return e.code if isinstance(e.code, int) else 0
    except KeyboardInterrupt:
        print("encircle: interrupted (finished sweep chunks are kept; rerun to resume)", file=sys.stderr)
        return 130
    except Exception as e:  # noqa: BLE001 - every error becomes one line
        try:
            line, status = _one_line(e), 2 if _is_user_error(e) else 1
        except Exception:  # noqa: BLE001 - e.g. an ImportError of the printer's own imports:
            line, status = _internal_line(e), 1  # still one line, not two tracebacks
        if tb:  # the traceback instead of the line; the status is the same
            import traceback

            traceback.print_exc()
        else:
            print(line, file=sys.stderr)
        return status
    return status or 0


def _warning_line(message, category, filename, lineno, line=None) -> str:
    return "encircle: warning: " + " ".join(str(message).split()) + "\n"


def _is_user_error(e) -> bool:
    from encircle.outputs.animate import AnimationError
    from encircle.io.checking import ConfigError
    from encircle.errors import FileFormatError, ValidationError
    from encircle.studies.sweep import SweepError

    return isinstance(e, (CLIError, ConfigError, SweepError, ValidationError, AnimationError,
                          FileFormatError, OSError))


def _one_line(e) -> str:
    from encircle.outputs.animate import AnimationError
    from encircle.io.checking import ConfigError
    from encircle.errors import FileFormatError
    from encircle.studies.sweep import SweepError

    if isinstance(e, ConfigError) and len(e.errors) > 1:
        msg = f"{e} (and {len(e.errors) - 1} more: encircle validate {e.file} lists them all)"
    elif isinstance(e, (CLIError, ConfigError, SweepError, FileFormatError)):
        msg = str(e)
    elif isinstance(e, AnimationError):
        msg = f"encircle animate: {e}"
    elif isinstance(e, OSError) and e.filename:
        msg = f"encircle: {e.filename}: {e.strerror or e}"
    elif _is_user_error(e):
        msg = f"encircle: {type(e).__name__}: {e}"
    else:
        return _internal_line(e)
    return " ".join(msg.split())


def _internal_line(e) -> str:
    msg = (f"encircle: {type(e).__name__}: {e} (internal error; rerun with --traceback "
           "anywhere on the command line and report it)")
    return " ".join(msg.split())


def _default_out(file) -> Path:
    return Path("out") / Path(file).stem


# ---------------------------------------------------------------------------- commands
#: ``encircle run`` says what a run is estimated to cost before it starts past this (s)
ANNOUNCE_SECONDS = 30.0


def _run_progress(spec, file):
    """The progress callback of one long ``encircle run``: first, when the cost model
    (:mod:`encircle.explore.cost`) estimates more than :data:`ANNOUNCE_SECONDS`, one line on
    stderr with the estimate; then, on a terminal, a bar of simulated seconds with the rate
    and the time left, drawn from the first report (half a second into the run: a short run
    draws nothing)."""
    from encircle.explore.cost import describe, estimate
    from encircle.run.progress import Progress

    try:
        seconds = estimate(spec).seconds
    except Exception:  # an estimate is a courtesy: never a reason for a run to fail
        seconds = 0.0
    if seconds > ANNOUNCE_SECONDS:
        print(f"encircle: {file}: {spec.scenario.n} UAVs over {spec.t_end:g} s, estimated "
              f"to take about {describe(seconds)}", file=sys.stderr)
    state: dict = {}

    def report(t: float) -> None:
        bar = state.get("bar")
        if bar is None:
            if t >= spec.t_end:  # finished before the first report: no bar at all
                return
            bar = state["bar"] = Progress(max(1, math.ceil(spec.t_end)), label=spec.scenario.name,
                                          unit="sim s", tty_only=True)
        bar.advance_to(int(t))
        if t >= spec.t_end:
            bar.close()

    return report


def cmd_run(args) -> int:
    from encircle.io.scenario_file import load_scenario
    from encircle.run.simulation import simulate_file

    spec = load_scenario(args.file, args.overrides, args.unset)
    out = Path(args.out) if args.out else _default_out(args.file)
    out.mkdir(parents=True, exist_ok=True)
    res = simulate_file(spec, progress=None if args.quiet else _run_progress(spec, args.file))
    res.save(out / "result.nc")
    m = res.metrics()
    info = res.integrator
    from encircle.io import jsonio
    from encircle.measure.metrics import metrics_record

    rec = metrics_record(m)  # strict JSON: an undefined metric is null, units from METRICS
    (out / "metrics.json").write_text(jsonio.dumps(
        {"scenario": spec.scenario.name, "file": str(args.file), "t_end": spec.t_end,
         "integrator": info, "metrics": {k: r["value"] for k, r in rec.items()},
         "units": {k: r["unit"] for k, r in rec.items()},
         "descriptions": {k: r["description"] for k, r in rec.items()}}, indent=2))
    if info.get("diverged"):  # nothing here is a result: say so, in one line
        raise CLIError(f"{args.file}: the run diverged (a non-finite state at t = "
                       f"{info.get('diverged_at', float('nan')):g} s), so it has no metrics; "
                       f"{out / 'result.nc'} is kept for inspection: lower the gains, or "
                       "tighten integrator.rtol and integrator.atol")
    if info.get("limited"):
        at = info.get("impossible_motion_at")
        why = (f"a UAV moved faster than uav.v_max allows after t = {at:g} s (integration "
               "error: tighten integrator.rtol and integrator.atol, or use rk4 with a smaller dt)"
               "; the result is flagged limited and has no metrics"
               if at is not None else "the adaptive integrator hit its step limit and finished "
               "without error control; the result is flagged limited")
        print(f"encircle: warning: {args.file}: {why}", file=sys.stderr)
    plots = [] if args.no_plots else standard_plots(res, out)
    if not args.quiet:
        print(f"{spec.scenario.name}: {spec.scenario.n} UAVs, {spec.t_end:g} s, "
              f"{info.get('method')} ({info.get('steps')} steps)")
        from encircle.model.orbit import orbit_text

        orbit = orbit_text(res.params)  # a rotating formation: its rate (encircle.model.orbit)
        if orbit:
            print(f"  {orbit}")
        w = max(len(k) for k in m)
        for k, val in m.items():
            print(f"  {k:<{w}}  {val:.6g}")
        print(f"wrote {out / 'result.nc'}, {out / 'metrics.json'}"
              + (f" and {len(plots)} plots" if plots else ""))
    return 0


def cmd_sweep(args) -> int:
    from encircle.studies.sweep import load_sweep, run_sweep

    if args.chunk_size is not None and args.chunk_size < 1:
        raise CLIError(f"encircle sweep: --chunk-size {args.chunk_size} must be >= 1")
    if args.workers is not None and args.workers < 1:
        raise CLIError(f"encircle sweep: --workers {args.workers} must be >= 1")
    sw = load_sweep(args.file, args.overrides, chunk_size=args.chunk_size,
                    save_results=args.save_results, unset=args.unset)
    out = Path(args.out) if args.out else _default_out(args.file)
    table = run_sweep(sw, out, scheduler=args.scheduler, workers=args.workers,
                      progress=not args.quiet,
                      overwrite=args.overwrite, as_frame=False)
    bad = {k: int(table[k].sum()) for k in ("diverged", "limited") if k in table}
    if any(bad.values()):
        print(f"encircle: warning: {sw.name}: {bad.get('diverged', 0)} runs diverged (their "
              f"metrics are NaN), {bad.get('limited', 0)} are flagged limited: see the "
              "'diverged' and 'limited' columns", file=sys.stderr)
    if not args.quiet:
        print(f"{sw.name}: {len(table['run'])} runs -> {out / 'summary.parquet'}, {out / 'summary.csv'}")
    return 0


def cmd_tune(args) -> int:
    from encircle.studies.tune.driver import cli_tune

    return cli_tune(args)


def cmd_robust(args) -> int:
    from encircle.studies.robustness import load_study, run_study

    if args.workers is not None and args.workers < 1:
        raise CLIError(f"encircle robust: --workers {args.workers} must be >= 1")
    study = load_study(args.file)
    out = Path(args.out) if args.out else _default_out(args.file)
    tables = run_study(study, out, workers=args.workers, progress=not args.quiet,
                       overwrite=args.overwrite, scheduler=args.scheduler)
    if not args.quiet:
        v = tables["verdicts"]
        print(f"{study.name}: {len(tables['runs'])} runs, {int(v['holds'].sum())} of {len(v)} "
              f"verdicts hold -> {out / 'index.html'}")
    return 0


def cmd_validate(args) -> int:
    from encircle.io.checking import ConfigError
    from encircle.io.scenario_file import is_sweep_data, load_scenario
    from encircle.io.tomlio import read_toml
    from encircle.studies.sweep import load_sweep

    bad = 0
    for f in args.files:  # every file, every problem in it: one line each on stderr
        try:
            data = read_toml(f)
            # a file is told by any table of its own kind, so that one missing its other
            # tables gets its own loader's message ("axes is missing"), not a scenario's
            if any(k in data for k in _TUNE_TABLES):  # a tune file
                from encircle.studies.tune import load_tune

                line = f"{f}: ok ({load_tune(f, args.overrides, args.unset).describe()})"
            elif any(k in data for k in _STUDY_TABLES):  # a robustness study
                from encircle.studies.robustness import load_study

                if args.overrides or args.unset:
                    opt = "--set" if args.overrides else "--unset"
                    raise CLIError(f"encircle validate: {f}: {opt} does not apply to a study file")
                line = f"{f}: ok ({load_study(f).describe()})"
            elif is_sweep_data(data):
                sw = load_sweep(f, args.overrides, unset=args.unset)
                line = f"{f}: ok ({sw.describe()})"
            else:
                spec = load_scenario(f, args.overrides, args.unset)
                s = spec.scenario
                line = (f"{f}: ok (scenario {s.name!r}: {s.n} UAVs, t_end {spec.t_end:g} s, "
                        f"{s.controller.law} law, {type(s.target).__name__} target, "
                        f"{spec.method} integrator)")
            if not args.quiet:
                print(line)
        except ConfigError as e:
            for err in e.errors:
                print(" ".join(str(err).split()), file=sys.stderr)
            bad += 1
        except CLIError as e:  # the other files are still checked
            print(" ".join(str(e).split()), file=sys.stderr)
            bad += 1
    return 2 if bad else 0


#: the top-level tables only a tune file has, and only a robustness study file has (a
#: sweep's are sweep, grid, random, scenario; a scenario file has scenario keys)
_TUNE_TABLES = ("space", "base", "objectives", "constraints", "tune")
_STUDY_TABLES = ("study", "axes")


def cmd_reproduce(args) -> int:
    try:
        from encircle.outputs.report import reproduce
    except ImportError as e:
        raise CLIError("encircle reproduce: the report module is not available in this version "
                       f"of encircle ({e})") from None
    if args.workers is not None and args.workers < 1:
        raise CLIError(f"encircle reproduce: --jobs {args.workers} must be >= 1")
    kw = {} if args.workers is None else {"workers": args.workers}
    if args.no_beyond:
        kw["beyond"] = False
    if args.starts != 20:
        if args.starts != 0 and args.starts < 2:
            raise CLIError(f"encircle reproduce: --starts {args.starts} must be 0 (none) or "
                           ">= 2")
        kw["starts"] = args.starts
    reproduce(args.out, progress=not args.quiet, **kw)  # ends with its own summary line
    return 0


def cmd_animate(args) -> int:
    from encircle.outputs.animate import animate
    from encircle.measure.metrics import is_finite_run
    from encircle.run.result import Result

    src = Path(args.result)
    if not src.is_file():
        what = "is a directory, not a result file" if src.is_dir() else "file not found"
        raise CLIError(f"{src}: {what}")
    res = Result.load(src)  # a foreign or damaged file: one FileFormatError naming it
    if not is_finite_run(res):
        raise CLIError(f"{src}: the run diverged (non-finite states): nothing to animate")
    out = Path(args.out) if args.out else src.with_suffix(".gif")
    from encircle.errors import ValidationError

    try:
        path = animate(res, out, fps=args.fps, frames=args.frames, dpi=args.dpi,
                       trail=args.trail, view=args.view, warp=args.warp)
    except ValidationError as e:     # a bad option, or a result with NaN positions
        raise CLIError(f"encircle animate: {e}") from None
    if not args.quiet:
        print(f"wrote {path}")
    return 0


def cmd_explore(args) -> int:
    if not 0 <= args.port <= 65535:
        raise CLIError(f"encircle explore: --port {args.port} must be within [0, 65535]")
    try:
        import dash  # noqa: F401
        import plotly  # noqa: F401
    except ImportError as e:
        raise CLIError(f"encircle explore needs dash and plotly ({e}): "
                       "pip install 'encircle[explore]'") from None
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:  # werkzeug would print
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)    # and exit(1) itself
        try:
            probe.bind(("127.0.0.1", args.port))
        except OSError as e:
            raise CLIError(f"encircle explore: --port {args.port}: cannot listen on "
                           f"127.0.0.1:{args.port} ({e.strerror or e}): choose another port, "
                           "or 0 for any free one") from None
    from encircle.explore import make_app, serve

    app = make_app(args.file, warm=True)
    try:
        server = serve(app, args.port)
    except OSError as e:
        raise CLIError(f"encircle explore: cannot listen on 127.0.0.1:{args.port}: "
                       f"{e.strerror or e}") from None
    print(f"encircle explore: serving on {server.url} (Ctrl-C stops)", flush=True)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass
    return 0


_COMMANDS = {"run": cmd_run, "sweep": cmd_sweep, "tune": cmd_tune, "robust": cmd_robust,
             "validate": cmd_validate,
             "reproduce": cmd_reproduce, "animate": cmd_animate, "explore": cmd_explore}


# ---------------------------------------------------------------------------- plots
def standard_plots(result, out_dir) -> list[Path]:
    """The standard plots of one run, as PNG files in ``out_dir``; returns their paths.

    Uses ``encircle.outputs.run_figures.plot_run(result, out_dir)`` when that exists;
    otherwise draws the paper's four panels (trajectories, inputs, speed and heading,
    position errors, as in figs. 6-10) and ``lambda_2(t)`` (figs. 11-12) here.
    """
    out_dir = Path(out_dir)
    try:
        from encircle.outputs.run_figures import plot_run
    except ImportError:
        plot_run = None
    if plot_run is not None:
        paths = plot_run(result, out_dir)
        return [Path(p) for p in paths] if paths is not None else []
    return _minimal_plots(result, out_dir)


def _minimal_plots(result, out_dir: Path) -> list[Path]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    t, n = result.t, result.n
    names = result.agent_names
    paths = []

    def save(fig, name):
        FigureCanvasAgg(fig)
        fig.tight_layout()
        p = out_dir / name
        fig.savefig(p, dpi=110)
        paths.append(p)

    fig = Figure(figsize=(6, 5))
    ax = fig.add_subplot()
    for i in range(n + 1):
        style = dict(color="k", lw=1.5, ls="--") if i == n else dict(lw=1)
        ax.plot(result.positions[:, i, 0], result.positions[:, i, 1], label=names[i], **style)
        ax.plot(*result.positions[0, i], "o", ms=3, color=ax.lines[-1].get_color())
    ax.set(xlabel="x (m)", ylabel="y (m)", title="trajectories", aspect="equal")
    ax.legend(fontsize=7)
    save(fig, "trajectories.png")

    fig = Figure(figsize=(7, 5))
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    for i in range(n):
        ax1.plot(t, result.inputs[:, i, 0], lw=0.8, label=names[i])
        ax2.plot(t, result.inputs[:, i, 1], lw=0.8)
    ax1.set(ylabel="v' (m/s^2)", title="control inputs")
    ax2.set(ylabel="phi' (rad/s)", xlabel="t (s)")
    ax1.legend(fontsize=7)
    save(fig, "inputs.png")

    fig = Figure(figsize=(7, 5))
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    for i in range(n):
        ax1.plot(t, result.speeds[:, i], lw=0.8, label=names[i])
        ax2.plot(t, result.headings[:, i], lw=0.8)
    ax1.set(ylabel="v (m/s)", title="speed and heading")
    ax2.set(ylabel="phi (rad)", xlabel="t (s)")
    ax1.legend(fontsize=7)
    save(fig, "speed_heading.png")

    fig = Figure(figsize=(7, 3.5))
    ax = fig.add_subplot()
    for i in range(n):
        ax.semilogy(t, result.formation_error[:, i] + 1e-12, lw=0.8, label=names[i])
    ax.set(xlabel="t (s)", ylabel="|p_i - p_t - P_i| (m)", title="position errors")
    ax.legend(fontsize=7)
    save(fig, "errors.png")

    fig = Figure(figsize=(7, 3.5))
    ax = fig.add_subplot()
    ax.plot(t, result.lambda2, lw=1)
    ax.set(xlabel="t (s)", ylabel="lambda_2", title="algebraic connectivity")
    save(fig, "lambda2.png")
    return paths


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
