"""``tune()``: a tune file's study run (or resumed) into its output directory, and the
``encircle tune`` command.

The output directory's ``manifest.json`` holds a hash of the whole problem (base runs,
space, objectives, constraints, sampler, seed, optuna's version): a directory of another
problem is refused (``overwrite=True`` discards it). Raising ``trials`` and rerunning
continues the same study.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from encircle.model.limits import MAX_TRIALS, MAX_WORKERS
from encircle.studies.sweep.store import atomic_write, locked
from encircle.studies.tune.evaluation import Executor
from encircle.studies.tune.outputs import (
    answer_text,
    nearest_text,
    pareto_table,
    plot_pareto,
    references,
    summary_html,
    trials_table,
    write_best,
)
from encircle.studies.tune.problem import FORMAT, TuneError, TuneProblem, load_tune
from encircle.studies.tune.search import open_study, optimise

__all__ = ["tune", "cli_tune"]


_OUTPUTS = ("manifest.json", "study.journal", "trials.csv", "pareto.csv", "pareto.png",
            "reference.csv", "summary.html")


def _open_out(out: Path, problem: TuneProblem, overwrite: bool):
    man = out / "manifest.json"
    if overwrite:
        import shutil

        for f in _OUTPUTS:
            (out / f).unlink(missing_ok=True)
        shutil.rmtree(out / "best", ignore_errors=True)
    elif man.exists():
        try:
            old = json.loads(man.read_text()).get("hash")
        except (OSError, ValueError):
            old = None
        if old != problem.hash:
            raise TuneError(f"{out}: holds a study of a different tune problem (store "
                            f"{str(old)[:12]}, {problem.file} gives {problem.hash[:12]}): use "
                            "another --out, or --overwrite to discard it")
    elif (out / "study.journal").exists():
        raise TuneError(f"{out}: holds a study without a manifest: use another --out, or "
                        "--overwrite to discard it")
    for t in out.glob(".tmp-*"):
        t.unlink(missing_ok=True)
    if not man.exists():
        text = json.dumps({"format": FORMAT, "hash": problem.hash, "name": problem.name,
                           "file": problem.file, "runs_per_trial": problem.n_runs}, indent=1)
        atomic_write(man, lambda p: p.write_text(text))


class _Bar:
    """Trials done, runs/s, best feasible value, ETA on stderr (rich); silent when disabled
    or not a terminal."""

    def __init__(self, problem: TuneProblem, total: int, enabled: bool):
        self.problem, self.total = problem, total
        self.enabled = enabled and sys.stderr.isatty()
        self.bar = None
        self.best = None
        self.n_feasible = 0
        self.runs = 0
        self.n_pruned = 0

    def start(self, done: int):
        self.t0, self.n0, self.done = time.perf_counter(), done, done
        if not self.enabled:
            return
        from rich.console import Console
        from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn,
                                   TimeElapsedColumn, TimeRemainingColumn)

        self.bar = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                            TextColumn("trials {task.fields[info]}"), TimeElapsedColumn(),
                            TextColumn("ETA"), TimeRemainingColumn(),
                            console=Console(stderr=True), transient=False)
        self.bar.start()
        self.task = self.bar.add_task(self.problem.name, total=self.total, completed=done, info="")

    def advance(self, res: dict):
        self.done += 1
        self.runs += res.get("runs", 0)
        self.n_pruned += bool(res.get("pruned"))
        o = self.problem.objectives[0]
        if res.get("feasible"):
            self.n_feasible += 1
            v = res["stats"][o.column]
            if self.best is None or (v < self.best if o.direction == "minimize" else v > self.best):
                self.best = v
        if self.bar is not None:
            rate = self.runs / max(time.perf_counter() - self.t0, 1e-9)
            best = f"best {o.column} {self.best:.4g}" if self.best is not None else "none feasible yet"
            stopped = f", {self.n_pruned} stopped early" if self.n_pruned else ""
            self.bar.update(self.task, advance=1, info=f"{rate:,.0f} runs/s{stopped}, {best}")

    def stop(self):
        if self.bar is not None:
            self.bar.stop()


def tune(source, out=None, *, overrides=(), unset=(), trials: int | None = None,
         scheduler: str | None = None, client=None, workers: int | None = None,
         progress: bool = True, overwrite: bool = False, retries: int = 3,
         connect_timeout: float = 10.0, on_trial=None):
    """Run (or resume) a tune file's study into ``out``; returns the Pareto table.

    Parameters
    ----------
    source : path, dict or TuneProblem
        A tune file (:doc:`/formats/tune`), its parsed contents, or :func:`load_tune`'s
        result.
    out : path, optional
        Output directory (default ``out/<name>``); a study already in it is resumed.
    overrides : sequence of str
        ``KEY=VALUE`` changes to the file (``"tune.trials=20"``).
    unset : sequence of str
        Keys taken out of the file before ``overrides`` (:func:`load_tune`).
    trials : int, optional
        Total trials (overrides ``[tune] trials``); more than the study has continues it.
    scheduler : str, optional
        A Dask distributed scheduler address; each trial's runs are submitted there.
    client : dask.distributed.Client, optional
        An existing client instead of ``scheduler`` (not closed here).
    workers : int, optional
        Local worker processes: default (or ``1``) this process, the engine's threads
        spreading each batch over the cores; ``k >= 2`` a pool of k forked processes.
    progress : bool
        Progress bar on stderr (when it is a terminal).
    overwrite : bool
        Discard what ``out`` holds first.
    retries, connect_timeout
        Dask task retries, seconds to wait for the scheduler.
    on_trial : callable, optional
        ``on_trial(n_done, n_total)`` after each trial (for tests and hooks).

    Returns
    -------
    pandas.DataFrame
        ``pareto.csv``: one row per feasible non-dominated trial, best first by the first
        objective: ``rank, trial, <space keys>, <objective and constraint columns>,
        <metric>.never, <metric>.<statistic> ...`` (every statistic of every metric).
    """
    problem = source if isinstance(source, TuneProblem) else load_tune(source, overrides, unset)
    n_trials = problem.trials if trials is None else trials
    if isinstance(n_trials, bool) or not isinstance(n_trials, int) or not 1 <= n_trials <= MAX_TRIALS:
        raise TuneError(f"trials = {n_trials!r} is out of range: must be an integer >= 1 and "
                        f"<= {MAX_TRIALS}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or not 1 <= workers <= MAX_WORKERS):
        raise TuneError(f"workers = {workers!r} is out of range: must be an integer >= 1 and "
                        f"<= {MAX_WORKERS}")
    out = Path(out) if out is not None else Path("out") / problem.name
    import optuna

    t0 = time.perf_counter()
    level = optuna.logging.get_verbosity()
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    with locked(out, TuneError, "another encircle tune is writing to this directory"):
        _open_out(out, problem, overwrite)
        ex = Executor(problem, scheduler, client, workers, retries, connect_timeout)
        bar = _Bar(problem, n_trials, progress)
        try:
            study, backend = open_study(out, problem)
            try:
                optimise(study, problem, ex, n_trials, bar, on_trial, backend.sync)
            finally:
                bar.stop()
            refs = references(out, problem, ex) if problem.reference and \
                "controller.tau" not in problem.base.grid_keys else None
        finally:
            ex.close()
            optuna.logging.set_verbosity(level)
        table = trials_table(study, problem, n_trials)
        if len(table) and (table["state"] == "failed").all():
            raise TuneError(f"{problem.file}: every trial failed, e.g. {table['error'].iloc[0]}")
        pareto = pareto_table(table, problem)
        atomic_write(out / "trials.csv", lambda p: table.to_csv(p, index=False))
        atomic_write(out / "pareto.csv", lambda p: pareto.to_csv(p, index=False))
        write_best(out, problem, pareto)
        plot_pareto(out, problem, table, pareto, refs)
        summary_html(out, problem, table, pareto, refs, time.perf_counter() - t0)
    return pareto


def cli_tune(args) -> int:
    """The ``encircle tune`` command (registered in :mod:`encircle.cli`)."""
    if args.trials is not None and not 1 <= args.trials <= MAX_TRIALS:
        raise TuneError(f"encircle tune: --trials {args.trials} must be >= 1 and <= {MAX_TRIALS}")
    if args.workers is not None and not 1 <= args.workers <= MAX_WORKERS:
        raise TuneError(f"encircle tune: --workers {args.workers} must be >= 1 and "
                        f"<= {MAX_WORKERS}")
    problem = load_tune(args.file, args.overrides, getattr(args, "unset", ()))
    out = Path(args.out) if args.out else Path("out") / Path(args.file).stem
    t0 = time.perf_counter()
    done = []
    pareto = tune(problem, out, trials=args.trials, scheduler=args.scheduler,
                  workers=args.workers, progress=not args.quiet, overwrite=args.overwrite,
                  on_trial=lambda i, n: done.append(i))
    if not args.quiet:
        n = args.trials or problem.trials
        msg = (f"{problem.name}: {n} trials x {problem.n_runs} runs ({len(done)} trials computed "
               f"now, in {time.perf_counter() - t0:.1f} s), ")
        if len(pareto):
            msg += f"{len(pareto)} Pareto point(s); best: " + answer_text(problem, pareto)
        else:
            msg += "no feasible point"
            import pandas as pd

            near = nearest_text(problem, pd.read_csv(out / "trials.csv"))
            if near:
                msg += "; " + near
        print(msg)
        print(f"wrote {out / 'pareto.csv'}, {out / 'pareto.png'}, {out / 'summary.html'}, "
              f"{out / 'best'}/")
    return 0
