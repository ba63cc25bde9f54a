"""The runs of a sweep definition: any run rebuilt alone from the definition and its id.

Runs are numbered ``run = point * count + sample``: grid points in order (the last grid key
varies fastest), and for each the ``count`` random draws. Draw ``sample`` uses the
generator ``default_rng(SeedSequence(seed, spawn_key=(sample,)))``, the same at every grid
point (common random numbers), so a run does not depend on how runs are chunked, scheduled
or resumed (:doc:`/formats/sweep`). A :class:`Plan` builds the runs of one definition and is
cached per process (:func:`plan_for`: a Dask worker or a forked local worker builds it once).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from collections.abc import Iterable

import numpy as np

from encircle.io.canonical import canonical_json
from encircle.io.initial import draw_initial
from encircle.io.overrides import KIND_PATHS, deep_merge, set_path
from encircle.io.scenario_file import RunSpec, scenario_from_dict

__all__ = ["Plan", "plan_for", "definition_hash", "point_dict", "set_path", "grid_path", "FORMAT"]

#: store format version (part of the definition hash)
FORMAT = 2


def grid_path(key: str) -> tuple:
    """A grid key's path in the scenario table (``n`` is short for ``initial.n``)."""
    return ("initial", "n") if key == "n" else tuple(key.split("."))


def point_dict(base: dict, grid: Iterable[tuple], values: Iterable) -> dict:
    """The scenario table of one grid point: ``base`` with each grid key (``grid``: ``(key,
    values)`` pairs) set to its value in ``values``. A ``target`` or ``observer`` table of
    the base's kind merges into the base's; one of another kind replaces it. A law, an
    integrator method or a formation kind drops the keys of the base it does not take
    (:func:`encircle.io.overrides.set_path`)."""
    d = json.loads(json.dumps(base))  # cheap deep copy of a JSON-able dict
    pairs = list(zip(grid, values))
    # a kind first, so that the keys set with it (a circle's radius) stay in its table
    pairs.sort(key=lambda kv: grid_path(kv[0][0]) not in KIND_PATHS)
    for (key, _), v in pairs:
        path = grid_path(key)
        if path[0] in ("target", "observer") and len(path) == 1 and isinstance(v, dict) \
                and isinstance(d.get(path[0]), dict):
            # a table of the base's kind merges into it; another kind replaces it (its keys,
            # e.g. a paper target's reading, mean nothing to a circle)
            d = deep_merge(d, {path[0]: v})
        else:
            set_path(d, path, json.loads(json.dumps(v)))
    return d


class Plan:
    """Builds any run of a definition; cached per process (Dask workers build it once).

    Parameters
    ----------
    definition : dict
        A sweep's definition (:attr:`encircle.studies.sweep.file.Sweep.definition`).
    """

    def __init__(self, definition: dict):
        self.d = definition
        self.grid = [tuple(kv) for kv in definition["grid"]]
        self.count = int(definition["count"])
        self.shape = tuple(len(v) for _, v in self.grid)
        self.n_points = int(np.prod(self.shape)) if self.grid else 1
        self.n_runs = self.n_points * self.count
        self._specs: dict[int, RunSpec] = {}
        self._origins: dict[int, np.ndarray] = {}  # each point's target position at t = 0
        self._targets: dict[str, object] = {}

    def point_values(self, p: int) -> tuple:
        """The grid values of point ``p``, one per grid key."""
        idx = np.unravel_index(p, self.shape) if self.grid else ()
        return tuple(vals[i] for (_, vals), i in zip(self.grid, idx))

    def point_spec(self, p: int, file: str = "<sweep>") -> RunSpec:
        """The validated scenario of grid point ``p`` (its initial states: draw 0 or the
        base's rows); errors name ``file``."""
        spec = self._specs.get(p)
        if spec is None:
            data = point_dict(self.d["scenario"], self.grid, self.point_values(p))
            spec = scenario_from_dict(data, file=file, base_dir=".")
            key = canonical_json(data.get("target", {}))
            tgt = self._targets.setdefault(key, spec.scenario.target)
            if tgt is not spec.scenario.target:  # share one target table across points
                spec = dataclasses.replace(spec, scenario=spec.scenario.replace(target=tgt))
            if len(self._specs) > 4096:
                self._specs.clear()
                self._origins.clear()
            self._specs[p] = spec
        return spec

    def sample_of(self, run: int) -> int:
        """The random draw of ``run`` (its index among its point's draws, plus a base's
        fixed ``initial.sample`` when the sweep draws nothing itself)."""
        s = run % self.count
        spec0 = self.d["scenario"].get("initial")
        if not self.d.get("random") and isinstance(spec0, dict):
            s += int(spec0.get("sample", 0))  # a base with one fixed random draw
        return s

    def run_spec(self, run: int) -> RunSpec:
        """Run ``run`` alone: its scenario (named ``<sweep> run <id>``) and how to simulate it."""
        if not 0 <= run < self.n_runs:
            raise IndexError(f"run {run} out of range 0..{self.n_runs - 1}")
        p = run // self.count
        spec = self.point_spec(p)
        scen = spec.scenario
        name = f"{self.d['name']} run {run}"
        if spec.initial_spec is not None:
            p0 = self._origins.get(p)
            if p0 is None:
                p0 = self._origins[p] = scen.target.sample(np.zeros(1))[0][0]
            init = draw_initial(spec.initial_spec, p0, scen.uav, self.sample_of(run),
                                offsets=scen.formation.offsets)
            scen = scen.replace(initial=init, name=name)
        else:
            scen = scen.replace(name=name)
        return dataclasses.replace(spec, scenario=scen, initial_spec=spec.initial_spec)


_PLANS: dict[str, Plan] = {}


def plan_for(definition: dict, key: str | None = None) -> Plan:
    """The (cached) :class:`Plan` of ``definition``; ``key``: its hash, if known."""
    key = key or definition_hash(definition)
    plan = _PLANS.get(key)
    if plan is None:
        if len(_PLANS) > 8:
            _PLANS.clear()
        plan = _PLANS[key] = Plan(definition)
    return plan


def definition_hash(definition: dict) -> str:
    """SHA-256 of the canonical JSON of ``definition``: the identity of a sweep's store."""
    return hashlib.sha256(canonical_json(definition).encode()).hexdigest()
