"""The initial states of a scenario file: ``initial`` as rows ``[x, y, v, phi]``, or as an
``[initial]`` table of random states (:class:`InitialSpec`) drawn by :func:`draw_initial`.

Draw ``sample`` of ``seed`` uses ``numpy.random.default_rng(SeedSequence(seed,
spawn_key=(sample,)))`` -- the same generator as ``SeedSequence(seed).spawn(N)[sample]`` --
and draws ``n`` values of x, y, v and phi in that order (constants draw nothing). So any run
of a sweep can be regenerated alone, and does not depend on how runs are chunked or
scheduled. The keys are documented with the scenario file, :doc:`/formats/scenario`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike

from encircle.errors import ValidationError
from encircle.io.checking import (
    BAD,
    Context,
    check_keys,
    is_number,
    read_count,
    read_matrix,
    read_str,
    read_vector,
)
from encircle.io.frames import Frame, heading_from_bearing
from encircle.model.dynamics import PER_UAV, UAVModel
from encircle.model.limits import MAX_UAVS, SEED_MAX

__all__ = ["INITIAL_KEYS", "InitialSpec", "draw_initial", "read_initial", "read_initial_spec",
           "read_distribution", "bearing_distribution", "check_speed_range"]

#: the keys of an ``[initial]`` table
INITIAL_KEYS = ("n", "seed", "sample", "relative_to", "x", "y", "v", "phi")


@dataclass(frozen=True)
class InitialSpec:
    """Random initial states: an ``[initial]`` table (see the module docstring).

    Each of ``x, y, v, phi`` is ``("const", c)``, ``("uniform", lo, hi)`` or
    ``("normal", mean, std)``.
    """

    n: int
    seed: int = 0
    sample: int = 0
    relative_to: str = "target"
    x: tuple = ("const", 0.0)
    y: tuple = ("const", 0.0)
    v: tuple | None = None
    phi: tuple = ("uniform", -math.pi, math.pi)

    def generator(self, sample: int | None = None) -> np.random.Generator:
        """The generator of draw ``sample`` (default ``self.sample``)."""
        s = self.sample if sample is None else sample
        return np.random.default_rng(np.random.SeedSequence(self.seed, spawn_key=(s,)))


def draw_initial(spec: InitialSpec, target_p0: ArrayLike, uav: UAVModel,
                 sample: int | None = None, offsets: ArrayLike | None = None) -> np.ndarray:
    """Initial states ``(n, 4)`` of draw ``sample`` of ``spec``.

    ``target_p0 (2,)``: the target's position at t = 0 (used when ``relative_to`` is
    ``"target"`` or ``"slots"``); ``offsets (n, 2)``: the formation's slots (``"slots"``).
    """
    rng = spec.generator(sample)
    n = spec.n
    v = spec.v if spec.v is not None else ("uniform", uav.v_min, uav.v_max)
    if spec.v is None and uav.mixed:  # each UAV's speed within its own bounds
        v = ("uniform", uav.per_uav("v_min", n), uav.per_uav("v_max", n))
    cols = []
    for d in (spec.x, spec.y, v, spec.phi):
        if d[0] == "const":
            cols.append(np.full(n, d[1]))
        elif d[0] == "uniform":
            cols.append(rng.uniform(d[1], d[2], n))
        else:
            cols.append(rng.normal(d[1], d[2], n))
    init = np.column_stack(cols)
    if spec.relative_to in ("target", "slots"):
        init[:, :2] += np.asarray(target_p0, float)
    if spec.relative_to == "slots" and offsets is not None:  # around each UAV's own slot
        init[:, :2] += np.asarray(offsets, float)
    if v[0] == "uniform":  # rounding of lo + (hi - lo) u can never leave [lo, hi] by more
        np.clip(init[:, 2], v[1], v[2], out=init[:, 2])
    return init


def read_initial(ctx: Context, data: dict, uav: UAVModel | object, target: object,
                 prefix: str,
                 frame: Frame = Frame()) -> tuple[np.ndarray, InitialSpec | None] | object:
    """The ``initial`` key of a scenario table -> (initial states (n, 4), InitialSpec or
    None), or :data:`~encircle.io.checking.BAD` when ``uav`` or ``target`` failed (random
    states cannot be drawn without them; their errors are reported). With
    ``frame.heading = "compass"`` the headings given (the rows' ``phi``, the table's) are
    compass bearings in degrees, converted to radians counter-clockwise from ``+x``
    (:mod:`encircle.io.frames`)."""
    if "initial" not in data:
        ctx.fail("initial", (prefix + "initial") + " is missing: give initial = [[x, y, v, phi], ...] "
                 "or an [initial] table of random states")
    if isinstance(data["initial"], dict):
        spec = read_initial_spec(ctx, data["initial"])
        if frame.heading == "compass" and "phi" in data["initial"]:
            spec = replace(spec, phi=bearing_distribution(ctx, spec.phi))
        if uav is BAD or target is BAD:  # cannot draw (their errors are reported)
            return BAD
        check_speed_range(ctx, spec, uav)
        p0 = target.sample(np.zeros(1))[0][0]
        return draw_initial(spec, p0, uav), spec
    if isinstance(data["initial"], list):
        initial = read_matrix(ctx, "initial", data["initial"], 4)
        if initial.shape[0] == 0:
            ctx.range_error("initial", [], "at least one row [x, y, v, phi]")
        if initial.shape[0] > MAX_UAVS:
            ctx.range_error("initial", f"{initial.shape[0]} rows", f"at most {MAX_UAVS} rows (UAVs)")
        if frame.heading == "compass":  # the rows' phi: compass bearings, degrees
            for i, b in enumerate(initial[:, 3]):
                try:
                    initial[i, 3] = frame.heading_of(f"initial[{i}][3]", b)
                except ValidationError as e:
                    ctx.from_validation(e)
        return initial, None
    ctx.type_error("initial", data["initial"], "a list of rows [x, y, v, phi] or a table")


def read_distribution(ctx: Context, key: str, v: object, allow_normal: bool = True) -> tuple:
    """One component of random states: a number, ``[lo, hi]``, ``{uniform = [lo, hi]}`` or
    ``{normal = [mean, std]}`` -> ``("const", c)``, ``("uniform", lo, hi)`` or
    ``("normal", mean, std)``."""
    if is_number(v):
        return ("const", float(v))
    if isinstance(v, list):
        v = {"uniform": v}
    if not isinstance(v, dict) or len(v) != 1:
        ctx.type_error(key, v, "a number, [lo, hi], {uniform = [lo, hi]} or {normal = [mean, std]}")
    (kind, args), = v.items()
    if kind not in ("uniform", "normal"):
        ctx.unknown(f"{key}.{kind}", ["normal", "uniform"])
    if kind == "normal" and not allow_normal:
        ctx.range_error(key, v, "a number or a uniform range [lo, hi] (speeds stay within "
                                "[uav.v_min, uav.v_max])")
    a = read_vector(ctx, key if kind == "uniform" else f"{key}.normal", args, 2)
    if not np.all(np.isfinite(a)):
        ctx.range_error(key, list(args), "finite")
    if kind == "uniform" and not a[0] <= a[1]:
        ctx.range_error(key, list(args), "[lo, hi] with lo <= hi")
    if kind == "normal" and not a[1] >= 0:
        ctx.range_error(f"{key}.normal", list(args), "[mean, std] with std >= 0")
    return (kind, float(a[0]), float(a[1]))


def read_initial_spec(ctx: Context, d: object) -> InitialSpec:
    """An ``[initial]`` table -> :class:`InitialSpec` (types and ranges checked)."""
    check_keys(ctx, d, INITIAL_KEYS, "initial")
    if "n" not in d:
        ctx.fail("initial.n", "initial.n is missing: random initial states need n (the number of UAVs)")
    n = read_count(ctx, "initial.n", d["n"], 1, MAX_UAVS)
    # a seed within the bound of every other seed (comm.seed, ...); a draw's index too
    seed = read_count(ctx, "initial.seed", d.get("seed", 0), 0, SEED_MAX)
    sample = read_count(ctx, "initial.sample", d.get("sample", 0), 0, SEED_MAX)
    rel = read_str(ctx, "initial.relative_to", d.get("relative_to", "target"))
    if rel not in ("target", "origin", "slots"):
        ctx.range_error("initial.relative_to", rel, "one of 'target', 'origin', 'slots'")
    kw = {}
    for c in ("x", "y", "v", "phi"):
        if c in d:
            kw[c] = read_distribution(ctx, f"initial.{c}", d[c], allow_normal=(c != "v"))
    return InitialSpec(n=n, seed=seed, sample=sample, relative_to=rel, **kw)


def bearing_distribution(ctx: Context, d: tuple) -> tuple:
    """A distribution of compass bearings (degrees; :func:`read_distribution`'s tuple) ->
    the same distribution of headings, rad counter-clockwise from ``+x``
    (``phi = pi/2 - radians(b)``, :func:`~encircle.io.frames.heading_from_bearing`): a
    constant maps to a constant, ``uniform [lo, hi]`` to ``uniform [phi(hi), phi(lo)]`` and
    ``normal [mean, std]`` to ``normal [phi(mean), radians(std)]``."""
    try:
        if d[0] == "const":
            return ("const", heading_from_bearing(d[1], "initial.phi"))
        if d[0] == "uniform":
            return ("uniform", heading_from_bearing(d[2], "initial.phi"),
                    heading_from_bearing(d[1], "initial.phi"))
        return ("normal", heading_from_bearing(d[1], "initial.phi.normal"), math.radians(d[2]))
    except ValidationError as e:
        ctx.from_validation(e)


def check_speed_range(ctx: Context, spec: InitialSpec, uav: UAVModel) -> None:
    """The drawn speeds of ``spec`` must lie within ``[uav.v_min, uav.v_max]`` (a mixed
    fleet's: UAV by UAV, its lists one value per drawn UAV)."""
    m = uav.fleet_size
    if m is not None and m != spec.n:
        name = next(k for k in PER_UAV if isinstance(getattr(uav, k), tuple))
        ctx.range_error(f"uav.{name}", list(getattr(uav, name)),
                        f"a list of n = {spec.n} values, one per UAV (it has {m})")
    if spec.v is None:
        return
    lo, hi = (spec.v[1], spec.v[1]) if spec.v[0] == "const" else spec.v[1:]
    if uav.mixed:  # UAV by UAV (a mixed fleet)
        vmin, vmax = uav.per_uav("v_min", spec.n), uav.per_uav("v_max", spec.n)
        bad = np.flatnonzero((lo < vmin) | (hi > vmax))
        if bad.size:
            i = int(bad[0])
            ctx.range_error("initial.v", spec.v[1] if spec.v[0] == "const" else [lo, hi],
                            f"within [uav.v_min[{i}], uav.v_max[{i}]] = [{vmin[i]:g}, "
                            f"{vmax[i]:g}] for UAV {i}")
        return
    if lo < uav.v_min or hi > uav.v_max:
        ctx.range_error("initial.v", spec.v[1] if spec.v[0] == "const" else [lo, hi],
                        f"within [uav.v_min, uav.v_max] = [{uav.v_min:g}, {uav.v_max:g}]")
