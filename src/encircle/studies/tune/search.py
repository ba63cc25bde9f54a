"""The search: an optuna study of the tune problem, resumable from its journal.

Why optuna
----------
The problem has several objectives and hard constraints, every trial costs a batch of
simulations, a long search must survive a crash, and a seed must give one answer. Optuna's
NSGA-II sampler (default) is a well-kept multi-objective genetic algorithm with Deb's
constrained domination (``Trial.set_constraint``: feasible points dominate infeasible ones,
and among infeasible ones the smaller total violation wins), its TPE sampler
(``sampler = "tpe"``) the model-based alternative, better per trial on small budgets, with
the same constraint handling (optuna >= 5 takes constraints from ``set_constraint``; its
older ``constraints_func`` argument is deprecated). Both keep all their state in optuna's
storage; here a ``JournalStorage`` in the output directory (an append-only log of JSON
lines; a line cut by a kill is dropped on the next start, and the log is fsync'ed at most
once a second). CMA-ES (``cma``) would handle one objective without constraints only;
scipy's optimisers are local and neither keep nor resume a study.

Determinism and resumption
--------------------------
Trials run one after another, in this process. Before trial ``i`` the sampler is rebuilt
with the seed ``SeedSequence([seed, i])``, so what it proposes depends only on the seed,
``i`` and the finished trials in the storage (never on a random state in memory): a run
that was killed and started again (same command, same ``--out``) proposes exactly what an
uninterrupted one would. A trial found running at start-up (the process died during its
evaluation) is evaluated again with its stored parameters; one killed before all its
parameters were drawn is marked abandoned and drawn again. Evaluations are deterministic
(the batched engine is bit-identical to single runs, locally and on Dask), so the tables
are identical to an uninterrupted run's.
"""

from __future__ import annotations

import json
import math
import os
import time
import warnings
from pathlib import Path

import numpy as np

from encircle.studies.tune.evaluation import Executor, evaluate, seen
from encircle.studies.tune.problem import TuneError, TuneProblem

__all__ = ["open_study", "optimise"]


def _sampler(problem: TuneProblem, i: int):
    import optuna

    seed = int(np.random.SeedSequence([problem.seed, i]).generate_state(1)[0])
    if problem.sampler == "nsga2":
        return optuna.samplers.NSGAIISampler(population_size=problem.population, seed=seed)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        return optuna.samplers.TPESampler(seed=seed, n_startup_trials=problem.startup,
                                          multivariate=True)


class _FlockLock:
    """The journal's lock (optuna's lock interface, ``acquire``/``release``), by ``flock``:
    the kernel releases it when a process dies, so a killed tune leaves no stale lock (optuna's
    own file locks would make the next run wait for their grace period)."""

    def __init__(self, path: Path):
        self.path = path
        self.fd = None

    def acquire(self) -> bool:
        import fcntl

        self.fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        fcntl.flock(self.fd, fcntl.LOCK_EX)
        return True

    def release(self) -> None:
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None


def _repair_journal(path: Path):
    """Drop a torn last line (a write cut by a kill): appends start on a fresh line."""
    if not path.exists():
        return
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        with open(path, "r+b") as f:
            f.truncate(data.rfind(b"\n") + 1)


def _journal_backend(path: Path, lock: _FlockLock):
    from optuna.storages.journal import JournalFileBackend

    class _Journal(JournalFileBackend):
        """optuna's journal file, appended without an fsync per operation (a trial is ~15
        of them, and an fsync costs milliseconds): a killed process loses nothing the kernel
        already holds, and :meth:`sync` is called at most once a second between trials."""

        def append_logs(self, logs):
            text = "\n".join(json.dumps(log, separators=(",", ":")) for log in logs) + "\n"
            lock.acquire()
            try:
                with open(path, "ab") as f:
                    f.write(text.encode("utf-8"))
            finally:
                lock.release()

        def sync(self):
            fd = os.open(path, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)

    return _Journal(str(path), lock_obj=lock)


def open_study(out: Path, problem: TuneProblem):
    """-> (optuna study in ``out/study.journal``, its journal backend)."""
    import optuna
    from optuna.storages import JournalStorage

    journal = out / "study.journal"
    _repair_journal(journal)
    backend = _journal_backend(journal, _FlockLock(out / ".journal.lock"))
    try:
        study = optuna.create_study(study_name=problem.name, storage=JournalStorage(backend),
                                    directions=[o.direction for o in problem.objectives],
                                    sampler=_sampler(problem, 0), load_if_exists=True)
    except (ValueError, UnicodeDecodeError) as e:  # JSONDecodeError is a ValueError
        raise TuneError(f"{journal}: damaged, not a journal optuna can replay "
                        f"({type(e).__name__}): use another --out, or --overwrite to start "
                        "the study afresh") from None
    return study, backend


def _run_trial(study, trial, problem, ex, i):
    import optuna

    values = {p.key: p.suggest(trial) for p in problem.space}
    res = evaluate(problem, ex, values, str(i))
    if "error" in res:
        trial.set_user_attr("encircle:error", res["error"])
        study.tell(trial, state=optuna.trial.TrialState.FAIL)
        return res
    trial.set_user_attr("encircle:stats", res["stats"])
    trial.set_user_attr("encircle:never", res["never"])
    trial.set_user_attr("encircle:censored", res["censored"])
    if res["graded"]:  # graded times of never-converged runs (only when some are asked for)
        trial.set_user_attr("encircle:graded", res["graded"])
    if res["pruned"]:  # stopped early: infeasible, statistics over the runs evaluated
        trial.set_user_attr("encircle:runs", res["runs"])
    for label, v in res["violations"].items():
        trial.set_constraint(label, v)
    vals = [seen(o, res) for o in problem.objectives]
    if not all(math.isfinite(v) for v in vals):
        trial.set_user_attr("encircle:error", "an objective is not finite: " + ", ".join(
            f"{o.column} = {v}" for o, v in zip(problem.objectives, vals)))
        study.tell(trial, state=optuna.trial.TrialState.FAIL)
        return res
    study.tell(trial, vals)
    return res


def optimise(study, problem: TuneProblem, ex: Executor, n_trials: int, bar, on_trial,
              sync=None):
    """Run the optuna ``study`` until ``n_trials`` trials are finished, evaluating each
    trial's point of ``problem``'s space with ``ex`` (stored trials are kept: a resumed
    study continues where it stopped); ``bar`` shows progress, ``on_trial`` is called after
    each trial, ``sync`` persists the study as trials finish."""
    from optuna.trial import Trial, TrialState

    trials = study.get_trials(deepcopy=False)
    live = [t for t in trials if not t.user_attrs.get("encircle:abandoned")]
    for t in live:  # a trial that was running when the process died
        if t.state != TrialState.RUNNING:
            continue
        i = t.user_attrs.get("encircle:index")
        if i is None or any(p.key not in t.params for p in problem.space):
            study._storage.set_trial_user_attr(t._trial_id, "encircle:abandoned", True)
            study.tell(t.number, state=TrialState.FAIL)
            continue
        study.sampler = _sampler(problem, i)
        _run_trial(study, Trial(study, t._trial_id), problem, ex, i)
    i = sum(1 for t in study.get_trials(deepcopy=False) if not t.user_attrs.get("encircle:abandoned"))
    bar.start(min(i, n_trials))
    synced = time.monotonic()
    while i < n_trials:
        study.sampler = _sampler(problem, i)
        trial = study.ask()
        trial.set_user_attr("encircle:index", i)
        res = _run_trial(study, trial, problem, ex, i)
        i += 1
        if sync is not None and (time.monotonic() - synced > 1.0 or i == n_trials):
            sync()  # to the disk at most once a second (a killed process loses nothing)
            synced = time.monotonic()
        bar.advance(res)
        if on_trial is not None:
            on_trial(i, n_trials)
