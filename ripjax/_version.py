"""The installed package's version: the one place that asks for it.

Looked up on first use (``importlib.metadata`` costs a few milliseconds, which ``import ripjax`` does not
pay) and remembered.  ``ripjax.__version__`` is this value; the layers below the entry points (``paper``,
``viz``) call :func:`version` rather than ``from .. import __version__``, so none of them imports the
package's face.
"""

from __future__ import annotations

from functools import cache

__all__ = ["version"]


@cache
def version() -> str:
    """The version of the installed ``ripjax`` distribution (``"0.0.0+unknown"`` in a source tree that was
    never installed)."""
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as _dist_version

    try:
        return _dist_version("ripjax")
    except PackageNotFoundError:  # running from a source tree without installation
        return "0.0.0+unknown"
