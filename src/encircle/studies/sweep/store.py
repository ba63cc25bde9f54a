"""A sweep's store (``--out DIR``): resumable, and never losing finished work.

``manifest.json`` holds the sweep's resolved definition, its hash and the SHA-256 of every
finished chunk; ``chunks/*.parquet`` one small file per finished chunk (its runs' ids and
parameters, metrics, integrator counts and timings); ``results/run-*.nc`` every run's result
(``save_results``); and ``summary.parquet`` and ``summary.csv``, one row per finished run in
run order (the columns: :doc:`/formats/sweep`), rewritten as chunks finish (at most every
:data:`SUMMARY_EVERY` seconds, and less often when writing it would take more than
:data:`SUMMARY_SHARE` of the time) and at the end,
so that an interrupted sweep leaves a summary of the runs it finished.

Every file is written to a temporary name and moved into place with ``os.replace`` (atomic
on POSIX, :func:`atomic_write`), and a chunk file is written only after its runs' result
files, so a crash or ``kill -9`` leaves only whole files. A chunk is entered in the manifest
with its checksum (and those of its runs' result files) before it is moved into place, and
checked on every resume: a damaged chunk or result file is deleted and its chunk
recomputed, with a one-line warning naming it; chunk files the manifest does not vouch for
(a removed manifest, files copied in from elsewhere) are never adopted: the store is refused
(``--overwrite`` discards it). A store written by a different definition is refused, never
mixed. A lock file (:func:`locked`) keeps two processes from writing one store.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from encircle.measure.metrics import METRICS
from encircle.studies.sweep.plan import FORMAT

if TYPE_CHECKING:  # annotations only (the sweep file's module imports this one)
    import encircle.studies.sweep.file

__all__ = ["FORMAT", "TIMING_COLUMNS", "SUMMARY_EVERY", "SUMMARY_SHARE", "SweepError", "Store", "locked",
           "atomic_write", "sha256", "warn"]

#: the columns that time each run (its chunk's time divided evenly among its runs): the only
#: columns of the summary that differ between two runs of one sweep
TIMING_COLUMNS = ("wall_time", "cpu_time")
#: seconds between two rewrites of the summary while a sweep runs, at least
SUMMARY_EVERY = 5.0
#: the share of a sweep's time its rewrites of the summary may take, at most (a table of a
#: million runs takes seconds to write)
SUMMARY_SHARE = 0.1


class SweepError(ValueError):
    """A sweep that cannot proceed (store conflict, lock, scheduler, a bad argument):
    one-line message."""


def _fsync_replace(tmp: Path, final: Path):
    with open(tmp, "rb") as f:
        os.fsync(f.fileno())
    os.replace(tmp, final)


def atomic_write(final: Path, write: Callable[[Path], object]) -> None:
    """``write(tmp_path)`` then move into place: readers see the old file or the whole new one."""
    tmp = final.with_name(f".tmp-{os.getpid()}-{final.name}")
    try:
        write(tmp)
        _fsync_replace(tmp, final)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


def sha256(path: Path) -> str:
    """The SHA-256 of a file's bytes (hex)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def warn(message: str) -> None:
    """One line on stderr (a damaged file being recomputed, and the like)."""
    print(f"encircle: warning: {' '.join(message.split())}", file=sys.stderr, flush=True)


class Store:
    """The store's files. ``manifest.json`` vouches for each chunk with its SHA-256: a chunk
    is written under a temporary name, entered in the manifest, then moved into place, so
    every chunk file in place is vouched for; one that is not (the manifest was removed, or
    files were copied in) is never adopted.

    Parameters
    ----------
    out : Path
        The store's folder.
    sweep : encircle.studies.sweep.file.Sweep
        The sweep it holds (its hash is the store's identity).
    """

    def __init__(self, out: Path, sweep: encircle.studies.sweep.file.Sweep):
        self.out, self.sweep = out, sweep
        self.chunks = out / "chunks"
        self.results = out / "results"
        self.manifest_path = out / "manifest.json"
        self.manifest: dict = {}
        #: the result columns of the chunks this process wrote or read, by file name
        self.written: dict[str, dict] = {}
        self._params: dict | None = None

    def parameters(self) -> dict:
        """The sweep's parameter columns, one row per run (computed once)."""
        if self._params is None:
            self._params = self.sweep.parameter_columns()
        return self._params

    def result_path(self, run: int) -> Path:
        """Where run ``run``'s full result is kept (``save_results``)."""
        return self.results / f"run-{run:07d}.nc"

    def _chunk_files(self) -> list[Path]:
        return sorted(self.chunks.glob("chunk-*.parquet")) if self.chunks.is_dir() else []

    def open(self, overwrite: bool) -> None:
        """Open the store for this sweep: a new one, or one of the same definition (any other
        is refused); ``overwrite`` discards what it holds first."""
        self.out.mkdir(parents=True, exist_ok=True)
        man = self.manifest_path
        if overwrite:
            self.clear()
        elif man.exists():
            try:
                old = json.loads(man.read_text())
                if not isinstance(old, dict) or not isinstance(old.get("chunks", {}), dict):
                    raise ValueError
            except (OSError, ValueError, UnicodeDecodeError):
                raise SweepError(f"{man}: not a manifest written by encircle sweep (damaged or "
                                 "foreign): use another --out, or --overwrite to discard the "
                                 "store") from None
            if old.get("hash") != self.sweep.hash:
                raise SweepError(
                    f"{self.out}: holds results of a different sweep definition (store "
                    f"{str(old.get('hash'))[:12]}, {self.sweep.file} gives {self.sweep.hash[:12]}): "
                    "use another --out, or --overwrite to discard them")
            self.manifest = old
        else:
            stray = self._chunk_files() + (sorted(self.results.glob("run-*.nc"))
                                           if self.results.is_dir() else [])
            if stray:
                raise SweepError(
                    f"{self.out}: holds {len(stray)} chunk or result files (e.g. {stray[0].name}) "
                    f"but no {man.name} vouches for them: use another --out, or --overwrite to "
                    "discard them")
        self.chunks.mkdir(exist_ok=True)
        if self.sweep.save_results:
            self.results.mkdir(exist_ok=True)
        for d in (self.out, self.chunks, self.results):
            for t in d.glob(".tmp-*") if d.exists() else ():
                t.unlink(missing_ok=True)  # leftovers of a killed writer
        if not self.manifest:
            self.manifest = {"format": FORMAT, "hash": self.sweep.hash, "name": self.sweep.name,
                             "file": self.sweep.file, "runs": self.sweep.n_runs,
                             "definition": self.sweep.definition, "chunks": {}}
            self._save_manifest()
        self.manifest.setdefault("chunks", {})

    def _save_manifest(self):
        from encircle.io import jsonio  # strict JSON: inf/NaN in the definition are written null

        text = jsonio.dumps(self.manifest, indent=1)
        atomic_write(self.manifest_path, lambda p: p.write_text(text))

    def clear(self) -> None:
        """Delete the store's chunks, results, manifest and summaries."""
        for d in (self.chunks, self.results):
            shutil.rmtree(d, ignore_errors=True)
        for f in ("manifest.json", "summary.parquet", "summary.csv"):
            (self.out / f).unlink(missing_ok=True)
        self.manifest = {}

    def done_runs(self) -> set[int]:
        """Runs of the chunks the manifest vouches for whose checksum matches; a damaged
        chunk is deleted (its runs are recomputed) with a one-line warning naming it."""
        entries = self.manifest["chunks"]
        on_disk = {f.name: f for f in self._chunk_files()}
        stray = sorted(set(on_disk) - set(entries))
        if stray:
            raise SweepError(f"{self.chunks}: {len(stray)} chunk files that {self.manifest_path.name} "
                             f"does not vouch for (e.g. {stray[0]}): use another --out, or "
                             "--overwrite to discard the store")
        done: set[int] = set()
        changed = False
        for name in sorted(entries):
            f = self.chunks / name
            if name not in on_disk:  # killed between the manifest and the move: recompute
                del entries[name]
                changed = True
                continue
            runs = None
            if sha256(f) == entries[name].get("sha256"):
                # pyarrow (0.05-0.07 s) only here: a new store imports it at its first
                # write, after the sweep's workers are forked, not before
                import pyarrow.parquet as pq

                try:
                    runs = pq.read_table(f, columns=["run"]).column("run").to_pylist()
                except Exception:  # noqa: BLE001 - cannot happen for a file we wrote
                    runs = None
            bad = f if runs is None else None
            if bad is None and self.sweep.save_results:
                for rname, sha in entries[name].get("results", {}).items():
                    rp = self.results / rname
                    if rp.exists() and sha256(rp) != sha:
                        bad = rp
                        break
            if bad is not None:
                warn(f"{bad}: damaged (its checksum differs from {self.manifest_path.name}): "
                      f"recomputing the runs of {name}")
                f.unlink(missing_ok=True)
                del entries[name]
                changed = True
                continue
            done.update(runs)
        if changed:
            self._save_manifest()
        if self.sweep.save_results:
            done = {r for r in done if self.result_path(r).exists()}
        return done

    def write_chunk(self, out: dict) -> None:
        """Store a finished chunk (:func:`~encircle.studies.sweep.executor.compute_chunk`'s
        result): its runs' result files, then the chunk, vouched for in the manifest before
        it is moved into place."""
        from encircle.io.tables import write_parquet

        runs = out["run"]
        sums = {}
        if out.get("results") is not None:
            for r, res in zip(runs, out["results"]):
                path = self.result_path(int(r))
                atomic_write(path, res.save)
                sums[path.name] = sha256(path)
        result = {k: np.asarray(v) for k, v in out.items() if k != "results"}
        # the file carries its runs' parameters too (grid values, sample, seed, n), so that a
        # chunk is readable alone; the summary takes them from the definition
        idx = np.asarray(runs, dtype=np.int64)
        params = {k: v[idx] for k, v in self.parameters().items() if k != "run"}
        columns = {"run": result["run"], **params,
                   **{k: v for k, v in result.items() if k not in params and k != "run"}}
        name = f"chunk-{int(runs[0]):07d}-{int(runs[-1]):07d}.parquet"
        final = self.chunks / name
        tmp = final.with_name(f".tmp-{os.getpid()}-{name}")
        try:
            write_parquet(columns, tmp)
            with open(tmp, "rb") as f:
                os.fsync(f.fileno())
            entry = {"sha256": sha256(tmp), "runs": len(runs)}
            if sums:
                entry["results"] = sums  # the chunk's result files, vouched for with it
            self.manifest["chunks"][name] = entry
            self._save_manifest()  # vouch first, then move into place
            os.replace(tmp, final)
            self.written[name] = self._results(columns)  # the summary need not read it back
        finally:
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()

    def _results(self, cols: dict) -> dict:
        """A chunk's run ids and result columns (its parameter columns left out; a chunk of
        a store written before timings, or a metric, were kept gets NaN there)."""
        params = self.parameters()
        out = {k: v for k, v in cols.items() if k == "run" or k not in params}
        for k in (*TIMING_COLUMNS, *METRICS):
            if k not in out:
                out[k] = np.full(len(out["run"]), np.nan)
        return out

    def summary(self, partial: bool = False) -> dict | None:
        """The summary table, one row per run in run order (a dict of numpy columns: the
        sweep's parameters, then each run's metrics, statistics and timings), also written
        as ``summary.parquet`` and ``summary.csv``. Chunks this process wrote or read before
        come from memory, the others from their files. ``partial``: the rows of the runs
        finished so far (None, and nothing written, when there are none); otherwise every
        run must be there."""
        from encircle.io.tables import csv_text, write_parquet

        parts = []
        for name in sorted(self.manifest["chunks"]):
            cols = self.written.get(name)
            if cols is None:
                cols = self.written[name] = self._results(self._read_chunk(self.chunks / name))
            parts.append(cols)
        N = self.sweep.n_runs
        if not parts or not sum(len(p["run"]) for p in parts):
            if partial:
                return None
            raise SweepError(f"{self.out}: no finished runs")
        names = list(parts[0])
        got = {k: np.concatenate([p[k] for p in parts]) for k in names}
        # each run once (the first chunk that holds it), in run order
        runs, first = np.unique(got["run"], return_index=True)
        if not partial and (len(runs) != N or not np.array_equal(runs, np.arange(N))):
            raise SweepError(f"{self.out}: {N - len(runs)} of {N} runs are missing")
        table = {k: v[runs] for k, v in self.parameters().items()}
        table.update({k: got[k][first] for k in names if k != "run"})
        pq_path, csv_path = self.out / "summary.parquet", self.out / "summary.csv"
        atomic_write(pq_path, lambda p: write_parquet(table, p))
        text = csv_text(table)
        atomic_write(csv_path, lambda p: p.write_text(text, encoding="utf-8"))
        return table

    def _read_chunk(self, f: Path) -> dict:
        import pyarrow.parquet as pq

        try:
            t = pq.read_table(f)
            return {k: t.column(k).to_numpy() for k in t.column_names}
        except Exception as e:  # noqa: BLE001 - pyarrow raises many types
            raise SweepError(f"{f}: cannot be read ({type(e).__name__}): rerun the same "
                             "command to recompute it") from None


@contextlib.contextmanager
def locked(out: Path, error: type | None = None,
           message: str = "another encircle sweep is writing to this store") -> Iterator[None]:
    """Hold the output folder's lock (one writer at a time), or raise ``error`` naming it."""
    import fcntl

    error = SweepError if error is None else error

    out.mkdir(parents=True, exist_ok=True)
    fd = os.open(out / ".lock", os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise error(f"{out}: {message}") from None
        yield
    finally:
        os.close(fd)
