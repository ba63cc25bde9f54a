"""Result: shapes, the target as a named agent, NetCDF round trip, metrics by hand."""

import numpy as np
import pytest

import encircle
from encircle import Result, simulate
from encircle.measure.metrics import METRIC_DOCS, convergence_time


@pytest.fixture(scope="module")
def res():
    return simulate(encircle.paper_scenario("B", -0.1), t_end=60.0, observer="fractional")


def test_shapes_and_names(res):
    T = res.t.size
    assert res.positions.shape == (T, 5, 2) and res.speeds.shape == (T, 5) and res.headings.shape == (T, 5)
    assert res.inputs.shape == (T, 4, 2) and res.lambda2.shape == (T,) and res.formation_error.shape == (T, 4)
    assert res.speed_estimates.shape == (T, 4)
    assert res.agent_names[-1] == "target" and res.agent_names[0] == "uav1"
    np.testing.assert_allclose(res.t[:3], [0.0, 0.1, 0.2])
    p_t = encircle.model.targets.PaperManeuver().sample(res.t)[0]
    np.testing.assert_allclose(res.target_position, p_t)
    err = np.linalg.norm(res.positions[:, :4] - res.positions[:, 4:] - res.offsets, axis=-1)
    np.testing.assert_allclose(res.formation_error, err)


def test_records_integrator_and_version(res):
    info = res.integrator
    assert info["method"] == "adaptive" and info["rtol"] == 1e-9 and info["version"] == encircle.__version__
    assert info["pair"] == "tsit5"  # the adaptive method's default pair, recorded
    assert "adaptive (tsit5)" in res._repr_html_()
    assert info["steps"] > 0 and info["rhs_evaluations"] > info["steps"]


def test_netcdf_round_trip(res, tmp_path):
    path = tmp_path / "run.nc"
    res.save(path)
    back = Result.load(path)
    for name in ("t", "positions", "speeds", "headings", "inputs", "lambda2", "formation_error",
                 "speed_estimates", "offsets"):
        np.testing.assert_array_equal(getattr(back, name), getattr(res, name))
    assert back.integrator == res.integrator and back.params == res.params
    assert back.metrics() == res.metrics()
    ds = res.to_xarray()
    assert ds["position"].dims == ("time", "agent", "xy") and list(ds["agent"].values)[-1] == "target"


def test_dataframe(res):
    df = res.to_dataframe()
    assert len(df) == res.t.size * 5
    row = df[(df.agent == "uav2") & (df.time == res.t[7])].iloc[0]
    assert row.x == res.positions[7, 1, 0] and row.dv == res.inputs[7, 1, 0]


def test_metrics_by_hand(res):
    m = res.metrics()
    assert set(m) == set(METRIC_DOCS)
    assert m["peak_dv"] == np.abs(res.inputs[..., 0]).max()
    assert m["lambda2_min"] == res.lambda2.min()
    acc = res.accelerations
    assert m["effort"] == pytest.approx(np.trapezoid(np.linalg.norm(acc, axis=-1).sum(1), res.t))
    e = res.formation_error.max(axis=1)
    tc = m["convergence_time"]
    assert np.all(e[res.t >= tc] < 1.0) and e[res.t < tc][-1] >= 1.0


def test_accelerations_are_M_u():
    r = simulate(encircle.paper_scenario("A", 0.0), t_end=5.0, t_sample=0.01)
    # p'' by differencing the sampled velocity
    vel = r.speeds[:, :4, None] * np.stack([np.cos(r.headings[:, :4]), np.sin(r.headings[:, :4])], -1)
    fd = (vel[2:] - vel[:-2]) / 0.02
    np.testing.assert_allclose(fd[50:-50], r.accelerations[1:-1][50:-50], atol=0.2)


def test_convergence_time_rules():
    t = np.arange(6.0)
    assert convergence_time(t, np.array([5, 3, 0.5, 2, 0.1, 0.1])[:, None]) == 4.0
    assert convergence_time(t, np.array([0.5] * 6)[:, None]) == 0.0
    assert np.isnan(convergence_time(t, np.array([5, 3, 0.5, 2, 0.1, 1.5])[:, None]))


def test_lambda2_from_the_engine_equals_the_graph_module(res):
    """The engine computes lambda_2 at each sample; numpy's batched eigvalsh on the sampled
    positions is the independent path."""
    from encircle.model.graph import Graph

    want = Graph(300.0, 10.0).lambda2(res.positions)
    np.testing.assert_allclose(res.lambda2, want, rtol=1e-12, atol=1e-14)


def test_plot_returns_a_drawn_figure(res):
    fig = res.plot()
    assert len(fig.axes) >= 4
    assert any(len(ax.lines) >= 5 for ax in fig.axes)  # four UAVs and the target


# ------------------------------------------------------------------ CF NetCDF, display, units
def test_netcdf_follows_cf_one_unit_per_variable(res, tmp_path):
    import xarray as xr

    path = tmp_path / "cf.nc"
    res.save(path)
    with xr.open_dataset(path, engine="h5netcdf") as ds:
        assert ds.attrs["Conventions"] == "CF-1.10"
        for name in list(ds.variables):
            var = ds[name]
            assert var.attrs.get("long_name"), f"{name} has no long_name"
            if var.dtype.kind in "fiu":
                units = var.attrs.get("units")
                assert units is not None, f"{name} has no units"
                assert "," not in units and "^" not in units and "/" not in units, (name, units)
        assert ds["lambda2"].attrs["units"] == "1"
        assert ds["accel"].attrs["units"] == "m s-2" and ds["turn_rate"].attrs["units"] == "rad s-1"
        np.testing.assert_array_equal(ds["accel"].values, res.inputs[..., 0])
        np.testing.assert_array_equal(ds["turn_rate"].values, res.inputs[..., 1])
        assert "inputs" not in ds
        from encircle.measure.metrics import METRICS
        m = res.metrics()
        for k, meta in METRICS.items():
            v = ds[f"metric_{k}"]
            assert v.attrs["units"] == meta.unit and v.attrs["long_name"] == meta.description
            np.testing.assert_equal(float(v.values), m[k])


def test_load_reads_the_0_1_0_layout(res, tmp_path):
    ds = res.to_xarray(metrics=False)
    old = ds.drop_vars(["accel", "turn_rate"]).assign(
        inputs=(("time", "uav", "input"), res.inputs, {"units": "m/s^2, rad/s"}))
    old = old.assign_coords(input=["dv", "dphi"])
    path = tmp_path / "old.nc"
    old.to_netcdf(path, engine="h5netcdf")
    back = Result.load(path)
    np.testing.assert_array_equal(back.inputs, res.inputs)
    np.testing.assert_array_equal(back.positions, res.positions)


def test_repr_is_short_and_names_the_key_figures(res):
    text = repr(res)
    assert len(text) < 500 and "\n" not in text
    assert "n=4" in text and "adaptive" in text and f"{res.t.size} samples" in text
    assert f"convergence_time={res.metrics()['convergence_time']:.4g}" in text


def test_html_repr_is_well_formed_with_table_and_plot(res):
    from html.parser import HTMLParser

    page = res._repr_html_()
    stack, seen = [], []
    void = {"polyline", "circle", "rect", "br"}

    class P(HTMLParser):
        def handle_starttag(self, tag, attrs):
            seen.append((tag, dict(attrs)))
            if tag not in void:
                stack.append(tag)

        def handle_startendtag(self, tag, attrs):
            seen.append((tag, dict(attrs)))

        def handle_endtag(self, tag):
            if tag in void:
                return
            assert stack and stack.pop() == tag, f"unbalanced </{tag}>"

    P().feed(page)
    assert not stack
    tags = [t for t, _ in seen]
    assert "table" in tags and "svg" in tags and tags.count("polyline") == res.n + 1
    assert "m/s^2" in page and "convergence_time" in page
    # the last point of each polyline is the agent's final position, mapped back
    lines = [a for t, a in seen if t == "polyline"]
    svg = dict(seen)["svg"]
    size = float(svg["width"])
    pos = res.positions
    stride = max(1, pos.shape[0] // 400)
    pts = pos[::stride]
    lo = pts.reshape(-1, 2).min(axis=0)
    span = float(max(pts.reshape(-1, 2).max(axis=0) - lo))
    scale = (size - 16.0) / span
    for a, line in enumerate(lines):
        u, v = map(float, line["points"].split()[-1].split(","))
        np.testing.assert_allclose([8.0 + (pts[-1, a, 0] - lo[0]) * scale,
                                    size - 8.0 - (pts[-1, a, 1] - lo[1]) * scale], [u, v], atol=0.06)


def test_metric_table_covers_every_metric_with_a_unit(res):
    from encircle.measure.metrics import METRICS, metrics_record

    assert list(res.metrics()) == list(METRICS)
    for k, m in METRICS.items():
        assert m.unit and m.description and k in METRIC_DOCS
    rec = metrics_record({"convergence_time": float("nan"), "final_error": 2.0})
    assert rec["convergence_time"]["value"] is None and rec["final_error"]["value"] == 2.0
    assert rec["final_error"]["unit"] == "m"


def test_a_result_is_the_run_record_the_measures_read(res):
    """Every attribute and method of the measures' protocol is a Result's, of the same kind
    (the protocol restates them, so this is where the two could drift apart)."""
    import dataclasses
    import inspect

    from encircle.measure.run_record import RunRecord

    names = set(RunRecord.__annotations__) | {
        k for k, v in vars(RunRecord).items()
        if not k.startswith("_") and (callable(v) or isinstance(v, property))}
    assert names >= {"t", "positions", "params", "n", "accelerations", "observer_stats"}
    for name in names:
        assert hasattr(res, name), name
        ours = inspect.getattr_static(Result, name, None)
        theirs = inspect.getattr_static(RunRecord, name, None)
        if isinstance(theirs, property):
            assert isinstance(ours, property), name
        elif callable(theirs):
            assert (list(inspect.signature(ours).parameters)
                    == list(inspect.signature(theirs).parameters)), name
    assert set(RunRecord.__annotations__) <= {f.name for f in dataclasses.fields(Result)}
