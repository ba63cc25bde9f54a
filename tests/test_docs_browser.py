"""The documentation's equations in a real browser, offline: the site is built with the
configuration of ``make docs``, and its model page (``docs/model.md``) is opened from disk
in headless Chromium (Debian's package) driven by Playwright, with every request that is not
a local file refused. MathJax must come from the site's own ``_static`` files, typeset
every equation, and leave no raw LaTeX in the text a reader sees. The pages' layout too: no
code block cut off behind a scroll bar (long lines wrap), and the left sidebar only where it
lists something.

Skips, saying why, only where Chromium is not installed (``.ci/run`` installs it).
"""

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"

CHROMIUM = os.environ.get("ENCIRCLE_CHROMIUM") or shutil.which("chromium") or "/usr/bin/chromium"
if not Path(CHROMIUM).is_file():
    pytest.skip(f"no Chromium at {CHROMIUM} (apt-get install chromium, or set ENCIRCLE_CHROMIUM)",
                allow_module_level=True)

from playwright import sync_api  # noqa: E402  (the test extra installs it)

# the launch options of the explorer's browser test (tests/test_explore_browser.py)
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run"]

#: what MathJax leaves behind where it did not typeset: the delimiters Sphinx writes
RAW_TEX = ("\\begin{equation", "\\(", "\\)", "\\[", "$$")


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    """The site as ``make docs`` builds it (its conf.py, every page), without the highlighted
    source pages, which the model page does not need (a third of the build time)."""
    out = tmp_path_factory.mktemp("docs-html")
    conf = (DOCS / "conf.py").read_text(encoding="utf-8")
    exts = re.search(r"extensions\s*=\s*\[(.*?)\]", conf, flags=re.S).group(1)
    exts = [e for e in re.findall(r"\"([^\"]+)\"", exts) if e != "sphinx.ext.viewcode"]
    proc = subprocess.run(
        [sys.executable, "-m", "sphinx", "-E", "-q", "-b", "html", "-D",
         "extensions=" + ",".join(exts), str(DOCS), str(out)],
        capture_output=True, text=True, cwd=ROOT, env=dict(os.environ, MPLBACKEND="Agg"))
    assert proc.returncode == 0, f"sphinx failed:\n{proc.stderr[-4000:]}"
    assert (out / "model.html").is_file()
    return out


def test_the_pages_load_nothing_from_the_network(site):
    """No script, stylesheet or font of any page comes from another host (no CDN)."""
    ref = re.compile(r"<(?:script|link|img)\b[^>]*?\b(?:src|href)=[\"']([^\"']+)[\"']", re.I)
    remote = {}
    for page in site.rglob("*.html"):
        for url in ref.findall(page.read_text(encoding="utf-8")):
            if re.match(r"(?:https?:)?//", url):
                remote.setdefault(str(page.relative_to(site)), []).append(url)
    assert remote == {}, remote
    model = (site / "model.html").read_text(encoding="utf-8")
    assert re.search(r"<script[^>]+src=\"_static/mathjax/tex-chtml\.js", model), \
        "the model page does not load the site's own MathJax"
    assert (site / "_static" / "mathjax" / "tex-chtml.js").is_file()
    assert list((site / "_static" / "mathjax" / "output" / "chtml" / "fonts").rglob("*.woff"))


@pytest.fixture(scope="module")
def browser():
    """One Chromium for the module (Playwright's sync API allows one driver at a time)."""
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        yield b
        b.close()


@pytest.fixture(scope="module")
def model_page(site, browser):
    pg = browser.new_page(viewport={"width": 1300, "height": 1000})
    refused, errors = [], []
    pg.on("pageerror", lambda e: errors.append(str(e)))

    def offline(route):
        if route.request.url.startswith("file:"):
            route.continue_()
        else:  # a reader without a network: nothing but the site's own files
            refused.append(route.request.url)
            route.abort()

    pg.route("**/*", offline)
    pg.goto((site / "model.html").as_uri())
    try:
        pg.wait_for_function("() => window.MathJax && MathJax.startup && MathJax.startup.promise",
                             timeout=30_000)
    except sync_api.TimeoutError:
        raise AssertionError(f"MathJax did not start from the site's own files within 30 s "
                             f"(refused network requests: {refused}; errors: {errors})") from None
    pg.evaluate("() => MathJax.startup.promise")  # resolves once the page is typeset
    pg.refused, pg.errors = refused, errors
    yield pg
    pg.close()


def test_mathjax_typesets_every_equation_offline(model_page):
    pg = model_page
    counts = pg.evaluate("""() => ({
        math: document.querySelectorAll('.math').length,
        display: document.querySelectorAll('div.math').length,
        untypeset: Array.from(document.querySelectorAll('.math'))
                        .filter(e => !e.querySelector('mjx-container')).length,
        containers: document.querySelectorAll('mjx-container').length,
        shown: document.querySelectorAll('mjx-container[display="true"]').length,
        errors: document.querySelectorAll('mjx-merror').length,
    })""")
    assert counts["display"] >= 10 and counts["math"] > counts["display"], counts
    assert counts["untypeset"] == 0, counts
    assert counts["containers"] >= counts["math"], counts
    assert counts["shown"] >= counts["display"], counts
    assert counts["errors"] == 0, counts  # LaTeX that MathJax could not parse
    assert pg.refused == [], f"the page asked the network for {pg.refused}"
    assert pg.errors == [], pg.errors


def test_no_raw_latex_is_left_in_the_visible_text(model_page):
    text = model_page.evaluate("() => document.querySelector('main').innerText")
    assert "Agents" in text and "The speed observer" in text  # the page's own text is there
    left = [t for t in RAW_TEX if t in text]
    assert left == [], f"raw LaTeX in the page's text: {left}"
    # the equations occupy room on the page (typeset, with the fonts the site ships)
    heights = model_page.evaluate(
        "() => Array.from(document.querySelectorAll('div.math mjx-container'))"
        ".map(e => e.getBoundingClientRect().height)")
    assert heights and min(heights) > 10, heights


def _open(browser, site, page, width):
    """A page of the site in a new tab, offline, ``width`` pixels wide."""
    pg = browser.new_page(viewport={"width": width, "height": 900})
    pg.route("**/*", lambda route: route.continue_() if route.request.url.startswith("file:")
             else route.abort())
    pg.goto((site / page).as_uri())
    return pg


#: what every code block of a page needs to be read whole: the widths its text overflows by
OVERFLOW = """() => Array.from(document.querySelectorAll('main pre'))
    .map(e => e.scrollWidth - e.clientWidth).filter(d => d > 1)"""


@pytest.mark.parametrize("width", [1300, 800])
def test_code_blocks_wrap_instead_of_scrolling(site, browser, width):
    for page in ("getting-started.html", "howto/real-conditions.html", "results.html"):
        pg = _open(browser, site, page, width)
        try:
            assert pg.evaluate("() => document.querySelectorAll('main pre').length") > 3
            assert pg.evaluate(OVERFLOW) == [], f"{page} at {width} px: code cut off"
        finally:
            pg.close()


def test_the_left_sidebar_is_shown_only_with_something_in_it(site, browser):
    shown = """() => { const s = document.querySelector('.bd-sidebar-primary');
        return s !== null && s.getBoundingClientRect().width > 0
               && getComputedStyle(s).display !== 'none'; }"""
    links = "() => document.querySelectorAll('.bd-sidebar-primary nav.bd-links a').length"
    for page, expected in (("getting-started.html", False), ("results.html", False),
                           ("howto/real-conditions.html", True), ("formats/scenario.html", True)):
        pg = _open(browser, site, page, 1300)
        try:
            assert pg.evaluate(shown) is expected, page
            if expected:
                assert pg.evaluate(links) >= 3, page
            else:  # the text takes the room instead
                assert pg.evaluate("() => document.querySelector('main').offsetWidth") > 800
        finally:
            pg.close()
