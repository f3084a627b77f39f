"""``ripjax.export``: the controller a rig runs, as C, Python, MATLAB or JSON (issue 21).

:func:`design_controller` places a pole set on a plant for a rig profile and checks that the sampled loop
is stable; the :class:`ControllerSpec` it returns holds every number the controller computes with (the
gain, the sample period, the rate filter's coefficient, the voltage clip, the reference, the encoder
resolution).  :func:`export_files` writes it in a format of :data:`FORMATS`:

* ``c``: ``NAME.h`` and ``NAME.c`` (:mod:`ripjax.export.c`): ``NAME_init``, ``NAME_step(state, theta1,
  theta2)`` and ``NAME_step_counts(state, counts1, counts2)``, no allocation, no library call;
* ``python``: ``NAME.py`` (:mod:`ripjax.export.python`), a module without imports with a ``Controller``;
* ``matlab``: ``NAME.m`` and ``NAME_counts.m`` (:mod:`ripjax.export.matlab`), MATLAB / Octave functions;
* ``json``: ``NAME.json`` (:mod:`ripjax.export.json_spec`), the numbers (read back by :func:`spec_from_json`).

Each file starts with a comment naming the plant, the poles and the rig it was designed for, and the
equations (:mod:`ripjax.export.controller`).  Every format computes the voltages of ripjax's own rig
controller (:func:`ripjax.rig.rig_trace`) to float precision (``tests/test_export.py``).

Example:
    >>> from ripjax.export import design_controller, export_files
    >>> files = export_files(design_controller("C2"), "c")
    >>> sorted(files)
    ['ripjax_controller.c', 'ripjax_controller.h']
"""

from __future__ import annotations

import keyword
import re

from ..errors import InputError, quoted
from .c import c_files
from .controller import (
    ControllerSpec,
    controller_spec,
    describe_plant,
    describe_rig,
    design_controller,
    header_lines,
    sampled_loop_matrix,
    spectral_radius,
)
from .json_spec import json_file, spec_from_json, spec_to_dict, spec_to_json
from .matlab import matlab_files
from .python import python_file

__all__ = ["ControllerSpec", "design_controller", "controller_spec", "sampled_loop_matrix", "spectral_radius",
           "describe_plant", "describe_rig", "header_lines", "spec_to_dict", "spec_to_json", "spec_from_json",
           "FORMATS", "DEFAULT_NAME", "check_name", "export_files"]

FORMATS = {"c": c_files, "python": python_file, "matlab": matlab_files, "json": json_file}
"""The formats: name -> ``emit(spec, name) -> {file name: text}``."""

DEFAULT_NAME = "ripjax_controller"
"""The default base name of the files and the prefix of the C functions."""

_MATLAB_KEYWORDS = {"break", "case", "catch", "classdef", "continue", "else", "elseif", "end", "for", "function",
                    "global", "if", "otherwise", "parfor", "persistent", "return", "spmd", "switch", "try", "while"}


def check_name(name) -> str:
    """``name`` if it can name a C prefix, a MATLAB function and a Python module: a letter, then letters,
    digits or ``_``, at most 40 characters (MATLAB's limit with ``_counts``), no keyword; else one line."""
    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z][A-Za-z0-9_]{0,39}", name):
        raise InputError(f"the controller's name must be a letter followed by letters, digits or _ (at most 40 "
                         f"characters: it names the C functions, the MATLAB function and the Python module), got "
                         f"{quoted(name)}")
    if keyword.iskeyword(name) or name in _MATLAB_KEYWORDS:
        raise InputError(f"the controller's name {name!r} is a Python or MATLAB keyword; choose another")
    return name


def export_files(spec: ControllerSpec, fmt: str, name: str = DEFAULT_NAME) -> dict:
    """``{file name: text}`` of ``spec`` in format ``fmt`` (a key of :data:`FORMATS`)."""
    if fmt not in FORMATS:
        raise InputError(f"unknown export format {quoted(fmt)}; expected one of {', '.join(FORMATS)}")
    if not isinstance(spec, ControllerSpec):
        raise InputError(f"spec must be a ripjax.export.ControllerSpec, got {type(spec).__name__}")
    return FORMATS[fmt](spec, check_name(name))
