"""Tables of numpy columns to Parquet and CSV files, without pandas.

A sweep's parent process writes a Parquet chunk for every chunk of runs and the summary
tables at the end. Through pandas, or through ``pyarrow.array`` on a numpy array (whose
checks for pandas objects import pandas), that costs the process pandas' import, 0.2-0.3 s
of CPU taken from the workers on a small machine. Here numbers and booleans go into Arrow
from their buffers, and the CSV text is written directly, the same bytes as pandas'
``DataFrame.to_csv(index=False)`` (``tests/test_tables.py`` checks both against pandas).

A table is a ``dict`` of equal-length 1-D numpy arrays, in column order.
"""

from __future__ import annotations

import csv
import io
import math

import numpy as np

__all__ = ["arrow_table", "write_parquet", "csv_text"]


def _arrow_array(v: np.ndarray):
    import pyarrow as pa

    v = np.asarray(v)
    if v.ndim != 1:
        raise ValueError(f"a table column must be 1-D, got shape {v.shape}")
    if v.dtype == bool:
        bits = np.packbits(v, bitorder="little")
        return pa.Array.from_buffers(pa.bool_(), len(v), [None, pa.py_buffer(bits)])
    if v.dtype.kind in "iuf":
        v = np.ascontiguousarray(v)
        return pa.Array.from_buffers(pa.from_numpy_dtype(v.dtype), len(v),
                                     [None, pa.py_buffer(v)])
    return pa.array(v)  # strings and the like (pyarrow's own conversion)


def arrow_table(columns: dict):
    """The columns as a ``pyarrow.Table`` (numbers and booleans from their buffers: NaN
    stays a value, as ``pyarrow.array`` keeps it)."""
    import pyarrow as pa

    names = list(columns)
    return pa.Table.from_arrays([_arrow_array(columns[k]) for k in names], names=names)


def write_parquet(columns: dict, path) -> None:
    """The columns as a Parquet file."""
    import pyarrow.parquet as pq

    pq.write_table(arrow_table(columns), path)


def _cells(v: np.ndarray) -> list[str]:
    """One column's CSV cells as pandas writes them: ``repr`` of floats (``''`` for NaN,
    ``inf``), integers, ``True``/``False``, and ``str`` of anything else."""
    if v.dtype.kind == "f":
        return ["" if math.isnan(x) else repr(x) for x in v.tolist()]
    if v.dtype.kind in "iub":
        return [str(x) for x in v.tolist()]
    return ["" if x is None or (isinstance(x, float) and math.isnan(x)) else str(x)
            for x in v.tolist()]


def csv_text(columns: dict) -> str:
    """The columns as CSV text: a header row, then one row per entry, ``\\n`` line ends and
    quotes where needed, as ``pandas.DataFrame(columns).to_csv(index=False)``."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n", quoting=csv.QUOTE_MINIMAL)
    w.writerow(list(columns))
    w.writerows(zip(*(_cells(np.asarray(v)) for v in columns.values())))
    return buf.getvalue()
