"""The architecture page's module map (``docs/architecture.md``, the ``encircle-module-map``
directive of ``docs/_ext/encircle_docs.py``) is the package as it is: every module, in the
layer order that ``tests/test_architecture.py`` enforces, and a module in no layer is a
build warning (an error under ``make docs``'s ``-W``)."""

import importlib.util
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "docs" / "_ext"))

import encircle_docs  # noqa: E402


def _architecture_test():
    spec = importlib.util.spec_from_file_location("_arch", ROOT / "tests" / "test_architecture.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_map_reads_the_rules_the_test_enforces():
    layers, exceptions = encircle_docs.architecture_rules()
    arch = _architecture_test()
    assert layers == arch.LAYERS
    assert exceptions == arch.EXCEPTIONS
    assert encircle_docs.unplaced_modules(encircle_docs._PKG, layers) == []


def test_a_module_in_no_layer_is_found(tmp_path):
    pkg = tmp_path / "encircle"
    (pkg / "model").mkdir(parents=True)
    (pkg / "model" / "__init__.py").write_text('"""The model."""\n')
    (pkg / "newlayer").mkdir()
    (pkg / "newlayer" / "__init__.py").write_text('"""New."""\n')
    (pkg / "loose.py").write_text('"""Loose."""\n')
    (pkg / "__init__.py").write_text('"""API."""\n')
    (pkg / "data").mkdir()  # a folder that is no package is not a layer
    assert encircle_docs.unplaced_modules(pkg, [{"model"}, {""}]) == ["loose", "newlayer"]


def test_summaries_are_first_sentences():
    s = encircle_docs.summary
    assert s("Target motions. The target never reacts\nto the UAVs.") == "Target motions."
    assert s("One line\nwrapped over two. Then more.") == "One line wrapped over two."
    assert s("Edges (``eqn:adj``, Eq. (3)) and more.\n\nSecond.") == \
        "Edges (``eqn:adj``, Eq. (3)) and more."
    assert s("Powers, e.g. Ren's. Then") == "Powers, e.g. Ren's."
    assert s("A law (``eqn:x``)::\n\n    f(x)") == "A law (``eqn:x``)."
    assert s("") == ""
    assert encircle_docs.first_paragraph("A\nB.\n\nC.") == "A B."


def _render_map():
    """The directive's output under plain docutils, Sphinx's cross-reference roles standing
    in as literals (``:mod:`x``` -> ``x``)."""
    from docutils import nodes
    from docutils.core import publish_doctree
    from docutils.parsers.rst import directives, roles

    def literal(name, rawtext, text, lineno, inliner, options=None, content=None):
        shown = text.split("<")[0].strip() if "<" in text else text.lstrip("~")
        return [nodes.literal(rawtext, shown)], []

    for name in ("mod", "class", "func", "meth", "data", "attr", "exc", "obj", "doc"):
        roles.register_local_role(name, literal)
    directives.register_directive("encircle-module-map", encircle_docs.ModuleMapDirective)
    return publish_doctree(".. encircle-module-map::\n", settings_overrides={"report_level": 5})


def test_every_module_is_on_the_map_in_layer_order():
    tree = _render_map()
    titles = [t.astext() for t in tree.findall(lambda n: n.tagname == "title")]
    layers, _ = encircle_docs.architecture_rules()
    assert len(titles) == len(layers)
    assert titles[1] == "1. encircle.numerics" and titles[-1].startswith(f"{len(layers) - 1}. ")
    order = [t.split(" ", 1)[1] for t in titles]
    assert order.index("encircle.model") < order.index("encircle.engine") < order.index(
        "encircle.run") < order.index("encircle.outputs") < order.index("encircle.studies")
    text = tree.astext()
    assert "Unknown interpreted text role" not in text
    pkg = encircle_docs._PKG
    for path in pkg.rglob("*.py"):
        parts = path.relative_to(pkg.parent).with_suffix("").parts
        dotted = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        assert dotted in text, f"{dotted} is not on the module map"
    # each module with its docstring's summary
    assert "encircle.numerics.cache: Compiled kernels that never run stale code." in text


def test_a_stray_module_warns(monkeypatch):
    monkeypatch.setattr(encircle_docs, "unplaced_modules", lambda pkg, layers: ["stray"])
    tree = _render_map()
    warnings = [m.astext() for m in tree.findall(lambda n: n.tagname == "system_message")]
    assert any("encircle.stray" in w and "no layer" in w for w in warnings), warnings
