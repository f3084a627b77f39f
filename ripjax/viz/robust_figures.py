"""The figure of the robust search on the rig (``experiments/robust_search.py``, docs/rig.md).

:func:`robust_figure` draws three panels:

* the caught fraction of each design on every held-out plant (dots), with its mean, 10 % quantile and
  worst plant, the rig's nominal plant and the ideal continuous loop;
* the hard training objective against wall-clock for the gradient search and CMA-ES;
* the arm angle of each design from one start on its worst held-out plant (does the arm come home?).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .style import new_figure

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["robust_figure"]

_COLOURS = ("black", "tab:blue", "tab:green", "tab:orange", "tab:purple", "tab:red")


def robust_figure(designs: dict, histories: dict | None = None, responses: dict | None = None, *,
                  targets: tuple[float, float] = (0.72, 0.60)) -> Figure:
    """``designs``: ``{label: ripjax.search.rig_measures.rig_measures dict}``;
    ``histories``: ``{label: [(wall_s, train_hard), ...]}``; ``responses``: ``{label: (t, x1, caption)}``.
    A history or response whose label starts with a design's label has that design's colour.  Returns the
    matplotlib figure."""
    n = 1 + (histories is not None) + (responses is not None)
    fig = new_figure(figsize=(5.6 * n, 4.8))
    axes = np.atleast_1d(fig.subplots(1, n))
    ax = axes[0]
    labels = list(designs)
    colour = {name: _COLOURS[i % len(_COLOURS)] for i, name in enumerate(labels)}

    def colour_of(name, i):
        match = [d for d in labels if name.startswith(d)]
        return colour[max(match, key=len)] if match else _COLOURS[(len(labels) + i) % len(_COLOURS)]

    for i, name in enumerate(labels):
        m = designs[name]
        c = colour[name]
        per = np.asarray(m["caught_per_plant"])
        jitter = np.linspace(-0.12, 0.12, len(per))
        ax.plot(i + jitter, per, "o", color=c, alpha=0.45, ms=5, label="one held-out plant" if i == 0 else None)
        ax.plot([i - 0.25, i + 0.25], [m["caught_mean"]] * 2, "-", color=c, lw=2.5,
                label="mean over plants" if i == 0 else None)
        ax.plot(i + 0.3, m["caught_q10"], "<", color=c, ms=8, label="10 % quantile" if i == 0 else None)
        ax.plot(i - 0.3, m["caught_nominal_rig"], "s", mfc="none", color=c, ms=8,
                label="rig, nominal plant" if i == 0 else None)
        ax.plot(i - 0.3, m["caught_ideal"], "x", color=c, ms=8, label="ideal loop" if i == 0 else None)
    mean_t, worst_t = targets
    ax.axhline(mean_t, color="0.5", ls="--", lw=1)
    ax.axhline(worst_t, color="0.5", ls=":", lw=1)
    ax.text(-0.55, mean_t, f"mean target {mean_t:g}", ha="left", va="bottom", fontsize=8, color="0.4")
    ax.text(-0.55, worst_t, f"worst-plant target {worst_t:g}", ha="left", va="bottom", fontsize=8, color="0.4")
    ax.set_xticks(range(len(labels)), labels, rotation=15, ha="right", fontsize=8)
    ax.set_xlim(-0.6, len(labels) - 0.4)
    ax.set_ylabel("caught fraction of held-out starts")
    ax.set_title("Caught on the rig, per held-out plant")
    ax.legend(fontsize=7, loc="lower right")
    ax.grid(True, axis="y", alpha=0.3)
    k = 1
    if histories is not None:
        ax = axes[k]
        k += 1
        for i, (name, hist) in enumerate(histories.items()):
            h = np.asarray(hist, float)
            ax.step(h[:, 0], np.maximum.accumulate(h[:, 1]), where="post", color=colour_of(name, i), label=name)
        ax.set_xlabel("wall-clock [s] (compilation included)")
        ax.set_ylabel("best training objective (hard)")
        ax.set_title("Robust search on the training plants")
        ax.legend(fontsize=8)
        ax.grid(True, alpha=0.3)
    if responses is not None:
        ax = axes[k]
        for i, (name, (t, x1, caption)) in enumerate(responses.items()):
            ax.plot(t, x1, color=colour_of(name, i), label=f"{name}: {caption}".replace("\n", " "))
        ax.axhspan(-0.1, 0.1, color="tab:green", alpha=0.12, label="home (|x1| ≤ 0.1 rad)")
        ax.set_xlabel("t [s]")
        ax.set_ylabel("arm angle x1 [rad]")
        ax.set_title("Arm angle on each design's worst held-out plant")
        ax.legend(fontsize=7)
        ax.grid(True, alpha=0.3)
    return fig
