"""What a reader sees, and files that do not lie (issue 29).

Titles and labels name the law that ran with its own parameters (any law, a user's
included); a changed scenario's name says what changed; the repr and the notebook card show
the conditions that were not ideal, from the parameters, so a loaded result shows them too;
a connectivity that is zero up to rounding is 0; legends sit outside the curves; a swarm is
drawn as a swarm by the standard plots; no figure leaks a warning; the animation draws the
desired slots; a saved result carries checksums, refused when altered, and a damaged or
stripped file says so on one line; the errata name the always-heard target's option.
"""

import dataclasses
import subprocess
import sys
import tomllib
import warnings
from pathlib import Path

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg

import encircle
from encircle.cli import main
from encircle.errors import FileFormatError
from encircle.measure.metrics import METRICS, clamp_connectivity, format_value, metrics_record
from encircle.outputs.animate import _Scene, animation, slot_offsets
from encircle.outputs.figure import run_name, run_title
from encircle.outputs.run_figures import RUN_PLOTS, SWARM_RUN_PLOTS, fig_lambda2, fig_run, plot_run
from encircle.outputs.style import SWARM_UAVS
from encircle.run.describe import conditions, law_text
from encircle.run.result import CHECKSUM_ATTR, Result

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def paper_runs():
    return {s: encircle.simulate(encircle.paper_scenario(s, tau=-0.1), t_end=40.0) for s in "AB"}


@pytest.fixture(scope="module")
def bounded():
    sc = encircle.paper_scenario("A", -0.1).replace(controller=encircle.BoundedConsensus())
    return encircle.simulate(sc, t_end=30.0)


@pytest.fixture(scope="module")
def lossy():
    sc = encircle.paper_scenario("A", -0.1, observer="fractional").replace(
        **{"comm.period": 0.1, "comm.loss": 0.2, "speed_source": "observer",
           "wind.velocity": (2.0, 0.0)})
    return encircle.simulate(sc, t_end=8.0)


def _title(fig):
    return fig._suptitle.get_text()


# ---------------------------------------------------------------------------- 1: the law
def test_the_title_names_the_law_that_ran(paper_runs, bounded):
    t = _title(fig_run(bounded))
    assert "nan" not in t and "α" not in t
    assert "bounded law" in t and "sₚ = 20 m" in t and "sᵥ = 5 m/s" in t and "k₁ = 1" in t
    t = _title(fig_run(paper_runs["A"]))
    assert t.startswith("set A, τ = −0.1: fractional law (τ = −0.1")
    assert "α₁ = 0.8" in t and "α₂ = 0.8889" in t
    # the same from a result's parameters alone (a loaded result's)
    assert law_text(bounded.params) == ("bounded law (k₁ = 1 s⁻², k₂ = 1.6 s⁻¹, "
                                        "sₚ = 20 m, sᵥ = 5 m/s)")


def test_a_users_law_without_tau_is_named_by_its_own_parameters(bounded):
    # a law this process cannot import: known by its record, its numbers no section declares
    p = {k: v for k, v in bounded.params.items() if k not in ("k1", "k2", "s_p", "s_v")}
    p.update(law="mylaws:Saturated", gain=2.5, u_max=40.0)
    mine = dataclasses.replace(bounded, params=p)
    assert law_text(p) == "mylaws:Saturated law (gain = 2.5, uₘₐₓ = 40)"
    title = _title(fig_run(mine))
    assert "mylaws:Saturated law (gain = 2.5, uₘₐₓ = 40)" in title and "nan" not in title
    ax = fig_lambda2([mine, bounded]).axes[0]
    labels = [line.get_label() for line in ax.lines]
    assert labels[:2] == [law_text(p), law_text(bounded.params)]
    assert "τ = 0" not in labels


def test_a_replaced_scenario_says_what_changed():
    sc = encircle.paper_scenario("A", -0.1)
    assert sc.replace(R=250.0).name == "A tau=-0.1 [R=250]"
    assert sc.replace(R=300.0).name == sc.name           # the value it had: no change
    assert sc.replace(controller=encircle.BoundedConsensus()).name == \
        "A tau=-0.1 [controller=bounded]"
    assert sc.replace(R=250.0).replace(R=200.0, k2=2.0).name == "A tau=-0.1 [R=200, k2=2]"
    assert sc.replace(**{"wind.velocity": (3.0, 0.0)}).name == "A tau=-0.1 [wind.velocity=(3, 0)]"
    assert sc.replace(initial=sc.initial + 1.0).name == "A tau=-0.1 [initial]"
    assert sc.replace(R=250.0, name="mine").name == "mine"
    # name= names the scenario, not its observer (whose parameters include a name)
    obs = encircle.paper_scenario("A", -0.1, observer="fractional")
    got = obs.replace(name="x")
    assert got.name == "x" and got.observer.name == obs.observer.name


def test_run_name_keeps_the_change_and_never_the_wrong_tau(bounded):
    res = encircle.simulate(encircle.paper_scenario("A", -0.1, R=250.0), t_end=1.0)
    assert run_name(res) == "set A, τ = −0.1 [R=250]"
    assert run_name(bounded) == "A tau=-0.1 [controller=bounded]"   # no tau: the name itself
    moved = dataclasses.replace(res, params={**res.params, "name": "A tau=-0.1", "tau": 0.2})
    assert run_name(moved) == "A tau=-0.1"


# ---------------------------------------------------------------------------- 2: conditions
def test_repr_card_and_title_show_the_conditions_also_when_loaded(lossy, tmp_path, paper_runs):
    path = tmp_path / "lossy.nc"
    lossy.save(path)
    back = Result.load(path)
    for res in (lossy, back):
        said = dict(conditions(res.params))
        assert set(said) == {"observer in the loop", "messages", "wind"}
        assert said["messages"] == "every 0.1 s, 20 % lost"
        text = repr(res)
        assert "conditions: observer in the loop" in text and "20 % lost" in text
        assert len(text) < 500
        card = res._repr_html_()
        assert "conditions (not ideal)" in card and "every 0.1 s, 20 % lost" in card
        assert "the law uses the observer&#x27;s speed estimates" in card
        assert "conditions: observer in the loop" in run_title(res)
    ideal = paper_runs["A"]
    assert conditions(ideal.params) == [] and "conditions" not in repr(ideal)
    assert "conditions" not in ideal._repr_html_()


# ---------------------------------------------------------------------------- 3: rounding
def test_a_connectivity_zero_up_to_rounding_is_zero(tmp_path):
    # the target out of every UAV's range: lambda_2 = 0, computed as about -1e-17
    res = encircle.simulate(encircle.paper_scenario("A", -0.1, R=60.0), t_end=10.0)
    assert np.abs(res.lambda2).min() < 1e-12
    m = res.metrics()
    assert m["lambda2_min"] == 0.0 and np.signbit(m["lambda2_min"]) is np.False_
    assert repr(res).endswith("lambda2_min=0)") and "e-1" not in repr(res)
    assert "1e-12 (n + 1)" in METRICS["lambda2_min"].description
    assert metrics_record(m)["lambda2_min"]["value"] == 0.0
    # the batch path agrees
    from encircle.run.batch_metrics import simulate_metrics

    got, _ = simulate_metrics([encircle.paper_scenario("A", -0.1, R=60.0)], t_end=10.0)
    assert float(got["lambda2_min"][0]) == 0.0
    # the rule itself
    assert clamp_connectivity(-4e-17, 5) == 0.0 and clamp_connectivity(1e-3, 5) == 1e-3
    assert clamp_connectivity(-1e-6, 5) == -1e-6            # not rounding: kept, seen
    np.testing.assert_array_equal(clamp_connectivity(np.array([-4e-17, 0.5]), 5), [0.0, 0.5])
    assert format_value(-4e-17) == "0" and format_value(1.894e-07) == "1.894e-07"
    assert format_value(float("nan")) == "nan" and format_value(None) == "None"


# ---------------------------------------------------------------------------- 4: legends
def _inside_an_axes(fig, legend):
    fig.canvas.draw()
    box = legend.get_window_extent()
    return [ax for ax in fig.axes if ax.get_window_extent().overlaps(box)]


@pytest.mark.parametrize("s", ["A", "B"])
def test_legends_of_the_run_figure_are_outside_the_axes(paper_runs, s):
    fig = fig_run(paper_runs[s])
    FigureCanvasAgg(fig)
    assert all(ax.get_legend() is None for ax in fig.axes)
    (legend,) = fig.legends
    labels = [t.get_text() for t in legend.get_texts()]
    assert labels[:5] == ["target", "uav1", "uav2", "uav3", "uav4"]
    assert _inside_an_axes(fig, legend) == []


def test_standard_plots_keep_legends_off_the_curves(paper_runs, tmp_path):
    from encircle.outputs import run_figures

    for kind in RUN_PLOTS:
        fig = run_figures._single(kind, paper_runs["B"])
        FigureCanvasAgg(fig)
        assert all(ax.get_legend() is None for ax in fig.axes), kind
        assert fig.legends and _inside_an_axes(fig, fig.legends[0]) == [], kind


# ---------------------------------------------------------------------------- 5: swarms
def test_encircle_run_draws_a_large_swarm_as_a_swarm(tmp_path, capsys):
    out = tmp_path / "lattice"
    assert main(["run", str(ROOT / "examples" / "lattice-1024.toml"), "--set", "t_end=2",
                 "--out", str(out), "-q"]) == 0
    assert sorted(p.name for p in out.glob("*.png")) == sorted(f"{k}.png" for k in SWARM_RUN_PLOTS)


def test_plot_run_switches_above_the_swarm_threshold(tmp_path):
    n = SWARM_UAVS + 6
    T = 11
    t = np.linspace(0.0, 4.0, T)
    off = encircle.Formation.lattice(n, 120.0).offsets
    tgt = np.stack([10 * t, np.zeros(T)], -1)
    P = tgt[:, None] + off + np.exp(-t)[:, None, None] * 20.0
    res = Result(t=t, positions=np.concatenate([P, tgt[:, None]], axis=1),
                 speeds=np.full((T, n + 1), 10.0), headings=np.zeros((T, n + 1)),
                 inputs=np.zeros((T, n, 2)), lambda2=np.full(T, 1e-3),
                 formation_error=np.linalg.norm(P - tgt[:, None] - off, axis=-1), offsets=off,
                 params={"R": 300.0, "sigma": 10.0, "name": "lattice", "law": "fractional",
                         "tau": -0.1, "k1": 1.0, "k2": 1.6})
    paths = plot_run(res, tmp_path / "swarm")
    assert [p.stem for p in paths] == list(SWARM_RUN_PLOTS)
    small = dataclasses.replace(res, positions=res.positions[:, -5:], speeds=res.speeds[:, -5:],
                                headings=res.headings[:, -5:], inputs=res.inputs[:, -4:],
                                formation_error=res.formation_error[:, -4:],
                                offsets=res.offsets[-4:])
    assert [p.stem for p in plot_run(small, tmp_path / "small")] == list(RUN_PLOTS)


# ---------------------------------------------------------------------------- 6: warnings
def test_a_tune_with_no_feasible_point_lays_out_without_warning(tmp_path):
    sys.path.insert(0, str(ROOT / "tests"))
    try:
        from test_tune import SMALL
    finally:
        sys.path.pop(0)
    from encircle.studies.tune import tune

    d = tomllib.loads(SMALL)
    d["tune"].update(trials=4, population=4)
    d["base"]["random"]["count"] = 1
    d["constraints"][0]["<="] = 0.001                   # nothing meets it
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        tune(d, tmp_path / "t", workers=1, progress=False)
    assert (tmp_path / "t" / "pareto.png").stat().st_size > 0


def test_an_animation_never_shown_is_dropped_quietly(paper_runs):
    import gc

    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        anim = animation(paper_runs["A"], frames=3, dpi=30)
        html = anim._repr_html_()
        del anim
        animation(paper_runs["A"], frames=3, dpi=30)   # made, never shown, dropped
        gc.collect()
    assert "<script" in html
    assert not [w for w in seen if "Animation" in str(w.message)]


# ---------------------------------------------------------------------------- the slots
def test_the_animation_draws_the_desired_slots_moving_with_the_target(paper_runs):
    res = paper_runs["A"]
    sc = _Scene(res, frames=5, dpi=30, trail=5.0)
    for f in range(len(sc.idx)):
        sc.draw(f)
        k = sc.idx[f]
        np.testing.assert_allclose(sc.slots.get_offsets(), res.positions[k, -1] + res.offsets)
        lo, hi = sc.ax.get_xlim()                       # the camera frames the slots too
        assert np.all((res.positions[k, -1, 0] + res.offsets[:, 0] > lo)
                      & (res.positions[k, -1, 0] + res.offsets[:, 0] < hi))
    assert sc.slots.get_facecolors().size == 0 or np.all(sc.slots.get_facecolors()[:, 3] == 0)
    # a dropped UAV's slot leaves with it; a loaded result's record gives the same
    p = {**res.params, "faults": [{"uav": 2, "t": 10.0, "kind": "drop"}], "reslot": "none"}
    steps = slot_offsets(dataclasses.replace(res, params=p))
    assert [s[0] for s in steps] == [0.0, 10.0]
    assert steps[0][2].all() and not steps[1][2][1] and steps[1][2].sum() == 3


# ---------------------------------------------------------------------------- 7: files
@pytest.fixture(scope="module")
def saved(paper_runs, tmp_path_factory):
    path = tmp_path_factory.mktemp("files") / "A.nc"
    paper_runs["A"].save(path)
    return path


def test_a_flipped_bit_is_refused_and_verify_false_reads_it(saved, tmp_path):
    import h5py

    with h5py.File(saved, "r") as f:
        d = f["position"]
        assert d.chunks is None and d.compression is None  # contiguous: bytes at an offset
        at = d.id.get_offset() + ((5 * d.shape[1] + 1) * d.shape[2]) * 8 + 3
    data = bytearray(saved.read_bytes())
    data[at] ^= 0x10
    bad = tmp_path / "flipped.nc"
    bad.write_bytes(bytes(data))
    with pytest.raises(FileFormatError) as e:
        Result.load(bad)
    msg = str(e.value)
    assert msg.startswith(f"{bad}: variable 'position' does not match its checksum")
    assert "verify=False" in msg and "\n" not in msg
    good = Result.load(saved)
    odd = Result.load(bad, verify=False)
    assert odd.positions[5, 1, 0] != good.positions[5, 1, 0]
    assert np.sum(odd.positions != good.positions) == 1


def test_every_numeric_variable_has_a_checksum_and_older_files_load_quietly(paper_runs, saved,
                                                                            tmp_path):
    import xarray as xr

    with xr.open_dataset(saved, engine="h5netcdf") as ds:
        numeric = [k for k, v in ds.variables.items() if v.dtype.kind in "fiub"]
        assert numeric and all(CHECKSUM_ATTR in ds[k].attrs for k in numeric)
        assert ds.attrs["encircle_checksums"] == "sha256"
    old = tmp_path / "old.nc"                      # as written before checksums
    paper_runs["A"].to_xarray().to_netcdf(old, engine="h5netcdf")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        back = Result.load(old)
    np.testing.assert_array_equal(back.positions, paper_runs["A"].positions)


def test_a_stripped_file_says_what_is_missing(saved, tmp_path):
    import xarray as xr

    with xr.open_dataset(saved, engine="h5netcdf") as ds:
        ds = ds.load()
    ds.attrs = {}
    for v in ds.variables.values():
        v.attrs = {}
    bare = tmp_path / "bare.nc"
    ds.to_netcdf(bare, engine="h5netcdf")
    with pytest.warns(UserWarning) as seen:
        res = Result.load(bare)
    (w,) = seen
    text = str(w.message)
    assert text.startswith(f"{bare}: has no attribute params, integrator, events")
    assert "scenario = None" in text and "no parameters" in text
    assert res.scenario is None and res.params == {}


def test_a_damaged_file_gives_one_clean_line(saved, tmp_path):
    # damaged early (its metadata): h5netcdf fails half-way through opening it, and its
    # finaliser used to print "Exception ignored ..." after the clean message
    data = bytearray(saved.read_bytes())
    data[100:164] = b"\xff" * 64
    bad = tmp_path / "damaged.nc"
    bad.write_bytes(bytes(data))
    half = tmp_path / "truncated.nc"
    half.write_bytes(saved.read_bytes()[: len(data) // 2])
    code = ("import sys\nfrom encircle.run.result import Result\n"
            "for p in sys.argv[1:]:\n"
            "    try:\n        Result.load(p)\n"
            "    except Exception as e:\n        print(type(e).__name__, e, file=sys.stderr)\n"
            "import gc; gc.collect()\n")
    out = subprocess.run([sys.executable, "-c", code, str(bad), str(half)],
                         capture_output=True, text=True, timeout=300)
    lines = out.stderr.splitlines()
    assert lines == [f"FileFormatError {bad}: not a result file written by encircle run (not "
                     f"NetCDF-4: {lines[0].rsplit(': ', 1)[-1]}",
                     f"FileFormatError {half}: not a result file written by encircle run (not "
                     f"NetCDF-4: OSError)"], out.stderr


# ---------------------------------------------------------------------------- 8: errata
def test_the_errata_name_the_always_heard_target():
    from encircle.paper import errata

    d = errata.decision("target-neighbour")
    assert "no switch" not in d.decision and 'target_link = "broadcast"' in d.decision
    (opt,) = [o for o in d.options if o.name == "broadcast"]
    g = eval(opt.api.strip("`"), {"Graph": encircle.Graph})
    assert g.target_link == "broadcast" and not opt.default
    assert opt.file == '`[graph] target_link = "broadcast"`'
