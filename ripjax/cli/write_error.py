"""How a failed write is told: :class:`WriteError` (the results could not be written) and
:func:`describe_os_error` (any ``OSError`` as one line naming the file)."""

from __future__ import annotations

__all__ = ["WriteError", "describe_os_error"]


class WriteError(OSError):
    """Writing the results failed (a full disk, an I/O error); the message names the file and the cause."""


def describe_os_error(exc: OSError) -> str:
    """One line: ``FILE: cause`` (or the error's own text when it names no file)."""
    if isinstance(exc, WriteError) or exc.filename is None:
        return str(exc)
    cause = exc.strerror or str(exc)
    return f"{exc.filename}: {cause}"
