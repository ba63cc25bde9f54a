"""The package's layers, read from its imports: no cycle, no import from a layer above, no
private name across modules, ``__all__`` everywhere.

The layers, bottom to top, are the folders of ``src/encircle`` (``docs/architecture.md``).
A module may import from its own layer and from the layers below it. Every import counts:
at the top, inside functions and under TYPE_CHECKING (annotations). One documented
exception: :meth:`encircle.Result.plot` and the result's notebook card reach the outputs
layer (the figure, the palette) inside the methods, since a Result is the object users hold.
"""

from __future__ import annotations

import ast
from pathlib import Path

import networkx as nx
import pytest

PKG = Path(__file__).resolve().parent.parent / "src" / "encircle"

#: bottom to top; a module's layer is its first dotted component below ``encircle``
LAYERS = [
    {"errors", "_version"},
    {"numerics"},
    {"model"},
    {"engine"},
    {"measure"},
    {"paper"},
    {"io"},
    {"run"},
    {"outputs"},
    {"studies"},
    {"explore"},
    {"cli", "warmup", "__main__", ""},   # "" is encircle/__init__.py: the public API
]
#: (importing module, imported layer) pairs allowed to go up, each documented above
EXCEPTIONS = {("encircle.run.result", "outputs")}


def _modules() -> dict[str, tuple[Path, bool]]:
    out = {}
    for p in PKG.rglob("*.py"):
        parts = list(p.relative_to(PKG.parent).with_suffix("").parts)
        ispkg = parts[-1] == "__init__"
        if ispkg:
            parts = parts[:-1]
        out[".".join(parts)] = (p, ispkg)
    return out


MODULES = _modules()


def _imports(mod: str) -> list[tuple[str, str | None, int]]:
    """``(imported module, imported name or None, line)`` of every import of the package's
    own modules in ``mod``, at any depth (functions and TYPE_CHECKING blocks included)."""
    path, ispkg = MODULES[mod]
    tree = ast.parse(path.read_text())
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = mod.split(".")
                if not ispkg:
                    base = base[:-1]
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if not (target == "encircle" or target.startswith("encircle.")):
                continue
            for alias in node.names:
                sub = f"{target}.{alias.name}"
                if sub in MODULES:
                    found.append((sub, None, node.lineno))
                else:
                    found.append((target, alias.name, node.lineno))
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.startswith("encircle.") and alias.name in MODULES:
                    found.append((alias.name, None, node.lineno))
    return found


def layer_of(mod: str) -> int:
    first = mod.split(".")[1] if "." in mod else ""
    for i, names in enumerate(LAYERS):
        if first in names:
            return i
    raise AssertionError(f"{mod}: in no layer (add its folder to LAYERS and the docs)")


def test_every_module_is_in_a_layer():
    for mod in MODULES:
        layer_of(mod)


def test_no_import_cycles():
    g = nx.DiGraph()
    for mod in MODULES:
        g.add_node(mod)
        for target, _, _ in _imports(mod):
            if target != mod and not target.startswith(mod + "."):  # a package's own members
                g.add_edge(mod, target)  # the documented exceptions too: no cycle through them
    cycles = [sorted(c) for c in nx.strongly_connected_components(g) if len(c) > 1]
    assert cycles == [], f"import cycles: {cycles}"


def test_no_import_from_a_layer_above():
    bad = []
    for mod in MODULES:
        mine = layer_of(mod)
        for target, _, line in _imports(mod):
            if target == "encircle":
                continue  # `from encircle import x` of a submodule resolves to it above
            theirs = layer_of(target)
            if theirs > mine:
                name = target.split(".")[1]
                if (mod, name) not in EXCEPTIONS:
                    bad.append(f"{mod}:{line} imports {target} (layer {name})")
    assert bad == [], "upward imports:\n" + "\n".join(bad)


def test_the_exceptions_import_only_inside_functions():
    for mod, layer in EXCEPTIONS:
        tree = ast.parse(MODULES[mod][0].read_text())
        top = [n for n in tree.body if isinstance(n, (ast.Import, ast.ImportFrom))]
        for node in top:
            target = getattr(node, "module", None) or ""
            assert not target.startswith(f"encircle.{layer}"), f"{mod}: {target} at import"


def test_no_private_names_across_modules():
    bad = []
    for mod in MODULES:
        for target, name, line in _imports(mod):
            if name and name.startswith("_") and not name.startswith("__") and target != mod:
                bad.append(f"{mod}:{line} imports {name} from {target}")
    assert bad == [], "private names imported across modules:\n" + "\n".join(bad)


def test_the_package_itself_is_not_imported_from_inside():
    # `from encircle import X` inside the package runs the whole public API's imports
    bad = [f"{mod}:{line} imports {name} from encircle" for mod in MODULES if mod != "encircle"
           for target, name, line in _imports(mod) if target == "encircle" and name]
    assert bad == [], "\n".join(bad)


@pytest.mark.parametrize("mod", sorted(m for m, (_, ispkg) in MODULES.items()
                                       if not ispkg and not m.endswith("__main__")))
def test_every_module_declares_all(mod):
    tree = ast.parse(MODULES[mod][0].read_text())
    names = {t.id for node in tree.body if isinstance(node, (ast.Assign, ast.AnnAssign))
             for t in (node.targets if isinstance(node, ast.Assign) else [node.target])
             if isinstance(t, ast.Name)}
    assert "__all__" in names, f"{mod} has no __all__"


def test_the_checks_see_a_violation(tmp_path, monkeypatch):
    """The checks above are live: a module of the model importing the engine is caught."""
    fake = "encircle.model._probe"
    MODULES[fake] = (tmp_path / "probe.py", False)
    (tmp_path / "probe.py").write_text("from encircle.engine import layout\n"
                                       "from encircle.errors import _show\n")
    try:
        with pytest.raises(AssertionError, match="upward"):
            test_no_import_from_a_layer_above()
        with pytest.raises(AssertionError, match="private"):
            test_no_private_names_across_modules()
    finally:
        del MODULES[fake]


def test_annotation_imports_count(tmp_path):
    """An import under TYPE_CHECKING is an edge like any other: a cycle closed by one, or an
    upward one, is caught."""
    a, b = "encircle.model._probe_a", "encircle.model._probe_b"
    MODULES[a] = (tmp_path / "a.py", False)
    MODULES[b] = (tmp_path / "b.py", False)
    (tmp_path / "a.py").write_text("from encircle.model import _probe_b\n")
    (tmp_path / "b.py").write_text("from typing import TYPE_CHECKING\n"
                                   "if TYPE_CHECKING:\n"
                                   "    from encircle.model import _probe_a\n"
                                   "    from encircle.run.result import Result\n")
    try:
        with pytest.raises(AssertionError, match="import cycles"):
            test_no_import_cycles()
        with pytest.raises(AssertionError, match="upward"):
            test_no_import_from_a_layer_above()
    finally:
        del MODULES[a], MODULES[b]
