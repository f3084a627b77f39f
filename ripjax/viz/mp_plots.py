"""MP against the pendulum start, one small panel per pole set (the report's sweep figures)."""

from __future__ import annotations

import numpy as np

__all__ = ["plot_mp_panels"]


def plot_mp_panels(angles, mp: dict, caught: dict, *, title: str = "", reference: str = "C2", ncols: int = 2):
    """MP against the start, one small panel per pole set, so that curves which coincide (MP = |x2(0)|
    for every held pendulum start) are still told apart: each panel shades where its set caught
    (green), held only (orange) and fell (grey), names its held and caught intervals, and shows
    ``reference`` (C2) in grey behind it."""
    from ..metrics import FAIL_ANGLE, held_interval
    from .plots import _OUTCOME_COLORS, CAUGHT, FELL, HELD_NOT_CAUGHT, _runs, new_figure

    v = np.asarray(angles, dtype=float)
    names = list(mp)
    n = len(names)
    ncols = min(ncols, n)
    nrows = -(-n // ncols)
    fig = new_figure((4.9 * ncols, 2.8 * nrows + 0.7))
    axes = np.asarray(fig.subplots(nrows, ncols, squeeze=False, sharex=True, sharey=True)).ravel()
    half = np.diff(v).min() / 2 if v.size > 1 else 0.5
    for ax, name in zip(axes, names, strict=False):
        m = np.asarray(mp[name], dtype=float)
        held = m < FAIL_ANGLE
        ok = np.asarray(caught[name], dtype=bool) & held
        for mask, key in ((ok, CAUGHT), (held & ~ok, HELD_NOT_CAUGHT), (~held, FELL)):
            for a, b in _runs(mask):
                ax.axvspan(v[a] - half, v[b - 1] + half, color=_OUTCOME_COLORS[key], alpha=0.45, lw=0)
        if reference in mp and name != reference:
            r = np.asarray(mp[reference], dtype=float)
            ax.plot(v, np.where(r < FAIL_ANGLE, r, np.nan), color="0.55", lw=1.0, ls="--")
        ax.plot(v, np.where(held, m, np.nan), color="black", lw=1.6)
        iv, ivc = held_interval(v, held), held_interval(v, ok)
        text = ("falls near 0" if iv is None else "held everywhere" if held.all() else
                f"held [{iv[0]:.2f}, {iv[1]:.2f}]")
        text += "" if ivc is None else f", caught [{ivc[0]:.2f}, {ivc[1]:.2f}]"
        ax.set_title(f"{name}\n{text}", fontsize=10)
        ax.axhline(FAIL_ANGLE, color="0.3", lw=0.8, ls=":")
        ax.set_ylim(0, 1.15 * FAIL_ANGLE)
        ax.grid(True, alpha=0.3)
        ax.tick_params(labelsize=9)
    for ax in axes[n:]:
        ax.set_visible(False)
    for ax in axes[(nrows - 1) * ncols:]:
        ax.set_xlabel("x2(0) [rad]", fontsize=9)
    for ax in axes[::ncols]:
        ax.set_ylabel("MP [rad]", fontsize=9)
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles = [Line2D([], [], color="black", lw=1.6, label="MP of the held starts"),
               Line2D([], [], color="0.55", lw=1.0, ls="--", label=f"{reference}, for comparison"),
               Line2D([], [], color="0.3", lw=0.8, ls=":", label="MP = π (fell)"),
               *(Patch(color=_OUTCOME_COLORS[k], alpha=0.45, label=t) for k, t in
                 ((CAUGHT, "caught"), (HELD_NOT_CAUGHT, "held, not caught"), (FELL, "fell")))]
    fig.legend(handles=handles, loc="outside lower center", ncol=3, fontsize=9, frameon=False)
    if title:
        fig.suptitle(title, fontsize=11)
    return fig
