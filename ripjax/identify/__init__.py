"""System identification: the plant of a rig from its logs (issue 21; docs/identify.md).

The public face (each name imported on first use): the log format (:func:`~ripjax.identify.logs.read_log`,
:func:`~ripjax.identify.logs.write_log`, :class:`~ripjax.identify.logs.Log`), the recommended experiment
(:func:`~ripjax.identify.excite.excitation`), the open-loop response to a voltage sequence
(:func:`~ripjax.identify.openloop.simulate_open_loop`), the identifiable coordinates
(:mod:`ripjax.identify.coords`), the fit (:func:`~ripjax.identify.fit.fit`), the tolerance profile from its
standard errors (:func:`~ripjax.identify.tolerance.tolerance_table`), the derivative-free comparison
(:func:`~ripjax.identify.cmaes.fit_cmaes`) and synthetic logs (:func:`~ripjax.identify.synthetic.synthetic_log`).
"""

from .._lazy import face as _face

_NAMES = {
    **dict.fromkeys(["COLUMNS", "Log", "read_log", "read_sequence", "write_log", "log_from_arrays"], "logs"),
    **dict.fromkeys(["Excitation", "excitation", "hanging_frequency"], "excite"),
    **dict.fromkeys(["simulate_open_loop", "open_loop_states"], "openloop"),
    **dict.fromkeys(["Coordinates", "coordinates", "combinations", "default_fit_keys"], "coords"),
    **dict.fromkeys(["FitSettings", "FitResult", "Problem", "make_problem", "fit", "residuals", "normal_equations",
                     "NotConverged"],
                    "fit"),
    **dict.fromkeys(["tolerance_table", "tolerance_toml", "load_tolerance"], "tolerance"),
    **dict.fromkeys(["fit_cmaes"], "cmaes"),
    **dict.fromkeys(["synthetic_log", "rig_log"], "synthetic"),
}
__all__ = sorted(_NAMES)
__getattr__, __dir__ = _face(__name__, _NAMES)
