"""What the page exports: the settings as a scenario file, the run's figure as PNG, the run as
NetCDF.

The scenario file is written from the very table the page ran (see
:mod:`encircle.explore.settings`), by :func:`to_toml`, a small writer of the TOML subset
scenario tables use (tables, inline tables, arrays, strings, numbers, booleans). The text is
parsed back and compared with the table before it is offered, and the table is checked with
:func:`encircle.config.scenario_from_dict`, so ``encircle run`` accepts the file and runs the
same scenario.
"""

from __future__ import annotations

import io
import json
import math
import tempfile
import tomllib
from pathlib import Path

from ..config import scenario_from_dict

__all__ = ["to_toml", "scenario_toml", "figure_png", "result_netcdf"]

_BARE = set("ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789_-")


def _key(k: str) -> str:
    return k if k and set(k) <= _BARE else json.dumps(k)


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)  # a JSON string is a TOML basic string
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + "}"
    if hasattr(v, "tolist"):  # numpy scalars and arrays
        return _value(v.tolist())
    raise TypeError(f"cannot write {type(v).__name__} as TOML")


def to_toml(data: dict, header: str = "") -> str:
    """TOML text of a scenario-like table: top-level values first, then one ``[table]`` per
    dict value (nested dicts inside a table become inline tables). Lists of rows are written
    one row a line. ``header`` lines are prefixed with ``#``."""
    lines = [f"# {h}".rstrip() for h in header.splitlines()]
    tables = {k: v for k, v in data.items() if isinstance(v, dict)}
    for k, v in data.items():
        if k in tables:
            continue
        if isinstance(v, list) and v and all(isinstance(r, list) for r in v):
            lines.append(f"{_key(k)} = [")
            lines += [f"  {_value(r)}," for r in v]
            lines.append("]")
        else:
            lines.append(f"{_key(k)} = {_value(v)}")
    for k, tab in tables.items():
        lines += ["", f"[{_key(k)}]"]
        lines += [f"{_key(kk)} = {_value(vv)}" for kk, vv in tab.items()]
    return "\n".join(lines) + "\n"


def scenario_toml(data: dict) -> str:
    """The scenario file of a page table: checked by ``scenario_from_dict`` and parsed back
    equal, or ``ValueError``."""
    scenario_from_dict(data, file="<export>")
    text = to_toml(data, header="written by encircle explore; run it with: encircle run FILE")
    if tomllib.loads(text) != data:  # pragma: no cover - a writer bug, never a user's
        raise ValueError("the scenario does not survive TOML writing; please report it")
    return text


def figure_png(result, dpi: int = 110) -> bytes:
    """The run's four-panel figure (:meth:`encircle.Result.plot`) as PNG bytes."""
    fig = result.plot()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


def result_netcdf(result) -> bytes:
    """The run as a NetCDF-4 file (:meth:`encircle.Result.save`), as bytes."""
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "result.nc"
        result.save(p)
        return p.read_bytes()
