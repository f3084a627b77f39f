"""The shipped plant presets: the rigs people own (docs/furuta.md), by name wherever a parameter file is taken.

``ripjax/data/presets/<name>.toml`` holds each preset's full-model parameters with the source of every value;
``ripjax/data/rigs/<name>.toml`` its rig profile (:func:`ripjax.rig.load_rig`).
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING

from .errors import InputError

if TYPE_CHECKING:
    import os

__all__ = ["PRESETS_DIR", "preset_names", "resolve_params_path", "params_file"]

PRESETS_DIR = Path(str(resources.files("ripjax") / "data" / "presets"))
"""Where the shipped plant presets live (``<name>.toml``, each value with its source)."""


def preset_names() -> list:
    """The names of the shipped plant presets (``--params NAME``)."""
    return sorted(p.stem for p in PRESETS_DIR.glob("*.toml"))


def resolve_params_path(path: str | os.PathLike[str]) -> Path:
    """A parameter file's path, or a preset's file for a bare preset name (one without a suffix or folder that
    is not an existing file); an unknown bare name is one line listing the known presets."""
    p = Path(path)
    if p.exists() or p.suffix or len(p.parts) != 1:
        return p
    names = preset_names()
    if p.name in names:
        return PRESETS_DIR / f"{p.name}.toml"
    raise InputError(f"unknown preset or parameter file {str(path)!r}; known presets: {', '.join(names)} "
                     f"(or the path of a TOML file)")


def params_file(path: str | os.PathLike[str]) -> Path:
    """The parameter file ``path`` names (:func:`resolve_params_path`), checked to exist and be a file; the
    first checks of :func:`ripjax.load_params`, also run by the CLI before JAX loads.  One-line InputError."""
    p = resolve_params_path(path)
    if not p.exists():
        raise InputError(f"parameter file {p} not found")
    if not p.is_file():
        raise InputError(f"parameter file {p} is not a file")
    return p
