"""Writing TOML: the small subset encircle's own files need (scenario, sweep and tune tables
of numbers, strings, lists of rows and tables), so that what encircle writes, ``tomllib``
reads back equal. Python's standard library reads TOML but does not write it."""

from __future__ import annotations

import json
import math

__all__ = ["to_toml", "key", "value"]

_BARE = set("ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789_-")


def key(k: str) -> str:
    """A TOML key: bare where it can be, else quoted."""
    return k if k and set(k) <= _BARE else json.dumps(k)


def value(v) -> str:
    """A TOML value: numbers (nan, inf), strings, booleans, lists and inline tables."""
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
        return "[" + ", ".join(value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{key(k)} = {value(x)}" for k, x in v.items()) + "}"
    if hasattr(v, "tolist"):  # numpy scalars and arrays
        return value(v.tolist())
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
            lines.append(f"{key(k)} = [")
            lines += [f"  {value(r)}," for r in v]
            lines.append("]")
        else:
            lines.append(f"{key(k)} = {value(v)}")
    for k, tab in tables.items():
        lines += ["", f"[{key(k)}]"]
        lines += [f"{key(kk)} = {value(vv)}" for kk, vv in tab.items()]
    return "\n".join(lines) + "\n"


