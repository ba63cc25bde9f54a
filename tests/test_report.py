"""``encircle reproduce``: every promised file, non-empty figures, a report that refers to
every figure, and a claims table equal to Result.metrics() of freshly simulated runs."""

import base64
import math
import re
import shutil
import subprocess
import tempfile

import numpy as np
import pandas as pd
import pytest
import xarray as xr
from PIL import Image

import encircle
from encircle.paper import claims as C
from encircle.paper.scenarios import PAPER_TAUS
from encircle.outputs.report import reproduce
from encircle.outputs.report.beyond import BeyondSettings

PAPER_FIGURES = [f"fig{k:02d}" for k in range(1, 13)]


@pytest.fixture(scope="module")
def out(tmp_path_factory):
    d = tmp_path_factory.mktemp("reproduce")
    report = reproduce(d, progress=False, beyond=BeyondSettings.quick())  # small, short
    assert report == d / "report.html"
    return d


@pytest.fixture(scope="module")
def html(out):
    return (out / "report.html").read_text(encoding="utf-8")


def _stems(out):
    return sorted(p.stem for p in (out / "figures").glob("*.png"))


def test_every_promised_file(out):
    for name in ("report.html", "claims.csv", "claims.md", "proof_checks.csv"):
        assert (out / name).stat().st_size > 500, name
    stems = _stems(out)
    for prefix in PAPER_FIGURES:                    # Figures 1-12 of the paper
        assert any(s.startswith(prefix + "_") for s in stems), prefix
    for extra in ("figL1_", "figP1_", "figC1_", "figU1_", "figU2_", "figB1_", "figB2_",
                  "figB3_", "figB4_", "figB5_", "figS1_", "figS2_"):
        assert any(s.startswith(extra) for s in stems), extra
    for s in stems:
        assert (out / "figures" / f"{s}.pdf").exists(), s
        assert (out / "data" / f"{s}.nc").exists(), s
    assert len(stems) == 24                         # 22 and the collision-avoidance S1, S2
    assert (out / "figures" / "figS3_encounter.gif").stat().st_size > 10_000


def test_no_figure_is_empty(out):
    for png in (out / "figures").glob("*.png"):
        im = np.asarray(Image.open(png).convert("L"), dtype=float)
        assert im.shape[0] > 400 and im.shape[1] > 600, png.name
        assert im.std() > 20, png.name                      # not blank
        ink = (im < 200).mean()
        assert 0.01 < ink < 0.5, (png.name, ink)
    for pdf in (out / "figures").glob("*.pdf"):
        b = pdf.read_bytes()
        assert b.startswith(b"%PDF") and len(b) > 10_000, pdf.name


def test_figure_data_are_readable_netcdf(out):
    for nc in (out / "data").glob("*.nc"):
        with xr.open_dataset(nc, engine="h5netcdf") as ds:
            assert len(ds.data_vars) >= 1, nc.name
            assert all(ds[v].size > 0 for v in ds.data_vars), nc.name
    with xr.open_dataset(out / "data" / "fig11_lambda2_A.nc", engine="h5netcdf") as ds:
        assert list(ds["tau"].values) == list(PAPER_TAUS)
        assert ds["lambda2"].dims == ("tau", "time")


def test_per_run_data_reload_as_results(out):
    r = encircle.Result.load(out / "data" / "fig07_run_A_tau-0.1.nc")
    assert r.params["tau"] == -0.1 and r.n == 4


def test_report_refers_to_and_embeds_every_figure(out, html):
    for s in _stems(out):
        assert f'id="{s}"' in html, s
        assert f"figures/{s}.pdf" in html and f"data/{s}.nc" in html, s
        b64 = base64.b64encode((out / "figures" / f"{s}.png").read_bytes()).decode()
        assert b64 in html, s                              # the exact PNG, embedded
    for k in range(1, 13):
        assert f"Figure {k}." in html


def test_report_is_self_contained(html):
    assert not re.search(r"""(src|href)=["']https?://""", html)
    assert "<script" not in html and "<link" not in html
    assert html.count("data:image/png;base64,") == 24
    assert html.count("data:image/gif;base64,") == 1           # the encounter's animation


def test_report_has_verdicts_settings_and_decisions(html):
    for k in range(1, 5):
        assert f"Claim {k}:" in html
    assert "rtol" in html and "adaptive" in html               # the integrator
    assert "numpy" in html and "matplotlib" in html            # versions
    assert "Reading decisions" in html and "Unicycle reading" in html
    assert html.count("ALTERNATIVE READING") >= 3
    assert "k1 = -0.3, k2 = 0.3" in html                     # the 1-D gains, both readings
    assert "k1 = 0.3, k2 = 0.9" in html


@pytest.fixture(scope="module")
def fresh_runs():
    return encircle.simulate_many(encircle.paper_scenarios(), t_end=150.0)


def test_claims_table_equals_result_metrics(out, fresh_runs):
    df = pd.read_csv(out / "claims.csv")
    runs = df[df["kind"] == "run"].reset_index(drop=True)
    assert list(runs["set"]) == ["A"] * 5 + ["B"] * 5
    assert np.allclose(runs["tau"], list(PAPER_TAUS) * 2)
    for k, r in enumerate(fresh_runs):
        m = r.metrics()
        for name, value in m.items():
            got = runs.loc[k, name]
            if math.isnan(value):
                assert math.isnan(got), (k, name)
            else:
                assert got == pytest.approx(value, rel=1e-12, abs=1e-300), (k, name)


def test_claims_verdicts_follow_the_rule(out, fresh_runs):
    df = pd.read_csv(out / "claims.csv")
    ver = df[df["kind"] == "verdict"].reset_index(drop=True)
    expected = C.evaluate(C.metrics_table(fresh_runs))
    assert len(ver) == 4
    for row, v in zip(ver.itertuples(), expected):
        assert row.verdict == v.text
        assert row.claim.startswith(f"{v.number}:")
    md = (out / "claims.md").read_text(encoding="utf-8")
    for v in expected:
        assert f"Claim {v.number} ({v.claim.short}): {v.text}" in md


def test_proof_checks(out):
    df = pd.read_csv(out / "proof_checks.csv")
    assert len(df) == 10
    # the paper's ||(L_n+B_n)^-1|| <= 1 (eqn:normMat) is false along every run
    assert (df["inv_norm_min"] > 1.0).all() and not df["paper_bound_holds"].any()
    lin = df[df["tau"] == 0.0]
    assert (lin["ratio_max"] < 1e-12).all()          # no residual for the linear law


def test_pool_draws_and_reports_errors(tmp_path):
    from encircle.run.progress import Progress
    from encircle.outputs.report import FigureSpec
    from encircle.outputs.report.drawing import draw_all, start_pool

    pool = start_pool(1)
    ok = FigureSpec("f2", "F", "t", "c", ("paper_figures.fig_formation", (4, 100.0), {}),
                    lambda: xr.Dataset({"x": ("i", [1.0])}))
    bad = FigureSpec("bad", "B", "t", "c", ("no_such_figure", (), {}),
                     lambda: xr.Dataset({"x": ("i", [1.0])}))
    try:
        with Progress(2, enabled=False) as prog:
            written = draw_all([ok], pool, tmp_path, tmp_path, ("png",), 50, prog)
            assert (tmp_path / "f2.png").stat().st_size > 0 and (tmp_path / "f2.nc").exists()
            assert written["f2"]["figures"] == [tmp_path / "f2.png"]
            with pytest.raises(RuntimeError, match="drawing bad failed.*no_such_figure"):
                draw_all([bad], pool, tmp_path, tmp_path, ("png",), 50, prog)
    finally:
        pool.shutdown()


def test_report_opens_with_the_errata_and_cites_the_paper(html):
    from encircle.paper.scenarios import CITATION

    body = html[html.index("<body>"):]
    assert body.index('id="errata"') < body.index('id="claims"') < body.index('id="figures"')
    assert "NOTES" not in html
    for author in CITATION["authors"]:
        assert author in html
    assert CITATION["title"] in html
    m = re.search(r"commit <code>([0-9a-f]{40}(\+dirty)?|unknown)</code>", html)
    assert m, "no code commit in the report"


def test_captions_carry_the_papers_equation_numbers_and_measured_numbers(out, html):
    assert "Eq. (3) eqn:adj" in html and "Eq. (35) eqn:normMat" in html
    assert not re.search(r"(?<!\) )eqn:[A-Za-z]+\)", html.replace("Eq. (", "Eq.("))
    r = encircle.Result.load(out / "data" / "fig07_run_A_tau-0.1.nc")
    from encircle.outputs.report.specs import num

    assert f"λ₂ starts at {num(r.lambda2[0])}" in html        # Figure 1, from the run
    md = (out / "claims.md").read_text(encoding="utf-8")
    assert "NOTES" not in md and "Eq. (35) eqn:normMat" in md


@pytest.mark.skipif(shutil.which("chromium") is None, reason="chromium is not installed")
def test_report_renders_in_headless_chromium(out, tmp_path):
    shot = tmp_path / "report.png"
    with tempfile.TemporaryDirectory() as profile:
        cmd = ["chromium", "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
               "--no-first-run", "--disable-background-networking",
               "--disable-component-update", "--disable-sync", f"--user-data-dir={profile}",
               f"--screenshot={shot}", "--window-size=1280,3000",
               (out / "report.html").resolve().as_uri()]
        subprocess.run(cmd, check=False, capture_output=True, timeout=120)
    assert shot.exists(), "chromium wrote no screenshot"
    im = np.asarray(Image.open(shot).convert("L"), dtype=float)
    assert im.shape[1] == 1280 and im.std() > 20
    assert (im < 128).mean() > 0.005                # text and figures were drawn


def test_beyond_section_is_in_the_report_with_its_runs_kept(out, html):
    assert 'id="beyond"' in html and 'href="#beyond"' in html
    assert "What this section costs" in html and "--no-beyond" in html
    for k in range(1, 5):
        assert f"Figure B{k}." in html
    kept = sorted(p.name for p in (out / "beyond").glob("*.nc"))
    assert "lattice-n64-seed0.nc" in kept and "rounds-n16-exact-seed0.nc" in kept
    assert not list((out / "beyond").glob("*.tmp"))        # every stored run is complete
    r = encircle.Result.load(out / "beyond" / "lattice-n64-seed0.nc")
    assert r.n == 64 and r.scenario is not None


def test_claims_over_random_starts(out, html):
    """The paired verdicts over the report's random starts: claims_random_starts.csv holds
    every run (each start at every tau) and the verdicts evaluate_paired gives on them."""
    frame = pd.read_csv(out / "claims_random_starts.csv")
    runs = frame[frame["kind"] == "run"].dropna(axis=1, how="all")
    assert len(runs) == 20 * len(PAPER_TAUS)
    assert runs["sample"].nunique() == 20
    assert all(sorted(g) == sorted(PAPER_TAUS) for _, g in runs.groupby("sample")["tau"])
    ref = C.evaluate_paired(runs, by=("set",), horizon=150.0, threshold=1.0)
    got = frame[frame["kind"] == "verdict"]
    want = [(f"{v.claim.number}: {v.claim.short}", m, v.verdict, v.p_holm)
            for v in ref for m, _ in v.comparisons]
    assert list(zip(got["claim"], got["metric"], got["verdict"], got["p_holm"])) == want
    assert 'id="starts"' in html and 'href="#starts"' in html
    section = html[html.index('id="starts"'):]
    for v in ref:
        assert v.verdict in section
    assert "effort_to_formation" in section
    assert "random starts" in (out / "claims.md").read_text(encoding="utf-8")
