"""The checks of a command line that need no JAX, run before a command's work (issue 23): a mistake in
``--params`` or ``--poles`` is one line in a fraction of a second, not after JAX's import."""

from __future__ import annotations

from typing import TYPE_CHECKING

from .errors import as_input_error

if TYPE_CHECKING:
    import argparse

__all__ = ["check_before_jax"]


def check_before_jax(args: argparse.Namespace) -> None:
    """The checks of ``--params`` and ``--poles`` that need no JAX, before a command starts its work (issue 23):
    an unknown preset, a missing parameter file or a pole string that does not parse is one line in a
    fraction of a second instead of after JAX's import.  The same functions give the same messages later
    (:func:`ripjax.presets.params_file`, ``ripjax.cli.controllers.pole_sets``); an ``lqr:`` spec needs the plant and
    is checked there."""
    params = getattr(args, "params", None)
    if isinstance(params, str):
        from ..presets import params_file

        with as_input_error():
            params_file(params)
    poles = getattr(args, "poles", None)
    texts = [poles] if isinstance(poles, str) else list(poles or []) if isinstance(poles, list) else []
    for text in texts:
        if not isinstance(text, str) or text.strip().lower().startswith("lqr:"):
            continue
        from ..poles import resolve_poles

        with as_input_error():
            resolve_poles(text, optimized_path=getattr(args, "optimized", None))
