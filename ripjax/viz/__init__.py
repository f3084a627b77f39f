"""Figures, the animation and the HTML report: draws what the lower layers computed.

The public face (each name imported on first use; importing it chooses no Matplotlib backend): the
region maps and MP curves of :mod:`~ripjax.viz.plots`, the paper's figures
(:func:`~ripjax.viz.paper_figures.write_figures`), the animation (:mod:`~ripjax.viz.animate`),
:func:`~ripjax.viz.report.build_report` and the search figures
(:func:`~ripjax.viz.search_figures.make_figures`, :func:`~ripjax.viz.search_figures.write_table`).
Anything else is imported from its module.
"""

from .._lazy import face as _face

_NAMES = {
    **dict.fromkeys(["new_figure", "save"], "style"),
    **dict.fromkeys(["plot_mp_sweep", "plot_mp_lines"], "mp_plots"),
    **dict.fromkeys(["plot_responses", "Run"], "responses"),
    **dict.fromkeys(["plot_region_map", "plot_region_maps", "outcome_categories", "OUTCOME_LABELS"], "regions"),
    **dict.fromkeys(["write_figures"], "paper_figures"),
    **dict.fromkeys(["render_animation"], "animate"),
    **dict.fromkeys(["build_report"], "report"),
    **dict.fromkeys(["make_figures", "write_table"], "search_figures"),
    **dict.fromkeys(["robust_figure"], "robust_figures"),
    **dict.fromkeys(["plot_rig_response"], "rig_plots"),
}
__all__ = sorted(_NAMES)
__getattr__, __dir__ = _face(__name__, _NAMES)
