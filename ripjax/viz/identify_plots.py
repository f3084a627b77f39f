"""The pictures of ``ripjax identify`` (issue 21): measured against simulated angles with the residuals per log,
and the gradient fit against CMA-ES (matplotlib, PNG; each function builds a Figure and returns it)."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

__all__ = ["plot_fit", "plot_fit_comparison"]


def _thin(n: int, most: int = 4000) -> slice:
    return slice(None, None, max(1, n // most))


def plot_fit(logs: list, simulated: list, title: str = "") -> Figure:
    """Per log (a row): arm and pendulum angles measured (grey) and simulated by the fitted plant (colour),
    and the residuals of both (mrad).  ``logs``: :class:`~ripjax.identify.logs.Log`; ``simulated``: (N, 2) each."""
    n = len(logs)
    fig = Figure(figsize=(13, 3.0 * n + 0.6), layout="constrained")
    axes = np.atleast_2d(fig.subplots(n, 3, squeeze=False))
    for row, (g, s) in enumerate(zip(logs, simulated, strict=True)):
        k = _thin(g.n)
        t = g.t[k]
        for col, (meas, sim, what) in enumerate(((g.x1, s[:, 0], "arm angle $x_1$"),
                                                 (g.x2, s[:, 1], "pendulum angle $x_2$"))):
            ax = axes[row, col]
            ax.plot(t, meas[k], color="0.55", lw=2.2, label="measured")
            ax.plot(t, sim[k], color="tab:blue" if col == 0 else "tab:red", lw=0.8, label="simulated (fit)")
            ax.set_ylabel(f"{what} [rad]")
            ax.set_xlabel("t [s]")
            ax.legend(loc="upper right", fontsize=8)
        ax = axes[row, 2]
        ax.plot(t, 1e3 * (s[:, 0] - g.x1)[k], color="tab:blue", lw=0.6, label="arm")
        ax.plot(t, 1e3 * (s[:, 1] - g.x2)[k], color="tab:red", lw=0.6, alpha=0.8, label="pendulum")
        rms = 1e3 * np.sqrt(np.mean((s - np.column_stack([g.x1, g.x2])) ** 2, axis=0))
        ax.set_title(f"residuals: RMS {rms[0]:.2f} / {rms[1]:.2f} mrad", fontsize=9)
        ax.set_ylabel("simulated − measured [mrad]")
        ax.set_xlabel("t [s]")
        ax.legend(loc="upper right", fontsize=8)
        axes[row, 0].set_title(str(g.name)[-60:], fontsize=9, loc="left")
    if title:
        fig.suptitle(title, fontsize=11)
    return fig


def plot_fit_comparison(curves: dict, title: str = "") -> Figure:
    """The cost against wall-clock for several fits of the same residual from the same start: ``curves``
    ``{label: (seconds (n,), cost (n,))}``, cost as the RMS residual (rad) on a log scale."""
    fig = Figure(figsize=(7.5, 4.6), layout="constrained")
    ax = fig.subplots()
    for label, (s, c) in curves.items():
        ax.step(np.asarray(s), np.asarray(c), where="post", label=label, lw=1.6)
    ax.set_xlabel("wall-clock since the start [s] (compilation excluded)")
    ax.set_ylabel("RMS residual of the angles [rad]")
    ax.set_yscale("log")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    if title:
        ax.set_title(title, fontsize=10)
    return fig
