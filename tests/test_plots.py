"""Figures (the figure modules of encircle.outputs): palette, every figure kind, plot_run."""

import io

import numpy as np
import pytest
from matplotlib.colors import to_rgb
from matplotlib.figure import Figure

import encircle
from encircle.paper import claims as C
from encircle.outputs import (
    claims_figure,
    figure,
    paper_figures,
    proof_figures,
    run_figures,
    run_panels,
    style,
    time_axes,
)
from encircle.outputs import report as R
from encircle.paper.scenarios import PAPER_TAUS


def _png_stats(fig):
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=60)
    from PIL import Image

    im = np.asarray(Image.open(io.BytesIO(buf.getvalue())).convert("L"), dtype=float)
    return im.shape, float(im.std()), float((im < 200).mean())


def _check(fig, min_axes=1):
    assert isinstance(fig, Figure)
    axes = [ax for ax in fig.get_axes() if ax.get_visible()]
    assert len(axes) >= min_axes
    assert sum(len(ax.lines) + len(ax.collections) + len(ax.patches) for ax in axes) > 0
    shape, std, ink = _png_stats(fig)
    assert shape[0] > 150 and shape[1] > 150
    assert std > 10 and 0.005 < ink < 0.6      # neither blank nor a solid block


# ------------------------------------------------------------------ palette

def test_tau_colours_diverge_and_are_distinct():
    cols = [to_rgb(style.tau_color(t)) for t in PAPER_TAUS]
    assert len(set(cols)) == 5
    for t, (r, g, b) in zip(PAPER_TAUS, cols):
        if t < 0:
            assert b > r
        elif t > 0:
            assert r > b
        else:
            assert abs(r - b) < 0.05 and abs(r - g) < 0.05      # grey
    assert style.tau_color(-0.2) == style.PAPER_TAU_COLORS[-0.2]
    assert style.tau_color(0.3) not in style.PAPER_TAU_COLORS.values()   # interpolated


def test_uav_colours_distinct_and_not_the_target():
    cols = [style.uav_color(i) for i in range(4)]
    assert len(set(cols)) == 4 and style.TARGET_COLOR not in cols
    assert style.uav_color(len(style.UAV_COLORS)) == style.uav_color(0)


def test_tau_label_uses_a_true_minus():
    assert "\u2212" in style.tau_label(-0.1) and "-" not in style.tau_label(-0.1)
    assert style.tau_label(0.0).endswith("= 0")


# ------------------------------------------------------------------ figures

@pytest.fixture(scope="module")
def runs():
    return encircle.simulate_many(encircle.paper_scenarios(), t_end=30.0)


@pytest.fixture(scope="module")
def obs_runs():
    rs = encircle.simulate_many([encircle.paper_scenario("A", -0.1, observer=k)
                                 for k in ("fractional", "linear")], t_end=30.0)
    return dict(zip(("fractional", "linear"), rs))


def test_fig_run_and_lambda2(runs):
    lim = run_figures.run_input_limits(runs[:5])
    assert lim[0][0] < 0 < lim[0][1]
    _check(run_figures.fig_run(runs[0], input_limits=lim), min_axes=6)
    _check(run_figures.fig_lambda2(runs[:5], reference=0.056, t_max=20.0, title="set A"))


def test_fig_scenario_and_formation(runs):
    _check(paper_figures.fig_scenario(runs[1], times=(0.0, 25.0)), min_axes=2)
    _check(paper_figures.fig_formation(4, 100.0), min_axes=2)
    _check(paper_figures.fig_formation(3, 50.0, printed=False), min_axes=1)


def test_fig_observers(obs_runs):
    ex, _ = R.data_observer_example(t_end=10.0, dt=1e-2, every=1)
    _check(paper_figures.fig_observer_example(ex), min_axes=3)
    _check(paper_figures.fig_observer_run(obs_runs), min_axes=3)


def test_fig_1d_lemma_proof_claims(runs):
    ds = R.data_1d_convergence(taus=(-0.4, 0.2), t_end=4.0, dt=1e-2, t_end_example=4.0)
    _check(paper_figures.fig_1d_convergence(ds), min_axes=3)
    _check(proof_figures.fig_lemma1(R.data_lemma1(n_r=101)), min_axes=2)
    sets = [C.run_label(r) for r in runs]
    dsp, _ = R.data_proof_terms(runs, sets)
    _check(proof_figures.fig_proof_terms(dsp), min_axes=6)
    table = C.metrics_table(runs)
    _check(claims_figure.fig_claims(table, C.evaluate(table)), min_axes=6)


def test_figures_do_not_touch_pyplot(runs):
    import matplotlib.pyplot as plt

    before = plt.get_fignums()
    run_figures.fig_run(runs[0])
    assert plt.get_fignums() == before


def test_plot_run_writes_the_standard_plots(runs, obs_runs, tmp_path):
    paths = run_figures.plot_run(runs[0], tmp_path / "run")
    names = sorted(p.stem for p in paths)
    assert names == sorted(run_figures.RUN_PLOTS)
    for p in paths:
        assert p.exists() and p.stat().st_size > 5000 and p.suffix == ".png"
    paths = run_figures.plot_run(obs_runs["fractional"], tmp_path / "obs", formats=("png", "pdf"))
    assert {p.stem for p in paths} == set(run_figures.RUN_PLOTS) | {"speed_estimates"}
    assert sum(p.suffix == ".pdf" for p in paths) == len(run_figures.RUN_PLOTS) + 1


def test_plot_speed_estimates_needs_an_observer(runs):
    fig = Figure()
    with pytest.raises(ValueError, match="observer"):
        run_panels.plot_speed_estimates(fig.subplots(), runs[0])


def test_save_figure_formats(runs, tmp_path):
    fig = run_figures.fig_lambda2(runs[:2])
    paths = figure.save_figure(fig, tmp_path / "x" / "lam", formats=("png", "pdf", "svg"), dpi=50)
    assert [p.suffix for p in paths] == [".png", ".pdf", ".svg"]
    assert paths[1].read_bytes().startswith(b"%PDF")


# ------------------------------------------------------------------ time axes, legends

def test_split_time_axis_gives_the_transient_its_share(runs):
    fig = Figure()
    ax = fig.subplots()
    ax.plot([0, 30], [0, 1])
    time_axes.split_time_axis(ax, 0.0, 10.0, 30.0, share=0.6)
    to_axes = lambda t: ax.transAxes.inverted().transform(ax.transData.transform((t, 0)))[0]  # noqa: E731
    assert to_axes(0.0) == pytest.approx(0.0)
    assert to_axes(10.0) == pytest.approx(0.6)
    assert to_axes(20.0) == pytest.approx(0.8)            # linear in each piece
    assert to_axes(30.0) == pytest.approx(1.0)
    assert "compressed ×3" in ax.get_xlabel()
    assert time_axes.split_factor(0.0, 10.0, 30.0) == pytest.approx(3.0)


def test_transient_end_from_the_convergence_time(runs):
    from encircle.measure.metrics import convergence_time

    tc = max(convergence_time(r.t, r.formation_error) for r in runs)
    # these 30 s runs are mostly transient: no split
    assert 1.5 * tc > 0.5 * runs[0].t[-1] and time_axes.transient_end(runs) is None
    from types import SimpleNamespace

    t = np.linspace(0.0, 150.0, 1501)
    err = np.maximum(100.0 * (1 - t / 12.0), 0.0)[:, None] * np.ones((1, 3))  # < 1 m from 11.88 s
    fake = SimpleNamespace(t=t, formation_error=err)
    assert time_axes.transient_end(fake) == 20.0                 # 1.5 x 11.9 s, rounded up
    assert time_axes.transient_end(fake, factor=3.0) == 50.0
    assert time_axes.transient_end(SimpleNamespace(t=t, formation_error=err + 2.0)) is None  # never
    nice_ceil = time_axes._nice_ceil
    assert nice_ceil(18.3) == 20 and nice_ceil(21.9) == 25 and nice_ceil(0.7) == 1


def test_heading_axis_says_unwrapped(runs):
    fig = Figure()
    a, b = fig.subplots(2, 1)
    run_panels.plot_speed_heading(a, b, runs[0])
    assert "unwrapped" in b.get_ylabel() and "mod" not in b.get_ylabel()
    assert any("π" in t.get_text() for t in b.get_yticklabels())


@pytest.mark.parametrize("kind", ["inputs", "speed_heading", "errors"])
def test_legends_do_not_collide_with_the_notes(runs, kind):
    fig = run_figures._single(kind, runs[1])
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    renderer = canvas.get_renderer()
    legends = list(fig.legends) + [ax.get_legend() for ax in fig.axes if ax.get_legend()]
    assert legends
    notes = [t for ax in fig.axes for t in ax.texts if t.get_text().strip()]
    for leg in legends:
        box = leg.get_window_extent(renderer)
        for t in notes:
            assert not box.overlaps(t.get_window_extent(renderer)), (kind, t.get_text())
        for ax in fig.axes:                       # outside every axes
            assert not box.overlaps(ax.get_window_extent(renderer)), kind
