"""The exceptions ripjax raises for user mistakes.

:class:`InputError` (a ``ValueError``) means *the input was wrong*: the message names the argument,
what was expected and what came, in one line.  The CLI turns exactly these into a one-line error with
exit code 2; anything else is a bug and shows its traceback.
"""

from __future__ import annotations

__all__ = ["InputError", "PlacementError", "quoted", "QUOTE_LIMIT"]

QUOTE_LIMIT = 200
"""The most characters of a user's input an error message quotes (the rest is cut, with the count)."""


def quoted(value: object, limit: int = QUOTE_LIMIT) -> str:
    """``repr(value)`` for an error message, cut to ``limit`` characters: ``'abc...' (60000 characters)``."""
    text = value if isinstance(value, str) else None
    r = repr(value)
    if len(r) <= limit:
        return r
    n = len(text) if text is not None else len(r)
    return f"{r[:limit]}... ({n} characters)"


class InputError(ValueError):
    """A user mistake in an argument, a file or an option (one line: what was expected, what came)."""


class PlacementError(InputError):
    """The requested poles cannot be placed accurately (the achieved closed-loop poles are off)."""
