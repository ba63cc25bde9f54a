"""What the page exports: the settings as a scenario file, the run's figure as PNG, the run as
NetCDF.

The scenario file is written from the very table the page ran (see
:mod:`encircle.explore.settings`), by :func:`to_toml`, a small writer of the TOML subset
scenario tables use (tables, inline tables, arrays, strings, numbers, booleans). The text is
parsed back and compared with the table before it is offered, and the table is checked with
:func:`encircle.io.scenario_file.scenario_from_dict`, so ``encircle run`` accepts the file
and runs the same scenario.
"""

from __future__ import annotations

import io
import tempfile
import tomllib
from pathlib import Path

from encircle.io.scenario_file import scenario_from_dict
from encircle.io.tomlio import to_toml

__all__ = ["to_toml", "scenario_toml", "figure_png", "result_netcdf"]

def scenario_toml(data: dict) -> str:
    """The scenario file of a page table: checked by ``scenario_from_dict`` and parsed back
    equal, or ``ValueError``."""
    scenario_from_dict(data, file="<export>")
    text = to_toml(data, header="written by encircle explore; run it with: encircle run FILE")
    if tomllib.loads(text) != data:  # pragma: no cover - a writer bug, never a user's
        raise ValueError("the scenario does not survive TOML writing; please report it")
    return text


def figure_png(result, dpi: int = 110) -> bytes:
    """The run's four-panel figure (:meth:`encircle.Result.plot`) as PNG bytes."""
    fig = result.plot()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


def result_netcdf(result) -> bytes:
    """The run as a NetCDF-4 file (:meth:`encircle.Result.save`), as bytes."""
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "result.nc"
        result.save(p)
        return p.read_bytes()
