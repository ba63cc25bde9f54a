"""Strict JSON: no NaN or Infinity ever reaches a file."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from encircle.io import jsonio


def _strict_loads(text):
    def bad(const):
        raise ValueError(f"non-standard JSON constant {const}")
    return json.loads(text, parse_constant=bad)


def test_non_finite_become_null_and_numpy_becomes_python():
    obj = {"a": float("nan"), "b": np.float64(np.inf), "c": np.arange(3), "d": (1, -np.inf),
           "e": np.int64(7), "f": Path("x/y"), 3: np.bool_(True), "g": [np.nan, 1.5]}
    text = jsonio.dumps(obj)
    back = _strict_loads(text)
    assert back == {"a": None, "b": None, "c": [0, 1, 2], "d": [1, None], "e": 7, "f": "x/y",
                    "3": True, "g": [None, 1.5]}


def test_unknown_types_are_errors_not_strings():
    with pytest.raises(TypeError):
        jsonio.dumps({"x": object()})


def test_plain_json_dumps_would_have_written_nan():
    # the reason for the module: Python's default is not JSON
    assert "NaN" in json.dumps({"x": math.nan})
    assert "NaN" not in jsonio.dumps({"x": math.nan})


def test_cli_metrics_json_is_strict_with_null_for_undefined(tmp_path, capsys):
    from encircle.cli import main

    out = tmp_path / "run"
    root = Path(__file__).resolve().parents[1]
    code = main(["run", str(root / "examples" / "paper-A.toml"), "--out", str(out),
                 "--set", "t_end=3.0", "--set", "observer=\"none\"", "--no-plots"])
    assert code == 0, capsys.readouterr().err
    m = _strict_loads((out / "metrics.json").read_text())
    assert m["metrics"]["speed_est_rms"] is None          # no observer: undefined
    assert m["metrics"]["convergence_time"] is None        # 3 s is too short to converge
    assert m["units"]["peak_dv"] == "m s-2" and m["units"]["lambda2_min"] == "1"
    assert m["descriptions"]["final_error"]
