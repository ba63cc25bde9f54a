"""Reading a file's tables key by key, and reporting what is wrong with them.

Every reader of encircle's files (scenario, sweep, tune and robustness files) checks each
key of a parsed TOML table with the helpers here: unknown keys, wrong types and values out
of range are a :class:`ConfigError` whose message is one line naming the file, the key path,
the value (spelled as TOML spells it) and what is allowed::

    paper-A.toml: controller.tau = -0.7 is out of range: must be a finite number > -0.5

A :class:`Context` is where a reader is (the file, and the key-path prefix, e.g.
``scenario.`` inside a sweep file); :class:`Problems` collects the errors of a file section
by section, so that all of them are reported at once (``encircle validate`` prints them all),
and :data:`BAD` stands for a section that failed.

Integers: a key that takes an integer takes a TOML integer only, ``4``, never ``4.0``,
``true`` or ``2.5`` (:func:`read_int`); and every count has an upper bound as well as a
lower one (:func:`read_count`), the bounds of :mod:`encircle.model.limits`. TOML tells an
integer from a float, so a file that writes ``4.0`` for a count meant something else, or
was written by a program that lost the type: either way it is named, not guessed at.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Mapping
from typing import NoReturn

import numpy as np

from encircle.errors import ValidationError, show_value

__all__ = [
    "ConfigError",
    "Context",
    "Problems",
    "BAD",
    "show_file_value",
    "is_number",
    "check_keys",
    "read_number",
    "read_int",
    "read_count",
    "read_str",
    "read_vector",
    "read_matrix",
]


class ConfigError(ValueError):
    """A bad scenario or sweep file: ``str(err)`` is one line, ``file: key = value ...``.

    ``errors`` lists every problem found in the file (this one first), each a ConfigError.
    """

    def __init__(self, file: str | os.PathLike, message: str, key: str | None = None):
        self.file = str(file)
        self.key = key
        self.message = message
        self.errors = [self]
        super().__init__(f"{self.file}: {message}")


class Context:
    """Where we are: the file and the key-path prefix (``scenario.`` inside a sweep).

    Parameters
    ----------
    file : str or os.PathLike
        The file named by every error.
    prefix : str
        Put before every key path in the messages.
    """

    def __init__(self, file: str | os.PathLike, prefix: str = ""):
        self.file, self.prefix = str(file), prefix

    def path(self, key: str) -> str:
        """The key path of ``key`` as the file spells it (with the prefix)."""
        return self.prefix + key

    def fail(self, key: str, message: str) -> NoReturn:
        """Raise a :class:`ConfigError` about ``key`` with ``message``."""
        raise ConfigError(self.file, message, self.path(key))

    def range_error(self, key: str, value: object, allowed: str) -> NoReturn:
        """Raise ``key = value is out of range: must be <allowed>``."""
        self.fail(key, f"{self.path(key)} = {show_file_value(value)} is out of range: must be "
                       f"{allowed}")

    def type_error(self, key: str, value: object, want: str) -> NoReturn:
        """Raise ``key = value has the wrong type: must be <want>``."""
        self.fail(key, f"{self.path(key)} = {show_file_value(value)} has the wrong type: must be "
                       f"{want}")

    def unknown(self, key: str, allowed: Iterable[str]) -> NoReturn:
        """Raise ``unknown key <key>: allowed here: <allowed>``."""
        self.fail(key, f"unknown key {self.path(key)}: allowed here: {', '.join(allowed)}")

    def from_validation(self, e: ValidationError,
                        mapping: Mapping[str, str] | None = None) -> NoReturn:
        """Re-raise a constructor's ValidationError with the file's key path (``mapping``:
        the constructor's field name -> the file's key, for fields named otherwise)."""
        key = e.field
        for old, new in (mapping or {}).items():
            if key == old or key.startswith(old + ".") or key.startswith(old + "["):
                key = new + key[len(old):]
                break
        self.range_error(key, e.value, e.allowed)


#: a section that failed validation
BAD = object()


class Problems:
    """A file's problems, collected section by section so that all are reported at once."""

    def __init__(self):
        self.found: list[ConfigError] = []

    def __bool__(self) -> bool:
        return bool(self.found)

    def part(self, fn: Callable, *args) -> object:
        """``fn(*args)``, or :data:`BAD` after recording its ConfigError(s)."""
        try:
            return fn(*args)
        except ConfigError as e:
            self.found.extend(e.errors)
            return BAD

    def raise_all(self) -> None:
        """Raise the first problem, carrying every one in its ``errors``, if any."""
        if self.found:
            first = self.found[0]
            first.errors = self.found
            raise first


def show_file_value(v: object) -> str:
    """A value as an error message shows it: booleans as TOML spells them, tables inline,
    long lists by their length, other values as :func:`encircle.errors.show_value`."""
    if isinstance(v, bool):
        return "true" if v else "false"  # as TOML spells it
    if isinstance(v, np.ndarray) and v.size <= 6:
        v = v.tolist()
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {show_file_value(x)}" for k, x in v.items()) + "}"
    if isinstance(v, (list, tuple)) and len(v) > 6:
        return f"[... {len(v)} items]"
    if isinstance(v, float) and v.is_integer() and abs(v) < 1e16:
        return repr(v)
    return show_value(v)


def is_number(v: object) -> bool:
    """Whether ``v`` is a TOML number (an int or a float, not a boolean)."""
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def check_keys(ctx: Context, table: object, allowed: Iterable[str], where: str = "") -> None:
    """``table`` must be a table whose keys are all in ``allowed`` (``where``: its key path)."""
    if not isinstance(table, dict):
        ctx.type_error(where, table, "a table")
    for k in table:
        if k not in allowed:
            ctx.unknown((where + "." if where else "") + k, sorted(allowed))


def read_number(ctx: Context, key: str, v: object) -> float:
    """``v`` as a float, or a type error naming ``key``."""
    if not is_number(v):
        ctx.type_error(key, v, "a number")
    return float(v)


def read_int(ctx: Context, key: str, v: object) -> int:
    """``v`` (an integer), or a type error naming ``key``."""
    if isinstance(v, bool) or not isinstance(v, int):
        ctx.type_error(key, v, "an integer")
    return v


def read_count(ctx: Context, key: str, v: object, lo: int, hi: int) -> int:
    """``v``, an integer within ``[lo, hi]`` (a TOML integer: not a boolean, not a float),
    or an error naming ``key`` and the range (below it, the lower bound the user missed;
    above it, both)."""
    v = read_int(ctx, key, v)
    if v < lo:
        ctx.range_error(key, v, f"an integer >= {lo}")
    if v > hi:
        ctx.range_error(key, v, f"an integer >= {lo} and <= {hi}")
    return v


def read_str(ctx: Context, key: str, v: object) -> str:
    """``v`` (a string), or a type error naming ``key``."""
    if not isinstance(v, str):
        ctx.type_error(key, v, "a string")
    return v


def read_vector(ctx: Context, key: str, v: object, length: int | None = None) -> np.ndarray:
    """A list of numbers (of ``length``, if given) as a float array."""
    want = "a list of numbers" + (f" of length {length}" if length else "")
    if not isinstance(v, list) or not all(is_number(x) for x in v):
        ctx.type_error(key, v, want)
    if length is not None and len(v) != length:
        ctx.range_error(key, v, f"a list of {length} numbers")
    return np.asarray(v, dtype=float)


def read_matrix(ctx: Context, key: str, v: object, cols: int) -> np.ndarray:
    """A list of rows of ``cols`` numbers as a float array ``(rows, cols)``."""
    want = f"a list of rows of {cols} numbers"
    if not isinstance(v, list) or not all(isinstance(r, list) for r in v):
        ctx.type_error(key, v, want)
    for i, r in enumerate(v):
        if not all(is_number(x) for x in r):
            ctx.type_error(f"{key}[{i}]", r, f"a row of {cols} numbers")
        if len(r) != cols:
            ctx.range_error(f"{key}[{i}]", r, f"a row of {cols} numbers")
    return np.asarray(v, dtype=float).reshape(len(v), cols)
