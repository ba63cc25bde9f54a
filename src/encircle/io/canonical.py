"""The canonical JSON text of a TOML-like value: keys sorted, no spaces, numpy values as
Python ones. Equal definitions give equal texts, so a hash of the text identifies a sweep's
or a tune's definition (its store), and groups runs that can share one batch."""

from __future__ import annotations

import json

import numpy as np

__all__ = ["canonical_json"]


def canonical_json(obj: object) -> str:
    """A deterministic JSON text of a TOML-like value (used for hashing definitions)."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), default=_json_default)


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    if hasattr(o, "isoformat"):
        return o.isoformat()
    raise TypeError(f"not JSON-able: {type(o).__name__}")
