"""Tick labels of the figures: plain-text powers of ten on log axes, multiples of pi on
heading axes.

The labels are plain unicode (``10⁻³``, ``3π/2``) rather than mathtext: parsing mathtext for
every tick of every log axis was a third of the time spent saving the report's figures.
"""

from __future__ import annotations

import math

import numpy as np
from matplotlib.ticker import FuncFormatter, MultipleLocator, NullFormatter

__all__ = ["log_ticks", "pi_ticks"]

_SUPERSCRIPT = str.maketrans("0123456789-", "⁰¹²³⁴⁵⁶⁷⁸⁹⁻")


def _pow10_label(x, pos=None) -> str:
    """Tick label ``10ⁿ`` (or ``−10ⁿ``, ``0``) in plain text: powers of ten only."""
    if x == 0:
        return "0"
    e = math.log10(abs(x))
    if abs(e - round(e)) > 1e-9:
        return ""
    sign = "\u2212" if x < 0 else ""
    return f"{sign}10{str(int(round(e))).translate(_SUPERSCRIPT)}"


def _plain_label(x, pos=None) -> str:
    """Tick label ``300``, ``2000`` ... for log axes spanning about a decade."""
    if x <= 0:
        return ""
    lead = x / 10 ** math.floor(math.log10(x) + 1e-12)
    return f"{x:g}" if any(abs(lead - d) < 1e-6 for d in (1, 2, 3, 5)) else ""


def log_ticks(ax, which="y", plain=False):
    """Plain-text tick labels on the log or symlog ``which`` axis of ``ax``.

    Parameters
    ----------
    ax : matplotlib Axes
    which : {"y", "x"}
        The axis whose scale is log or symlog.
    plain : bool
        False: powers of ten only (``10⁻³``), no minor labels. True: plain numbers at
        1, 2, 3, 5 x 10^k, major and minor (for ranges of about a decade).
    """
    axis = ax.yaxis if which == "y" else ax.xaxis
    if plain:
        axis.set_major_formatter(FuncFormatter(_plain_label))
        axis.set_minor_formatter(FuncFormatter(_plain_label))
    else:
        axis.set_major_formatter(FuncFormatter(_pow10_label))
        axis.set_minor_formatter(NullFormatter())


def pi_ticks(ax):
    """y ticks at multiples of pi/2 (or of pi when the range is large), labelled with π.

    Call it once the data are drawn: the step is chosen from the current y limits.

    Parameters
    ----------
    ax : matplotlib Axes
        Axes whose y axis is an angle in radians (a heading, unwrapped).
    """
    lo, hi = ax.get_ylim()
    step = np.pi / 2 if hi - lo <= 4 * np.pi else np.pi * max(1, round((hi - lo) / (8 * np.pi)))

    def fmt(x, pos=None):
        k = round(2 * x / np.pi)
        if k == 0:
            return "0"
        sign = "\u2212" if k < 0 else ""
        k = abs(k)
        if k % 2 == 0:
            return f"{sign}{k // 2 if k != 2 else ''}π"
        return f"{sign}{k if k != 1 else ''}π/2"

    ax.yaxis.set_major_locator(MultipleLocator(step))
    ax.yaxis.set_major_formatter(FuncFormatter(fmt))
