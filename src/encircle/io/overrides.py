"""Changes on top of a file: ``--set KEY=VALUE`` strings (:func:`parse_overrides`),
``--unset KEY`` (:func:`apply_unsets`) and one table merged over another
(:func:`deep_merge`), as the command line, sweeps, tunes and robustness studies apply them.

The rules, the same wherever one table goes on top of another (``--set``, a sweep's
``[scenario]`` on its base, a tune's ``[base.scenario]``, a study's axis values):

* tables merge key by key, any other value replaces;
* a ``target`` or ``observer`` table of another ``kind`` than the base's replaces it whole
  (a paper target's ``reading`` means nothing to a circle);
* a table that switches its kind -- ``controller.law``, ``integrator.method``,
  ``formation.kind`` -- drops the keys of the base the new kind does not take
  (:func:`encircle.io.sections.kind_keys`): ``--set controller.law="bounded"`` drops the
  fractional law's ``tau``, ``integrator = {method = "rk4", dt = 0.02}`` the adaptive
  method's ``rtol``; the keys both take (``k1``, ``t_sample``) are kept;
* anything else is taken away explicitly: ``--unset KEY`` on the command line, an
  ``unset = ["KEY", ...]`` list in a ``[scenario]`` table
  (:func:`encircle.io.scenario_file.read_scenario_changes`). Replacing a table whole is
  taking it away and giving it: ``--unset integrator --set integrator={...}``.

TOML reads ``integrator = {...}`` and ``[scenario.integrator]`` into the same table, so the
merge cannot (and does not) depend on how a table was written.
"""

from __future__ import annotations

import copy
import tomllib
from collections.abc import Iterable

from encircle.io.checking import ConfigError
from encircle.io.sections import kind_keys

__all__ = ["KIND_KEYS", "KIND_PATHS", "parse_overrides", "parse_key", "deep_merge", "set_path", "remove_path",
           "apply_unsets"]

#: the tables whose kind selects the keys they take -> (kind key, default kind)
KIND_KEYS = {"controller": ("law", "fractional"), "integrator": ("method", "adaptive"),
             "formation": ("kind", "polygon")}
#: the key paths that select a table's kind (set first, so the keys set with them stay)
KIND_PATHS = (("target", "kind"), ("observer", "kind"),
              *((k, kk) for k, (kk, _) in KIND_KEYS.items()))


def parse_key(text: str, file: str = "--unset") -> tuple[str, ...]:
    """A TOML key (dotted, quoted parts allowed) -> its path: ``'grid."graph.R"'`` ->
    ``("grid", "graph.R")``."""
    try:
        d = tomllib.loads(f"{text.strip()} = 0")
    except tomllib.TOMLDecodeError:
        raise ConfigError(file, f"{text!r} is not a TOML key") from None
    path = []
    while isinstance(d, dict):
        (k, d), = d.items()
        path.append(k)
    return tuple(path)


def parse_overrides(items: Iterable[str], file: str = "--set") -> dict:
    """``["controller.tau=-0.2", 'grid."graph.R"=[250, 300]']`` -> a nested dict.

    Keys are TOML keys (dotted, quoted parts allowed); values are TOML values, and anything
    that is not a TOML value is taken as a string. Later items go on top of earlier ones
    (:func:`deep_merge`).
    """
    out: dict = {}
    for item in items or ():
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(file, f"{item!r} is not KEY=VALUE")
        try:
            d = tomllib.loads(f"{key.strip()} = {value.strip()}")
        except tomllib.TOMLDecodeError:
            esc = value.strip().replace("\\", "\\\\").replace('"', '\\"')
            try:
                d = tomllib.loads(f'{key.strip()} = "{esc}"')
            except tomllib.TOMLDecodeError:
                raise ConfigError(file, f"{item!r}: {key.strip()!r} is not a TOML key") from None
        out = deep_merge(out, d)
    return out


def _replaces(k: str, base: dict, over: dict) -> bool:
    """Whether table ``over`` of key ``k`` replaces ``base`` whole (a target or observer of
    another kind; a target without one is the paper's, an observer without one is given by
    its ``tau_o``)."""
    if k not in ("target", "observer"):
        return False
    old = base.get("kind", "paper" if k == "target" else None)
    return over.get("kind", old) != old


def _switched(k: str, base: dict, over: dict) -> dict:
    """``base`` without the keys the kind ``over`` switches to does not take (the base
    itself when ``over`` keeps the kind, or names one that is not known: its error is
    reported when the table is read)."""
    if k not in KIND_KEYS:
        return base
    kkey, default = KIND_KEYS[k]
    new = over.get(kkey)
    if not isinstance(new, str) or new == base.get(kkey, default):
        return base
    keep = kind_keys(k, new)
    return base if keep is None else {x: v for x, v in base.items() if x in keep}


def deep_merge(base: dict, over: dict) -> dict:
    """``over`` on top of ``base`` (a new table; the rules: the module docstring)."""
    out = copy.deepcopy(base)
    for k, v in over.items():
        b = out.get(k)
        if isinstance(v, dict) and isinstance(b, dict) and not _replaces(k, b, v):
            out[k] = deep_merge(_switched(k, b, v), v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def set_path(d: dict, path: tuple, value: object) -> None:
    """Set ``d[path[0]][path[1]]... = value``, making (or replacing by) tables on the way.
    A kind key set to another kind does what :func:`deep_merge` does with it: a
    ``target.kind`` or ``observer.kind`` starts its table afresh, a ``controller.law``,
    ``integrator.method`` or ``formation.kind`` drops the keys the new kind does not take."""
    for p in path[:-1]:
        nxt = d.get(p)
        if not isinstance(nxt, dict):
            nxt = {}
            d[p] = nxt
        parent, d = d, nxt
    if len(path) >= 2:
        over = {path[-1]: value}
        table = {} if _replaces(path[-2], d, over) else _switched(path[-2], d, over)
        if table is not d:
            d = parent[path[-2]] = table
    d[path[-1]] = value


def remove_path(d: dict, path: tuple) -> bool:
    """Delete ``d[path[0]][path[1]]...`` (in place); whether it was there."""
    for p in path[:-1]:
        d = d.get(p)
        if not isinstance(d, dict):
            return False
    if isinstance(d, dict) and path[-1] in d:
        del d[path[-1]]
        return True
    return False


def apply_unsets(data: dict, keys: Iterable[str], file: str,
                 patches: Iterable[tuple] = ()) -> dict:
    """``--unset KEY ...`` on a parsed file: a copy of ``data`` without those keys.

    ``patches`` are the paths of the file's tables that are changes on top of another file
    (a sweep's ``("scenario",)``, a tune's ``("base", "scenario")``): a key under one is
    removed from it and added to its ``unset`` list, so that it is taken from the scenario
    beneath too (which checks it). Any other key must be in the file."""
    out = copy.deepcopy(data)
    patches = [tuple(p) for p in patches]
    for text in keys or ():
        path = parse_key(text)
        under = next((p for p in patches if path[:len(p)] == p and len(path) > len(p)), None)
        if under is None:
            if not remove_path(out, path):
                raise ConfigError(file, f"--unset {text}: {file} has no key {text}")
            continue
        remove_path(out, path)
        table = out
        for p in under:
            if not isinstance(table.get(p), dict):
                table[p] = {}
            table = table[p]
        rest = ".".join(path[len(under):])
        listed = table.setdefault("unset", [])
        if not isinstance(listed, list):
            raise ConfigError(file, f"{'.'.join(under)}.unset has the wrong type: must be a "
                                    "list of key paths")
        if rest not in listed:
            listed.append(rest)
    return out
