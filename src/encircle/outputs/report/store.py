"""A directory of finished runs, so that no finished run is lost when a long job dies.

Each run is saved as ``<key>.nc`` (:meth:`encircle.run.result.Result.save`, which records the
scenario) the moment it finishes, written to a temporary name and moved into place, so a
file in the store is always complete. Asked for the same run again, the store loads it
instead of simulating, but only if the file's scenario equals the one asked for
(:func:`encircle.io.scenario_table.same_scenario`) and it was simulated with the same horizon,
output grid and integrator settings by the same numeric code (the engine's fingerprint); otherwise the run is simulated again and replaced. The
CPU and wall time of each simulation are kept in ``timings.json`` beside the runs.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np

__all__ = ["RunStore"]


class RunStore:
    """Finished runs under ``directory`` (created on first use).

    Parameters
    ----------
    directory : str or Path
    **simulate_kwargs
        Passed to :func:`encircle.simulate` for every run: ``t_end``, ``t_sample``,
        ``rtol``, ``atol``, ... (the settings a stored run must match).
    """

    def __init__(self, directory, **simulate_kwargs):
        self.dir = Path(directory)
        self.kw = dict(simulate_kwargs)
        #: keys simulated by this store object / loaded from files
        self.simulated: list[str] = []
        self.loaded: list[str] = []

    def _timings_path(self) -> Path:
        return self.dir / "timings.json"

    def timings(self) -> dict:
        """``{key: {"cpu_seconds", "wall_seconds"}}`` of the runs simulated into the store."""
        try:
            return json.loads(self._timings_path().read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return {}

    def _record(self, key, cpu, wall):
        t = self.timings()
        t[key] = {"cpu_seconds": cpu, "wall_seconds": wall}
        tmp = self._timings_path().with_suffix(".json.tmp")
        tmp.write_text(json.dumps(t, indent=1, sort_keys=True), encoding="utf-8")
        os.replace(tmp, self._timings_path())

    def _matches(self, res, scenario) -> bool:
        from encircle.io.scenario_table import same_scenario
        from encircle.run.simulation import sample_times

        if res.scenario is None or not same_scenario(res.scenario, scenario):
            return False
        ts = sample_times(self.kw.get("t_end", 150.0), self.kw.get("t_sample"))
        if res.t.shape != np.shape(ts) or not np.allclose(res.t, ts, rtol=0, atol=1e-9):
            return False
        integ = res.integrator
        from encircle.engine import fingerprint

        if integ.get("engine") != fingerprint():   # simulated by other numeric code
            return False
        for k in ("rtol", "atol", "dt"):
            if k in self.kw and self.kw[k] is not None and integ.get(k) != self.kw[k]:
                return False
        return True

    def get(self, key: str, scenario):
        """The run ``key`` of ``scenario``: loaded when stored and matching, else simulated
        (and stored at once)."""
        from encircle.errors import FileFormatError
        from encircle.run.result import Result
        from encircle.run.simulation import simulate

        path = self.dir / f"{key}.nc"
        if path.is_file():
            try:
                res = Result.load(path)
            except FileFormatError:
                res = None
            if res is not None and self._matches(res, scenario):
                self.loaded.append(key)
                return res
        self.dir.mkdir(parents=True, exist_ok=True)
        c0, w0 = time.process_time(), time.perf_counter()
        res = simulate(scenario, **self.kw)
        cpu, wall = time.process_time() - c0, time.perf_counter() - w0
        tmp = path.with_name(path.name + ".tmp")
        res.save(tmp)
        os.replace(tmp, path)
        self._record(key, cpu, wall)
        self.simulated.append(key)
        return res
