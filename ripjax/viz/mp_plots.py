"""MP (eq. 27) against the start: a few starts as markers (Figs. 11 and 13, :func:`plot_mp_sweep`), a dense
line of starts with one outcome strip per controller (:func:`plot_mp_lines`), and one small panel per pole
set (the report's sweeps, :func:`plot_mp_panels`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from ..closed_loop import FAIL_ANGLE
from .style import FAIL_COLOR, _axis_label, _colors, _runs, new_figure

if TYPE_CHECKING:
    from collections.abc import Iterable

    from matplotlib.figure import Figure
    from numpy.typing import ArrayLike

__all__ = ["plot_mp_sweep", "plot_mp_lines", "plot_mp_panels"]

_MP_LABEL = r"MP $=\max_t |x_2(t)|$ [rad]"
_HIGHLIGHT_COLORS = ["tab:green", "tab:purple", "tab:orange"]


def _finish_mp_axes(ax, axis: str, title: str, log: bool) -> None:
    """Scale, labels, title and grid shared by the MP-against-start plots."""
    if log:
        ax.set_yscale("log")
    ax.set_xlabel(_axis_label(axis))
    ax.set_ylabel(_MP_LABEL)
    ax.set_title(title)
    ax.grid(True, alpha=0.3)




def _coincide(mp: dict) -> list:
    """Pairs of controllers whose held MP values are the same wherever both hold (3+ common starts)."""
    names = list(mp)
    pairs = []
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            va, vb = np.asarray(mp[a], float), np.asarray(mp[b], float)
            both = (va < FAIL_ANGLE) & (vb < FAIL_ANGLE)
            if both.sum() >= 3 and np.allclose(va[both], vb[both], rtol=1e-3, atol=1e-6):
                pairs.append((a, b))
    return pairs


def plot_mp_sweep(angles: ArrayLike, mp: dict, axis: str, *, title: str = "", highlight: Iterable[float] = (),
                  highlight_labels: list[str] | None = None, log: bool = False) -> Figure:
    """MP (eq. 27) against the initial angle, one marker series per controller (Figs. 11 and 13).

    Held starts (MP < pi) are markers joined by thin lines (never across a fall); starts where the
    pendulum fell are crosses in a band above the line MP = pi (their MP lies between pi and 2 pi:
    the run stops counting at 2 pi).  Markers shrink from one controller to the next, so equal values
    stay visible (a note says when two controllers coincide).

    Args:
        angles: (N,) starts along ``axis``.
        mp: ``{name: (N,) MP}``.
        axis: ``"x1"``..``"x4"`` (for the label).
        highlight: starts to ring (the starts of the response figures), each in its own colour,
            explained in the legend by ``highlight_labels`` (default: "start d = ... rad").
        log: a log y-axis (default: linear; the fallen starts sit in their band either way).
    """
    fig = new_figure((7.4, 4.8))
    ax = fig.add_subplot()
    angles = np.asarray(angles, dtype=float)
    vals = {n: np.asarray(v, dtype=float) for n, v in mp.items()}
    allv = np.concatenate(list(vals.values()))
    any_fell = bool((allv >= FAIL_ANGLE).any())
    colors = _colors(vals)
    n = len(vals)
    band_lo, band_hi = FAIL_ANGLE * 1.02, FAIL_ANGLE * 1.22
    handles = []
    placed = {}
    for i, (name, v) in enumerate(vals.items()):
        c = colors[name]
        held = v < FAIL_ANGLE
        ms = max(9.0 - 3.5 * i, 3.5)
        filled = i > 0
        for a, b in _runs(held):
            ax.plot(angles[a:b], v[a:b], "-", color=c, lw=0.9, alpha=0.6)
        ax.plot(angles[held], v[held], "o", ms=ms, color=c, mfc=c if filled else "none", mew=1.3)
        y = np.where(held, v, band_lo + (band_hi - band_lo) * (i + 0.5) / n)
        placed[name] = y
        if (~held).any():
            ax.plot(angles[~held], y[~held], "x", color=c, ms=7, mew=1.6)
        handles.append(Line2D([], [], color=c, marker="o", ms=ms, mfc=c if filled else "none", lw=0.9,
                              label=f"{name}: held (MP < π)"))
        if (~held).any():
            handles.append(Line2D([], [], color=c, marker="x", ms=7, mew=1.6, ls="none",
                                  label=f"{name}: fell (MP ≥ π)"))
    labels = list(highlight_labels or [f"start {h:g} rad" for h in highlight])
    for j, h in enumerate(highlight):
        k = int(np.argmin(np.abs(angles - h)))
        col = _HIGHLIGHT_COLORS[j % len(_HIGHLIGHT_COLORS)]
        for y in placed.values():
            ax.plot(angles[k], y[k], "o", ms=15, mfc="none", mew=1.8, color=col)
        handles.append(Line2D([], [], color=col, marker="o", ms=12, mfc="none", mew=1.8, ls="none",
                              label=labels[j]))
    if any_fell:
        ax.axhspan(FAIL_ANGLE, band_hi * 1.02, color=FAIL_COLOR, alpha=0.07, lw=0)
        ax.axhline(FAIL_ANGLE, color=FAIL_COLOR, ls="--", lw=1.2)
        ax.text(angles.min(), FAIL_ANGLE * 1.005, " MP = π: the pendulum fell (crosses: MP between π and 2π)",
                color=FAIL_COLOR, fontsize=8, va="bottom", ha="left")
        ax.set_ylim(top=band_hi * 1.02)
        if not log:
            ax.set_ylim(bottom=0)
    else:
        ax.text(0.5, 0.97, f"no start fell: every MP < π (highest {allv.max():.3g} rad; the line MP = π is "
                "off this scale)", transform=ax.transAxes, ha="center", va="top", fontsize=8, color="0.3")
    for a, b in _coincide(vals):
        ax.text(0.5, 0.5 if any_fell else 0.91, f"{a} and {b} coincide wherever both hold (markers drawn smaller "
                "for each next controller)", transform=ax.transAxes, ha="center", va="top", fontsize=8, color="0.3")
    _finish_mp_axes(ax, axis, title, log)
    fig.legend(handles=handles, loc="outside lower center", ncol=min(3, len(handles)), fontsize=8, frameon=False)
    return fig


def plot_mp_lines(values: ArrayLike, mp: dict, axis: str, *, title: str = "", log: bool = False,
                  caught: dict | None = None) -> Figure:
    """MP against a dense line of starts (a sweep of many points), one curve per controller.

    Top: MP of the held starts (a gap where the pendulum fell), the line MP = pi if any fell.  Below:
    one strip per controller along the same axis, in the controller's colour where it held (pale where
    held but not caught, if ``caught`` is given) and grey where it fell, with the held interval around
    0 in the legend: where two controllers' held curves coincide (MP = |x2(0)| for a pendulum sweep)
    the strips still tell them apart.

    Args:
        values: (N,) starts along ``axis``, ascending.
        mp: ``{name: (N,) MP}``.
        axis: ``"x1"``..``"x4"`` (for the label).
        log: as in :func:`plot_mp_sweep`.
        caught: optional ``{name: (N,) bool}`` (held and settled at t_f, from :func:`ripjax.metrics.verdicts`).
    """
    v = np.asarray(values, dtype=float)
    vals = {n: np.asarray(m, dtype=float) for n, m in mp.items()}
    n = len(vals)
    fig = new_figure((7.4, 4.6 + 0.32 * n))
    top, strip = fig.subplots(2, 1, sharex=True, height_ratios=[4.0, 0.45 * n + 0.3])
    allv = np.concatenate(list(vals.values()))
    colors = _colors(vals)
    handles = []
    half = np.diff(v).min() / 2 if v.size > 1 else 0.5
    for i, (name, m) in enumerate(vals.items()):
        c = colors[name]
        held = m < FAIL_ANGLE
        ok = np.asarray(caught[name], dtype=bool) & held if caught is not None else held
        lw = 1.2 + 1.4 * (n - 1 - i) / max(n - 1, 1) if n > 1 else 1.6
        top.plot(v, np.where(held, m, np.nan), "-", color=c, lw=lw)
        row = n - 1 - i
        for mask, kw in ((ok, dict(color=c)), (held & ~ok, dict(color=c, alpha=0.35)), (~held, dict(color="0.82"))):
            for a, b in _runs(mask):
                strip.fill_between([v[a] - half, v[b - 1] + half], row + 0.12, row + 0.88, lw=0, **kw)
        iv = _held_interval(v, held)
        text = "falls at the start nearest 0" if iv is None else (
            "held everywhere" if held.all() else f"held on [{iv[0]:.3g}, {iv[1]:.3g}]")
        if caught is not None:
            ivc = _held_interval(v, ok)
            text += "; not caught at 0" if ivc is None else f", caught on [{ivc[0]:.3g}, {ivc[1]:.3g}]"
        handles.append(Line2D([], [], color=c, lw=lw, label=f"{name}: {text}"))
    strip.set_yticks(np.arange(n) + 0.5, list(reversed(list(vals))), fontsize=8)
    strip.set_ylim(0, n)
    strip.set_xlim(v.min(), v.max())
    strip.grid(True, axis="x", alpha=0.3)
    strip_key = "strips: full colour caught, pale held only, grey fell" if caught is not None else \
        "strips: colour held, grey fell (MP ≥ π)"
    handles.append(Patch(color="0.82", label=strip_key))
    if (allv >= FAIL_ANGLE).any():
        top.axhline(FAIL_ANGLE, color=FAIL_COLOR, ls="--", lw=1.2)
        handles.append(Line2D([], [], color=FAIL_COLOR, ls="--", lw=1.2, label="MP = π (the pendulum fell)"))
    _finish_mp_axes(top, axis, title, log)
    top.set_xlabel("")
    strip.set_xlabel(_axis_label(axis))
    fig.legend(handles=handles, loc="outside lower center", ncol=2 if n < 4 else 1, fontsize=8, frameon=False)
    return fig


def _held_interval(values, ok):
    from ..metrics import held_interval

    return held_interval(values, ok)


def plot_mp_panels(angles: ArrayLike, mp: dict, caught: dict, *, title: str = "", reference: str = "C2",
                   ncols: int = 2) -> Figure:
    """MP against the start, one small panel per pole set, so that curves which coincide (MP = |x2(0)|
    for every held pendulum start) are still told apart: each panel shades where its set caught
    (green), held only (orange) and fell (grey), names its held and caught intervals, and shows
    ``reference`` (C2) in grey behind it."""
    from ..metrics import FAIL_ANGLE, Category, held_interval
    from .regions import _OUTCOME_COLORS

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
        for mask, key in ((ok, Category.CAUGHT), (held & ~ok, Category.HELD), (~held, Category.FELL)):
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
                 ((Category.CAUGHT, "caught"), (Category.HELD, "held, not caught"), (Category.FELL, "fell")))]
    fig.legend(handles=handles, loc="outside lower center", ncol=3, fontsize=9, frameon=False)
    if title:
        fig.suptitle(title, fontsize=11)
    return fig
