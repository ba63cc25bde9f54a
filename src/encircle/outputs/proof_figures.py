"""The proof's key step, measured: Lemma 1's residual function and the residual ``r_s``
against the homogeneous part ``F`` along the paper's runs.

=============================  ========================================================
:func:`fig_lemma1`             Lemma 1's residual function and its bound
:func:`fig_proof_terms`        ``||r_s||`` against ``||F||`` and ``||(L_n+B_n)^-1||`` per run
=============================  ========================================================

Both take the ``xarray.Dataset`` built by :mod:`encircle.outputs.report` (whose schema each
states) and ``label=None``, a prefix for the title.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from encircle.paper.scenarios import eq
from encircle.outputs.figure import new_figure, panel_title, styled, suptitle
from encircle.outputs.style import WARNING_COLOR, tau_color, tau_label
from encircle.outputs.ticks import log_ticks

__all__ = ["fig_lemma1", "fig_proof_terms"]


@styled
def fig_lemma1(ds, *, label=None) -> Figure:
    """Lemma 1 (``eqn:funcResidue``, ``ineq:err3``): ``f_bar(r)`` and its bound.

    Panel (a) draws the function and the bound per power, panel (b) the power a bound
    needs (``alpha = 1 - log2(1 + eps)``) with the paper's powers on it.

    Parameters
    ----------
    ds : xarray.Dataset, dims (power, r) and (eps,)
        As built by :func:`encircle.outputs.report.data_lemma1`: ``f`` (``power``, ``r``) for the
        paper's fractional powers (coords ``alpha``, ``tau``, ``which``), ``bound``
        (``power``) = ``2^(1-alpha) - 1``, ``f_max`` (``power``) the largest value on the
        grid, and ``alpha_of_eps`` (``eps``) = ``1 - log2(1 + eps)``.
    """
    fig = new_figure((11.0, 4.1))
    ax, bx = fig.subplots(1, 2, width_ratios=[1.35, 1.0])
    r = ds["r"].values
    for k in range(ds.sizes["power"]):
        sel = ds.isel(power=k)
        a = float(sel["alpha"])
        tau = float(sel["tau"])
        which = str(sel["which"].values)
        col = tau_color(tau)
        ls = "-" if which == "alpha1" else (0, (5, 2))
        ax.plot(r, sel["f"].values, color=col, ls=ls,
                label=rf"$\{which[:-1]}_{which[-1]}$ = {a:.3g} ({tau_label(tau)})")
        ax.axhline(float(sel["bound"]), color=col, ls=ls, lw=0.8, alpha=0.7)
        ax.annotate(f"bound {float(sel['bound']):.3f}", xy=(r[-1], float(sel["bound"])),
                    xytext=(-2, 2), textcoords="offset points", ha="right", va="bottom",
                    fontsize=7, color=col)
    ax.axvline(1.0, color="0.6", lw=0.6)
    ax.set_xscale("log")
    log_ticks(ax, "x")
    ax.set_xlim(r[0], r[-1])
    ax.set_ylim(bottom=0)
    ax.set_xlabel(r"$r = |p_j - p_t| / |p_i - p_t|$")
    ax.set_ylabel(r"$\bar f(r)$")
    ax.legend(fontsize=7.5, loc="upper left")
    panel_title(ax, "a", r"residual function and its bound $2^{1-\alpha} - 1$ (thin lines)")
    eps = ds["eps"].values
    bx.plot(eps, ds["alpha_of_eps"].values, color="k", lw=1.4,
            label=r"$\alpha = 1 - \log_2(1 + \epsilon)$")
    for k in range(ds.sizes["power"]):
        sel = ds.isel(power=k)
        a, b, fm = float(sel["alpha"]), float(sel["bound"]), float(sel["f_max"])
        col = tau_color(float(sel["tau"]))
        bx.plot(b, a, "o", color=col, ms=6, zorder=5)
        bx.plot(fm, a, "D", mfc="white", mec=col, ms=5, zorder=5)
        bx.plot([fm, b], [a, a], color=col, lw=0.8)
    bx.plot([], [], "o", color="0.3", label=r"bound $\epsilon = 2^{1-\alpha} - 1$")
    bx.plot([], [], "D", mfc="white", mec="0.3", label=r"measured $\max_r \bar f(r)$")
    bx.set_xlabel(r"$\epsilon$ (guaranteed bound on $\bar f$)")
    bx.set_ylabel(r"power $\alpha$")
    bx.set_xlim(0, eps[-1])
    bx.legend(fontsize=7.5, loc="upper right")
    panel_title(bx, "b", r"power needed for a bound $\epsilon$; the paper's powers")
    suptitle(fig, label, f"Lemma 1: the residual function of {eq('eqn:funcResidue')} for the paper's fractional "
                r"powers ($\tau$ < 0)")
    return fig


@styled
def fig_proof_terms(ds, *, t_max=40.0, label=None) -> Figure:
    """The residual ``r_s`` against the homogeneous part ``F`` (``eqn:NLerrSP``) along the
    runs, and ``||(L_n+B_n)^-1||`` against the paper's bound 1 (``eqn:normMat``).

    Parameters
    ----------
    ds : xarray.Dataset, dims (run, time)
        As built by :func:`encircle.outputs.report.data_proof_terms`: ``F_norm``, ``r_s_norm``,
        ``ratio`` (NaN where ``F`` is negligible), ``inv_norm`` over (``run``, ``time``),
        with coords ``set`` and ``tau`` on ``run``; attr ``paper_bound``.
    """
    sets = list(dict.fromkeys(ds["set"].values.tolist()))
    fig = new_figure((11.0, 8.4))
    axes = fig.subplots(3, len(sets), sharex=True, squeeze=False)
    t = ds["time"].values
    for c, s in enumerate(sets):
        runs = [k for k in range(ds.sizes["run"]) if ds["set"].values[k] == s]
        for k in runs:
            sel = ds.isel(run=k)
            tau = float(sel["tau"])
            col = tau_color(tau)
            axes[0, c].plot(t, np.maximum(sel["F_norm"].values, 1e-14), color=col, lw=1.2,
                            label=tau_label(tau))
            if tau != 0.0:
                axes[0, c].plot(t, np.maximum(sel["r_s_norm"].values, 1e-14), color=col,
                                lw=1.0, ls=(0, (3, 1.5)))
                axes[1, c].plot(t, sel["ratio"].values, color=col, lw=1.2, label=tau_label(tau))
            axes[2, c].plot(t, sel["inv_norm"].values, color=col, lw=1.2, label=tau_label(tau))
        axes[0, c].set_yscale("log")
        log_ticks(axes[0, c])
        axes[0, c].set_ylim(1e-6, None)
        axes[0, c].set_ylabel(r"$\|F\|$ (solid), $\|r_s\|$ (dashed) (m/s$^2$)")
        panel_title(axes[0, c], "abcdef"[c], f"set {s}: homogeneous part and residual")
        axes[1, c].set_yscale("log")
        log_ticks(axes[1, c])
        axes[1, c].axhline(0.1, color="0.4", lw=0.8, ls=":")
        axes[1, c].axhline(1.0, color=WARNING_COLOR, lw=0.8, ls=":")
        axes[1, c].text(1.0, 0.1, "0.1  ", transform=axes[1, c].get_yaxis_transform(),
                        ha="right", va="bottom", fontsize=7, color="0.3")
        axes[1, c].text(1.0, 1.0, r"1: $\|r_s\| = \|F\|$  ",
                        transform=axes[1, c].get_yaxis_transform(), ha="right", va="bottom",
                        fontsize=7, color=WARNING_COLOR)
        axes[1, c].set_ylim(1e-3, 2.0)
        axes[1, c].set_ylabel(r"$\|r_s\| / \|F\|$")
        panel_title(axes[1, c], "abcdef"[len(sets) + c],
                    rf"set {s}: ratio where $\|F\|$ > {ds.attrs.get('f_floor', 1e-3):g} max")
        axes[2, c].axhline(ds.attrs.get("paper_bound", 1.0), color="k", lw=1.2, ls="--",
                           label=f"paper's bound ({eq('eqn:normMat')})")
        axes[2, c].set_ylim(0, 1.1 * float(np.nanmax(ds["inv_norm"].values)))
        axes[2, c].set_ylabel(r"$\|(L_n + B_n)^{-1}\|_2$")
        axes[2, c].set_xlabel("t (s)")
        panel_title(axes[2, c], "abcdef"[2 * len(sets) + c],
                    f"set {s}: true inverse norm vs the paper's bound 1")
        for ax in axes[:, c]:
            ax.set_xlim(t[0], min(t[-1], t_max) if t_max else t[-1])
    axes[0, 0].legend(fontsize=7.2, ncols=2, loc="upper right")
    axes[2, 0].legend(fontsize=7.2, ncols=2, loc="center right")
    suptitle(fig, label, rf"The proof's key step measured: $\dot Z = F(Z) + R(Z)$ ({eq('eqn:NLerrSP1')}), "
                r"$r_s = -[(L_n+B_n)\otimes I_2]^{-1}(k_1\xi_1 + k_2\xi_2)$")
    return fig
