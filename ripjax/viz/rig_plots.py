"""The rig's time-domain picture: what the sampled controller measured, estimated and applied against
the true state (matplotlib, PNG).

:func:`plot_rig_response` draws, per run (one controller from one start), the true arm and pendulum
angles with the encoder readings ``theta_k`` (a staircase), the true rates with the filtered-derivative
estimates ``v_k``, and the held voltage ``u_k`` as a step plot; a second, zoomed column shows the start
of the run, where the encoder steps (horizontal lines at the encoder levels ``n q``) and the lag of the
rate filter are visible.  Like :mod:`ripjax.viz.plots` it builds a :class:`~matplotlib.figure.Figure`
directly and returns it.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

if TYPE_CHECKING:
    from collections.abc import Iterable

    from ..rig import RigProfile

__all__ = ["RigRun", "plot_rig_response", "ZOOM_ANGLE_SAMPLES", "ZOOM_RATE_S"]

ZOOM_ANGLE_SAMPLES = 40
"""The angle zoom covers the first this many samples (40 ms at Ts = 1 ms): a few encoder counts."""
ZOOM_RATE_S = 0.3
"""The rate and voltage zoom covers the first this many seconds (several filter time constants)."""

TRUE_COLOR = "0.15"
MEASURED_COLOR = "tab:orange"
INPUT_COLOR = "tab:blue"
_ROWS = (
    (r"arm angle $x_1$ [rad]", "angle", 0),
    (r"pendulum angle $x_2$ [rad]", "angle", 1),
    (r"arm rate $x_3$ [rad/s]", "rate", 0),
    (r"pendulum rate $x_4$ [rad/s]", "rate", 1),
    ("motor voltage $u$ [V]", "input", None),
)


class RigRun:
    """One run for :func:`plot_rig_response`: ``title`` (controller, start and verdict), the sample times
    ``t_k`` (S,), readings ``theta`` (S, 2), estimates ``v`` (S, 2), held inputs ``u`` (S,), and the true
    state ``x`` (T, 4) on the step times ``t`` (T,)."""

    __slots__ = ("title", "t_k", "theta", "v", "u", "t", "x")

    def __init__(self, title: str, t_k: np.ndarray, theta: np.ndarray, v: np.ndarray, u: np.ndarray, t: np.ndarray,
                 x: np.ndarray):
        self.title = str(title)
        self.t_k, self.theta, self.v, self.u, self.t, self.x = (np.asarray(a, dtype=float)
                                                               for a in (t_k, theta, v, u, t, x))


def _steps(t_k, y, t_end):
    """A zero-order-hold staircase: each value from its sample time to the next (the last to ``t_end``)."""
    return np.append(t_k, t_end), np.append(y, y[-1:], axis=0)


def _window(t, y, lo, hi, pad=0.08):
    m = (t >= lo) & (t <= hi)
    ys = y[m]
    ys = ys[np.isfinite(ys)]
    if ys.size == 0:
        return None
    a, b = float(ys.min()), float(ys.max())
    w = max(b - a, 1e-9)
    return a - pad * w, b + pad * w


def _encoder_levels(ax, q, ylim, max_levels=60):
    """Faint horizontal lines at the encoder levels n q inside ``ylim`` (when there are few enough)."""
    lo, hi = ylim
    n0, n1 = math.ceil(lo / q), math.floor(hi / q)
    if 0 < n1 - n0 + 1 <= max_levels:
        for n in range(n0, n1 + 1):
            ax.axhline(n * q, color=MEASURED_COLOR, lw=0.4, alpha=0.35, zorder=0)


def plot_rig_response(runs: Iterable[RigRun], *, rig: RigProfile, title: str = "",
                      zoom_angle_samples: int = ZOOM_ANGLE_SAMPLES, zoom_rate_s: float = ZOOM_RATE_S) -> Figure:
    """Measured against true angles, estimated against true rates, and the held voltage, per run.

    Args:
        runs: a list of :class:`RigRun`, one block of five rows each (stacked top to bottom).
        rig: the :class:`ripjax.rig.RigProfile` (for the encoder levels, the sample period, the limit).
        title: the figure's title.
        zoom_angle_samples: the right-hand angle panels show the first this many samples.
        zoom_rate_s: the right-hand rate and voltage panels show the first this many seconds.

    Left column: the whole run (the zoom windows shaded). Right column: the zooms, with the encoder
    levels ``n q`` drawn faintly in the angle panels, so that each step of the staircase is one count.
    """
    runs = list(runs)
    if not runs:
        raise ValueError("plot_rig_response needs at least one run")
    fig = Figure(figsize=(11.0, 9.2 * len(runs) + 0.6), layout="constrained")
    subs = np.atleast_1d(fig.subfigures(len(runs), 1))
    u_max = None if math.isinf(rig.u_max) else rig.u_max
    limit_drawn = False
    for sub, run in zip(subs, runs, strict=True):
        t_end = float(run.t[-1])
        windows = {"angle": (0.0, min(t_end, zoom_angle_samples * rig.Ts)), "rate": (0.0, min(t_end, zoom_rate_s))}
        axes = sub.subplots(5, 2, gridspec_kw={"width_ratios": [2.2, 1.0]})
        for r, row in enumerate(_ROWS):
            limit_drawn |= _draw_row(axes[r], r, row, run, rig, windows["angle" if row[1] == "angle" else "rate"])
        sub.suptitle(run.title, fontsize=10)
    _legend(fig, limit_drawn, u_max, title)
    return fig


def _draw_row(panels, r: int, row: tuple, run: RigRun, rig, win: tuple) -> bool:
    """Row ``r`` of one run's block: the whole run (``full``, the zoom window shaded) and the zoom on ``win``;
    ``row`` is ``(label, kind, index)`` of :data:`_ROWS`.  True where the voltage limit was drawn."""
    label, kind, i = row
    full, zoom = panels
    t, x, t_k = run.t, run.x, run.t_k
    t_end = float(t[-1])
    q = rig.q
    u_max = None if math.isinf(rig.u_max) else rig.u_max
    if kind == "input":
        ts, ys = _steps(t_k, run.u, t_end)
        true = None
    else:
        meas = run.theta[:, i] if kind == "angle" else run.v[:, i]
        ts, ys = _steps(t_k, meas, t_end)
        true = x[:, i] if kind == "angle" else x[:, 2 + i]
    for ax in (full, zoom):
        if true is not None:
            ax.plot(t, true, color=TRUE_COLOR, lw=1.1, zorder=3)
        ax.step(ts, ys, where="post", color=INPUT_COLOR if kind == "input" else MEASURED_COLOR,
                lw=1.0 if ax is full else 1.3)
        ax.grid(True, alpha=0.3)
    limit_drawn = False
    if kind == "input" and u_max is not None and np.nanmax(np.abs(ys)) >= 0.5 * u_max:
        limit_drawn = True
        for ax in (full, zoom):  # the limit, where the voltage comes near it (else it flattens the steps)
            for s in (1, -1):
                ax.axhline(s * u_max, color="gray", ls=":", lw=0.8)
            lo, hi = _window(ts, ys, 0.0, t_end)
            ax.set_ylim(min(lo, -1.05 * u_max), max(hi, 1.05 * u_max))
    full.axvspan(*win, color="tab:green", alpha=0.08, lw=0)
    full.set_xlim(0.0, t_end)
    full.set_ylabel(label, fontsize=8)
    zoom.set_xlim(*win)
    lims = [w for w in (_window(ts, ys, *win), None if true is None else _window(t, true, *win)) if w]
    if lims:
        ylim = (min(a for a, _ in lims), max(b for _, b in lims))
        zoom.set_ylim(*ylim)
        if kind == "angle":
            _encoder_levels(zoom, q, ylim)
    if kind == "angle":
        zoom.set_title(f"first {win[1] * 1e3:.0f} ms: one step = one count ({q * 1e3:.2f} mrad)", fontsize=8)
    elif r == 2:
        zoom.set_title(f"first {win[1]:g} s: filter lag ({1e3 / rig.omega_c:.0f} ms time constant)", fontsize=8)
    for ax in (full, zoom):
        ax.tick_params(labelsize=7)
        if r < 4:
            ax.tick_params(labelbottom=False)
    if r == 4:
        full.set_xlabel("time [s]", fontsize=8)
        zoom.set_xlabel("time [s]", fontsize=8)
    return limit_drawn


def _legend(fig: Figure, limit_drawn: bool, u_max, title: str) -> None:
    """One legend for every block (the limit's entry where it was drawn) and the figure's title."""
    handles = [Line2D([], [], color=TRUE_COLOR, lw=1.1, label="true state (plant)"),
               Line2D([], [], color=MEASURED_COLOR, lw=1.3, drawstyle="steps-post",
                      label=r"controller's view: encoder reading $\theta_k$ / rate estimate $v_k$"),
               Line2D([], [], color=INPUT_COLOR, lw=1.3, drawstyle="steps-post", label=r"held voltage $u_k$")]
    if limit_drawn:
        handles.append(Line2D([], [], color="gray", ls=":", lw=0.8, label=f"limit ±{u_max:g} V"))
    fig.legend(handles=handles, loc="outside lower center", ncol=len(handles), fontsize=8, frameon=False)
    if title:
        fig.suptitle(title, fontsize=11)
