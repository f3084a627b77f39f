"""The export formats, by name: :data:`FORMATS` and :func:`export_files`."""

from __future__ import annotations

from ..errors import InputError, quoted
from .c import c_files
from .controller import ControllerSpec
from .json_spec import json_file
from .matlab import matlab_files
from .names import DEFAULT_NAME, FORMAT_NAMES, check_name
from .python import python_file

__all__ = ["FORMATS", "export_files"]

FORMATS = {"c": c_files, "python": python_file, "matlab": matlab_files, "json": json_file}
"""The formats (:data:`~ripjax.export.names.FORMAT_NAMES`): name -> ``emit(spec, name) -> {file name: text}``."""
assert tuple(FORMATS) == FORMAT_NAMES


def export_files(spec: ControllerSpec, fmt: str, name: str = DEFAULT_NAME) -> dict:
    """``{file name: text}`` of ``spec`` in format ``fmt`` (a key of :data:`FORMATS`), the files and the C
    functions named after ``name`` (:func:`~ripjax.export.names.check_name`)."""
    if fmt not in FORMATS:
        raise InputError(f"unknown export format {quoted(fmt)}; expected one of {', '.join(FORMATS)}")
    if not isinstance(spec, ControllerSpec):
        raise InputError(f"spec must be a ripjax.export.ControllerSpec, got {type(spec).__name__}")
    return FORMATS[fmt](spec, check_name(name))
