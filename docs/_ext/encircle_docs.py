"""Sphinx extension of the encircle documentation: pages rendered from the package's data.

Directives
----------
``.. encircle-parameters:: [SECTION]``
    The declared parameters (of one scenario-file section), from
    ``encircle.model.registry.parameter_table()``: key, type, unit, default, allowed values
    and meaning, as validation applies them.
``.. encircle-errata::``
    Every reading decision of ``encircle.paper.errata.DECISIONS`` as a section with its options.
``.. encircle-equations::``
    The paper's equations: label, number, section (``encircle.paper.equations.EQUATIONS``).
``.. encircle-metrics::``
    The metrics with their units (``encircle.measure.metrics.METRICS``).
``.. encircle-module-map::``
    The package's layers bottom to top (in the order ``tests/test_architecture.py``
    enforces), each with its ``__init__`` docstring's first paragraph and every module with
    its docstring's summary, read from ``src/encircle`` at build time.

On the API pages, every ``eqn:...`` label in a docstring is followed by the paper's
equation number, so a reader of the printed paper can find it.

:func:`write_api_index` writes the API reference's index page (``api/index.rst``) from the
package's modules as they are, so a module added or removed needs no edit here.
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil
import re
from pathlib import Path

from docutils import nodes
from docutils.parsers.rst import Directive
from docutils.statemachine import StringList
from sphinx.util.nodes import nested_parse_with_titles

__all__ = ["setup", "write_api_index", "inline", "widen_simple_tables", "architecture_rules",
           "first_paragraph", "summary", "unplaced_modules"]

_CODE = re.compile(r"`([^`]+)`")


def inline(text: str) -> list[nodes.Node]:
    """Plain text with Markdown-style `code` spans -> docutils nodes (no markup otherwise)."""
    out: list[nodes.Node] = []
    pos = 0
    for m in _CODE.finditer(text):
        if m.start() > pos:
            out.append(nodes.Text(text[pos:m.start()]))
        out.append(nodes.literal(m.group(1), m.group(1)))
        pos = m.end()
    if pos < len(text):
        out.append(nodes.Text(text[pos:]))
    return out


def _para(text: str) -> nodes.paragraph:
    p = nodes.paragraph()
    p.extend(inline(text))
    return p


def _table(header: list[str], rows: list[list], widths: list[int] | None = None) -> nodes.table:
    """A docutils table; cells are strings (with `code` spans) or lists of nodes."""
    table = nodes.table(classes=["encircle-table"])
    group = nodes.tgroup(cols=len(header))
    table += group
    for w in widths or [1] * len(header):
        group += nodes.colspec(colwidth=w)

    def row_of(cells):
        row = nodes.row()
        for c in cells:
            entry = nodes.entry()
            if isinstance(c, list):
                entry.extend(c)
            else:
                entry += _para(str(c))
            row += entry
        return row

    thead = nodes.thead()
    thead += row_of(header)
    group += thead
    body = nodes.tbody()
    for r in rows:
        body += row_of(r)
    group += body
    return table


def _section(document, title: str, name: str) -> nodes.section:
    sec = nodes.section(ids=[name], names=[name])
    sec += nodes.title(title, title)
    document.note_explicit_target(sec)
    return sec


def _parse_rst(directive: Directive, text: str) -> list[nodes.Node]:
    node = nodes.container()
    nested_parse_with_titles(directive.state, StringList(text.splitlines(), "<encircle>"), node)
    return node.children


def _docstring_sections(doc: str, wanted: list[str]) -> str:
    """The named sections (title underlined with ``-``) of an rst docstring, in order."""
    doc = inspect.cleandoc(doc)
    parts = re.split(r"\n(?=[^\n]+\n-{3,}\n)", "\n" + doc)
    keep = [p.strip("\n") for p in parts if p.strip().split("\n", 1)[0].strip() in wanted]
    if keep:  # the page already has a heading for the first section
        keep[0] = keep[0].split("\n", 2)[2] if keep[0].count("\n") >= 2 else ""
    return "\n\n".join(keep)


class ParametersDirective(Directive):
    """``.. encircle-parameters:: [SECTION]``: the declared parameters (of one section), from
    ``encircle.model.registry.parameter_table()``, so the tables cannot drift from the code."""

    optional_arguments = 1

    def run(self):
        registry = importlib.import_module("encircle.model.registry")
        section = self.arguments[0] if self.arguments else None
        cells = []
        for r in registry.parameter_table():
            sec, _, name = r["key"].partition(".")
            if section is not None and sec != section:
                continue
            shown = r["key"] if section is None else name
            key = [nodes.paragraph("", "", nodes.literal(shown, shown))]
            if r.get("class"):
                key.append(nodes.paragraph("", r["class"], classes=["sd-text-muted"]))
            kind = ", ".join(x for x in (r.get("type") or "",
                                         (r.get("unit") or "").replace(" ", "\u00a0")) if x)
            default = r.get("default")
            kind_cell = [_para(kind)] + ([_para(f"default `{default}`")]
                                         if default not in (None, "") else [])
            cells.append([key, kind_cell, r.get("allowed", "") or "", r.get("doc", "") or ""])
        if not cells:
            raise self.error(f"encircle-parameters: no parameter in section {section!r}")
        return [_table(["key", "type, unit, default", "allowed", "meaning"], cells,
                       [26, 16, 22, 36])]


class ErrataDirective(Directive):
    """``.. encircle-errata::``: one section per decision."""

    def run(self):
        from encircle.paper.errata import DECISIONS

        doc = self.state.document
        out = []
        for d in DECISIONS:
            sec = _section(doc, f"{d.number}. {d.title}", f"decision-{d.key}")
            if d.equations:
                sec += _para(f"Paper: {d.where}.")
            for label, text in (("The paper", d.paper), ("The problem", d.problem),
                                ("encircle's reading", d.decision)):
                p = nodes.paragraph()
                p += nodes.strong(label, label)
                p += nodes.Text(". ")
                p.extend(inline(text))
                sec += p
            sec += nodes.rubric("", "Options")
            items = nodes.bullet_list()
            for o in d.options:
                p = nodes.paragraph()
                p += nodes.strong("", "", nodes.literal(o.name, o.name))
                p += nodes.Text(" (default): " if o.default else ": ")
                p.extend(inline(o.what))
                item = nodes.list_item("", p)
                how = nodes.paragraph()
                if o.api:
                    how += nodes.emphasis("Python", "Python")
                    how += nodes.Text(": ")
                    how.extend(inline(o.api))
                if o.file:
                    if o.api:
                        how += nodes.Text("; ")
                    how += nodes.emphasis("scenario file", "scenario file")
                    how += nodes.Text(": ")
                    how.extend(inline(o.file))
                if len(how):
                    item += how
                items += item
            sec += items
            out.append(sec)
        return out


class EquationsDirective(Directive):
    """``.. encircle-equations::``: the label -> number table."""

    def run(self):
        from encircle.paper.equations import EQUATIONS

        rows = [[e.numbers, f"`{e.label}`", e.section, e.what] for e in EQUATIONS.values()]
        return [_table(["number", "label", "section", "what it states"], rows, [8, 20, 24, 48])]


class MetricsDirective(Directive):
    """``.. encircle-metrics::``: name, unit, meaning, when undefined."""

    def run(self):
        from encircle.measure.metrics import METRICS

        rows = [[f"`{k}`", m.unit.replace(" ", "\u00a0"), m.description, m.undefined or "-"]
                for k, m in METRICS.items()]
        return [_table(["metric", "unit", "meaning", "undefined (null) when"], rows,
                       [18, 10, 48, 24])]


# ---------------------------------------------------------------------------- docstrings
_BORDER = re.compile(r"^(\s*)(=+)( +)(=+)\s*$")


def widen_simple_tables(lines: list[str]) -> bool:
    """Repair two-column simple tables whose first-column text runs past its border, in place.

    A common slip in docstrings (a longer name added to a table): docutils rejects the whole
    table. The first column is widened to its longest cell; nothing else changes. Returns
    whether anything was repaired.
    """
    changed = False
    i = 0
    while i < len(lines):
        m = _BORDER.match(lines[i])
        if not m:
            i += 1
            continue
        # the table ends at a border line followed by a blank line (or the end)
        end = next((k for k in range(i + 1, len(lines)) if _BORDER.match(lines[k])
                    and (k + 1 == len(lines) or not lines[k + 1].strip())), None)
        if end is None:
            break
        indent, w1 = m.group(1), len(m.group(2))
        s2 = len(indent) + w1 + len(m.group(3))
        rows = [k for k in range(i + 1, end) if not _BORDER.match(lines[k])]
        if any(lines[k][len(indent) + w1:s2].strip() for k in rows):
            cells = {}
            for k in rows:
                body = lines[k][len(indent):]
                if body[w1:w1 + 1].strip():  # overflows: the cell runs to the next blank
                    cut = w1 + re.search(r"\s|$", body[w1:]).start()
                    cells[k] = (body[:cut].rstrip(), body[cut:].strip())
                else:
                    cells[k] = (body[:w1].rstrip(), body[w1:].strip())
            new_w1 = max(w1, max(len(c[0]) for c in cells.values()))
            border = f"{indent}{'=' * new_w1}  {'=' * len(m.group(4))}"
            for k in range(i, end + 1):
                if k in cells:
                    a, b = cells[k]
                    lines[k] = f"{indent}{a.ljust(new_w1)}  {b}".rstrip()
                else:
                    lines[k] = border
            changed = True
        i = end + 1
    return changed


def _repair_docstring(app, what, name, obj, options, lines):
    widen_simple_tables(lines)


# ---------------------------------------------------------------------------- API index
_GROUPS = [  # by layer (``docs/architecture.md``), the layers users meet first
    ("Scenarios and their components (model)", ["model"]),
    ("Running and results (run, measure)", ["run", "measure"]),
    ("Files (io)", ["io"]),
    ("Sweeps, tuning and robustness studies (studies)", ["studies"]),
    ("The paper: scenarios, equations, errata, analysis (paper)", ["paper"]),
    ("Figures, animations and the report (outputs)", ["outputs"]),
    ("The command line and the explorer", ["cli", "warmup", "explore"]),
    ("Errors", ["errors"]),
    ("The compiled engine and its numerics (engine, numerics)", ["engine", "numerics"]),
]


def _modules() -> tuple[list[str], dict[str, str]]:
    """Public module names, and those that fail to import (name -> error; the test suite's
    meta-test reports those, the reference lists them instead of failing the build)."""
    import encircle

    names, broken = [], {}
    for m in pkgutil.walk_packages(encircle.__path__, "encircle.", onerror=lambda name: None):
        parts = m.name.split(".")
        if any(p.startswith("_") for p in parts[1:]):
            continue
        try:
            importlib.import_module(m.name)
        except Exception as e:  # noqa: BLE001 - reported on the page
            broken[m.name] = f"{type(e).__name__}: {e}"
            continue
        names.append(m.name)
    return sorted(names), broken


def write_api_index(folder: Path) -> Path:
    """Write ``folder/index.rst``: the top-level names, then every public module by group."""
    import encircle

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    import shutil

    shutil.rmtree(folder / "generated", ignore_errors=True)  # stubs of modules since removed
    lines = [
        ".. This page is written by docs/_ext/encircle_docs.py at each build; do not edit.",
        "",
        "API reference",
        "=============",
        "",
        "Everything below is imported from the package as it is built. The names most",
        "scripts need are available from ``encircle`` itself:",
        "",
        ".. autosummary::",
        "",
    ]
    for name in encircle.__all__:
        obj = getattr(encircle, name)
        if inspect.ismodule(obj) or not (inspect.isclass(obj) or callable(obj)):
            continue
        lines.append(f"   {obj.__module__}.{obj.__qualname__}")
    mods, broken = _modules()
    used: set[str] = set()
    for title, keys in _GROUPS + [("Other modules", None)]:
        if keys is None:
            chosen = [m for m in mods if m not in used]
        else:
            chosen = [m for m in mods if m.split(".")[1] in keys and m not in used]
        if not chosen:
            continue
        used.update(chosen)
        lines += ["", title, "-" * len(title), "", ".. autosummary::", "   :toctree: generated",
                  ""]
        lines += [f"   {m}" for m in chosen]
    if broken:
        lines += ["", "Not importable in this build", "----------------------------", ""]
        lines += [f"- ``{m}``: ``{err.splitlines()[0] if err else ''}``" for m, err in sorted(broken.items())]
    path = folder / "index.rst"
    text = "\n".join(lines) + "\n"
    if not path.exists() or path.read_text() != text:
        path.write_text(text)
    return path


def _number_equation_labels(app, doctree):
    """On API pages, follow each ``eqn:...`` label with the paper's equation number."""
    if not app.env.docname.startswith("api/"):
        return
    from encircle.paper.equations import EQUATIONS

    for lit in list(doctree.findall(nodes.literal)):
        eq = EQUATIONS.get(lit.astext())
        if eq is not None and isinstance(lit.parent, nodes.Element):
            lit.parent.insert(lit.parent.index(lit) + 1,
                              nodes.inline("", f" {eq.numbers}", classes=["encircle-eqnum"]))


# ---------------------------------------------------------------------------- module map
#: where the layer order is enforced; the map reads it from there, so the two cannot differ
_ARCH_TEST = Path(__file__).resolve().parents[2] / "tests" / "test_architecture.py"
_PKG = Path(__file__).resolve().parents[2] / "src" / "encircle"


def architecture_rules(test_file: Path = _ARCH_TEST) -> tuple[list[set[str]], set[tuple[str, str]]]:
    """``LAYERS`` (bottom to top) and ``EXCEPTIONS`` as ``tests/test_architecture.py`` states
    them, read without importing the test."""
    import ast

    found = {}
    for node in ast.parse(test_file.read_text()).body:
        target = node.target if isinstance(node, ast.AnnAssign) else (
            node.targets[0] if isinstance(node, ast.Assign) and len(node.targets) == 1 else None)
        if isinstance(target, ast.Name) and target.id in ("LAYERS", "EXCEPTIONS"):
            found[target.id] = ast.literal_eval(node.value)
    missing = {"LAYERS", "EXCEPTIONS"} - set(found)
    if missing:
        raise ValueError(f"{test_file}: no literal {', '.join(sorted(missing))}")
    return [set(x) for x in found["LAYERS"]], set(found["EXCEPTIONS"])


def _docstring(path: Path) -> str:
    import ast

    return inspect.cleandoc(ast.get_docstring(ast.parse(path.read_text())) or "")


def first_paragraph(doc: str) -> str:
    """A docstring's first paragraph, on one line."""
    return " ".join(doc.strip().split("\n\n", 1)[0].split()) if doc.strip() else ""


_SENTENCE_END = re.compile(r"(?<!\be\.g)(?<!\bi\.e)(?<!\bEq)(?<!\bEqs)(?<!\bcf)\.\s+(?=[A-Z(`*:])")


def summary(doc: str) -> str:
    """A docstring's summary: the first sentence of its first paragraph, on one line."""
    para = first_paragraph(doc)
    m = _SENTENCE_END.search(para)
    return _closed(para[:m.start() + 1] if m else para)


def _closed(text: str) -> str:
    """A paragraph that introduced a display (``...::``, ``...:``) ends with a full stop."""
    return text.rstrip(":") + "." if text.endswith(":") else text


def _layer_modules(pkg: Path, names: set[str]) -> list[tuple[str, Path, bool]]:
    """``(dotted name, file, is a package)`` of a layer's top-level members, packages first."""
    out = []
    for name in sorted(names, key=lambda x: (x != "", x)):
        if name == "":
            out.append(("encircle", pkg / "__init__.py", False))
        elif (pkg / name / "__init__.py").is_file():
            out.append((f"encircle.{name}", pkg / name / "__init__.py", True))
        elif (pkg / f"{name}.py").is_file():
            out.append((f"encircle.{name}", pkg / f"{name}.py", False))
    return out


def _members(folder: Path, dotted: str) -> list[tuple[str, Path, bool]]:
    """A package's modules and subpackages (``__init__`` excluded), by name."""
    out = []
    for p in sorted(folder.iterdir()):
        if p.is_dir() and (p / "__init__.py").is_file():
            out.append((f"{dotted}.{p.name}", p / "__init__.py", True))
        elif p.suffix == ".py" and p.name != "__init__.py":
            out.append((f"{dotted}.{p.stem}", p, False))
    return out


def _mod_ref(dotted: str) -> str:
    """An rst reference to a module's API page (private modules have none: a literal)."""
    if dotted == "encircle":  # the public API: the reference's index page lists it
        return ":doc:`encircle </api/index>`"
    if any(part.startswith("_") for part in dotted.split(".")[1:]):
        return f"``{dotted}``"
    return f":mod:`{dotted}`"


def unplaced_modules(pkg: Path, layers: list[set[str]]) -> list[str]:
    """The package's top-level modules and folders that no layer names."""
    placed = set().union(*layers)
    found = {p.stem if p.suffix == ".py" else p.name for p in pkg.iterdir()
             if (p.suffix == ".py" or (p / "__init__.py").is_file())}
    found = {"" if f == "__init__" else f for f in found}
    return sorted(found - placed)


class ModuleMapDirective(Directive):
    """``.. encircle-module-map::``: the layers bottom to top, each with its modules.

    Walks ``src/encircle`` (reading docstrings, importing nothing) in the layer order of
    ``tests/test_architecture.py``. A module or folder in no layer is a build warning (an
    error under ``-W``), as it is a test failure.
    """

    def run(self):
        reporter = self.state.document.reporter
        try:
            layers, exceptions = architecture_rules()
        except (OSError, SyntaxError, ValueError) as e:
            return [reporter.warning(f"encircle-module-map: cannot read the layers: {e}",
                                     line=self.lineno)]
        out = []
        stray = unplaced_modules(_PKG, layers)
        if stray:
            out.append(reporter.warning(
                "encircle-module-map: in no layer of tests/test_architecture.py: "
                + ", ".join(f"encircle.{s}" if s else "encircle" for s in stray),
                line=self.lineno))
        doc = self.state.document
        for i, names in enumerate(layers):
            members = _layer_modules(_PKG, names)
            if not members:
                continue
            title = ", ".join(d for d, _, _ in members)
            sec = _section(doc, f"{i}. {title}", f"layer-{i}")
            if len(members) == 1 and members[0][2]:  # a layer folder: its own description
                dotted, path, _ = members[0]
                sec.extend(self._in_module(dotted, _closed(first_paragraph(_docstring(path)))))
                sec += self._list(_members(path.parent, dotted))
            else:
                sec += self._list(members)
            ups = sorted(f"{_mod_ref(m)} (layer ``{layer}``)" for m, layer in exceptions
                         if m.split(".")[1:2] and m.split(".")[1] in names)
            if ups:
                sec.extend(self._in_module(None, "Allowed to import from above, inside "
                                                 "functions only: " + "; ".join(ups) + "."))
            out.append(sec)
        return out

    def _in_module(self, module: str | None, text: str) -> list[nodes.Node]:
        """rst ``text`` parsed as if inside ``module``: a docstring's references to its own
        names (``:class:`ControlLaw```, ``:mod:`.pairs```) resolve as on its API page."""
        env = getattr(self.state.document.settings, "env", None)
        ctx = env.ref_context if env is not None else {}
        old = ctx.get("py:module")
        if module is None:
            ctx.pop("py:module", None)
        else:
            ctx["py:module"] = module
        try:
            return _parse_rst(self, text)
        finally:
            if old is None:
                ctx.pop("py:module", None)
            else:
                ctx["py:module"] = old

    def _list(self, entries: list[tuple[str, Path, bool]]) -> nodes.bullet_list:
        """One item per module (its summary), a package's members nested under it."""
        items = nodes.bullet_list(bullet="-")
        for dotted, path, ispkg in entries:
            item = nodes.list_item()
            item.extend(self._in_module(dotted, f"{_mod_ref(dotted)}: {summary(_docstring(path))}"))
            if ispkg:
                item += self._list(_members(path.parent, dotted))
            items += item
        return items


def setup(app):
    app.add_directive("encircle-parameters", ParametersDirective)
    app.add_directive("encircle-errata", ErrataDirective)
    app.add_directive("encircle-equations", EquationsDirective)
    app.add_directive("encircle-metrics", MetricsDirective)
    app.add_directive("encircle-module-map", ModuleMapDirective)
    app.connect("autodoc-process-docstring", _repair_docstring)
    app.connect("doctree-read", _number_equation_labels)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}

