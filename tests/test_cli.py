"""The ``encircle`` command: help, run, sweep, validate, reproduce; and the table of bad
inputs with the exact one-line message each gives (exit status 2, no traceback)."""

import json
import subprocess
import sys
import types
from pathlib import Path

import pandas as pd
import pytest

from encircle.cli import GLOBAL_OPTIONS, main

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
ENCIRCLE = str(Path(sys.executable).with_name("encircle"))

B = "initial = [[18.2, 71.5, 8.0, 0.0], [-11.7, 97.7, 8.5, 0.8]]\n"
SW = "[sweep]\nchunk_size = 10\n[scenario]\n" + B + "t_end = 5.0\n"
B8 = "initial = [[18.2, 71.5, 8.0, 0.0], [-11.7, 97.7, 8.0, 0.8]]\n"

#: (what is wrong, file text, the message after "FILE: ")
BAD_FILES = [
    ("bad TOML", "t_end = = 3\n", "invalid TOML: Invalid value (at line 1, column 9)"),
    ("unknown key", B + "tend = 3.0\n", "unknown key tend: allowed here: comm, controller, faults, formation, frame, "
     "graph, initial, integrator, name, noise, observer, random_faults, safety, t_end, target, uav, wind"),
    ("unknown key in a table", B + "[graph]\nrange = 300.0\n", "unknown key graph.range: allowed here: R, sigma, target_link"),
    ("missing initial", "[graph]\nR = 300.0\n", "initial is missing: give initial = [[x, y, v, phi], ...] "
     "or an [initial] table of random states"),
    # every out-of-range field
    ("t_end", B + "t_end = -1.0\n", "t_end = -1.0 is out of range: must be a finite number > 0"),
    ("initial row", "initial = [[1.0, 2.0, 8.0]]\n", "initial[0] = [1.0, 2.0, 8.0] is out of range: must be a row of 4 numbers"),
    ("initial empty", "initial = []\n", "initial = [] is out of range: must be at least one row [x, y, v, phi]"),
    ("initial speed", "initial = [[0.0, 0.0, 30.0, 0.0]]\n",
     "initial[0].v = 30.0 is out of range: must be within [uav.v_min, uav.v_max] = [5, 25]"),
    ("initial.n", "[initial]\nn = 0\n", "initial.n = 0 is out of range: must be an integer >= 1"),
    ("initial.seed", "[initial]\nn = 2\nseed = -3\n", "initial.seed = -3 is out of range: must be an integer >= 0"),
    ("initial.x", "[initial]\nn = 2\nx = [1.0, -1.0]\n", "initial.x = [1.0, -1.0] is out of range: must be [lo, hi] with lo <= hi"),
    ("initial.v", "[initial]\nn = 2\nv = [1.0, 10.0]\n",
     "initial.v = [1.0, 10.0] is out of range: must be within [uav.v_min, uav.v_max] = [5, 25]"),
    ("initial.relative_to", '[initial]\nn = 2\nrelative_to = "moon"\n',
     "initial.relative_to = 'moon' is out of range: must be one of 'target', 'origin', 'slots'"),
    ("formation.delta", B + "[formation]\ndelta = 0.0\n", "formation.delta = 0.0 is out of range: must be a finite number > 0"),
    ("formation.angles", B + "[formation]\nangles = [0.0, 1.0, 2.0]\n",
     "formation.angles = [0.0, 1.0, 2.0] is out of range: must be a list of n = 2 angles (one per UAV)"),
    ("target.kind", B + '[target]\nkind = "teleport"\n', "target.kind = 'teleport' is out of range: must be one of "
     "'paper', 'constant_velocity', 'circle', 'waypoints', 'recorded', or 'module:Class' naming a "
     "TargetMotion subclass in an importable module"),
    ("target.reading", B + '[target]\nreading = "polar"\n',
     "target.reading = 'polar' is out of range: must be one of 'cartesian', 'unicycle'"),
    ("target.speed", B + "[target]\nspeed = -1.0\n", "target.speed = -1.0 is out of range: must be a finite number >= 0"),
    ("target.period", B + "[target]\nperiod = 0.0\n", "target.period = 0.0 is out of range: must be a finite number > 0"),
    ("target.radius", B + '[target]\nkind = "circle"\nradius = 0.0\n',
     "target.radius = 0.0 is out of range: must be a finite number > 0"),
    ("target.points", B + '[target]\nkind = "waypoints"\npoints = [[0.0, 0.0]]\n',
     "target.points = [[0.0, 0.0]] is out of range: must be at least 2 waypoints [[x, y], ...]"),
    ("target.file", B + '[target]\nkind = "recorded"\nfile = "nope.csv"\n',
     "target.file = 'nope.csv' is out of range: must be an existing CSV file ({dir}/nope.csv not found)"),
    ("graph.R", B + "[graph]\nR = 0.0\n", "graph.R = 0.0 is out of range: must be a finite number > 0 and <= 1e+07"),
    ("graph.sigma", B + "[graph]\nsigma = -1.0\n", "graph.sigma = -1.0 is out of range: must be a finite number >= 0 and <= 100"),
    ("controller.tau", B + "[controller]\ntau = -0.6\n", "controller.tau = -0.6 is out of range: must be a finite number > -0.5 and <= 5"),
    ("controller.k1", B + "[controller]\nk1 = 0.0\n", "controller.k1 = 0.0 is out of range: must be a finite number >= 1e-06 and <= 1e+06"),
    ("controller.k2", B + "[controller]\nk2 = -1.6\n", "controller.k2 = -1.6 is out of range: must be a finite number >= 1e-06 and <= 1e+06"),
    ("controller.neighbour_accel", B + '[controller]\nneighbour_accel = "psychic"\n',
     "controller.neighbour_accel = 'psychic' is out of range: must be one of 'exact', 'previous', 'target', 'rounds', 'chebyshev'"),
    ("controller.sample_period", B + "[controller]\nsample_period = 0.0\n",
     "controller.sample_period = 0.0 is out of range: must be a finite number > 0 (or omitted)"),
    ("uav.v_min", B + "[uav]\nv_min = 0.0\n", "uav.v_min = 0.0 is out of range: must be a finite number > 0"),
    ("uav.v_max", B + "[uav]\nv_max = 4.0\n", "uav.v_min = 5.0 is out of range: must be < uav.v_max = 4"),
    ("uav.max_accel", B + "[uav]\nmax_accel = 0.0\n", "uav.max_accel = 0.0 is out of range: must be > 0 and <= 1e+06 (inf: no limit)"),
    ("uav.max_turn_rate", B + "[uav]\nmax_turn_rate = -1.0\n",
     "uav.max_turn_rate = -1.0 is out of range: must be > 0 and <= 10000 (inf: no limit)"),
    ("uav.max_bank", B + "[uav]\nmax_bank = 1.6\n",
     "uav.max_bank = 1.6 is out of range: must be > 0 and < 1.5708 (inf: no limit)"),
    ("uav.max_roll_rate", B + "[uav]\nmax_roll_rate = 0.0\n",
     "uav.max_roll_rate = 0.0 is out of range: must be > 0 and <= 10000 (inf: no limit)"),
    ("uav.max_roll_rate without a sample period", B + "[uav]\nmax_roll_rate = 0.5\n",
     "uav.max_roll_rate = 0.5 is out of range: must be inf (no limit) unless "
     "controller.sample_period is set (the roll-rate limit acts on the held input, per "
     "sample)"),
    ("observer", 'observer = "kalman"\n' + B,
     "observer = 'kalman' is out of range: must be one of 'linear', 'fractional', 'none', or a table"),
    ("observer.tau_o", B + "[observer]\ntau_o = 0.3\n",
     "observer.tau_o = 0.3 is out of range: must be a finite number > -0.5 and <= 0"),
    ("observer.l1", B + '[observer]\nkind = "linear"\nl1 = 0.0\n', "observer.l1 = 0.0 is out of range: must be a finite number >= 1e-06 and <= 1e+06"),
    ("observer.initial_speed", B + '[observer]\nkind = "linear"\ninitial_speed = [5.0]\n',
     "observer.initial_speed = [5.0] is out of range: must be an array of shape (2)"),
    ("noise.position_std", B + "[noise]\nposition_std = -1.0\n",
     "noise.position_std = -1.0 is out of range: must be a finite number >= 0 and <= 10000"),
    ("noise.period", B + "[noise]\nperiod = 0.0\n", "noise.period = 0.0 is out of range: must be a finite number > 0 and <= 100000"),
    ("noise.seed", B + "[noise]\nseed = -1\n", "noise.seed = -1 is out of range: must be an integer >= 0 and <= 2147483647"),
    ("integrator.method", B + '[integrator]\nmethod = "euler"\n',
     "integrator.method = 'euler' is out of range: must be one of 'rk4', 'adaptive'"),
    ("integrator.rtol", B + "[integrator]\nrtol = 2.0\n",
     "integrator.rtol = 2.0 is out of range: must be a finite number >= 1e-13 and < 1"),
    ("integrator.atol", B + "[integrator]\natol = 0.0\n", "integrator.atol = 0.0 is out of range: must be a finite number >= 1e-13 and <= 1000, or a list of 3 such numbers"),
    ("integrator.dt", B + '[integrator]\nmethod = "rk4"\ndt = 0.0\n',
     "integrator.dt = 0.0 is out of range: must be a finite number > 0"),
    ("integrator.t_sample", B + "[integrator]\nt_sample = 0.0\n",
     "integrator.t_sample = 0.0 is out of range: must be a finite number > 0"),
    # wrong types
    ("string for a number", B + '[controller]\ntau = "fast"\n', "controller.tau = 'fast' has the wrong type: must be a number"),
    ("bool for a number", B + "[controller]\ntau = true\n", "controller.tau = true has the wrong type: must be a number"),
    ("list for a number", B + "[graph]\nR = [300.0]\n", "graph.R = [300.0] has the wrong type: must be a number"),
    ("number for a table", B + "graph = 300.0\n", "graph = 300.0 has the wrong type: must be a table"),
    ("string for initial", 'initial = "A"\n',
     "initial = 'A' has the wrong type: must be a list of rows [x, y, v, phi] or a table"),
    ("float for an integer", B + "[noise]\nseed = 1.5\n", "noise.seed = 1.5 has the wrong type: must be an integer"),
    ("string in a row", 'initial = [[1.0, 2.0, "v", 0.0]]\n',
     "initial[0] = [1.0, 2.0, 'v', 0.0] has the wrong type: must be a row of 4 numbers"),
    # sweep files: grids with no points and other grid errors
    ("grid with no points", SW + '[grid]\n"controller.tau" = []\n',
     'grid."controller.tau" = [] has no values: a grid key needs at least one'),
    ("grid linspace with no points", SW + '[grid]\n"graph.R" = {linspace = [100.0, 300.0, 0]}\n',
     'grid."graph.R".linspace = [100.0, 300.0, 0] has no points: num must be >= 1'),
    ("grid value not a list", SW + '[grid]\n"controller.tau" = 0.1\n',
     'grid."controller.tau" = 0.1 has the wrong type: must be a list of values (or {linspace = [start, stop, num]})'),
    ("grid unknown key", SW + '[grid]\n"controller.tua" = [0.1]\n',
     'unknown key grid."controller.tua": a grid key is a scenario key path such as controller.tau, graph.R, '
     'uav.v_max, formation.delta, t_end, n'),
    ("grid value out of range", SW + '[grid]\n"controller.tau" = [0.0, -0.6]\n',
     'grid."controller.tau"[1] = -0.6: controller.tau = -0.6 is out of range: must be a finite number > -0.5 and <= 5'),
    ("grid value of wrong type", SW + '[grid]\n"graph.R" = [300.0, "far"]\n',
     "grid.\"graph.R\"[1] = 'far': graph.R = 'far' has the wrong type: must be a number"),
    ("grid combination", SW.replace(B, B8) + '[grid]\n"uav.v_min" = [5.0, 8.0]\n"uav.v_max" = [25.0, 8.0]\n',
     "grid point 3 (uav.v_min = 8.0, uav.v_max = 8.0): uav.v_min = 8.0 is out of range: must be < uav.v_max = 8"),
    ("grid n without random states", SW + "[grid]\nn = [3, 4]\n",
     "grid.n needs random initial states (a [random] table, or an [initial] table in the base scenario): "
     "a list of initial rows has a fixed length"),
    ("sweep.chunk_size", SW.replace("chunk_size = 10", "chunk_size = 0"),
     "sweep.chunk_size = 0 is out of range: must be an integer >= 1"),
    ("sweep.save_results", SW.replace("chunk_size = 10", 'save_results = "yes"'),
     "sweep.save_results = 'yes' has the wrong type: must be true or false"),
    ("sweep.base", SW.replace("chunk_size = 10", 'base = "nope.toml"'),
     "sweep.base = 'nope.toml' is out of range: must be an existing scenario file ({dir}/nope.toml not found)"),
    ("scenario key at a sweep's top", SW + "[controller]\ntau = 0.1\n",
     "unknown key controller: allowed here: grid, random, scenario, sweep (scenario keys go under [scenario])"),
    ("random.count", SW + "[random]\ncount = 0\n", "random.count = 0 is out of range: must be an integer >= 1"),
    ("random.v", SW + "[random]\ncount = 5\nv = [1.0, 9.0]\n",
     "random.v = [1.0, 9.0] is out of range: must be within [uav.v_min, uav.v_max] = [5, 25]"),
    ("random unknown key", SW + "[random]\ncount = 5\nsample = 3\n",
     "unknown key random.sample: allowed here: count, n, phi, relative_to, seed, v, x, y"),
]


def run_cli(capsys, *argv):
    code = main(list(argv))
    cap = capsys.readouterr()
    return code, cap.out, cap.err


@pytest.mark.parametrize("what,text,message", BAD_FILES, ids=[c[0] for c in BAD_FILES])
def test_bad_input_table(tmp_path, capsys, what, text, message):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    code, out, err = run_cli(capsys, "validate", str(f))
    assert code == 2 and out == ""
    assert err == f"{f}: {message.replace('{dir}', str(tmp_path))}\n"


@pytest.mark.parametrize("argv,message", [
    (["validate", "missing.toml"], "missing.toml: file not found"),
    (["run", "missing.toml"], "missing.toml: file not found"),
    (["sweep", "missing.toml"], "missing.toml: file not found"),
    (["run", str(EXAMPLES / "tau-sweep.toml")], f"{EXAMPLES / 'tau-sweep.toml'}: is a sweep file (it has a "
     "[sweep], [grid] or [random] table): use encircle sweep"),
    (["sweep", str(EXAMPLES / "paper-A.toml")], f"{EXAMPLES / 'paper-A.toml'}: is a scenario file, not a sweep "
     "(a sweep has a [sweep], [grid] or [random] table): use encircle run"),
    (["run"], "encircle run: the following arguments are required: FILE (see 'encircle run --help')"),
    (["frobnicate"], "encircle: argument COMMAND: invalid choice: 'frobnicate' (choose from 'run', 'sweep', "
     "'tune', 'robust', 'validate', 'reproduce', 'animate', 'explore') (see 'encircle --help')"),
    (["sweep", "x.toml", "--chunk-size", "x"],
     "encircle sweep: argument --chunk-size: invalid int value: 'x' (see 'encircle sweep --help')"),
    (["sweep", str(EXAMPLES / "tau-sweep.toml"), "--workers", "0"], "encircle sweep: --workers 0 must be >= 1"),
    (["run", "a.toml", "--bogus"], "encircle run: unrecognized arguments: --bogus (see 'encircle run --help')"),
    (["run", str(EXAMPLES / "paper-A.toml"), "--set", "t_end"], "--set: 't_end' is not KEY=VALUE"),
    ([], "encircle: a COMMAND is required (see 'encircle --help')"),
])
def test_bad_usage_is_one_line_status_2(capsys, argv, message):
    code, out, err = run_cli(capsys, *argv)
    assert (code, out, err) == (2, "", message + "\n")


# ----------------------------------------------------------------------- the command line
#: a command line of every subcommand, by its arguments (an option with its value is one);
#: the arguments parse, none of the files exists
COMMAND_ARGS = {
    "run": ["run", "a.toml", "--out o", "--set t_end=3"],
    "sweep": ["sweep", "a.toml", "-j 2", "--chunk-size 4"],
    "tune": ["tune", "a.toml", "--trials 3", "-q"],
    "robust": ["robust", "a.toml", "--overwrite"],
    "validate": ["validate", "a.toml", "b.toml", "-q", "--set t_end=3"],
    "reproduce": ["reproduce", "--out o", "--no-beyond"],
    "animate": ["animate", "r.nc", "--view world", "--fps 5"],
    "explore": ["explore", "a.toml", "--port 0"],
}
COMMAND_LINES = {c: " ".join(a).split() for c, a in COMMAND_ARGS.items()}


def test_every_subcommand_has_a_command_line():
    from encircle.cli import _COMMANDS

    assert set(COMMAND_LINES) == set(_COMMANDS)


def _positions(args, flag):
    """``flag`` first, right after the subcommand, between every two of its arguments, last."""
    return [tuple(" ".join(args[:i] + [flag] + args[i:]).split()) for i in range(len(args) + 1)]


GLOBAL_CASES = [(cmd, flag, argv) for cmd, args in COMMAND_ARGS.items()
                for flag in GLOBAL_OPTIONS for argv in _positions(args, flag)]


def test_the_global_options_are_the_parsers():
    from encircle.cli import build_parser

    top = {o for a in build_parser()._actions for o in a.option_strings if o.startswith("--")}
    assert set(GLOBAL_OPTIONS) == top - {"--help"}


@pytest.mark.parametrize("cmd,flag,argv", GLOBAL_CASES,
                         ids=[f"{c}-{f[2:]}-{' '.join(a)}" for c, f, a in GLOBAL_CASES])
def test_a_global_option_is_accepted_anywhere_on_the_line(capsys, cmd, flag, argv):
    from encircle.cli import build_parser

    if flag == "--version":  # prints the version wherever it is, runs nothing
        code, out, err = run_cli(capsys, *argv)
        assert (code, err) == (0, "") and out.startswith("encircle ") and len(out.splitlines()) == 1
        return
    assert flag == "--traceback", f"a new global option {flag} needs its check here"
    args = build_parser().parse_args(list(argv))
    plain = build_parser().parse_args(COMMAND_LINES[cmd])
    assert args.traceback is True and getattr(plain, "traceback", False) is False
    assert {k: v for k, v in vars(args).items() if k != "traceback"} == vars(plain)


@pytest.mark.parametrize("argv", [["validate", "X", "--traceback"], ["--traceback", "validate", "X"],
                                  ["validate", "--traceback", "X"]])
def test_validate_with_traceback_reports_the_file_not_a_usage_traceback(capsys, argv):
    """Issue 29: ``encircle validate X --traceback`` printed a traceback of a usage error, exit 1."""
    code, out, err = run_cli(capsys, *argv)
    assert (code, out, err) == (2, "", "X: file not found\n")


#: (what, argv, the one stderr line): each usage error, wherever its flags are
USAGE_ERRORS = [
    ("unknown command", ["frobnicate"], "encircle: argument COMMAND: invalid choice: 'frobnicate' "
     "(choose from 'run', 'sweep', 'tune', 'robust', 'validate', 'reproduce', 'animate', 'explore') "
     "(see 'encircle --help')"),
    ("unknown command, --traceback", ["--traceback", "frobnicate"], "encircle: argument COMMAND: invalid "
     "choice: 'frobnicate' (choose from 'run', 'sweep', 'tune', 'robust', 'validate', 'reproduce', "
     "'animate', 'explore') (see 'encircle --help')"),
    ("no command", [], "encircle: a COMMAND is required (see 'encircle --help')"),
    ("no command, --traceback", ["--traceback"], "encircle: a COMMAND is required (see 'encircle --help')"),
    ("unknown option", ["validate", "a.toml", "--bogus"],
     "encircle validate: unrecognized arguments: --bogus (see 'encircle validate --help')"),
    ("unknown option before the command", ["--bogus", "run", "a.toml"],
     "encircle run: unrecognized arguments: --bogus (see 'encircle run --help')"),
    ("unknown option, --traceback", ["sweep", "a.toml", "--bogus", "--traceback"],
     "encircle sweep: unrecognized arguments: --bogus (see 'encircle sweep --help')"),
    ("extra argument", ["run", "a.toml", "b.toml"],
     "encircle run: unrecognized arguments: b.toml (see 'encircle run --help')"),
    ("missing argument", ["validate"],
     "encircle validate: the following arguments are required: FILE (see 'encircle validate --help')"),
    ("missing argument, --traceback", ["animate", "--traceback"],
     "encircle animate: the following arguments are required: RESULT (see 'encircle animate --help')"),
    ("missing option value", ["run", "a.toml", "--out"],
     "encircle run: argument -o/--out: expected one argument (see 'encircle run --help')"),
    ("bad choice", ["animate", "r.nc", "--view", "side"], "encircle animate: argument --view: invalid "
     "choice: 'side' (choose from 'fit', 'target', 'world', 'orbit') (see 'encircle animate --help')"),
    ("bad choice, --traceback", ["animate", "r.nc", "--traceback", "--warp", "log"], "encircle animate: "
     "argument --warp: invalid choice: 'log' (choose from 'change', 'linear') (see 'encircle animate --help')"),
    ("bad number", ["tune", "a.toml", "--trials", "many"],
     "encircle tune: argument --trials: invalid int value: 'many' (see 'encircle tune --help')"),
    ("bad number, --traceback", ["--traceback", "explore", "--port", "http"],
     "encircle explore: argument --port: invalid int value: 'http' (see 'encircle explore --help')"),
]


@pytest.mark.parametrize("what,argv,line", USAGE_ERRORS, ids=[u[0] for u in USAGE_ERRORS])
def test_a_usage_error_is_one_line_and_status_2(capsys, what, argv, line):
    code, out, err = run_cli(capsys, *argv)
    assert (code, out, err) == (2, "", line + "\n")


def test_usage_errors_of_the_real_command_print_no_usage_block():
    for argv in (["validate", "X", "--traceback", "--bogus"], ["frobnicate"], ["animate"]):
        r = subprocess.run([ENCIRCLE, *argv], capture_output=True, text=True)
        assert r.returncode == 2 and r.stdout == "" and len(r.stderr.splitlines()) == 1, r.stderr
        assert "usage:" not in r.stderr and "Traceback" not in r.stderr


def test_the_internal_error_hint_says_where_traceback_goes(capsys, monkeypatch):
    import encircle.cli as cli

    def boom(args):
        raise RuntimeError("boom")

    monkeypatch.setitem(cli._COMMANDS, "validate", boom)
    code, out, err = run_cli(capsys, "validate", "a.toml")
    assert code == 1 and err == ("encircle: RuntimeError: boom (internal error; rerun with --traceback "
                                 "anywhere on the command line and report it)\n")
    code, out, err = run_cli(capsys, "validate", "a.toml", "--traceback")
    assert code == 1 and err.startswith("Traceback (most recent call last):") \
        and err.endswith("RuntimeError: boom\n")


def test_real_command_prints_no_traceback(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text(B + "[controller]\ntau = -0.6\n")
    r = subprocess.run([ENCIRCLE, "run", str(f)], capture_output=True, text=True)
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr == f"{f}: controller.tau = -0.6 is out of range: must be a finite number > -0.5 and <= 5\n"
    r = subprocess.run([ENCIRCLE, "sweep", "--bogus"], capture_output=True, text=True)
    assert r.returncode == 2 and len(r.stderr.splitlines()) == 1 and "Traceback" not in r.stderr


def test_help_lists_commands_each_with_an_example(capsys):
    code, out, _ = run_cli(capsys, "--help")
    assert code == 0
    for c in ("run", "sweep", "validate", "reproduce", "animate"):
        assert f"    {c}" in out
        code, sub, _ = run_cli(capsys, c, "--help")
        assert code == 0 and "example:\n  encircle " + c in sub
    code, out, _ = run_cli(capsys, "--version")
    assert code == 0 and out.startswith("encircle ")


def test_validate_examples(capsys):
    files = sorted(str(p) for p in EXAMPLES.glob("*.toml"))
    assert len(files) >= 4
    code, out, err = run_cli(capsys, "validate", *files)
    assert code == 0 and err == ""
    assert [line.split(": ok (")[0] for line in out.splitlines()] == files
    assert "1000 runs" in out and "40 runs" in out


def test_run_writes_result_metrics_and_plots(tmp_path, capsys):
    out = tmp_path / "run"
    code, text, err = run_cli(capsys, "run", str(EXAMPLES / "paper-A.toml"), "--out", str(out),
                              "--set", "t_end=4.0")
    assert code == 0, err
    from encircle import Result

    res = Result.load(out / "result.nc")
    assert res.t[-1] == 4.0 and res.n == 4
    m = json.loads((out / "metrics.json").read_text())
    assert m["t_end"] == 4.0 and m["metrics"]["final_error"] == res.metrics()["final_error"]
    assert {"trajectories.png", "inputs.png", "errors.png", "lambda2.png"} <= {p.name for p in out.glob("*.png")}
    assert "final_error" in text


def test_standard_plots_fallback_without_plots_module(tmp_path, monkeypatch):
    import encircle
    from encircle.cli import standard_plots

    res = encircle.simulate(encircle.paper_scenario("A", -0.1), t_end=2.0)
    monkeypatch.setitem(sys.modules, "encircle.outputs.run_figures", None)  # import fails
    paths = standard_plots(res, tmp_path)
    assert sorted(p.name for p in paths) == ["errors.png", "inputs.png", "lambda2.png",
                                             "speed_heading.png", "trajectories.png"]


def test_sweep_command_writes_tables(tmp_path, capsys):
    out = tmp_path / "sw"
    args = ["sweep", str(EXAMPLES / "tau-sweep.toml"), "--out", str(out), "--set", "random.count=1",
            "--set", "scenario.t_end=3.0", "--chunk-size", "4"]
    code, text, err = run_cli(capsys, *args)
    assert code == 0 and err == ""  # no progress bar: stderr is not a terminal
    t = pd.read_parquet(out / "summary.parquet")
    c = pd.read_csv(out / "summary.csv")
    assert len(t) == 10 and list(t.columns) == list(c.columns)
    pd.testing.assert_frame_equal(t, c, check_exact=True)  # CSV floats round-trip exactly
    assert len(list((out / "chunks").glob("chunk-*.parquet"))) == 3
    code, text, err = run_cli(capsys, *args[:-4], "--quiet")  # another definition, same store
    assert code == 2 and "holds results of a different sweep definition" in err


def test_reproduce_calls_report_or_fails_in_one_line(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "encircle.outputs.report", None)
    code, out, err = run_cli(capsys, "reproduce", "--out", str(tmp_path))
    assert code == 2 and err.startswith("encircle reproduce: the report module is not available") \
        and err.count("\n") == 1
    calls = []
    fake = types.ModuleType("encircle.outputs.report")
    fake.reproduce = lambda out="out", progress=True: calls.append((out, progress)) or Path(out) / "report.html"
    monkeypatch.setitem(sys.modules, "encircle.outputs.report", fake)
    code, out, err = run_cli(capsys, "reproduce", "--out", str(tmp_path), "--quiet")
    assert code == 0 and calls == [(str(tmp_path), False)]
    fake.reproduce = lambda out="out", progress=True, **kw: calls.append(kw) or Path(out)
    code, out, err = run_cli(capsys, "reproduce", "--out", str(tmp_path), "-q", "--no-beyond")
    assert code == 0 and calls[-1] == {"beyond": False}
    code, out, err = run_cli(capsys, "reproduce", "--out", str(tmp_path), "-q", "--starts", "0")
    assert code == 0 and calls[-1] == {"starts": 0}
    code, out, err = run_cli(capsys, "reproduce", "--out", str(tmp_path), "-q", "--starts", "1")
    assert code == 2 and "--starts 1 must be 0 (none) or >= 2" in err


def test_validate_checks_every_file(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text(B + "[graph]\nR = 0.0\n")
    good = str(EXAMPLES / "paper-A.toml")
    code, out, err = run_cli(capsys, "validate", str(bad), good, str(tmp_path / "none.toml"))
    assert code == 2 and out.startswith(f"{good}: ok (scenario")
    assert err.splitlines() == [f"{bad}: graph.R = 0.0 is out of range: must be a finite number > 0 and <= 1e+07",
                                f"{tmp_path / 'none.toml'}: file not found"]
