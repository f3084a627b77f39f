"""The designer's PNG: the s-plane, the region map (viz's own :func:`ripjax.viz.plots.plot_region_map`) and
the time response, side by side (matplotlib, no pyplot)."""

from __future__ import annotations

import io
from typing import TYPE_CHECKING

import numpy as np

import ripjax

from ..viz.plots import outcome_categories, plot_region_map
from .engine import CAUGHT, FELL, plane_axes
from .panels import PAIR_COLOR

if TYPE_CHECKING:
    from .engine import DesignSettings, MapResult, Response


def design_figure_png(r: MapResult, resp: Response, open_loop: np.ndarray, settings: DesignSettings) -> bytes:
    """One PNG with the s-plane, the region map and the time response (matplotlib, no pyplot)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(13, 4.2), dpi=110, constrained_layout=True)
    FigureCanvasAgg(fig)
    a1, a2, a3 = fig.subplots(1, 3)
    p = r.poles
    box = settings.box
    a1.add_patch(__import__("matplotlib.patches", fromlist=["Rectangle"]).Rectangle(
        (box.re_min, -box.im_max), box.re_max - box.re_min, 2 * box.im_max, fc="#3a9d5d", alpha=0.08,
        ec="#3a9d5d", ls="--"))
    a1.axvline(0, color="#b00020", lw=0.8)
    a1.axhline(0, color="#777", lw=0.8)
    a1.plot(open_loop.real, open_loop.imag, "x", color="#666", ms=8, mew=2, label="open loop")
    a1.plot(p.real, p.imag, "o", color=PAIR_COLOR, mec="#222", ms=9, label="closed loop")
    lo = min(p.real.min(), open_loop.real.min(), -2)
    hi = max(open_loop.real.max(), 1)
    a1.set_xlim(lo - 0.1 * (hi - lo), hi + 0.1 * (hi - lo))
    ym = max(3.0, np.abs(p.imag).max(), np.abs(open_loop.imag).max()) * 1.3
    a1.set_ylim(-ym, ym)
    a1.set_xlabel("Re p [1/s]")
    a1.set_ylabel("Im p [1/s]")
    a1.set_title(ripjax.format_poles(p, compact=True), fontsize=10)
    a1.legend(fontsize=8, loc="upper left")
    (ix, xlo, xhi), (iy, ylo, yhi) = plane_axes(r.plane, settings.region)
    # the library's region map (categories from the designer's classes), the marked start on top
    cats = outcome_categories(held=r.classes != FELL, caught=r.classes == CAUGHT)
    n = r.numbers
    plot_region_map(r.xs, r.ys, xlabel=f"x{ix + 1}", ylabel=f"x{iy + 1}", ax=a2, categories=cats,
                    title=f"caught {n['caught_fraction']:.3f}, held {n['held_fraction']:.3f} (4-D box); "
                          f"{r.n}×{r.n} map")
    a2.plot([resp.x0[ix]], [resp.x0[iy]], "o", mfc="none", mec="#b00020", ms=10, mew=2)
    a3.plot(resp.t, resp.x[:, 0], color="#1f5fbf", label="x1 [rad]")
    a3.plot(resp.t, resp.x[:, 1], color="#d9480f", label="x2 [rad]")
    a4 = a3.twinx()
    a4.plot(resp.t, resp.u, color="#444", lw=1, alpha=0.7, label="u [V]")
    a4.set_ylabel("u [V]")
    a3.set_xlabel("t [s]")
    a3.set_ylabel("rad")
    a3.legend(fontsize=8, loc="upper right")
    a3.set_title(f"from [{', '.join(f'{v:.2f}' for v in resp.x0)}]: peak |u| {resp.peak_u:.2f} V", fontsize=10)
    fig.suptitle("ripjax design · K = [" + ", ".join(f"{k:.4g}" for k in r.K) + "]", fontsize=11)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", metadata={"Software": "ripjax design", "Comment": ripjax.format_poles(p)})
    return buf.getvalue()


