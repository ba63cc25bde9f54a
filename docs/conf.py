"""Sphinx configuration of the encircle documentation (``make docs``)."""

from __future__ import annotations

import os
import re
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))
sys.path.insert(0, str(HERE.parent / "src"))

import encircle  # noqa: E402
from encircle_docs import write_api_index  # noqa: E402

project = "encircle"
author = "encircle developers"
copyright = "2026, encircle developers"
version = release = encircle.__version__

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "sphinx-mathjax-offline",  # MathJax 3 copied into _static/mathjax: readable offline
    "sphinx.ext.viewcode",
    "numpydoc",
    "encircle_docs",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "Thumbs.db", ".DS_Store"]
templates_path = ["_templates"]

# equations: MathJax from the site's own files (sphinx-mathjax-offline copies them into
# _static/mathjax at the end of the build), never from a CDN, so the pages read offline
mathjax_path = "mathjax/tex-chtml.js"

# Markdown pages: $...$ and $$...$$ math, ::: fences, anchors for headings
myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist"]
myst_heading_anchors = 3

# API reference: one page per module, members from each module's __all__
write_api_index(HERE / "api")
autosummary_generate = True
autosummary_ignore_module_all = False
autodoc_default_options = {"members": True, "show-inheritance": True}
autodoc_typehints = "signature"
# numpy's ArrayLike is a long Union; with `from __future__ import annotations` (every module)
# the alias is kept by its name (numpy.typing.ArrayLike), so signatures read
# `positions: ArrayLike`
autodoc_type_aliases = {"ArrayLike": "ArrayLike"}
autodoc_member_order = "bysource"
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_validation_checks: set[str] = set()
numpydoc_xref_param_type = False

html_theme = "pydata_sphinx_theme"
html_title = f"encircle {release}"
html_theme_options = {
    "navigation_with_keys": False,
    "show_toc_level": 2,
    "footer_start": ["copyright"],
    "footer_end": ["sphinx-version"],
}
html_show_sourcelink = False
html_static_path = ["_static"]
html_css_files = ["encircle.css"]  # long code lines wrap instead of scrolling


def _sidebars() -> dict[str, list[str]]:
    """The left sidebar ("Section Navigation") lists the pages of the current section, so a
    page of the top level with no toctree of its own (getting-started, results, model, ...)
    would show it empty: those pages have none, and their text takes the width. Pages in a
    section (formats/, howto/, api/) keep it."""
    toctree = re.compile(r"^(```|:::)\{toctree\}|^\.\. toctree::", re.M)
    return {p.stem: [] for p in sorted(HERE.glob("*.md"))
            if p.stem == root_doc or not toctree.search(p.read_text(encoding="utf-8"))}


html_sidebars = _sidebars()

# the build must not depend on the network or on a display
os.environ.setdefault("MPLBACKEND", "Agg")
