"""What ``encircle validate`` and ``encircle robust`` say about a file (issue 29): every error
of a file listed, each naming the key and showing the offending value; a study file that
lacks a section or a key is told so by that section's or key's name.

The oracle is the file itself: each case writes the smallest file with the defect and the
exact lines it must give.
"""

from pathlib import Path

import pytest

from encircle.cli import main
from encircle.model.limits import DENSE_MAX_N

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
BASE = (EXAMPLES / "paper-A.toml").as_posix()
B = "initial = [[18.2, 71.5, 8.0, 0.0], [-11.7, 97.7, 8.5, 0.8]]\n"
N = DENSE_MAX_N + 1
DENSE = (f"t_end = 10.0\n[initial]\nn = {N}\n")
FAULT = "[[faults]]\nuav = 1\nt = 1.0\n"


def run_cli(capsys, *argv):
    code = main(list(argv))
    cap = capsys.readouterr()
    return code, cap.out, cap.err


# ----------------------------------------------------------------------- every error listed
#: (what, file text, the lines after "FILE: ", in order)
SEVERAL = [
    ("several bad keys", B + "[graph]\nR = 0.0\nsigma = -1.0\n[controller]\ntau = -0.7\n",
     ["graph.R = 0.0 is out of range", "graph.sigma = -1.0 is out of range",
      "controller.tau = -0.7 is out of range"]),
    ("bad keys in several sections", B + "t_end = -1.0\n[uav]\nv_min = 0.0\n[noise]\nseed = -1\n",
     ["uav.v_min = 0.0 is out of range", "noise.seed = -1 is out of range",
      "t_end = -1.0 is out of range"]),
    ("every condition beyond its size limit", B + "t_end = 1000.0\n[comm]\nperiod = 1e-5\n"
     "[wind]\ngust_std = 1.0\ngust_period = 1e-5\n[controller]\nsample_period = 1e-5\n",
     ["comm.period = 1e-05 is out of range: must be at most 1e+07 broadcasts",
      "wind.gust_period = 1e-05 is out of range: must be at most 5e+06 gust samples",
      "controller.sample_period = 1e-05 is out of range: must be at most 1e+07 control samples"]),
]


@pytest.mark.parametrize("what,text,lines", SEVERAL, ids=[c[0] for c in SEVERAL])
def test_validate_lists_every_error_of_a_file(tmp_path, capsys, what, text, lines):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    code, out, err = run_cli(capsys, "validate", str(f))
    assert code == 2 and out == ""
    got = err.splitlines()
    assert len(got) == len(lines), got
    for line, want in zip(got, lines):
        assert line.startswith(f"{f}: {want}"), (line, want)
    # run names the first one and says how many more there are
    code, out, err = run_cli(capsys, "run", str(f), "--out", str(tmp_path / "o"))
    assert code == 2 and len(err.splitlines()) == 1
    assert err.startswith(f"{f}: {lines[0]}")
    assert err.endswith(f"(and {len(lines) - 1} more: encircle validate {f} lists them all)\n")


def test_real_conditions_beyond_the_dense_path_are_valid(tmp_path, capsys):
    # every real condition runs on the large-swarm path too (tests/test_swarm_conditions.py)
    f = tmp_path / "big.toml"
    f.write_text('observer = "linear"\n' + DENSE + '[controller]\nspeed_source = "observer"\n'
                 "[comm]\nperiod = 0.1\n" + FAULT + '[[faults]]\nuav = 2\nt = 3.0\n'
                 'kind = "silent"\n')
    code, out, err = run_cli(capsys, "validate", str(f))
    assert code == 0 and err == "", err


#: a bad [[faults]] entry: the message names the entry's key and shows its value
FAULTS = [
    ("a fault's UAV beyond n", B + "[[faults]]\nuav = 7\nt = 1.0\n", "faults[0].uav = 7 is out of range: must be <= n = 2"),
    ("a fault's time", B + "[[faults]]\nuav = 1\nt = -1.0\n",
     "faults[0].t = -1.0 is out of range: must be a finite number >= 0"),
    ("a fault's kind", B + '[[faults]]\nuav = 1\nt = 1.0\nkind = "explode"\n',
     "faults[0].kind = 'explode' is out of range: must be one of 'drop', 'silent', 'stuck'"),
    ("two faults of one UAV", B + FAULT + "[[faults]]\nuav = 1\nt = 2.0\n",
     "faults[1].uav = 1 is out of range: must be one fault per UAV"),
    ("faults not a list of tables", B + "faults = [1, 2]\n",
     "faults = [1, 2] has the wrong type: must be a list of tables [[faults]] with uav, t, kind"),
]


@pytest.mark.parametrize("what,text,line", FAULTS, ids=[c[0] for c in FAULTS])
def test_a_bad_fault_shows_its_value(tmp_path, capsys, what, text, line):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    code, out, err = run_cli(capsys, "validate", str(f))
    assert (code, out, err) == (2, "", f"{f}: {line}\n")
    assert "faults = 'faults'" not in err


# ----------------------------------------------------------------------- study files
MISSING_BASE = ('study.base is missing{where}: give [study] base = "scenario.toml", the scenario '
                "every run starts from (or the UAVs' initial states under [scenario])")
AXES = '[axes]\n"graph.R" = [300.0, 250.0]\n'
RANDOM = "[random]\ncount = 2\n"

#: (what, study file text, the lines after "FILE: ")
STUDIES = [
    ("no [axes]", f'[study]\nbase = "{BASE}"\n' + RANDOM,
     ["axes is missing: give an [axes] table of condition key = [values], the first value of "
      "each the ideal"]),
    ("an empty [axes]", f'[study]\nbase = "{BASE}"\n[axes]\n',
     ["axes is empty: give at least one condition key = [values], the first value the ideal"]),
    ("axes not a table", f'axes = 3\n[study]\nbase = "{BASE}"\n',
     ["axes = 3 has the wrong type: must be a table of condition key = [values]"]),
    ("no [study]", RANDOM + AXES, [MISSING_BASE.format(where=" (the file has no [study] table)")]),
    ("no study.base", "[study]\ntaus = [-0.1, 0.1]\n" + RANDOM + AXES, [MISSING_BASE.format(where="")]),
    ("study not a table", "study = 3\n" + AXES,
     ["study = 3 has the wrong type: must be a table (name, base, taus, ...)"]),
    ("nothing at all", "", [MISSING_BASE.format(where=" (the file has no [study] table)"),
                            "axes is missing: give an [axes] table of condition key = [values], "
                            "the first value of each the ideal"]),
    ("a base that does not exist", '[study]\nbase = "nope.toml"\n' + AXES,
     ["study.base = 'nope.toml' is out of range: must be an existing scenario file "
      "({dir}/nope.toml not found)"]),
    ("a shared problem is not an axis value's", f'[study]\nbase = "{BASE}"\nchunk_size = 0\n'
     "[random]\ncount = 0\n" + AXES,
     ["study.chunk_size = 0 is out of range: must be an integer >= 1",
      "random.count = 0 is out of range: must be an integer >= 1"]),
    ("scenario not a table", f'scenario = 3\n[study]\nbase = "{BASE}"\n' + AXES,
     ["scenario = 3 has the wrong type: must be a table of scenario keys"]),
]


@pytest.mark.parametrize("what,text,lines", STUDIES, ids=[c[0] for c in STUDIES])
def test_a_study_file_names_what_it_lacks(tmp_path, capsys, what, text, lines):
    f = tmp_path / "study.toml"
    f.write_text(text)
    want = [f"{f}: {line.replace('{dir}', str(tmp_path))}" for line in lines]
    if "study" in text or "axes" in text:  # validate takes a file without either for a scenario
        code, out, err = run_cli(capsys, "validate", str(f))
        assert (code, out) == (2, "") and err.splitlines() == want
    code, out, err = run_cli(capsys, "robust", str(f), "--out", str(tmp_path / "o"), "-q")
    assert (code, out) == (2, "") and len(err.splitlines()) == 1
    assert err.startswith(want[0]) and "random.n" not in err
    assert not (tmp_path / "o").exists()  # nothing ran


def test_validate_goes_on_after_a_file_it_cannot_take(tmp_path, capsys):
    study = EXAMPLES / "robust-study.toml"
    good = EXAMPLES / "paper-A.toml"
    code, out, err = run_cli(capsys, "validate", str(study), str(good), "--set", "t_end=5")
    assert code == 2 and out.startswith(f"{good}: ok (scenario")
    assert err == f"encircle validate: {study}: --set does not apply to a study file\n"
