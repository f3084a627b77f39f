"""Animations of the closed loop: controllers side by side, drawn in the manner of Figs. 8 and 10.

Each controller gets a column with

* a top view (Fig. 8): the circle swept by the arm, the arm at angle ``x1`` (0 pointing up, positive
  counter-clockwise), the pendulum's shadow on the table (its horizontal reach ``2L sin x2``, across
  the arm) and, as a red dot, where the arm tip started;
* a side view along the arm, seen from the motor (Fig. 10): the pendulum at angle ``x2`` from
  upright (positive to the right, leaning towards decreasing ``x1``), the upright as a dashed line
  and, as a red dot, where the pendulum tip started.

Below, shared by all columns, the pendulum angle ``x2(t)`` and the motor voltage ``u(t)`` are traced
as time runs (the voltage limit dotted, if any), with the time in the title.  The GIF is written
with matplotlib's PillowWriter, one frame per ``1/fps`` s of simulated time (real-time playback).

:func:`render_animation` draws given trajectories on a given time grid; :func:`animate` draws
:func:`ripjax.simulate`'s trajectories on their own grid.  Neither simulates: the caller does (viz draws
what it is given, issue 19).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from ..errors import InputError
from ..params import PAPER_PARAMS, Params
from .style import FAIL_COLOR

if TYPE_CHECKING:
    import os

    from numpy.typing import ArrayLike

__all__ = ["frame_indices", "fall_times", "render_animation", "animate"]


def frame_indices(t: ArrayLike, fps: float) -> np.ndarray:
    """Indices into the uniform time grid ``t`` nearest to ``0, 1/fps, 2/fps, ...`` up to ``t[-1]``."""
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size < 2:
        raise InputError(f"t must be a 1-D time grid with at least 2 points, got shape {t.shape}")
    if not fps > 0:
        raise InputError(f"fps must be positive, got {fps!r}")
    dt = (t[-1] - t[0]) / (t.size - 1)
    times = np.arange(0.0, t[-1] - t[0] + 1e-9, 1.0 / fps)
    idx = np.clip(np.round(times / dt).astype(int), 0, t.size - 1)
    return np.unique(idx)


def _check_runs(t, runs) -> dict:
    """``{label: (x, u, fall time)}`` of ``runs`` (a :class:`~ripjax.trajectory.Trajectory` or a
    :class:`~ripjax.viz.responses.Run` each, checked against ``t`` by :func:`~ripjax.viz.responses.run_arrays`)."""
    from .responses import run_arrays

    if not runs or len(runs) > 3:
        raise InputError(f"render_animation draws 1 to 3 controllers, got {len(runs)}")
    data = {}
    for label, run in runs.items():
        try:
            data[label] = run_arrays(run, t)
        except InputError as e:
            raise InputError(f"run {label!r}: {e}") from None
    return data


def fall_times(t: ArrayLike, runs: dict) -> dict:
    """``{label: time}`` at which each run of ``runs`` (``{label: Trajectory or Run}``) fell or blew up,
    ``None`` where it held: the times :func:`render_animation` marks "fell at t = ...", as the runs give
    them (a :class:`~ripjax.trajectory.Trajectory`'s verdict and ``event_time``, a
    :class:`~ripjax.viz.responses.Run`'s ``event_time``); viz derives none."""
    t = np.asarray(t, dtype=float)
    return {label: fell for label, (_, _, fell) in _check_runs(t, runs).items()}


def render_animation(
    t: ArrayLike,
    runs: dict,
    path: str | os.PathLike[str],
    *,
    params: Params = PAPER_PARAMS,
    fps: float = 25.0,
    u_max: float | None = None,
    title: str = "",
    dpi: int = 80,
    progress: Callable[[int, int], None] | None = None,
) -> Path:
    """Write a GIF of the trajectories ``runs`` on the time grid ``t``.

    Args:
        t: (T,) uniform time grid (s).
        runs: one entry per controller (1 to 3 of them, drawn left to right): a
            :class:`~ripjax.trajectory.Trajectory` (:func:`ripjax.simulate`'s) or a
            :class:`~ripjax.viz.responses.Run` ``(x (T, 4), u (T,), event_time)`` (the rig's trace: its true
            state, held voltage and the fall time of :func:`ripjax.rig.rig_verdicts`); the fall drawn is
            the one given (:func:`fall_times`).
        path: the GIF to write (its folder must exist).
        params: plant parameters (arm length ``r`` and pendulum length ``2L`` set the drawing).
        fps: frames per second of simulated time; the GIF plays in real time.
        u_max: voltage limit (V) to mark on the voltage trace, or ``None``.
        title: first line of the figure title (the time is appended).
        dpi: resolution (80 gives 800 x 512 pixels for two controllers).
        progress: called as ``progress(done, total)`` after each frame.

    Returns:
        The path written.
    """
    from matplotlib.animation import PillowWriter

    from .style import controller_color, new_figure

    t = np.asarray(t, dtype=float)
    checked = _check_runs(t, runs)
    data = {n: (x, u) for n, (x, u, _) in checked.items()}
    fallen_at = {n: fell for n, (_, _, fell) in checked.items()}
    frames = frame_indices(t, fps)
    ncol = len(data)
    colors = {n: controller_color(n, i) for i, n in enumerate(data)}
    scene = _Scene(t, data, float(params.r), 2.0 * float(params.L), fallen_at,
                   {n: None if v is None else int(np.argmax(t >= v)) for n, v in fallen_at.items()})

    fig = new_figure((5.0 * ncol, 6.4), layout=None)
    gs = fig.add_gridspec(3, 2 * ncol, height_ratios=[1.6, 0.62, 0.62], hspace=0.38, wspace=0.08,
                          left=0.09, right=0.98, top=0.86, bottom=0.08)
    artists = _controller_columns(fig, gs, scene, colors)
    angle_ax, volt_ax = _trace_axes(fig, gs, scene, u_max)
    traces = _trace_lines(angle_ax, volt_ax, colors)
    cursors = [a.axvline(0, color="0.3", lw=0.8) for a in (angle_ax, volt_ax)]
    head = fig.suptitle("", fontsize=11, family="monospace")

    path = Path(path)
    writer = PillowWriter(fps=fps)
    with writer.saving(fig, str(path), dpi):
        for k in range(len(frames)):  # one draw per frame (FuncAnimation would draw twice)
            i = int(frames[k])
            _draw_frame(scene, i, artists, traces)
            for cur in cursors:
                cur.set_xdata([t[i], t[i]])
            head.set_text(f"{title}   t = {t[i]:4.2f} s" if title else f"t = {t[i]:4.2f} s")
            if progress is not None:
                progress(k + 1, len(frames))
            writer.grab_frame()
    return path


class _Scene(NamedTuple):
    """What every step of the drawing reads: the runs on their grid, the lengths drawn (arm ``r``,
    pendulum ``rod`` = 2L) and each run's fall (time and grid index, ``None`` where it held)."""

    t: np.ndarray
    data: dict
    r: float
    rod: float
    fallen_at: dict
    fell_index: dict


def _top_view(fig, cell, x0, color, scene: _Scene):
    """The top view (Fig. 8): the arm's circle, the hub, the arm tip's start; returns (axes, arm, shadow)."""
    from matplotlib.patches import Circle

    r, reach = scene.r, (scene.r + scene.rod) * 1.04
    top = fig.add_subplot(cell)
    top.set_aspect("equal")
    top.set_xlim(-reach, reach)
    top.set_ylim(-reach, reach)
    top.add_patch(Circle((0, 0), r, fill=False, ls="--", lw=0.8, color="0.6"))
    top.add_patch(Circle((0, 0), 0.03, color="0.35", zorder=6))
    a0 = x0[0]
    top.plot([-r * math.sin(a0)], [r * math.cos(a0)], "o", color="tab:red", ms=7, zorder=5)
    top.set_title("top view (cf. Fig. 8)", fontsize=8)
    top.set_xticks([])
    top.set_yticks([])
    (arm,) = top.plot([], [], "-", color=color, lw=4, solid_capstyle="round", zorder=3)
    (shadow,) = top.plot([], [], "-", color="tab:orange", lw=2.5, alpha=0.9, zorder=4)
    top.set_xlabel("orange: the pendulum's shadow", fontsize=8, color="0.35")
    return top, arm, shadow


def _side_view(fig, cell, x0, color, scene: _Scene):
    """The side view from the motor (Fig. 10): the upright, the pendulum tip's start; returns
    (axes, pendulum, bob, status label)."""
    from matplotlib.patches import Rectangle

    rod = scene.rod
    side = fig.add_subplot(cell)
    side.set_aspect("equal")
    lim = rod * 1.15
    side.set_xlim(-lim, lim)
    side.set_ylim(-lim, lim)
    side.axvline(0, color="0.6", ls="--", lw=0.8)
    side.text(-0.012, -lim * 0.95, "upright ↑", fontsize=8, color="0.5", va="bottom", ha="right")
    side.axhline(0, color="0.85", lw=0.6)
    side.add_patch(Rectangle((-0.035, -0.02), 0.07, 0.04, color="0.35", zorder=6))
    p0 = x0[1]
    side.plot([rod * math.sin(p0)], [rod * math.cos(p0)], "o", color="tab:red", ms=7, zorder=5)
    side.set_title("side view, from the motor (cf. Fig. 10)", fontsize=8)
    side.set_xticks([])
    side.set_yticks([])
    (pend,) = side.plot([], [], "-", color=color, lw=3.5, solid_capstyle="round", zorder=3)
    (bob,) = side.plot([], [], "o", color=color, ms=9, zorder=4)
    status = side.set_xlabel("", fontsize=8)
    return side, pend, bob, status


def _controller_columns(fig, gs, scene: _Scene, colors: dict) -> dict:
    """One column per controller (top and side view under its name); ``{name: artists to move}``."""
    artists = {}
    for col, name in enumerate(scene.data):
        x, _ = scene.data[name]
        c = colors[name]
        top, arm, shadow = _top_view(fig, gs[0, 2 * col], x[0], c, scene)
        side, pend, bob, status = _side_view(fig, gs[0, 2 * col + 1], x[0], c, scene)
        box_l, box_r = top.get_position(), side.get_position()
        fig.text((box_l.x0 + box_r.x1) / 2, 0.905, name, ha="center", va="bottom", fontsize=11,
                 color=c, fontweight="bold")
        artists[name] = dict(arm=arm, shadow=shadow, pend=pend, bob=bob, status=status)
    return artists


def _trace_axes(fig, gs, scene: _Scene, u_max):
    """The shared traces' axes below the columns, x2(t) and u(t), scaled by what happens while the
    pendulum is up (after a fall the unsaturated voltage runs away); returns (angle axes, voltage axes)."""
    t, data, fell_index = scene.t, scene.data, scene.fell_index
    angle_ax = fig.add_subplot(gs[1, :])
    volt_ax = fig.add_subplot(gs[2, :], sharex=angle_ax)
    held = [d[0][: (fell_index[n] or t.size) + 1] for n, d in data.items()]
    u_held = np.concatenate([d[1][: (fell_index[n] or t.size) + 1] for n, d in data.items()])
    x2_held = np.concatenate([h[:, 1] for h in held])
    any_fell = any(v is not None for v in fell_index.values())
    if any_fell:
        a_lo, a_hi = -1.5 * math.pi, 1.5 * math.pi
        for s in (1, -1):
            angle_ax.axhline(s * math.pi, color=FAIL_COLOR, ls="--", lw=0.8)
        # inside the axes, just below the +pi line (the axes is short: above it the text would be cut)
        angle_ax.text(0.995, math.pi, "±π: fell", transform=angle_ax.get_yaxis_transform(), ha="right", va="top",
                      fontsize=8, color=FAIL_COLOR, bbox=dict(boxstyle="square,pad=0.1", fc="white", ec="none"))
    else:
        a_lo, a_hi = min(x2_held.min(), -0.05), max(x2_held.max(), 0.05)
        pad = 0.12 * (a_hi - a_lo)
        a_lo, a_hi = a_lo - pad, a_hi + pad
    angle_ax.set_ylim(a_lo, a_hi)
    u_peak = max(float(np.abs(u_held).max()), 0.5)
    if u_max is not None:
        u_peak = max(min(u_peak, u_max), 0.5)
    volt_ax.set_ylim(-1.15 * u_peak, 1.15 * u_peak)
    angle_ax.set_xlim(t[0], t[-1])
    if u_max is not None:
        for s in (1, -1):
            volt_ax.axhline(s * u_max, color="gray", ls=":", lw=0.9)
        volt_ax.text(t[-1], u_max, f"limit ±{u_max:g} V ", ha="right", va="top", fontsize=8, color="gray")
    angle_ax.set_ylabel("pendulum\n$x_2$ [rad]", fontsize=9)
    volt_ax.set_ylabel("voltage\n$u$ [V]", fontsize=9)
    volt_ax.set_xlabel("time [s]", fontsize=9)
    for a in (angle_ax, volt_ax):
        a.grid(True, alpha=0.3)
        a.tick_params(labelsize=8)
    angle_ax.tick_params(labelbottom=False)
    return angle_ax, volt_ax


def _trace_lines(angle_ax, volt_ax, colors: dict) -> dict:
    """``{name: (angle, voltage, angle after the fall, voltage after the fall)}`` lines, empty at first."""
    traces = {}
    for name, c in colors.items():
        (la,) = angle_ax.plot([], [], color=c, lw=1.4, label=name)
        (lu,) = volt_ax.plot([], [], color=c, lw=1.4, label=name)
        (fa,) = angle_ax.plot([], [], color=c, lw=1.0, alpha=0.3)  # after the fall: faded
        (fu,) = volt_ax.plot([], [], color=c, lw=1.0, alpha=0.3)
        traces[name] = (la, lu, fa, fu)
    angle_ax.legend(fontsize=8, loc="upper left", ncol=len(colors))
    return traces


def _draw_frame(scene: _Scene, i: int, artists: dict, traces: dict) -> None:
    """Move every controller's arm, shadow, pendulum, status and traces to the grid index ``i``."""
    t, r, rod = scene.t, scene.r, scene.rod
    for name, (x, u) in scene.data.items():
        a1, a2 = x[i, 0], x[i, 1]
        tip = np.array([-r * math.sin(a1), r * math.cos(a1)])
        # a positive x2 leans the pendulum towards decreasing x1 (the arm accelerates towards increasing
        # x1 under it: A[3, 2] > 0), which is to the right when seen from the motor (the side view)
        across = np.array([math.cos(a1), math.sin(a1)])
        sh = tip + rod * math.sin(a2) * across
        art = artists[name]
        art["arm"].set_data([0, tip[0]], [0, tip[1]])
        art["shadow"].set_data([tip[0], sh[0]], [tip[1], sh[1]])
        px, py = rod * math.sin(a2), rod * math.cos(a2)
        art["pend"].set_data([0, px], [0, py])
        art["bob"].set_data([px], [py])
        fallen_at = scene.fallen_at[name]
        if fallen_at is not None and t[i] >= fallen_at:
            art["status"].set_text(f"fell at t = {fallen_at:.2f} s")
            art["status"].set_color(FAIL_COLOR)
        else:
            art["status"].set_text(f"x2 = {round(a2, 3) + 0.0:+.3f} rad    u = {round(u[i], 2) + 0.0:+6.2f} V")
            art["status"].set_color("0.15")
        la, lu, fa, fu = traces[name]
        fell = scene.fell_index[name]
        j = i if fell is None else min(i, fell)
        la.set_data(t[: j + 1], x[: j + 1, 1])
        lu.set_data(t[: j + 1], u[: j + 1])
        fa.set_data(t[j: i + 1], x[j: i + 1, 1])
        fu.set_data(t[j: i + 1], u[j: i + 1])


def animate(trajectories: dict, path: str | os.PathLike[str], *, params: Params = PAPER_PARAMS, fps: float = 25.0,
            u_max: float | None = None, title: str = "", dpi: int = 80,
            progress: Callable[[int, int], None] | None = None) -> Path:
    """Write the GIF of ``trajectories`` (``{label: Trajectory}``, from :func:`ripjax.simulate` on one time
    grid) drawn on their own grid (see :func:`render_animation`); ``u_max``: the limit they ran under, to mark.

    Example:
        >>> import ripjax
        >>> from ripjax.viz.animate import animate
        >>> A, B, _, _ = ripjax.linearize()
        >>> runs = {name: ripjax.simulate(ripjax.place(A, B, poles), [0, 0.5, 0, 0], t_final=2.0)  # doctest: +SKIP
        ...         for name, poles in (("C1", ripjax.C1), ("C2", ripjax.C2))}
        >>> animate(runs, "c1_vs_c2.gif")  # doctest: +SKIP
    """
    if not trajectories:
        raise InputError("animate draws 1 to 3 controllers, got 0")
    t = np.asarray(next(iter(trajectories.values())).t, dtype=float)
    return render_animation(t, trajectories, path, params=params, fps=fps, u_max=u_max, title=title, dpi=dpi,
                            progress=progress)
