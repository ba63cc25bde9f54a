"""Strict JSON: what encircle writes is valid JSON (RFC 8259), with ``null`` where a number is
undefined, never ``NaN`` or ``Infinity``.

Python's :func:`json.dumps` writes bare ``NaN`` by default, which other JSON readers reject.
:func:`jsonable` converts numpy values and non-finite floats first; :func:`dumps` then
serialises with ``allow_nan=False``, so a missed case is an error, not a bad file.
"""

from __future__ import annotations

import json
import math
from pathlib import PurePath
from typing import Any

import numpy as np

__all__ = ["jsonable", "dumps"]


def jsonable(obj: Any) -> Any:
    """A copy of ``obj`` made of JSON types only.

    numpy scalars and arrays become Python numbers and lists, tuples become lists, paths
    become strings, and NaN or infinite floats become ``None``. Dict keys become strings.
    """
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return jsonable(obj.item())
    if isinstance(obj, bool) or obj is None or isinstance(obj, (int, str)):
        return obj
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, PurePath):
        return str(obj)
    if hasattr(obj, "isoformat"):
        return obj.isoformat()
    raise TypeError(f"not JSON-able: {type(obj).__name__}")


def dumps(obj: Any, **kwargs) -> str:
    """``json.dumps(jsonable(obj), allow_nan=False, **kwargs)``: always valid JSON."""
    return json.dumps(jsonable(obj), allow_nan=False, **kwargs)
