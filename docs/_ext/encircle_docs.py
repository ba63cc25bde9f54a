"""Sphinx extension of the encircle documentation: pages rendered from the package's data.

Directives
----------
``.. encircle-schema:: scenario``
    The scenario-file keys. From ``encircle.schema.parameter_table()`` when that exists
    (rows with ``key, type, unit, default, allowed, doc``), else from the ``encircle.config``
    module docstring, so the build works either way.
``.. encircle-schema:: sweep``
    The sweep-file layout, from the ``encircle.sweep`` module docstring.
``.. encircle-errata::``
    Every reading decision of ``encircle.errata.DECISIONS`` as a section with its options.
``.. encircle-equations::``
    The paper's equations: label, number, section (``encircle.equations.EQUATIONS``).
``.. encircle-metrics::``
    The metrics with their units (``encircle.metrics.METRICS``).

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

__all__ = ["setup", "write_api_index", "inline", "widen_simple_tables"]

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


class SchemaDirective(Directive):
    """``.. encircle-schema:: scenario|sweep``"""

    required_arguments = 1

    def run(self):
        kind = self.arguments[0]
        if kind == "scenario":
            try:
                schema = importlib.import_module("encircle.schema")
                table = schema.parameter_table
            except (ImportError, AttributeError):
                import encircle.config as config

                text = _docstring_sections(config.__doc__ or "",
                                           ["Scenario file", "Random initial states"])
                note = _para("The keys of a scenario file, as documented in "
                             "`encircle.config`:")
                return [note] + _parse_rst(self, text)
            cells = []
            for r in table():
                key = [nodes.paragraph("", "", nodes.literal(r["key"], r["key"]))]
                if r.get("class"):
                    key.append(nodes.paragraph("", r["class"], classes=["sd-text-muted"]))
                kind = ", ".join(x for x in (r.get("type") or "",
                                             (r.get("unit") or "").replace(" ", "\u00a0")) if x)
                default = r.get("default")
                kind_cell = [_para(kind)] + ([_para(f"default `{default}`")]
                                             if default not in (None, "") else [])
                cells.append([key, kind_cell, r.get("allowed", "") or "", r.get("doc", "") or ""])
            return [_table(["key", "type, unit, default", "allowed", "meaning"], cells,
                           [26, 16, 22, 36])]
        if kind == "sweep":
            import encircle.sweep as sweep

            text = _docstring_sections(sweep.__doc__ or "", ["Sweep file", "Runs and seeds",
                                                             "Store (``--out DIR``)"])
            return _parse_rst(self, text)
        raise self.error(f"encircle-schema: unknown kind {kind!r} (scenario or sweep)")


class ErrataDirective(Directive):
    """``.. encircle-errata::``: one section per decision."""

    def run(self):
        from encircle.errata import DECISIONS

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
        from encircle.equations import EQUATIONS

        rows = [[e.numbers, f"`{e.label}`", e.section, e.what] for e in EQUATIONS.values()]
        return [_table(["number", "label", "section", "what it states"], rows, [8, 20, 24, 48])]


class MetricsDirective(Directive):
    """``.. encircle-metrics::``: name, unit, meaning, when undefined."""

    def run(self):
        from encircle.metrics import METRICS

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
_GROUPS = [
    ("Scenarios and simulation", ["scenario", "simulation", "paper", "formation", "graph",
                                  "dynamics", "control", "laws", "targets", "observers",
                                  "sensing", "wind", "comm", "faults"]),
    ("Results", ["result", "metrics", "jsonio"]),
    ("Files, sweeps and the command line", ["config", "schema", "sweep", "tables", "tune",
                                            "robustness", "cli", "errors", "progress"]),
    ("The paper: equations, errata, analysis", ["equations", "errata", "analysis", "reference",
                                                "claims"]),
    ("Figures and reports", ["style", "plots", "animate", "report"]),
    ("Engine", ["engine", "fixed_step"]),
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
    from encircle.equations import EQUATIONS

    for lit in list(doctree.findall(nodes.literal)):
        eq = EQUATIONS.get(lit.astext())
        if eq is not None and isinstance(lit.parent, nodes.Element):
            lit.parent.insert(lit.parent.index(lit) + 1,
                              nodes.inline("", f" {eq.numbers}", classes=["encircle-eqnum"]))


def setup(app):
    app.add_directive("encircle-schema", SchemaDirective)
    app.add_directive("encircle-errata", ErrataDirective)
    app.add_directive("encircle-equations", EquationsDirective)
    app.add_directive("encircle-metrics", MetricsDirective)
    app.connect("autodoc-process-docstring", _repair_docstring)
    app.connect("doctree-read", _number_equation_labels)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}

