"""What the export's formats and files are called (no JAX: the CLI checks ``--format`` and ``--name`` with it
before JAX's import)."""

from __future__ import annotations

import keyword
import re

from ..errors import InputError, quoted

__all__ = ["FORMAT_NAMES", "DEFAULT_NAME", "check_name"]

FORMAT_NAMES = ("c", "python", "matlab", "json")
"""The export formats (:data:`ripjax.export.formats.FORMATS`)."""

DEFAULT_NAME = "ripjax_controller"
"""The default base name of the files and the prefix of the C functions."""

MATLAB_KEYWORDS = frozenset({"break", "case", "catch", "classdef", "continue", "else", "elseif", "end", "for",
                             "function", "global", "if", "otherwise", "parfor", "persistent", "return", "spmd",
                             "switch", "try", "while"})
"""MATLAB's reserved words (``iskeyword``): none can name a function."""


def check_name(name: object, what: str = "the controller's name") -> str:
    """``name`` if it can name a C prefix, a MATLAB function and a Python module: a letter, then letters,
    digits or ``_``, at most 40 characters (with ``_counts`` within MATLAB's 63), no Python or MATLAB
    keyword; else a one-line :class:`~ripjax.errors.InputError` that starts with ``what``."""
    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z][A-Za-z0-9_]{0,39}", name):
        raise InputError(f"{what} must be a letter followed by letters, digits or _ (at most 40 characters: it "
                         f"names the C functions, the MATLAB function and the Python module), got {quoted(name)}")
    if keyword.iskeyword(name) or name in MATLAB_KEYWORDS:
        raise InputError(f"{what} {name!r} is a Python or MATLAB keyword; choose another")
    return name
