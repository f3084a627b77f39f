"""Arm angle, pendulum angle and motor voltage against time (the paper's Figs. 12 and 14): a run is drawn
up to its fall, faded a moment after it, and the scales come from the runs that held."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from matplotlib.lines import Line2D

from ..closed_loop import FAIL_ANGLE, HELD
from ..errors import InputError
from .style import FAIL_COLOR, _colors, new_figure

if TYPE_CHECKING:
    from matplotlib.figure import Figure
    from numpy.typing import ArrayLike

__all__ = ["Run", "plot_responses", "run_arrays"]

_UNITS = ("rad", "rad", "V")
_FALL_TAIL_S = 0.25
"""How long a fallen run is drawn (faded) after its fall."""


class Run(NamedTuple):
    """One run to draw, with its fall time given by the caller (viz derives none, issue 19 item 3).

    Attributes:
        x: (T, 4) the state on the time grid.
        u: (T,) the input on the time grid.
        event_time: when the run fell or blew up (s), as the library's verdict says (a
            :class:`~ripjax.trajectory.Trajectory`'s or :class:`~ripjax.metrics.Verdicts`' ``event_time``,
            :func:`ripjax.rig.rig_verdicts` for a rig trace); ``None`` or NaN: it held.
    """

    x: Any
    u: Any
    event_time: float | None


def run_arrays(run: Any, t: ArrayLike) -> tuple[np.ndarray, np.ndarray, float | None]:
    """``(x, u, event_time)`` of a run given as a :class:`~ripjax.trajectory.Trajectory` (its verdict and
    ``event_time``) or a :class:`Run` / ``(x, u, event_time)`` triple, checked against the time grid ``t``:
    ``x`` of shape (T, 4), ``u`` (T,), ``event_time`` a time on the grid's span or ``None`` / NaN (held,
    returned as ``None``).  The fall time is the caller's, never derived from ``x``: an ``(x, u)`` pair is
    refused with an :class:`~ripjax.errors.InputError`."""
    t = np.asarray(t, dtype=float)
    if hasattr(run, "verdict") and hasattr(run, "event_time"):  # a Trajectory
        x, u, ev = run.x, run.u, (math.nan if int(np.asarray(run.verdict)) == HELD else run.event_time)
    elif isinstance(run, tuple) and len(run) == 3:
        x, u, ev = run
    elif isinstance(run, tuple) and len(run) == 2:
        raise InputError("a run to draw must be a Trajectory or Run(x, u, event_time) with the library's fall "
                         "time (None if it held), got an (x, u) pair: viz does not derive fall times")
    else:
        raise InputError(f"a run to draw must be a Trajectory or Run(x, u, event_time), got {type(run).__name__}")
    x, u = np.asarray(x, dtype=float), np.asarray(u, dtype=float)
    if x.shape != (t.size, 4) or u.shape != (t.size,):
        raise InputError(f"a run on {t.size} time points needs x of shape ({t.size}, 4) and u of shape "
                         f"({t.size},), got {x.shape} and {u.shape}")
    ev = None if ev is None else _time(ev)
    ev = None if ev is None or math.isnan(ev) else ev
    if ev is not None and not t[0] <= ev <= t[-1]:
        raise InputError(f"event_time must lie on the time grid [{t[0]:g}, {t[-1]:g}] s (or be None: held), "
                         f"got {ev:g}")
    return x, u, ev


def _time(value: Any) -> float:
    a = np.asarray(value)
    if a.shape != () or not (np.issubdtype(a.dtype, np.floating) or np.issubdtype(a.dtype, np.integer)):
        raise InputError(f"event_time must be a number of seconds, NaN or None, got {value!r:.80}")
    return float(a)


def _span(arrays, pad=0.08, floor=1e-3):
    lo = min(float(np.nanmin(a)) for a in arrays)
    hi = max(float(np.nanmax(a)) for a in arrays)
    width = max(hi - lo, floor)
    return lo - pad * width, hi + pad * width


def plot_responses(t: ArrayLike, trajectories: dict, starts: list[str], *, title: str = "",
                   u_max: float | None = None) -> Figure:
    """Arm angle, pendulum angle and motor voltage against time (Figs. 12 and 14).

    Args:
        t: (T,) time grid.
        trajectories: ``{name: [run per start]}``; a run is a :class:`~ripjax.trajectory.Trajectory` or a
            :class:`Run` ``(x (T, 4), u (T,), event_time)`` (see :func:`run_arrays`): its ``event_time``
            marks the fall, as given (viz derives no fall time).
        starts: the column titles, one per start.
        u_max: the voltage limit to draw (dotted), or ``None``.

    A run that fell is drawn solid up to its fall, faded for a quarter second after it, and then
    not at all; a red cross and "fell at t = ..." mark the fall.  The scales come from the runs that
    held (from the part before the fall when none held), so a fallen run's spin never flattens the
    others; the pendulum panel shows +/- pi (the fall level) when a run fell.
    """
    ncol = len(starts)
    fig = new_figure((max(5.2 * ncol, 8.0), 7.8))
    axes = np.asarray(fig.subplots(3, ncol, sharex=True, squeeze=False))
    t = np.asarray(t, dtype=float)
    names = list(trajectories)
    colors = _colors(names)
    any_fell_anywhere = False
    for col, start in enumerate(starts):
        parts = {n: run_arrays(trajectories[n][col], t) for n in names}
        fell_any = any(p[2] is not None for p in parts.values())
        any_fell_anywhere |= fell_any
        column = axes[:, col]
        _draw_runs(column, t, parts, colors)
        _scale_column(column, t, parts, u_max, fell_any)
        _mark_limits(column, t, u_max, fell_any)
        column[0].set_title(start)
        column[2].set_xlabel("time [s]")
        column[2].set_xlim(t[0], t[-1])
        for r in range(3):
            column[r].grid(True, alpha=0.3)
    _label_and_legend(fig, axes, names, colors, any_fell_anywhere, ncol, title)
    return fig


def _draw_runs(column, t, parts: dict, colors: dict) -> None:
    """One start's runs (``{name: (x, u, fall time)}``) in its column of three panels: solid up to the
    fall, faded for :data:`_FALL_TAIL_S` after it, a red cross and a note at the fall."""
    for name, (x, u, ev) in parts.items():
        c = colors[name]
        series = (x[:, 0], x[:, 1], u)
        valid = t <= (math.inf if ev is None else ev)
        tail = (t >= (ev or 0.0)) & (t <= (ev or 0.0) + _FALL_TAIL_S) if ev is not None else np.zeros_like(valid)
        for r, y in enumerate(series):
            column[r].plot(t[valid], y[valid], color=c, lw=1.5)
            if ev is not None:
                column[r].plot(t[tail], y[tail], color=c, lw=1.0, alpha=0.3)
                k = int(np.argmax(t >= ev))
                column[r].axvline(ev, color=c, ls=":", lw=0.9)
                column[r].plot([t[k]], [y[k]], "x", color=FAIL_COLOR, ms=9, mew=2, zorder=5, clip_on=True)
        if ev is not None:
            left = ev < 0.75 * t[-1]
            column[1].annotate(f"{name} fell at t = {ev:.2f} s", xy=(ev, 0.62), xycoords=("data", "axes fraction"),
                               xytext=(5 if left else -5, 0), textcoords="offset points", color=c, fontsize=8,
                               ha="left" if left else "right", va="center",
                               bbox=dict(boxstyle="round,pad=0.2", fc="white", ec="none", alpha=0.85))


def _scale_column(column, t, parts: dict, u_max, fell_any: bool) -> None:
    """Each panel's scale from the runs that held (from the part before the fall when none held), +/- pi
    on the pendulum panel when a run fell, and a note for a run off that scale before its fall."""
    held_parts = [p for p in parts.values() if p[2] is None]
    scale_parts = held_parts or [(x[t <= ev], u[t <= ev], ev) for x, u, ev in parts.values()]
    for r, idx in enumerate((0, 1, None)):
        arrays = [p[1] if idx is None else p[0][:, idx] for p in scale_parts]
        if r == 2 and u_max is not None:
            arrays.append(np.array([-u_max, u_max]))
        lo, hi = _span(arrays)
        if r == 1 and fell_any:
            lo, hi = min(lo, -1.15 * FAIL_ANGLE), max(hi, 1.15 * FAIL_ANGLE)
        column[r].set_ylim(lo, hi)
        notes = []
        for name, (x, u, ev) in parts.items():
            y = (u if idx is None else x[:, idx])[t <= (math.inf if ev is None else ev)]
            if y.size and (y.min() < lo or y.max() > hi):
                notes.append(f"{name} off scale before its fall: {y.min():.3g} to {y.max():.3g} {_UNITS[r]}")
        if notes:
            column[r].text(0.99, 0.03, "\n".join(notes), transform=column[r].transAxes, ha="right",
                           va="bottom", fontsize=7, color="0.25",
                           bbox=dict(boxstyle="round,pad=0.25", fc="white", ec="0.8", alpha=0.9))


def _mark_limits(column, t, u_max, fell_any: bool) -> None:
    """The fall level +/- pi (when a run fell) and the voltage limit (dotted), labelled at the right."""
    if fell_any:
        for s in (1, -1):
            column[1].axhline(s * FAIL_ANGLE, color=FAIL_COLOR, ls="--", lw=0.8)
        column[1].text(t[-1], FAIL_ANGLE, "+π: fell ", color=FAIL_COLOR, fontsize=8, ha="right", va="bottom")
        column[1].text(t[-1], -FAIL_ANGLE, "−π: fell ", color=FAIL_COLOR, fontsize=8, ha="right", va="top")
    if u_max is not None:
        for s in (1, -1):
            column[2].axhline(s * u_max, color="gray", ls=":", lw=0.8)
        column[2].text(t[-1], u_max, f"limit ±{u_max:g} V ", color="gray", fontsize=8, ha="right", va="top")


def _label_and_legend(fig, axes, names: list, colors: dict, any_fell: bool, ncol: int, title: str) -> None:
    """The rows' labels, one legend for all columns (with the fall mark if a run fell), the title."""
    axes[0, 0].set_ylabel(r"arm angle $x_1$ [rad]")
    axes[1, 0].set_ylabel(r"pendulum angle $x_2$ [rad]")
    axes[2, 0].set_ylabel("motor voltage $u$ [V]")
    handles = [Line2D([], [], color=colors[n], lw=1.5, label=n) for n in names]
    if any_fell:
        handles.append(Line2D([], [], color=FAIL_COLOR, marker="x", ms=8, mew=2, ls="none",
                              label=f"fall (|x2| = π); faded: the next {_FALL_TAIL_S:g} s, then not drawn"))
    fig.legend(handles=handles, loc="outside lower center", ncol=len(handles) if ncol > 1 else min(len(handles), 3),
               fontsize=8, frameon=False)
    if title:
        fig.suptitle(title)
