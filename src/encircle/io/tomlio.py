"""TOML files in and out.

Reading (:func:`read_toml`): a file of at most :data:`MAX_TOML_BYTES`, parsed by ``tomllib``,
every failure (missing, unreadable, too large, not UTF-8, not TOML) a one-line
:class:`~encircle.io.checking.ConfigError` naming the file.

Writing (:func:`to_toml`, :func:`key`, :func:`value`): the small subset encircle's own files
need (scenario, sweep and tune tables of numbers, strings, lists of rows and tables), so
that what encircle writes, ``tomllib`` reads back equal. Python's standard library reads
TOML but does not write it."""

from __future__ import annotations

import json
import math
import os
import tomllib
from pathlib import Path

from encircle.errors import ValidationError
from encircle.io.checking import ConfigError

__all__ = ["read_toml", "MAX_TOML_BYTES", "to_toml", "key", "value"]

#: the largest TOML file read (a scenario with 16 384 initial rows is about 1 MiB)
MAX_TOML_BYTES = 64 * 2**20


def read_toml(path: str | os.PathLike) -> dict:
    """Parse a TOML file, turning every failure into a one-line :class:`ConfigError`."""
    if not isinstance(path, (str, os.PathLike)):
        raise ValidationError("path", path, "a file's path (str or os.PathLike)")
    p = Path(path)
    try:
        with open(p, "rb") as f:
            raw = f.read(MAX_TOML_BYTES + 1)  # /dev/zero is a "file" too
    except FileNotFoundError:
        raise ConfigError(path, "file not found") from None
    except IsADirectoryError:
        raise ConfigError(path, "is a directory, not a TOML file") from None
    except OSError as e:
        raise ConfigError(path, f"cannot read: {e.strerror}") from None
    if len(raw) > MAX_TOML_BYTES:
        raise ConfigError(path, f"larger than {MAX_TOML_BYTES // 2**20} MiB: not a scenario, "
                                "sweep or study file")
    try:
        return tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise ConfigError(path, "invalid TOML: not UTF-8 text") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(path, f"invalid TOML: {e}") from None


_BARE = set("ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789_-")


def key(k: str) -> str:
    """A TOML key: bare where it can be, else quoted."""
    return k if k and set(k) <= _BARE else json.dumps(k)


def value(v: object) -> str:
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


