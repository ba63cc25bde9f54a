"""Compiled kernels that never run stale code.

numba's own on-disk cache checks only the source file of the function it compiled, so an
edit to a compiled helper in another module (inlined into the right-hand side) would go
unnoticed and old machine code would keep running. Here every kernel of the package is
cached in a folder named by a fingerprint of *all* the package's numeric sources (every
module that uses numba or declares parameters, ``numerics/``, ``engine/``, ``model/laws/``,
``model/parameters.py`` and ``model/registry.py``): editing any of
them changes the folder, and the kernels recompile by themselves.

The cache root is ``$ENCIRCLE_CACHE_DIR`` if set, else ``__pycache__/numba`` inside the
package (or ``~/.cache/encircle/numba`` where that is not writable). :func:`prune` removes
the folders of other fingerprints.
"""

from __future__ import annotations

import functools
import hashlib
import os
import shutil
from pathlib import Path

from numba.core import caching as _caching

__all__ = ["kernel_fingerprint", "cache_dir", "install", "prune", "stable_identity"]

_PKG = Path(__file__).resolve().parent.parent
# a module is numeric if it uses numba or declares parameters (engine slots derive from them)
_MARKERS = (b"from numba", b"import numba", b"= param(")


def _numeric_sources() -> list[Path]:
    out = []
    for p in sorted(_PKG.rglob("*.py")):
        if "__pycache__" in p.parts:
            continue
        data = p.read_bytes()
        rel = p.relative_to(_PKG).parts
        if (rel[0] in ("numerics", "engine") or rel[:2] == ("model", "laws")
                or rel in (("model", "parameters.py"), ("model", "registry.py"))
                or any(m in data for m in _MARKERS)):
            out.append(p)
    return out


@functools.lru_cache(maxsize=1)
def kernel_fingerprint() -> str:
    """Hash of every numeric source file of the package (names and contents) and of how
    :mod:`.vecmath` compiles on this machine."""
    from encircle.numerics.vecmath import KEY

    h = hashlib.sha256(KEY.encode())
    for p in _numeric_sources():
        h.update(p.relative_to(_PKG).as_posix().encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:16]


def _writable(path: Path) -> bool:
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / ".probe"
        probe.write_bytes(b"")
        probe.unlink()
        return True
    except OSError:
        return False


@functools.lru_cache(maxsize=1)
def _root() -> Path:
    env = os.environ.get("ENCIRCLE_CACHE_DIR")
    if env:
        return Path(env)
    local = _PKG / "__pycache__" / "numba"
    if _writable(local):
        return local
    return Path.home() / ".cache" / "encircle" / "numba"


def cache_dir() -> Path:
    """Where this code's kernels are cached."""
    return _root() / kernel_fingerprint()


class _FingerprintLocator(getattr(_caching, "_CacheLocator", None) or _caching.CacheLocator):
    """numba cache locator for the package's own functions (see the module docstring)."""

    def __init__(self, py_func, py_file):
        self._lineno = py_func.__code__.co_firstlineno
        rel = Path(py_file).resolve().relative_to(_PKG).with_suffix("")
        self._path = str(cache_dir() / "_".join(rel.parts))

    def get_cache_path(self):
        return self._path

    def get_source_stamp(self):
        return kernel_fingerprint()

    def get_disambiguator(self):
        return str(self._lineno)

    @classmethod
    def from_function(cls, py_func, py_file):
        try:
            Path(py_file).resolve().relative_to(_PKG)
        except ValueError:
            return None  # not ours: numba's usual locators take it
        self = cls(py_func, py_file)
        try:
            self.ensure_cache_path()
        except OSError:
            return None
        return self


def install() -> None:
    """Put the fingerprint locator first in numba's list (before any kernel is defined)."""
    impl = getattr(_caching, "CacheImpl", None) or getattr(_caching, "_CacheImpl")
    classes = impl._locator_classes
    if _FingerprintLocator not in classes:
        classes.insert(0, _FingerprintLocator)


def prune() -> list[Path]:
    """Remove cache folders of other fingerprints under the cache root; returns them."""
    root, keep = _root(), kernel_fingerprint()
    gone = []
    if root.is_dir():
        for d in root.iterdir():
            if d.is_dir() and d.name != keep:
                shutil.rmtree(d, ignore_errors=True)
                gone.append(d)
    return gone


def stable_identity(dispatcher):
    """Name a compiled function by its module and qualified name; returns it (a decorator).

    A kernel that takes a compiled function as an argument is specialised on it, and numba
    names such an argument in the kernel's cache key by an id drawn afresh in each process:
    the kernel would never be found in the cache. A stable name makes it load."""
    py = dispatcher.py_func
    try:
        dispatcher._set_uuid(f"encircle:{py.__module__}.{py.__qualname__}")
    except AssertionError:  # it already has one (unpickled): keep it
        pass
    return dispatcher
