"""``encircle explore`` in a real browser: headless Chromium (Debian's package) driven by
Playwright against ``encircle explore --port 0`` started as a subprocess.

Moves the tau slider and checks that the plots and the metrics change, scrubs the time
cursor and checks the live links against the graph model (``eqn:adj``, numpy), types a bad
value and checks the CLI's message appears beside the field, and exports the scenario file
and checks that it reproduces the metrics the page shows, to the last bit.

Skips, saying why, where Playwright or Chromium is not installed.
"""

import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("dash")
sync_api = pytest.importorskip("playwright.sync_api", reason="the python playwright package is not installed")

CHROMIUM = os.environ.get("ENCIRCLE_CHROMIUM") or shutil.which("chromium") or "/usr/bin/chromium"
if not Path(CHROMIUM).is_file():
    pytest.skip(f"no Chromium at {CHROMIUM} (apt-get install chromium, or set ENCIRCLE_CHROMIUM)",
                allow_module_level=True)

ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run"]
SRC = Path(__file__).resolve().parents[1] / "src"


@pytest.fixture(scope="module")
def browser():
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        yield b
        b.close()


def _serve(*args):
    """``encircle explore ARGS --port 0`` as a subprocess, and the address it serves on."""
    env = dict(os.environ, PYTHONPATH=str(SRC) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen([sys.executable, "-m", "encircle.cli", "explore", *args, "--port", "0"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    line = proc.stdout.readline()
    m = re.search(r"serving on (http://127\.0\.0\.1:\d+/)", line)
    if not m:
        proc.kill()
        raise AssertionError(f"encircle explore did not start: {line!r} "
                             f"{proc.stderr.read()[-2000:]}")
    return proc, m.group(1)


@pytest.fixture(scope="module")
def page(browser):
    proc, url = _serve()
    try:
        pg = _open(browser, url)
        yield pg
        pg.close()
    finally:
        proc.terminate()
        proc.wait(timeout=10)


def _open(browser, url):
    """A page on ``url`` once the first run is drawn; ``page.errors`` collects JS errors."""
    pg = browser.new_page(viewport={"width": 1500, "height": 1100}, accept_downloads=True)
    errors = []
    pg.on("pageerror", lambda e: errors.append(str(e)))
    pg.goto(url)
    pg.wait_for_selector("td[data-metric]", timeout=60_000)
    _wait_plot(pg, "fig-lambda2")
    pg.errors = errors
    return pg


def _wait_plot(pg, fig):
    pg.wait_for_function(f"() => {{ const g = document.querySelector('#{fig} .js-plotly-plot');"
                         " return g && g._fullData && g._fullData.length > 0; }", timeout=30_000)


def _trace(pg, fig, i=0, axis="y"):
    return np.array(pg.evaluate(
        f"() => Array.from(document.querySelector('#{fig} .js-plotly-plot')._fullData[{i}].{axis})"))


def _metrics(pg, run="A"):
    """The metrics table's exact values (read in one go: the table may be re-rendering)."""
    cells = pg.evaluate(f"() => Array.from(document.querySelectorAll(\"td[data-run='{run}']\"))"
                        ".map(c => [c.dataset.metric, c.dataset.value])")
    return {k: float(v) for k, v in cells}


def _wait_metrics_change(pg, before, timeout=30.0):
    t0 = time.time()
    while time.time() - t0 < timeout:
        now = _metrics(pg)
        if now and now != before and set(now) == set(before):
            return now
        pg.wait_for_timeout(100)
    raise AssertionError("the metrics did not change")


def _click_slider(pg, sel, frac):
    box = pg.locator(sel).bounding_box()
    pg.mouse.click(box["x"] + frac * box["width"], box["y"] + box["height"] / 2)


def _tau_field(pg):
    return pg.locator("#knob-tau input[type=number]")


VIEWS = ("fig-traj", "fig-inputs", "fig-speeds", "fig-errors", "fig-lambda2")


def test_slider_move_changes_plots_and_metrics(page):
    m0, lam0, x0 = _metrics(page), _trace(page, "fig-lambda2"), _trace(page, "fig-traj", 0, "x")
    views0 = {v: _trace(page, v) for v in VIEWS}
    assert float(_tau_field(page).input_value()) == -0.1
    _click_slider(page, "#knob-tau .dash-slider-root", 0.85)
    m1 = _wait_metrics_change(page, m0)
    tau = float(_tau_field(page).input_value())
    assert 0.3 < tau < 0.45  # the number field follows the slider
    page.wait_for_function("() => document.querySelector('#status').textContent.includes('steps')")
    def changed(v):
        y1 = _trace(page, v)
        return y1.shape != views0[v].shape or not np.allclose(y1, views0[v])

    t0 = time.time()  # the views redraw just after the table (a client-side step)
    while not all(changed(v) for v in VIEWS) and time.time() - t0 < 10:
        page.wait_for_timeout(100)
    assert all(changed(v) for v in VIEWS), [v for v in VIEWS if not changed(v)]
    lam1, x1 = _trace(page, "fig-lambda2"), _trace(page, "fig-traj", 0, "x")
    assert lam1.shape != lam0.shape or not np.allclose(lam1, lam0)
    assert not np.allclose(x1, x0)
    assert m1["peak_dv"] != m0["peak_dv"] and m1["effort"] != m0["effort"]
    assert not page.errors, page.errors


def test_time_cursor_draws_the_live_links_of_the_graph_model(page, tmp_path):
    from encircle.io.scenario_file import load_scenario
    from encircle.run.simulation import simulate_file
    from encircle.model.graph import weights

    before = page.inner_text("#cursor")
    _click_slider(page, "#time", 0.02)
    page.wait_for_function(f"() => document.querySelector('#cursor').textContent !== {before!r}")
    text = page.inner_text("#cursor")
    t, links = re.match(r"t = ([\d.]+) s · (\d+) links", text).groups()
    f = _export(page, "toml", tmp_path)
    res = simulate_file(load_scenario(f))
    k = int(np.argmin(np.abs(res.t - float(t))))
    A = weights(res.positions[k], res.params["R"], res.params["sigma"])
    assert int(links) == int(np.count_nonzero(np.triu(A, 1)))
    assert float(t) < 5.0  # near the start: the drawn links are not the final formation's
    vline = page.evaluate("() => document.querySelector('#fig-errors .js-plotly-plot').layout.shapes[0].x0")
    assert vline == pytest.approx(float(t), abs=0.06)


def _export(page, kind, tmp_path):
    with page.expect_download(timeout=30_000) as dl:
        page.click(f"#export-{kind}")
    path = tmp_path / dl.value.suggested_filename
    dl.value.save_as(path)
    return path


def test_exported_scenario_reproduces_the_shown_metrics(page, tmp_path):
    from encircle.io.scenario_file import load_scenario
    from encircle.run.simulation import simulate_file

    shown = _metrics(page)
    f = _export(page, "toml", tmp_path)
    assert f.name == "explore-A.toml"
    spec = load_scenario(f)
    assert spec.scenario.controller.tau == float(_tau_field(page).input_value())
    ran = simulate_file(spec).metrics()
    for k, v in shown.items():  # data-value is repr(float): exact
        assert v == ran[k] or (np.isnan(v) and np.isnan(ran[k])), k
    png = _export(page, "png", tmp_path)
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_bad_input_shows_the_cli_message_and_the_page_recovers(page):
    m0 = _metrics(page)
    field = _tau_field(page)
    field.fill("-0.7")
    field.press("Enter")
    msg = page.locator("#knob-tau .msg")
    msg.wait_for(state="visible", timeout=30_000)
    assert msg.inner_text() == "controller.tau = -0.7 is out of range: must be a finite number > -0.5 and <= 5"
    assert "not run" in page.inner_text("#status")
    assert _metrics(page) == m0  # the last good run stays on screen
    field.fill("0.05")
    field.press("Enter")
    _wait_metrics_change(page, m0)
    assert msg.inner_text() == ""
    out = Path(__file__).resolve().parents[1] / "out"
    if out.is_dir():  # for a human to look at (never committed: out/ is ignored)
        page.screenshot(path=str(out / "explore-browser.png"), full_page=True)
    assert not page.errors, page.errors


def test_compare_mode_overlays_b(page):
    m0 = _metrics(page)
    page.click("#compare input[type=checkbox]")
    page.wait_for_selector("td[data-run='B']", timeout=30_000)
    b = _metrics(page, "B")
    assert b and b != m0
    n_dashed = page.evaluate("() => document.querySelector('#fig-traj .js-plotly-plot')._fullData"
                             ".filter(t => t.line && t.line.dash === 'dash' && t.mode === 'lines').length")
    assert n_dashed >= 4
    assert "A:" in page.inner_text("#cursor") and "B:" in page.inner_text("#cursor")


def _boxes(pg):
    """Per view: the toolbar's box, and the boxes of its title, subtitle and legend."""
    return pg.evaluate("""() => Array.from(document.querySelectorAll('.js-plotly-plot')).map(g => {
        const box = e => { const r = e.getBoundingClientRect(); return [r.left, r.top, r.right, r.bottom]; };
        return {id: g.closest('[id^=fig-]').id, modebar: box(g.querySelector('.modebar')),
                text: Array.from(g.querySelectorAll('.gtitle, .gtitle-subtitle, .legend')).map(box),
                plot: [g._fullLayout._size.t, g._fullLayout._size.h, g._fullLayout.height],
                legendRight: g.querySelector('.legend') ? box(g.querySelector('.legend'))[0] : null,
                plotRight: box(g.querySelector('.nsewdrag'))[2]};
    })""")


def _overlap(a, b):
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def test_titles_clear_the_toolbar_and_compare_keeps_the_plot_its_size(page):
    """Issue 29: the titles ran into the plot toolbar; 16 legend entries squeezed the
    trajectories in compare mode (now one entry per UAV, in a column at the right)."""
    assert page.locator("#compare input[type=checkbox]").is_checked()  # left on by the test above
    for fig in VIEWS:
        page.hover(f"#{fig}")  # the toolbar shows on hover
        page.wait_for_timeout(150)
    boxes = _boxes(page)
    assert {b["id"] for b in boxes} == set(VIEWS)
    for b in boxes:
        assert b["modebar"][2] > b["modebar"][0]
        for t in b["text"]:
            assert not _overlap(t, b["modebar"]), (b["id"], t, b["modebar"])
    traj = next(b for b in boxes if b["id"] == "fig-traj")
    top, height, total = traj["plot"]
    assert height > 0.7 * total and top < 70  # nothing pushes the plot down
    assert traj["legendRight"] >= traj["plotRight"]  # the legend is a column beside it
    page.click("#compare input[type=checkbox]")  # back to one run
    page.wait_for_function("() => !document.querySelector(\"td[data-run='B']\")", timeout=30_000)
    single = next(b for b in _boxes(page) if b["id"] == "fig-traj")
    assert single["plot"] == traj["plot"]  # the same plot area with and without B


def test_a_real_condition_runs_and_a_bad_one_is_reported_beside_it(page):
    m0 = _metrics(page)
    field = page.locator("#knob-latency input[type=number]")
    field.fill("0.2")
    field.press("Enter")
    msg = page.locator("#knob-latency .msg")
    msg.wait_for(state="visible", timeout=30_000)
    assert msg.inner_text() == ("comm.latency = 0.2 is out of range: must be 0 when comm.period "
                                "= 0 (no broadcasts: set comm.period > 0)")
    period = page.locator("#knob-comm_period input[type=number]")
    period.fill("0.1")
    period.press("Enter")
    m1 = _wait_metrics_change(page, m0)
    assert msg.inner_text() == "" and m1["effort"] != m0["effort"]
    for f in (field, period):  # back to the ideal run
        f.fill("0")
        f.press("Enter")
    _wait_metrics_change(page, m1)
    assert not page.errors, page.errors


@pytest.fixture(scope="module")
def swarm_page(browser, tmp_path_factory):
    f = tmp_path_factory.mktemp("swarm") / "swarm-70.toml"
    f.write_text('name = "swarm-70"\nt_end = 5.0\n\n[initial]\nn = 70\nseed = 0\n'
                 'relative_to = "target"\nx = [-150.0, 150.0]\ny = [-150.0, 150.0]\n'
                 '\n[integrator]\nrtol = 1e-6\natol = 1e-6\n')
    proc, url = _serve(str(f))
    try:
        pg = _open(browser, url)
        pg.scenario_file = f
        yield pg
        pg.close()
    finally:
        proc.terminate()
        proc.wait(timeout=10)


def test_a_swarm_is_drawn_as_a_swarm(swarm_page):
    """Above 64 UAVs: dots coloured by formation error, the statistics in time, no legend
    entry per UAV, the links as one trace."""
    pg = swarm_page
    title = pg.evaluate("() => document.querySelector('#fig-traj .js-plotly-plot').layout.title.text")
    assert title == "Swarm of 70 UAVs at the cursor"
    legend = pg.evaluate("() => Array.from(document.querySelectorAll('.legend .traces')).length")
    assert legend <= 4 * 5  # a few entries a view, never one per UAV
    dots = pg.evaluate("""() => document.querySelector('#fig-traj .js-plotly-plot')._fullData
        .filter(t => t.mode === 'markers' && Array.isArray(t.marker.color) && t.marker.color.length === 70).length""")
    assert dots == 1
    t, links = re.match(r"t = ([\d.]+) s · 70 UAVs, (\d+) links( \(\d+ drawn\))?, λ₂ = ",
                        pg.inner_text("#cursor")).groups()[:2]
    # the links the cursor found on its grid of cells are the graph model's (eqn:adj, numpy)
    from encircle.io.scenario_file import load_scenario
    from encircle.run.simulation import simulate_file
    from encircle.model.graph import weights

    res = simulate_file(load_scenario(pg.scenario_file))
    k = int(np.argmin(np.abs(res.t - float(t))))
    A = weights(res.positions[k], res.params["R"], res.params["sigma"])
    assert abs(int(links) - int(np.count_nonzero(np.triu(A, 1)))) <= 1  # float32 at the edge
    for fig in VIEWS:
        pg.hover(f"#{fig}")
        pg.wait_for_timeout(150)
    for b in _boxes(pg):
        for t in b["text"]:
            assert not _overlap(t, b["modebar"]), (b["id"], t, b["modebar"])
    out = Path(__file__).resolve().parents[1] / "out"
    if out.is_dir():
        pg.screenshot(path=str(out / "explore-swarm.png"), full_page=True)
    assert not pg.errors, pg.errors


def _slots(pg):
    """The cursor's slot markers (open circles) of the trajectories: ``(n, 2)``."""
    xy = pg.evaluate("""() => { const t = document.querySelector('#fig-traj .js-plotly-plot')._fullData
        .find(d => d.mode === 'markers' && d.marker && d.marker.symbol === 'circle-open');
        return [Array.from(t.x), Array.from(t.y)]; }""")
    return np.array(xy, float).T


def test_a_standoff_orbit_turns_the_slots_and_the_target_frame_holds_them(page, tmp_path):
    """The orbit knob (formation.orbit_rate): in the world view the cursor draws the slots
    at p_t + Rot(rate t) P_i(0); in the target's frame the paths are turned with them and
    the slots stand at P_i(0) (numpy, on the exported file's run)."""
    from encircle.io.scenario_file import load_scenario
    from encircle.run.simulation import simulate_file

    m0 = _metrics(page)
    field = page.locator("#knob-orbit_rate input")
    field.fill("0.1")
    field.press("Enter")
    _wait_metrics_change(page, m0)
    f = _export(page, "toml", tmp_path)
    res = simulate_file(load_scenario(f))
    assert res.orbit_rate == 0.1
    t = float(re.match(r"t = ([\d.]+) s", page.inner_text("#cursor")).group(1))
    k = int(np.argmin(np.abs(res.t - t)))
    th = 0.1 * res.t[k]
    rot = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    want = res.positions[k, -1] + res.offsets @ rot.T
    np.testing.assert_allclose(_slots(page), want, atol=1e-6)
    page.click("#view input[value=target]")
    page.wait_for_function("() => document.querySelector('#fig-traj .js-plotly-plot')"
                           ".layout.title.text === \"In the target's frame\"", timeout=30_000)
    page.wait_for_timeout(300)
    np.testing.assert_allclose(_slots(page), res.offsets, atol=1e-9)
    rel = res.positions[:, 0] - res.positions[:, -1]  # uav1's path, turned by -rate t
    c, s = np.cos(-0.1 * res.t), np.sin(-0.1 * res.t)
    q = np.stack([c * rel[:, 0] - s * rel[:, 1], s * rel[:, 0] + c * rel[:, 1]], -1)
    x, y = _trace(page, "fig-traj", 0, "x"), _trace(page, "fig-traj", 0, "y")
    from encircle.explore.figures import uniform_indices

    idx = uniform_indices(len(res.t))
    np.testing.assert_allclose(np.stack([x, y], -1), q[idx], atol=1e-3)  # float32 on the wire
    out = Path(__file__).resolve().parents[1] / "out"
    if out.is_dir():
        page.screenshot(path=str(out / "explore-orbit.png"), full_page=True)
    page.click("#view input[value=world]")
    field.fill("0")
    field.press("Enter")
    assert not page.errors, page.errors
