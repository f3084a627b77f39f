"""How the command line tells what went wrong, in one line: a mistake in what was typed (:class:`CLIError`,
exit 2; :func:`as_input_error` around a library call that only checks the input), an interruption
(:class:`CLIInterrupt`), a failed write (:class:`WriteError`; :func:`describe_os_error` for any
``OSError``).  :mod:`ripjax.cli.options` re-exports the first ones, where the subcommands import them."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

from ..errors import InputError

__all__ = ["CLIError", "CLIInterrupt", "MAX_MESSAGE", "first_line", "as_input_error", "WriteError",
           "describe_os_error"]


class CLIError(InputError):
    """A mistake in the command line: printed as one line, exit code 2."""


class CLIInterrupt(KeyboardInterrupt):
    """Ctrl-C or SIGTERM, with a message saying what was kept (exit code 130)."""


MAX_MESSAGE = 1000
"""The longest error line the CLI prints (messages quote at most 200 characters of an input, see
:func:`ripjax.errors.quoted`; this is the guard for any other)."""


def first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    line = text.splitlines()[0] if text else type(exc).__name__
    return line if len(line) <= MAX_MESSAGE else f"{line[:MAX_MESSAGE]}... ({len(line)} characters)"


@contextmanager
def as_input_error() -> Iterator[None]:
    """Around a library call that only checks what the user typed (a pole string, a parameter file):
    a ``ValueError`` there is a mistake in the input.  Computations are never wrapped in this, so a
    library bug keeps its traceback."""
    try:
        yield
    except InputError:
        raise
    except ValueError as exc:
        raise CLIError(first_line(exc)) from exc


class WriteError(OSError):
    """Writing the results failed (a full disk, an I/O error); the message names the file and the cause."""


def describe_os_error(exc: OSError) -> str:
    """One line: ``FILE: cause`` (or the error's own text when it names no file)."""
    if isinstance(exc, WriteError) or exc.filename is None:
        return str(exc)
    cause = exc.strerror or str(exc)
    return f"{exc.filename}: {cause}"
