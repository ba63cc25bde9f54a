"""Tables without pandas (encircle.io.tables) against pandas itself, and a sweep's parent
process that never imports it."""

import subprocess
import sys
import textwrap

from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq

from encircle.io.tables import arrow_table, csv_text, write_parquet


def _table():
    rng = np.random.default_rng(3)
    f = np.concatenate([rng.normal(0, 1, 12) * 10.0 ** rng.integers(-12, 17, 12),
                        [np.nan, np.inf, -np.inf, -0.0, 0.0, 0.1, 1e-06, 1e16, 123456789012345.0,
                         2.0 ** -1074, 1.7976931348623157e308, 5.0]])
    k = len(f)
    return {
        "run": np.arange(k, dtype=np.int64),
        "x": f,
        "big": (np.arange(k, dtype=np.int64) - 3) * 10**15,
        "flag": np.arange(k) % 3 == 0,
        "label": np.array([f"a,{i}" if i % 4 == 0 else ('say "hi"' if i % 4 == 1 else
                           ("two\nlines" if i % 4 == 2 else "plain")) for i in range(k)],
                          dtype=object),
    }


def test_csv_text_is_pandas_to_csv():
    t = _table()
    assert csv_text(t) == pd.DataFrame(t).to_csv(index=False)


def test_csv_of_numbers_only_is_pandas_to_csv():
    t = {k: v for k, v in _table().items() if k != "label"}
    assert csv_text(t) == pd.DataFrame(t).to_csv(index=False)


def test_arrow_table_holds_the_values_and_types_pandas_gives(tmp_path):
    t = _table()
    write_parquet(t, tmp_path / "a.parquet")
    got = pd.read_parquet(tmp_path / "a.parquet")
    want = pd.DataFrame(t)
    pd.testing.assert_frame_equal(got, want)
    assert arrow_table(t).schema == pq.read_schema(tmp_path / "a.parquet").remove_metadata()
    kinds = {f.name: str(f.type) for f in arrow_table(t).schema}
    assert kinds == {"run": "int64", "x": "double", "big": "int64", "flag": "bool",
                     "label": "string"}


def test_a_column_must_be_one_dimensional():
    import pytest

    with pytest.raises(ValueError, match="1-D"):
        arrow_table({"a": np.zeros((2, 2))})


def test_a_sweep_from_the_command_line_never_imports_pandas(tmp_path):
    """The parent writes its chunks and summaries without pandas (as_frame=False, the
    command line's choice); the files are those pandas reads back."""
    toml = tmp_path / "s.toml"
    base = Path(__file__).resolve().parents[1] / "examples" / "paper-A.toml"
    toml.write_text(textwrap.dedent(f"""
        [sweep]
        name = "tiny"
        base = {str(base)!r}
        chunk_size = 2
        [scenario]
        t_end = 2.0
        [grid]
        "controller.tau" = [-0.1, 0.0, 0.2]
    """).replace("'", '"'))
    code = textwrap.dedent(f"""
        import sys
        from encircle.cli import main
        assert main(["sweep", {str(toml)!r}, "--out", {str(tmp_path / 'o')!r}, "--quiet"]) == 0
        print("pandas" in sys.modules)
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split()
    assert out == ["False"]
    df = pd.read_parquet(tmp_path / "o" / "summary.parquet")
    assert df["run"].tolist() == [0, 1, 2] and df["controller.tau"].tolist() == [-0.1, 0.0, 0.2]
    assert (tmp_path / "o" / "summary.csv").read_text() == df.to_csv(index=False)
