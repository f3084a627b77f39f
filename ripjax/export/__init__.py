"""``ripjax.export``: the controller a rig runs, as C, Python, MATLAB or JSON (issue 21).

:func:`~ripjax.export.controller.design_controller` places a pole set on a plant for a rig profile and
checks that the sampled loop is stable; the :class:`~ripjax.export.controller.ControllerSpec` it returns
holds every number the controller computes with (the gain, the sample period, the rate filter's
coefficient, the voltage clip, the reference, the encoder resolution).
:func:`~ripjax.export.formats.export_files` writes it in a format of
:data:`~ripjax.export.formats.FORMATS`:

* ``c``: ``NAME.h`` and ``NAME.c`` (:mod:`ripjax.export.c`): ``NAME_init``, ``NAME_step(state, theta1,
  theta2)`` and ``NAME_step_counts(state, counts1, counts2)``, no allocation, no library call;
* ``python``: ``NAME.py`` (:mod:`ripjax.export.python`), a module without imports with a ``Controller``;
* ``matlab``: ``NAME.m`` and ``NAME_counts.m`` (:mod:`ripjax.export.matlab`), MATLAB / Octave functions;
* ``json``: ``NAME.json`` (:mod:`ripjax.export.json_spec`), the numbers (read back by
  :func:`~ripjax.export.json_spec.spec_from_json`).

Each file starts with a comment naming the plant, the poles and the rig it was designed for, and the
equations (:mod:`ripjax.export.controller`).  Every format computes the voltages of ripjax's own rig
controller (:func:`ripjax.rig.rig_trace`) to float precision (``tests/test_export.py``).  The names below
are imported on first use (``import ripjax.export.names`` needs no JAX).

Example:
    >>> from ripjax.export import design_controller, export_files
    >>> files = export_files(design_controller("C2"), "c")
    >>> sorted(files)
    ['ripjax_controller.c', 'ripjax_controller.h']
"""

from .._lazy import face as _face

_NAMES = {
    **dict.fromkeys(["ControllerSpec", "design_controller", "controller_spec", "sampled_loop_matrix",
                     "spectral_radius", "describe_plant", "describe_rig", "header_lines"], "controller"),
    **dict.fromkeys(["FORMATS", "export_files"], "formats"),
    **dict.fromkeys(["FORMAT_NAMES", "DEFAULT_NAME", "check_name"], "names"),
    **dict.fromkeys(["spec_to_dict", "spec_to_json", "spec_from_json"], "json_spec"),
}
__all__ = sorted(_NAMES)
__getattr__, __dir__ = _face(__name__, _NAMES)
