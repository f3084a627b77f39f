"""A package face whose names are imported on first use (PEP 562), shared by ``ripjax.search``,
``ripjax.paper`` and ``ripjax.viz``.

``from ripjax.search import run_search`` then imports :mod:`ripjax.search.gradient` (and JAX) only when
asked, and ``import ripjax.search.checkpoint`` stays as light as that module alone.  One of core's shared
private helpers (with :mod:`ripjax._checks`, :mod:`ripjax._testhook` and :mod:`ripjax._version`), which
every layer may import (``docs/architecture.md``).
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from collections.abc import Callable

__all__ = ["face"]


def face(package: str, names: dict[str, str]) -> tuple[Callable[[str], object], Callable[[], list[str]]]:
    """``(__getattr__, __dir__)`` for ``package`` whose public ``names`` map to the submodule defining them."""
    module = import_module(package)

    def __getattr__(name):
        if name in names:
            value = getattr(import_module(f"{package}.{names[name]}"), name)
            setattr(module, name, value)
            return value
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__():
        return sorted(set(vars(module)) | set(names))

    return __getattr__, __dir__
