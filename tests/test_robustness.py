"""The robustness study (encircle.studies.robustness, ``encircle robust``)."""

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import encircle
from encircle.cli import main as cli_main
from encircle.io.checking import ConfigError
from encircle.studies.robustness import load_study, run_study

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

STUDY = """
[study]
name = "tiny"
base = "{base}"
chunk_size = 10

[scenario]
t_end = 20.0
integrator = {{method = "adaptive", rtol = 1e-6, atol = 1e-6, t_sample = 0.1}}

[random]
count = 2
seed = 3
x = [-100.0, 100.0]
y = [0.0, 150.0]
v = [5.0, 10.0]

[axes]
"graph.R" = [300.0, 200.0]
"slower" = [{{}}, {{"uav.v_max" = 15.0, "graph.sigma" = 12.0}}]
"""


def _write(tmp_path, text, name="study.toml"):
    f = tmp_path / name
    f.write_text(text)
    return f


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("robust")
    f = _write(tmp, STUDY.format(base=(EXAMPLES / "paper-A.toml").as_posix()))
    study = load_study(f)
    return study, run_study(study, tmp / "out", workers=1, progress=False), tmp / "out"


def test_a_study_writes_its_tables_figures_and_page(tiny):
    study, tables, out = tiny
    runs, stats, verdicts = tables["runs"], tables["stats"], tables["verdicts"]
    assert len(runs) == 2 * 2 * 5 * 2 and len(stats) == 2 * 2 * 5 and len(verdicts) == 2 * 2 * 4
    assert set(stats["value"]) == {"300", "200", "ideal", "uav.v_max = 15, graph.sigma = 12"}
    assert set(verdicts["claim"]) == {1, 2, 3, 4}
    for name in ("runs.csv", "stats.csv", "verdicts.csv", "graph.R.png", "index.html",
                 "graph.R/0/summary.csv", "graph.R/1/summary.csv", "slower/1/summary.csv"):
        assert (out / name).stat().st_size > 0
    page = (out / "index.html").read_text()
    assert "claim 4" in page and "graph.R" in page and "graph.R.png" in page
    back = pd.read_csv(out / "verdicts.csv", dtype={"value": str})
    assert back["holds"].tolist() == verdicts["holds"].tolist()
    assert back["value"].tolist() == verdicts["value"].tolist()


def test_stats_are_the_means_over_starts_of_independent_runs(tiny):
    """Oracle: the same starts simulated one by one with encircle.simulate."""
    study, tables, _ = tiny
    label, sw = study.axes["graph.R"][1]
    assert label == "200"
    params = sw.parameters()
    pick = params[np.isclose(params["controller.tau"], -0.1)]
    effort, conv = [], []
    for run in pick["run"]:
        spec = sw.run_spec(int(run))
        m = encircle.simulate(spec.scenario, **spec.simulate_kwargs()).metrics()
        effort.append(m["effort"])
        conv.append(m["convergence_time"])
    st = tables["stats"]
    row = st[(st["value"] == "200") & np.isclose(st["tau"], -0.1)].iloc[0]
    assert row["effort_mean"] == pytest.approx(np.mean(effort), rel=1e-9)
    assert row["converged"] == pytest.approx(np.mean(np.isfinite(conv)))
    want = np.mean([math.inf if math.isnan(c) else c for c in conv])
    assert row["convergence_time_mean"] == pytest.approx(want, rel=1e-9)


def test_claim_4_verdict_follows_the_rule_on_the_means(tiny):
    study, tables, _ = tiny
    st, v = tables["stats"], tables["verdicts"]
    for value in ("300", "200"):
        s = st[st["value"] == value].set_index("tau")["convergence_time_mean"]
        neg, pos = s.loc[[-0.2, -0.1]].mean(), s.loc[[0.1, 0.2]].mean()
        holds = bool(neg > pos * (1 + study.margin)) if np.isfinite(pos) else False
        got = v[(v["value"] == value) & (v["claim"] == 4)]["holds"].item()
        assert got == holds
        row = v[(v["value"] == value) & (v["claim"] == 4)]
        assert row["undecided"].item() == bool(np.isinf(neg) and np.isinf(pos))


def test_verdicts_compare_the_studys_own_taus(tmp_path):
    # a study of tau = -0.11 and 0.11 decides the claims on those two (the rule's default
    # taus, -0.2 ... 0.2, are not in it); one without a negative tau decides nothing
    text = STUDY.format(base=(EXAMPLES / "paper-A.toml").as_posix())
    text = text.split('"slower"')[0]  # one axis: graph.R
    out = {}
    for name, taus in (("both", "[-0.11, 0.11]"), ("positive", "[0.11, 0.2]")):
        f = _write(tmp_path, text.replace("chunk_size = 10", f"chunk_size = 10\ntaus = {taus}"),
                   f"{name}.toml")
        out[name] = run_study(load_study(f), tmp_path / name, workers=1,
                              progress=False)["verdicts"]
    both, positive = out["both"], out["positive"]
    assert not both["undecided"].any() and both["holds"].any()
    assert positive["undecided"].all() and not positive["holds"].any()


def test_a_rerun_resumes_from_the_stores(tiny, tmp_path):
    study, tables, out = tiny
    again = run_study(study, out, workers=1, progress=False)
    pd.testing.assert_frame_equal(again["stats"], tables["stats"])


@pytest.mark.parametrize("text, key", [
    ('[study]\nbase = "{base}"\nwhat = 1\n[axes]\n"graph.R" = [300.0, 200.0]\n', "study.what"),
    ('[study]\nbase = "{base}"\n[axes]\n"controller.tau" = [0.1, 0.2]\n', "axes.controller.tau"),
    ('[study]\nbase = "{base}"\n[axes]\n"graph.R" = [300.0]\n', 'axes."graph.R"'),
    ('[study]\nbase = "{base}"\n[axes]\n"graph.Q" = [1.0, 2.0]\n', 'axes."graph.Q"'),
    ('[study]\nbase = "{base}"\n[axes]\n"with observer" = [{{}}, 1.0]\n', 'axes."with observer"[1]'),
    ('[study]\nbase = "{base}"\n[axes]\n"with observer" = [{{}}, {{"graph.Q" = 1.0}}]\n',
     'axes."with observer"[1]'),
    ('[study]\nbase = "{base}"\ntaus = [-0.7, 0.1]\n[axes]\n"graph.R" = [300.0, 200.0]\n', "study.taus"),
    ('[study]\nbase = "{base}"\n', "axes"),
    ('[study]\nbase = "{base}"\nname = 3\n[axes]\n"graph.R" = [300.0, 200.0]\n', "study.name"),
    ('[study]\nbase = "{base}"\n[axes]\n"gains" = [{{}}, {{"controller.tau" = 0.3}}]\n',
     'axes."gains"[1]'),
])
def test_bad_study_files_name_the_key(tmp_path, text, key):
    f = _write(tmp_path, text.format(base=(EXAMPLES / "paper-A.toml").as_posix()))
    with pytest.raises(ConfigError) as e:
        load_study(f)
    assert key in str(e.value) and "\n" not in str(e.value)
    p = subprocess.run([sys.executable, "-m", "encircle", "robust", str(f), "-o",
                        str(tmp_path / "o")], capture_output=True, text=True)
    assert p.returncode == 2 and p.stderr.count("\n") == 1 and "Traceback" not in p.stderr
    assert key in p.stderr


# ---------------------------------------------------------------------------- Dask
SMALL = """
[study]
name = "small"
base = "{base}"
taus = [-0.1, 0.1]
chunk_size = 1

[scenario]
t_end = 4.0
integrator = {{rtol = 1e-6, atol = 1e-6, t_sample = 0.1}}

[random]
count = 2
seed = 3
x = [-100.0, 100.0]
y = [0.0, 150.0]
v = [5.0, 10.0]

[axes]
"graph.R" = [300.0, 200.0]
"""


@pytest.fixture(scope="module")
def cluster():
    distributed = pytest.importorskip("dask.distributed")
    # threads of this process (an in-process transport: nothing listens on a port)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cl, \
            distributed.Client(cl) as client:
        yield cl, client


def _tables(out):
    return {name: (Path(out) / name).read_text() for name in ("runs.csv", "stats.csv", "verdicts.csv")}


def test_a_study_on_dask_equals_a_local_one_and_resumes(cluster, tmp_path, capsys):
    """``--scheduler``: the same stores and tables as a local study, bit for bit, and a
    study interrupted on the cluster resumes from its stores there."""
    cl, client = cluster
    f = _write(tmp_path, SMALL.format(base=(EXAMPLES / "paper-A.toml").as_posix()))
    study = load_study(f)
    local = tmp_path / "local"
    run_study(study, local, workers=1, progress=False)
    out = tmp_path / "dask"
    code = cli_main(["robust", str(f), "--out", str(out), "--scheduler",
                              cl.scheduler_address])
    assert code == 0, capsys.readouterr().err
    assert capsys.readouterr().out.startswith("small: 8 runs, ")
    assert _tables(out) == _tables(local)
    # interrupted: two chunks of a store and the tables gone; the rerun computes just those
    chunks = sorted((out / "graph.R" / "1" / "chunks").glob("chunk-*.parquet"))
    for c in chunks[:2]:
        c.unlink()
    for name in ("runs.csv", "stats.csv", "verdicts.csv"):
        (out / name).unlink()
    run_study(study, out, client=client, progress=False)
    assert _tables(out) == _tables(local)
    assert len(list((out / "graph.R" / "1" / "chunks").glob("chunk-*.parquet"))) == len(chunks)


def test_an_unreachable_scheduler_is_one_line(tmp_path, capsys):
    f = _write(tmp_path, SMALL.format(base=(EXAMPLES / "paper-A.toml").as_posix()))
    code = cli_main(["robust", str(f), "--out", str(tmp_path / "o"), "--scheduler",
                              "tcp://127.0.0.1:9"])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("cannot connect to the Dask scheduler at tcp://127.0.0.1:9")
    assert len(err.splitlines()) == 1


def test_paired_verdicts_beside_the_means_and_their_figures(tiny):
    """verdicts.csv carries the paired verdict (encircle.paper.claims.evaluate_paired on
    runs.csv, Holm across the study); with 2 starts no claim can hold (the exact one-sided
    Wilcoxon p is at least 1/4)."""
    from encircle.paper.claims import evaluate_paired
    from encircle.studies.robustness import PAIRED_COLUMNS

    study, tables, out = tiny
    v = tables["verdicts"]
    assert set(PAIRED_COLUMNS) <= set(v.columns)
    assert not v["verdict"].str.startswith("holds").any() and (v["p"] >= 0.25).all()
    assert v["starts"].isin([1, 2]).all()  # 1: a start that formed on neither side is out
    ref = evaluate_paired(tables["runs"], negative=[-0.2, -0.1], positive=[0.1, 0.2],
                          margin=study.margin, by=("axis", "value"), horizon=20.0)
    got = {(r.axis, r.value, r.claim): r for r in v.itertuples()}
    for x in ref:
        row = got[x.group + (x.claim.number,)]
        m, c = x.binding
        assert row.metric == m and row.p_holm == x.p_holm
        np.testing.assert_array_equal([row.ci_low, row.ci_high], [c.ci_low, c.ci_high])
        assert row.formation == x.formation
    for name in ("graph.R-starts.png", "graph.R-claims.png", "slower-claims.png"):
        assert (out / name).stat().st_size > 0
    page = (out / "index.html").read_text()
    assert "graph.R-claims.png" in page and "p = " in page and "Holm" in page
    back = pd.read_csv(out / "verdicts.csv", dtype={"value": str})
    assert back["verdict"].tolist() == v["verdict"].tolist()
