"""The frame of every figure: its creation in the project's style, its titles, its saving.

The figure functions of :mod:`encircle.outputs` (and of :mod:`encircle.studies.robustness`)
build a :class:`matplotlib.figure.Figure` directly with :func:`new_figure`, not through
``pyplot``: no global state, no GUI backend, safe in a batch run. Each is wrapped in
:func:`styled`, which applies the project's rc settings (:data:`STYLE`) while it draws.
Titles follow one pattern: :func:`suptitle` prefixes the figure's title with the label the
report gives it (``"Figure 4"``), so that a PNG names its figure when seen on its own;
:func:`panel_title` letters the panels; :func:`run_name` names a paper run and
:func:`run_title` titles a run with the law that ran and its conditions.
:func:`save_figure` writes a figure in several formats with reproducible metadata.
"""

from __future__ import annotations

import functools
import re
import textwrap
from pathlib import Path

from matplotlib import rc_context
from matplotlib.figure import Figure

from encircle.outputs.style import RC, tau_label
from encircle.run.describe import conditions, law_text

__all__ = ["STYLE", "styled", "new_figure", "suptitle", "panel_title", "run_name",
           "run_title", "save_figure"]

#: rc settings applied inside every figure function (:data:`encircle.outputs.style.RC`)
STYLE = RC


def styled(fn):
    """Decorate a figure function so that it draws under the project's rc settings.

    Parameters
    ----------
    fn : callable
        A function drawing a figure (or into axes).

    Returns
    -------
    callable
        ``fn``, run inside ``matplotlib.rc_context(STYLE)``: the settings hold while the
        figure is built and are restored after, so nothing global changes.
    """
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with rc_context(STYLE):
            return fn(*args, **kwargs)
    return wrapper


def new_figure(figsize, layout="constrained") -> Figure:
    """A new :class:`matplotlib.figure.Figure`, without ``pyplot``.

    Parameters
    ----------
    figsize : (float, float)
        Width and height in inches.
    layout : str
        Matplotlib layout engine (default ``"constrained"``).

    Returns
    -------
    matplotlib.figure.Figure
    """
    return Figure(figsize=figsize, layout=layout)


def suptitle(fig, label, text, **kw):
    """Figure title, prefixed with ``label`` (e.g. ``"Figure 4"``) when given.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    label : str or None
        The report's label of the figure; None or empty for none.
    text : str
        The title.
    **kw
        Passed to :meth:`matplotlib.figure.Figure.suptitle`.
    """
    fig.suptitle(f"{label}: {text}" if label else text, **kw)


def panel_title(ax, letter, text):
    """Title ``(letter) text`` at the left of the axes ``ax``: the panels of a figure.

    Parameters
    ----------
    ax : matplotlib Axes
    letter : str
        The panel's letter, ``"a"``, ``"b"``, ...
    text : str
        What the panel shows.
    """
    ax.set_title(f"({letter}) {text}", loc="left")


def run_name(result) -> str:
    """``'set A, τ = −0.1'`` for the paper's run names (``'A tau=-0.1'``), else the name.

    A changed paper scenario keeps what its name says changed (``'A tau=-0.1 [R=250]'`` is
    ``'set A, τ = −0.1 [R=250]'``, :meth:`encircle.model.scenario.Scenario.replace`); a
    name whose ``tau`` is not the run's is shown as it is.

    Parameters
    ----------
    result : Result
        A run; its ``params["name"]`` (and ``params["tau"]``) are read.

    Returns
    -------
    str
        The name to put in a title (empty when the run has none).
    """
    name = str(result.params.get("name", ""))
    m = re.match(r"^\s*([A-Za-z0-9_]+)\s+tau\s*=\s*([-+]?[0-9.]+(?:[eE][-+]?[0-9]+)?)(.*)$",
                 name)
    tau = result.params.get("tau")
    try:
        same = tau is not None and float(m.group(2)) == float(tau) if m else False
    except ValueError:  # "1.2.3": not a number, not a paper name
        same = False
    if same:
        return f"set {m.group(1)}, " + tau_label(tau) + m.group(3).rstrip()
    return name


def run_title(result, width: int = 120, detail: bool = True) -> str:
    """The title of a run's figure: its name (:func:`run_name`), the law that ran with its
    own parameters (:func:`encircle.run.describe.law_text`) and, on a line below, the
    conditions that were not ideal (:func:`encircle.run.describe.conditions`).

    Parameters
    ----------
    result : Result
        A run (simulated or loaded: only ``params`` is read).
    width : int
        Lines are wrapped at this many characters.
    detail : bool
        Each condition with its values (``"messages: every 0.1 s, 20 % lost"``); False:
        by name only (``"messages"``), for a title with little room.

    Returns
    -------
    str
        ``"set A, τ = −0.1: fractional law (τ = −0.1, k₁ = 1 s⁻², k₂ = 1.6 s⁻¹; α₁ = 0.8,
        α₂ = 0.8889)"``, with ``"\\nconditions: messages: every 0.1 s, ..."`` when some are not
        ideal.
    """
    name, law = run_name(result), law_text(result.params)
    head = f"{name}: {law}" if name and law else (name or law)
    lines = textwrap.wrap(head, width) or [""]
    line = ""
    for k, (what, text) in enumerate(conditions(result.params)):
        # a line breaks between conditions, never inside one (unless it alone is too long)
        item = ("conditions: " if k == 0 else "") + (f"{what}: {text}" if detail else what)
        sep = "; " if detail else ", "
        if line and len(line) + 2 + len(item) > width:
            lines.append(line + sep.strip())
            line = item
        else:
            line = f"{line}{sep}{item}" if line else item
    if line:
        lines += textwrap.wrap(line, width)
    return "\n".join(lines)


def save_figure(fig: Figure, stem, formats=("png", "pdf"), dpi=150) -> list[Path]:
    """Write ``fig`` as ``stem.<fmt>`` for each format; returns the paths.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    stem : str or Path
        File path without the extension; its folder is created if missing.
    formats : sequence of str
        Matplotlib formats, e.g. ``("png", "pdf")``.
    dpi : int
        Raster resolution.

    Returns
    -------
    list of Path
        The files written, in the order of ``formats``.
    """
    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    out = []
    for k, fmt in enumerate(formats):
        p = stem.with_name(stem.name + "." + fmt)
        fig.savefig(p, dpi=dpi, format=fmt, metadata=_metadata(fmt))
        if k == 0 and len(formats) > 1:
            # the layout is solved at the first save; the other formats reuse it
            fig.set_layout_engine("none")
        out.append(p)
    return out


def _metadata(fmt):
    # no date in the PDF: the same figure gives the same file
    if fmt == "png":
        return {"Software": "encircle"}
    if fmt == "pdf":
        return {"Creator": "encircle", "CreationDate": None}
    return None
