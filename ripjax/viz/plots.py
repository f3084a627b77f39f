"""Figures in the manner of the paper's Figs. 11-14, and region maps (matplotlib, PNG): one name for the
plotting modules, each of one concept.

* ``style.py``: colours (C1 blue, C2 black, red kept for failure), labels, :func:`new_figure`,
  :func:`save`;
* ``mp_plots.py``: MP against the start (:func:`plot_mp_sweep`, :func:`plot_mp_lines`);
* ``responses.py``: responses against time (:func:`plot_responses`; a run is a Trajectory or a
  :class:`Run` with its fall time, checked by :func:`run_arrays`);
* ``regions.py``: region maps and their categories (:func:`plot_region_map`,
  :func:`plot_region_maps`, :func:`outcome_categories`).

Every function builds a :class:`matplotlib.figure.Figure` directly (no pyplot state, no backend
choice: that is left to the program that imports ripjax) and returns it; :func:`save` writes it.
"""

from __future__ import annotations

from .mp_plots import plot_mp_lines, plot_mp_sweep
from .regions import (
    OUTCOME_LABELS,
    Category,
    outcome_categories,
    plot_region_map,
    plot_region_maps,
    region_legend_handles,
)
from .responses import Run, plot_responses, run_arrays
from .style import FAIL_COLOR, controller_color, new_figure, poles_label, save

__all__ = [
    "FAIL_COLOR",
    "Category",
    "OUTCOME_LABELS",
    "Run",
    "controller_color",
    "new_figure",
    "plot_mp_sweep",
    "plot_mp_lines",
    "plot_responses",
    "run_arrays",
    "outcome_categories",
    "plot_region_map",
    "plot_region_maps",
    "region_legend_handles",
    "poles_label",
    "save",
]
