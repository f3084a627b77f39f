"""Region maps: the outcome (caught / held but not caught / fell) over a grid of initial states, one map
(:func:`plot_region_map`) or several with one legend (:func:`plot_region_maps`); the categories come from
the verdicts (:func:`outcome_categories`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from ..closed_loop import BLEW_UP, FAIL_ANGLE
from ..metrics import Category, categories
from .style import _axis_label, new_figure, poles_label

if TYPE_CHECKING:
    from typing import Any

    from matplotlib.axes import Axes
    from matplotlib.figure import Figure
    from numpy.typing import ArrayLike

__all__ = ["Category", "OUTCOME_LABELS", "outcome_categories", "plot_region_map",
           "plot_region_maps", "region_legend_handles"]

CAUGHT, HELD_NOT_CAUGHT, FELL = Category.CAUGHT, Category.HELD, Category.FELL  # (module-local names)
"""Region-map categories: caught (held and settled at t_f), held but not caught, fell (or blew up)."""

OUTCOME_LABELS = {
    CAUGHT: "caught (held and settled at $t_f$)",
    HELD_NOT_CAUGHT: "held (MP < π), not settled at $t_f$",
    FELL: "fell (MP ≥ π) or blew up",
}
_OUTCOME_COLORS = {CAUGHT: "#1b9e77", HELD_NOT_CAUGHT: "#fdb863", FELL: "#e3e3e3"}
_HELD_ONLY_LABEL = "held (MP < π); settling not evaluated"


def outcome_categories(v: Any = None, *, held: ArrayLike | None = None, caught: ArrayLike | None = None,
                       mp: ArrayLike | None = None) -> np.ndarray:
    """The region-map :class:`~ripjax.metrics.Category` of every start (:func:`ripjax.metrics.categories`).

    From a :class:`ripjax.metrics.Verdicts` (``v``), from ``held``/``caught`` masks, or from ``mp``
    alone (then nothing counts as caught: held starts are ``Category.HELD``).
    """
    if v is not None:
        held, caught = np.asarray(v.held), np.asarray(v.caught)
        held = held & (np.asarray(v.verdict) != BLEW_UP)
    elif mp is not None:
        held = np.asarray(mp, dtype=float) < FAIL_ANGLE
        caught = np.zeros_like(held)
    if held is None or caught is None:
        raise ValueError("outcome_categories needs a Verdicts, held and caught masks, or mp")
    return categories(held, caught)



def _region_title(title: str, poles, cat, settled_known: bool = True) -> str:
    parts = [title] if title else []
    if poles is not None:
        parts.append(f"poles {poles_label(poles)}")
    head = "\n".join(parts)
    share = f"held {100 * np.mean(cat != FELL):.0f} % of the grid"
    if settled_known:
        share = f"caught {100 * np.mean(cat == CAUGHT):.0f} %, {share}"
    return f"{head}\n{share}" if head else share


def plot_region_map(xs: ArrayLike, ys: ArrayLike, mp: ArrayLike | None = None, xlabel: str = "x1", ylabel: str = "x2",
                    title: str = "", *, ax: Axes | None = None, categories: ArrayLike | None = None,
                    poles: ArrayLike | None = None, legend: bool = True) -> Figure:
    """A map of the outcome over a grid of initial states: caught / held but not caught / fell.

    Args:
        xs: (nx,) grid values along the horizontal axis (cell centres).
        ys: (ny,) grid values along the vertical axis.
        mp: (ny, nx) MP in rad, used when ``categories`` is not given (then held/fell only: MP does not
            say whether a run settled).
        xlabel: ``"x1"``..``"x4"`` (expanded to a label with units) or any text, for the horizontal axis.
        ylabel: the same for the vertical axis.
        title: the controller's name; the title adds its ``poles`` and the shares of the grid.
        ax: draw into this axes (e.g. one panel of a comparison); a new figure by default.
        categories: (ny, nx) from :func:`outcome_categories` (e.g. of :func:`ripjax.metrics.verdicts`
            over ``numpy.meshgrid(xs, ys)``); ``categories[j, i]`` belongs to the start ``(xs[i], ys[j])``.
        poles: the controller's closed-loop poles, written in the title (:func:`ripjax.format_poles`).
        legend: add the category legend to this axes (panels of :func:`plot_region_maps` share one).

    Three flat colours (no colour scale), the held boundary (MP = pi) as a black line, the caught
    boundary dashed, and the upright equilibrium (x = 0) as a black plus.  Returns the figure.
    """
    xs = np.asarray(xs, dtype=float).ravel()
    ys = np.asarray(ys, dtype=float).ravel()
    if categories is None:
        if mp is None:
            raise ValueError("plot_region_map needs categories (from outcome_categories) or mp")
        mp = np.asarray(mp, dtype=float)
        _check_grid(mp, xs, ys, "mp")
        cat = outcome_categories(mp=mp)
        settled_known = False
    else:
        cat = np.asarray(categories)
        _check_grid(cat, xs, ys, "categories")
        settled_known = True
    if ax is None:
        fig = new_figure((6.4, 5.2))
        ax = fig.add_subplot()
    else:
        fig = ax.figure
    from matplotlib.colors import BoundaryNorm, ListedColormap

    cmap = ListedColormap([_OUTCOME_COLORS[k] for k in sorted(Category)])  # colour k for category value k
    ax.pcolormesh(xs, ys, cat, cmap=cmap, norm=BoundaryNorm([-0.5, 0.5, 1.5, 2.5], 3), shading="nearest",
                  rasterized=True)
    held = (cat != FELL).astype(float)
    if 0 < held.mean() < 1:
        ax.contour(xs, ys, held, levels=[0.5], colors="black", linewidths=1.3)
    caught = (cat == CAUGHT).astype(float)
    if settled_known and 0 < caught.mean() < 1 and not np.array_equal(caught, held):
        ax.contour(xs, ys, caught, levels=[0.5], colors="black", linewidths=0.9, linestyles="--")
    if xs.min() <= 0 <= xs.max() and ys.min() <= 0 <= ys.max():
        ax.plot([0], [0], "+", color="black", ms=10, mew=1.5)
    ax.set_xlabel(_axis_label(xlabel))
    ax.set_ylabel(_axis_label(ylabel))
    ax.set_title(_region_title(title, poles, cat, settled_known), fontsize=9)
    if legend:
        ax.legend(handles=region_legend_handles(settled_known), fontsize=7, loc="upper right", framealpha=0.9)
    return fig


def region_legend_handles(settled_known: bool = True) -> list:
    """Legend entries of :func:`plot_region_map` (for one legend shared by several panels)."""
    if settled_known:
        cats = [Patch(facecolor=_OUTCOME_COLORS[k], edgecolor="0.5", label=OUTCOME_LABELS[k]) for k in OUTCOME_LABELS]
    else:
        cats = [Patch(facecolor=_OUTCOME_COLORS[HELD_NOT_CAUGHT], edgecolor="0.5", label=_HELD_ONLY_LABEL),
                Patch(facecolor=_OUTCOME_COLORS[FELL], edgecolor="0.5", label=OUTCOME_LABELS[FELL])]
    lines = [Line2D([], [], color="black", lw=1.3, label="held boundary (MP = π)")]
    if settled_known:
        lines.append(Line2D([], [], color="black", lw=0.9, ls="--", label="caught boundary"))
    lines.append(Line2D([], [], color="black", marker="+", ms=9, mew=1.5, ls="none", label="upright (x = 0)"))
    return cats + lines


def _check_grid(a, xs, ys, what):
    if a.shape != (ys.size, xs.size):
        raise ValueError(f"{what} must have shape (len(ys), len(xs)) = ({ys.size}, {xs.size}), got {a.shape}")
    if xs.size < 2 or ys.size < 2:
        raise ValueError(f"a region map needs at least 2 points per axis, got {xs.size} x {ys.size}")


def plot_region_maps(xs: ArrayLike, ys: ArrayLike, panels: dict, xlabel: str, ylabel: str, *, title: str = "",
                     ncols: int | None = None) -> Figure:
    """Several region maps side by side with one shared legend.

    ``panels``: ``{name: (categories (ny, nx), poles or None)}``.  Returns the figure.
    """
    n = len(panels)
    ncols = ncols or (n if n <= 3 else -(-n // 2))
    nrows = -(-n // ncols)
    fig = new_figure((4.9 * ncols, 4.4 * nrows + 0.8))
    axes = np.asarray(fig.subplots(nrows, ncols, squeeze=False)).ravel()
    for ax, (name, (cat, poles)) in zip(axes, panels.items(), strict=False):
        plot_region_map(xs, ys, None, xlabel, ylabel, name, ax=ax, categories=cat, poles=poles, legend=False)
    for ax in axes[n:]:
        ax.set_visible(False)
    fig.legend(handles=region_legend_handles(True), loc="outside lower center", ncol=3, fontsize=8, frameon=False)
    if title:
        fig.suptitle(title, fontsize=11)
    return fig
