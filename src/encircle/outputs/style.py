"""The one palette and the one naming of every figure, the report and the animation.

A UAV keeps its colour and its name everywhere: ``uav1``, ``uav2``, ... (the agent names of
:attr:`encircle.run.result.Result.agent_names` and of the NetCDF files) and ``target`` for the
target, which is black. ``tau`` has a diverging map (negative blue, 0 grey, positive red)
whose five paper values ``-0.2, -0.1, 0, 0.1, 0.2`` are exact anchors. The UAV colours are
chosen away from that map's blue-grey-red, so that a UAV is never mistaken for a ``tau``.

The figures of :mod:`encircle.outputs`, the animation (:mod:`encircle.outputs.animate`) and the
report import from here; nothing else defines a colour or an agent's name.
"""

from __future__ import annotations

import numpy as np
from matplotlib import colormaps
from matplotlib.colors import LinearSegmentedColormap, ListedColormap, to_hex

__all__ = [
    "UAV_COLORS",
    "TARGET_COLOR",
    "TARGET_NAME",
    "LINK_COLOR",
    "LINK_CMAP",
    "FORMATION_FILL",
    "WARNING_COLOR",
    "ALTERNATIVE_COLOR",
    "HOLDS_COLOR",
    "FAILS_COLOR",
    "TAU_CMAP",
    "PAPER_TAU_COLORS",
    "OBSERVER_COLORS",
    "SET_STYLES",
    "SWARM_ERROR_CMAP",
    "SIZE_CMAP",
    "size_colors",
    "SWARM_UAVS",
    "RC",
    "uav_name",
    "agent_names",
    "uav_color",
    "uav_colors",
    "agent_colors",
    "tau_color",
    "tau_label",
]

#: UAV i (0-based) has colour ``UAV_COLORS[i % 8]`` (Okabe-Ito based, colour-blind safe)
UAV_COLORS = ("#E69F00", "#009E73", "#8E44AD", "#0099C6", "#A6761D", "#66A61E",
              "#E7298A", "#5C5C5C")
#: the target, in every figure and the animation
TARGET_COLOR = "#000000"
#: the target's name (UAV ``i`` is :func:`uav_name` ``(i)``)
TARGET_NAME = "target"
#: communication links drawn in one colour (width by weight)
LINK_COLOR = "#5E81AC"
#: links coloured by their weight ``a_ij`` (the animation)
LINK_CMAP = "viridis"
#: light fill of the formation polygon
FORMATION_FILL = "#EEF3FA"
#: warnings, violated bounds and the animation's time cursor
WARNING_COLOR = "#C0262D"
#: an alternative reading drawn beside the one used
ALTERNATIVE_COLOR = "#D95F02"
#: a claim that holds / does not hold (figure titles; the report's badges match)
HOLDS_COLOR, FAILS_COLOR = "#1B7837", "#B2182B"

# anchors of the tau map: the paper's five values are exact anchors, +-0.3, +-0.4 (the
# 1-D figure) interpolate towards darker ends.
_TAU_ANCHORS = ((-0.4, "#08214F"), (-0.2, "#1F5FAD"), (-0.1, "#6BAED6"), (0.0, "#7F7F7F"),
                (0.1, "#F4A261"), (0.2, "#C0262D"), (0.4, "#5A0010"))
_TAU_LO, _TAU_HI = -0.4, 0.4
#: diverging colour map over tau in [-0.4, 0.4]
TAU_CMAP = LinearSegmentedColormap.from_list(
    "encircle_tau", [((t - _TAU_LO) / (_TAU_HI - _TAU_LO), c) for t, c in _TAU_ANCHORS])
#: the colours of the paper's five taus
PAPER_TAU_COLORS = {t: c for t, c in _TAU_ANCHORS if -0.25 < t < 0.25}
#: speed observers (Figs. 4 and 5)
OBSERVER_COLORS = {"linear": "#B15928", "fractional": "#E7298A"}
#: initial sets A and B, where both appear in one axes
SET_STYLES = {"A": {"ls": "-", "marker": "o"}, "B": {"ls": "--", "marker": "s"}}

#: a large swarm's UAVs coloured by their formation error (log scale): plasma without its
#: pale-yellow end, so the largest errors stay visible on white (dark = in place)
SWARM_ERROR_CMAP = ListedColormap(colormaps["plasma"](np.linspace(0.0, 0.82, 256)),
                                  name="encircle_error")
#: one colour per swarm size n in studies over n (light = few UAVs, dark = many)
SIZE_CMAP = "viridis"
#: above this many UAVs a run is drawn as a swarm: statistics and colour as data
#: (:mod:`encircle.outputs.swarm_plots`), not one line per UAV; the animation's threshold too
SWARM_UAVS = 64

#: matplotlib rc settings of every figure and of the animation
RC = {
    "font.size": 9.0,
    "axes.titlesize": 9.5,
    "axes.labelsize": 9.0,
    "legend.fontsize": 8.0,
    "xtick.labelsize": 8.0,
    "ytick.labelsize": 8.0,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "grid.linewidth": 0.5,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "lines.linewidth": 1.3,
    "legend.frameon": False,
    "figure.dpi": 100,
    "pdf.fonttype": 42,
    "axes.formatter.use_mathtext": False,
}


def uav_name(i: int) -> str:
    """Name of UAV ``i`` (0-based): ``'uav1'`` for ``i = 0``."""
    return f"uav{int(i) + 1}"


def agent_names(n: int) -> list[str]:
    """``['uav1', ..., 'uav<n>', 'target']``: the names of ``n`` UAVs and the target."""
    return [uav_name(i) for i in range(int(n))] + [TARGET_NAME]


def uav_color(i: int) -> str:
    """Colour of UAV ``i`` (0-based), ``'#rrggbb'``."""
    return UAV_COLORS[int(i) % len(UAV_COLORS)]


def uav_colors(n: int) -> list[str]:
    """Colours of UAVs ``0 .. n-1``."""
    return [uav_color(i) for i in range(int(n))]


def agent_colors(n: int) -> list[str]:
    """Colours of ``n`` UAVs then the target (the order of :func:`agent_names`)."""
    return uav_colors(n) + [TARGET_COLOR]


def tau_color(tau: float) -> str:
    """Colour of ``tau`` on the diverging map (values outside [-0.4, 0.4] are clipped)."""
    tau = float(tau)
    for t, c in _TAU_ANCHORS:
        if abs(tau - t) < 1e-12:
            return c
    x = (min(max(tau, _TAU_LO), _TAU_HI) - _TAU_LO) / (_TAU_HI - _TAU_LO)
    return to_hex(TAU_CMAP(x))


def tau_label(tau: float) -> str:
    """``'τ = −0.2'`` with a true minus sign."""
    return "τ = " + f"{tau:+g}".replace("+0", "0").replace("-", "\u2212").lstrip("+")


def size_colors(ns) -> list[str]:
    """One colour per swarm size in ``ns`` (in order), evenly spaced on :data:`SIZE_CMAP`
    from its light-green end (fewest UAVs) to dark blue (most)."""
    ns = list(ns)
    cmap = colormaps[SIZE_CMAP]
    if len(ns) == 1:
        return [to_hex(cmap(0.3))]
    return [to_hex(cmap(0.85 - 0.75 * k / (len(ns) - 1))) for k in range(len(ns))]
