"""The documentation builds with warnings as errors, its pages hold what they promise, and
the code on its pages runs. Skipped when Sphinx (the ``docs`` extra) is not installed."""

import re
import sys
from pathlib import Path

import pytest

pytest.importorskip("sphinx")
pytest.importorskip("myst_parser")
pytest.importorskip("numpydoc")
pytest.importorskip("pydata_sphinx_theme")

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
sys.path.insert(0, str(DOCS / "_ext"))

import encircle_docs  # noqa: E402


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    from sphinx.cmd.build import build_main

    out = tmp_path_factory.mktemp("docs")
    # the configuration of `make docs` without the highlighted-source pages (a third of the
    # build time; `make docs` in CI builds those too)
    import runpy

    conf = runpy.run_path(str(DOCS / "conf.py"))
    ext = ",".join(e for e in conf["extensions"] if e != "sphinx.ext.viewcode")
    code = build_main(["-W", "--keep-going", "-q", "-b", "html", "-D", f"extensions={ext}",
                       str(DOCS), str(out)])
    assert code == 0, "sphinx -W failed (see the warnings above)"
    return out


def _text(path):
    import html

    text = html.unescape(re.sub(r"<[^>]+>", " ", path.read_text(encoding="utf-8")))
    return re.sub(r"\s+", " ", text.replace("\u2019", "'").replace("\u201c", '"').replace("\u201d", '"'))


def test_pages_exist(site):
    for page in ("index", "getting-started", "results", "formats/index", "formats/scenario",
                 "formats/sweep", "formats/tune", "formats/robust", "model", "errata", "equations",
                 "citing", "changelog", "howto/index", "howto/control-law", "howto/target",
                 "howto/dask", "howto/tuning", "api/index", "api/generated/encircle.run.result"):
        assert (site / f"{page}.html").exists(), page


def test_errata_page_has_every_decision_and_option(site):
    from encircle.paper.errata import DECISIONS

    text = _text(site / "errata.html")
    for d in DECISIONS:
        assert f"{d.number}. {d.title}" in text
        for o in d.options:
            assert o.name in text
    assert "NOTES" not in text


def test_equation_numbers_are_shown_with_labels(site):
    text = _text(site / "equations.html")
    assert "(14)" in text and "eqn:controllerCJ" in text and "(5)-(7)" in text
    model = (site / "model.html").read_text(encoding="utf-8")
    for tag in ("\\tag{14}", "\\tag{5–7}", "\\tag{59}"):
        assert tag in model
    assert "eqn:controllerCJ" in model


def test_metrics_and_schema_are_rendered_from_the_package(site):
    from encircle.measure.metrics import METRICS

    text = _text(site / "results.html")
    for k, m in METRICS.items():
        assert k in text
    assert "neighbour_accel" in _text(site / "formats" / "scenario.html")
    assert "chunk_size" in _text(site / "formats" / "sweep.html")


#: modules whose text still cites a file outside the project; they are being rewritten by
#: their owners (strict xfail: fixing one makes its entry here fail, so it gets removed)
_STILL_CITING_OUTSIDE = ()
#: the notes file outside the project, as a source would cite it
_NOTES = re.compile(r"\bNOTES\b")


def _page_module(page):
    """The module a page documents (API page or highlighted source), else None."""
    parts = page.with_suffix("").parts
    if "generated" in parts:
        return parts[-1]
    if "_modules" in parts:
        return ".".join(parts[parts.index("_modules") + 1:])
    return None


def test_nothing_outside_the_project_is_referred_to(site):
    offenders = set()
    for page in site.rglob("*.html"):
        text = page.read_text(encoding="utf-8")
        if "NOTES.md" in text or "NOTES decision" in text or "/work/" in text:
            offenders.add(_page_module(page) or str(page.relative_to(site)))
    if offenders & set(_STILL_CITING_OUTSIDE):
        offenders.discard("api/index.html")  # it repeats each module docstring's first line
    import encircle  # the sources themselves (comments included), as the source pages show them

    pkg = Path(encircle.__file__).parent
    for f in pkg.rglob("*.py"):  # the word, not a name that contains it (_SECTION_NOTES)
        if _NOTES.search(f.read_text(encoding="utf-8")):
            offenders.add(".".join(("encircle",) + f.relative_to(pkg).with_suffix("").parts))
    assert offenders <= set(_STILL_CITING_OUTSIDE), sorted(offenders - set(_STILL_CITING_OUTSIDE))


@pytest.mark.parametrize("module", _STILL_CITING_OUTSIDE)
@pytest.mark.xfail(strict=True, reason="its owner has not yet replaced the outside citation")
def test_module_no_longer_cites_outside(module):
    import importlib
    import inspect

    src = inspect.getsource(importlib.import_module(module))
    assert not _NOTES.search(src)


# ---------------------------------------------------------------- the extension's pieces
def _render(rst):
    from docutils.core import publish_doctree
    from docutils.parsers.rst import directives

    directives.register_directive("encircle-parameters", encircle_docs.ParametersDirective)
    return publish_doctree(rst, settings_overrides={"report_level": 5})


def test_parameter_tables_come_from_the_registry():
    from encircle.model.registry import parameter_table

    text = _render(".. encircle-parameters:: graph\n").astext()
    graph = [r for r in parameter_table() if r["key"].startswith("graph.")]
    for r in graph:
        assert r["key"].split(".")[1] in text and r["allowed"] in text
    assert "controller.tau" not in text and "tau" not in text.split()
    tree = _render(".. encircle-parameters::\n")
    assert len(list(tree.findall(lambda n: n.tagname == "row"))) == 1 + len(parameter_table())


def test_widen_simple_tables_repairs_an_overflowing_first_column():
    lines = ["=====  ====", "a      one", "toolong two", "       more", "=====  ====", ""]
    assert encircle_docs.widen_simple_tables(lines)
    assert lines[0] == "=======  ====" and lines[2] == "toolong  two"
    assert lines[3] == "         more" and lines[1] == "a        one"
    ok = ["===  ===", "a    b", "===  ===", ""]
    assert not encircle_docs.widen_simple_tables(ok) and ok[1] == "a    b"


# ---------------------------------------------------------------- the pages' code runs
def _python_blocks(page):
    text = (DOCS / page).read_text(encoding="utf-8")
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


# getting-started.md and results.md run in full in tests/test_docs_output.py, their printed
# output compared with the page's
@pytest.mark.parametrize("page,skip", [("howto/target.md", ()),
                                       ("howto/control-law.md", ()),
                                       ("howto/frames.md", ())])
def test_code_on_the_page_runs(page, skip, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    monkeypatch.syspath_prepend(str(tmp_path))
    ns = {}
    for block in _python_blocks(page):
        module = re.match(r"# (\w+)\.py\n", block)
        if module:  # a module of the reader's own, which the next blocks import
            (tmp_path / f"{module.group(1)}.py").write_text(block)
            continue
        block = block.replace("t_end=150.0", "t_end=10.0").replace("t_end=120.0", "t_end=10.0")
        block = block.replace("t_end=100.0", "t_end=10.0")
        exec(compile(block, page, "exec"), ns)
    assert (tmp_path / "run.nc").exists() or not skip


def test_api_pages_give_the_paper_number_after_each_label(site):
    text = _text(site / "api" / "generated" / "encircle.model.graph.html")
    assert "eqn:adj (3)" in text


# ---------------------------------------------------------------- the site's layout
def test_no_page_shows_an_empty_section_navigation(site):
    """The left sidebar lists the current section's pages: every page that shows it lists
    some, and the top-level pages without a section of their own show none."""
    nav = re.compile(r'<nav class="bd-docs-nav bd-links".*?</nav>', re.S)
    empty = []
    for page in site.rglob("*.html"):
        if "_modules" in page.parts or page.name in ("search.html", "genindex.html"):
            continue
        for block in nav.findall(page.read_text(encoding="utf-8")):
            if 'class="reference internal"' not in block:
                empty.append(str(page.relative_to(site)))
    assert empty == [], empty
    for page in ("getting-started", "results", "model", "errata"):
        assert "Section Navigation" not in (site / f"{page}.html").read_text(encoding="utf-8")
    for page in ("howto/real-conditions", "formats/scenario", "api/generated/encircle.model.graph"):
        assert "Section Navigation" in (site / f"{page}.html").read_text(encoding="utf-8")


def test_signatures_name_array_like_not_its_union(site):
    pages = {p.name: p.read_text(encoding="utf-8") for p in (site / "api" / "generated").glob("*.html")}
    expanded = sorted(n for n, t in pages.items() if "_SupportsArray" in t or "_NestedSequence" in t)
    assert expanded == [], expanded
    sig = _text(site / "api" / "generated" / "encircle.model.graph.html")
    assert "weights ( positions : ArrayLike , R : float , sigma : float )" in sig


def test_the_sites_stylesheet_wraps_long_code_lines(site):
    css = (site / "_static" / "encircle.css").read_text(encoding="utf-8")
    assert "pre-wrap" in css
    assert "_static/encircle.css" in (site / "getting-started.html").read_text(encoding="utf-8")
