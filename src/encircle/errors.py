"""Validation errors and the small checks every public constructor uses.

Every bad input raises :class:`ValidationError` (a ``ValueError``) whose message names
the field, the bad value and the allowed range, e.g.
``tau = -0.6 is out of range: must be > -0.5``.
"""

from __future__ import annotations

import math
import os
import numbers
from collections.abc import Iterable, Sequence

import numpy as np

__all__ = [
    "ConnectivityWarning",
    "InfeasibleSlotsWarning",
    "ValidationError",
    "ValidationErrors",
    "FileFormatError",
    "check_real",
    "check_array",
    "check_choice",
    "check_int",
    "show_value",
]


class ValidationError(ValueError):
    """Bad input to encircle: the message names the field and the allowed range."""

    def __init__(self, field: str, value: object, allowed: str):
        self.field = field
        self.value = value
        self.allowed = allowed
        super().__init__(f"{field} = {show_value(value)} is out of range: must be {allowed}")


class ValidationErrors(ValidationError):
    """Several :class:`ValidationError` of one input at once, so that a file's reader can
    report each (``encircle validate`` lists them all): ``errors`` holds them, the fields
    ``field``, ``value`` and ``allowed`` are the first's, the message joins all."""

    def __init__(self, errors: "Iterable[ValidationError]"):
        self.errors = list(errors)
        first = self.errors[0]
        super().__init__(first.field, first.value, first.allowed)
        self.args = ("; ".join(str(e) for e in self.errors),)


class ConnectivityWarning(UserWarning):
    """A run starts with UAVs that have no path to the target (Theorem 1's spanning-tree
    condition fails for them from t = 0): they follow their own group, not the target."""


class InfeasibleSlotsWarning(UserWarning):
    """The formation's slots, fixed or rotating (``formation.orbit_rate``), ask what the UAVs
    cannot fly: a slot slower than ``uav.v_min`` (fixed slots around a slow target), faster
    than ``uav.v_max``, or turning tighter than ``uav.max_turn_rate`` allows."""


class FileFormatError(ValueError):
    """A file encircle cannot use (not written by encircle, damaged, of another format):
    ``str(err)`` is one line, ``file: what is wrong``."""

    def __init__(self, file: str | os.PathLike, message: str):
        self.file = str(file)
        self.message = " ".join(str(message).split())
        super().__init__(f"{self.file}: {self.message}")


def show_value(value: object) -> str:
    """``value`` as an error message shows it: its ``repr``, numpy scalars as Python numbers,
    a small array by its values, a large one by its shape."""
    if isinstance(value, np.ndarray):
        if value.size > 6:
            return f"array of shape {value.shape}"
        return np.array2string(value, separator=", ")
    if isinstance(value, (tuple, list)) and any(isinstance(x, np.generic) for x in value):
        value = type(value)(x.item() if isinstance(x, np.generic) else x for x in value)
    if isinstance(value, np.generic):  # np.float64(1.0) -> 1.0
        value = value.item()
    return repr(value)


def check_real(field: str, value: object, *, gt: float | None = None, ge: float | None = None,
               lt: float | None = None, le: float | None = None) -> float:
    """Return ``value`` as a finite float, or raise naming ``field`` and the range."""
    parts = []
    if gt is not None:
        parts.append(f"> {gt:g}")
    if ge is not None:
        parts.append(f">= {ge:g}")
    if lt is not None:
        parts.append(f"< {lt:g}")
    if le is not None:
        parts.append(f"<= {le:g}")
    allowed = "a finite number" + (" " + " and ".join(parts) if parts else "")
    if isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in "iuf":
        value = value.item()
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise ValidationError(field, value, allowed)  # "1e-6" is text, not a number
    try:
        x = float(value)
    except (TypeError, ValueError, OverflowError):  # OverflowError: an int beyond a float
        raise ValidationError(field, value, allowed) from None
    if not math.isfinite(x):
        raise ValidationError(field, value, allowed)
    if (gt is not None and not x > gt) or (ge is not None and not x >= ge) \
            or (lt is not None and not x < lt) or (le is not None and not x <= le):
        raise ValidationError(field, value, allowed)
    return x


def check_int(field: str, value: object, *, ge: int | None = None, le: int | None = None) -> int:
    """Return ``value`` as an int within ``[ge, le]``, or raise naming ``field``."""
    parts = []
    if ge is not None:
        parts.append(f">= {ge}")
    if le is not None:
        parts.append(f"<= {le}")
    allowed = "an integer" + (" " + " and ".join(parts) if parts else "")
    # an int, not a float that happens to be whole (4.0) nor a bool: the TOML files' rule,
    # applied to the Python API too
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ValidationError(field, value, allowed)
    x = int(value)
    if (ge is not None and x < ge) or (le is not None and x > le):
        raise ValidationError(field, value, allowed)
    return x


def check_array(field: str, value: object, shape: tuple) -> np.ndarray:
    """Return ``value`` as a finite float array of ``shape`` (``None`` = any length)."""
    want = "(" + ", ".join("any" if s is None else str(s) for s in shape) + ")"
    try:
        raw = np.asarray(value)
        if raw.dtype.kind not in "iuf":  # text, booleans, objects: not numbers
            raise TypeError
        a = np.asarray(raw, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise ValidationError(field, value, f"a numeric array of shape {want}") from None
    if a.ndim != len(shape) or any(s is not None and s != d for s, d in zip(shape, a.shape)):
        raise ValidationError(field, a if a.size <= 6 else f"array of shape {a.shape}",
                              f"an array of shape {want}")
    if not np.all(np.isfinite(a)):
        raise ValidationError(field, a, "finite (no NaN or inf)")
    return a


def check_choice(field: str, value: object, choices: Sequence[str]) -> str:
    """Return ``value`` if it is one of ``choices``, else raise listing them."""
    if not isinstance(value, str) or value not in choices:  # not an array's elementwise ==
        raise ValidationError(field, value, "one of " + ", ".join(repr(c) for c in choices))
    return value
