"""Figs. 11-14 of the paper drawn from a :class:`ripjax.paper.reproduce.Reproduction` (computed by the paper
layer and passed in: viz draws, issue 19).

``ripjax reproduce`` (``ripjax.cli.reproduce.write_reproduction``) runs
:func:`ripjax.paper.reproduce.reproduce` with ``figures=`` :func:`write_figures`: the data files (CSV,
``summary.json``, ``paper_vs_ripjax.md``) and

* ``fig11_mp_arm.png``, ``fig13_mp_pendulum.png``: MP against the start (experiments 1 and 2);
* ``fig12_response_arm.png``, ``fig14_response_pendulum.png``: the responses from 0.3 and 0.6 rad.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from ..paper.reproduce import RESPONSE_STARTS, Reproduction
from .mp_plots import plot_mp_sweep
from .responses import plot_responses
from .style import save

if TYPE_CHECKING:
    import os

    from matplotlib.figure import Figure

__all__ = ["FIGURE_FILES", "mp_figure", "response_figure", "write_figures"]

FIGURE_FILES = {
    "fig11_mp_arm.png": "Fig. 11: MP against the initial arm angle (experiment 1)",
    "fig12_response_arm.png": "Fig. 12: responses from arm starts 0.3 and 0.6 rad",
    "fig13_mp_pendulum.png": "Fig. 13: MP against the initial pendulum angle (experiment 2)",
    "fig14_response_pendulum.png": "Fig. 14: responses from pendulum starts 0.3 and 0.6 rad",
}
"""The figure files of a reproduction folder and their captions."""

_WHAT = {1: "arm", 2: "pendulum"}


def _response_fig_number(number: int) -> int:
    return 10 + 2 * number


def mp_figure(rep: Reproduction, number: int) -> Figure:
    """Fig. 11 (``number = 1``) or Fig. 13 (``number = 2``): MP of the 21 starts, C1 and C2."""
    res = rep.experiments[number]
    fig_no = _response_fig_number(number)
    labels = [f"start of Fig. {fig_no}, {side} ({d:g} rad)" for side, d in zip(("left", "right"), RESPONSE_STARTS,
                                                                              strict=True)]
    return plot_mp_sweep(res.angles, res.mp, res.axis, highlight=RESPONSE_STARTS, highlight_labels=labels,
                         title=f"Experiment {number}: MP vs initial {_WHAT[number]} angle (cf. Fig. {fig_no - 1})")


def response_figure(rep: Reproduction, number: int) -> Figure:
    """Fig. 12 (``number = 1``) or Fig. 14 (``number = 2``): responses from :data:`RESPONSE_STARTS`."""
    runs = rep.responses[number]
    t = next(iter(runs.values()))[0].t
    starts = [f"initial {_WHAT[number]} angle {d} rad" for d in RESPONSE_STARTS]
    return plot_responses(t, runs, starts,
                          title=f"Closed-loop responses, experiment {number} (cf. Fig. {_response_fig_number(number)})")


def write_figures(rep: Reproduction, out_dir: str | os.PathLike[str]) -> list:
    """Write Figs. 11-14 (:data:`FIGURE_FILES`) of ``rep`` into ``out_dir``; returns the paths."""
    out = Path(out_dir)
    return [
        save(mp_figure(rep, 1), out / "fig11_mp_arm.png"),
        save(response_figure(rep, 1), out / "fig12_response_arm.png"),
        save(mp_figure(rep, 2), out / "fig13_mp_pendulum.png"),
        save(response_figure(rep, 2), out / "fig14_response_pendulum.png"),
    ]
