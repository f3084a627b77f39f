"""Feedback during long waits: what the command is doing, on stderr.

Every wait of more than about two seconds says what it is (compiling, which pole set, how far) with
:func:`stage` (a line with a running clock) or :func:`ripjax.cli.output.progress_bar` (a bar with a
total).  Both write to stderr, and only when stderr is a terminal or the command was given
``--progress``; ``--quiet`` silences them.  So a log file or a pipe gets the results and no bar.
"""

from __future__ import annotations

import sys
import threading
import time
from contextlib import contextmanager
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import argparse
    from collections.abc import Iterator


__all__ = ["enabled", "stage", "note"]


def enabled(args: argparse.Namespace) -> bool:
    """Feedback on: not ``--quiet``, and stderr is a terminal or ``--progress`` was given."""
    if getattr(args, "quiet", False):
        return False
    if getattr(args, "progress", False):
        return True
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


def note(args: argparse.Namespace, text: str) -> None:
    """One line of feedback (when :func:`enabled`)."""
    if enabled(args):
        print(text, file=sys.stderr, flush=True)


@contextmanager
def stage(args: argparse.Namespace, text: str, tick: float = 1.0) -> Iterator[None]:
    """``with stage(args, "measure: C2 (1 of 3): held and caught on 16384 states"):`` prints the text with
    a running clock (rewritten in place on a terminal, every ``tick`` s) and then ``... done (12.3 s)``."""
    if not enabled(args):
        yield
        return
    tty = sys.stderr.isatty()
    t0 = time.perf_counter()
    stop = threading.Event()

    def clock():
        while not stop.wait(tick):
            print(f"\r{text} ... {time.perf_counter() - t0:.0f} s", end="", file=sys.stderr, flush=True)

    if tty:
        print(f"{text} ...", end="", file=sys.stderr, flush=True)
        th = threading.Thread(target=clock, daemon=True)
        th.start()
    else:
        print(f"{text} ...", file=sys.stderr, flush=True)
    ok = False
    try:
        yield
        ok = True
    finally:
        if tty:
            stop.set()
            th.join()
        end = "done" if ok else "stopped"
        prefix = f"\r{text} ... " if tty else f"{text}: "
        print(f"{prefix}{end} ({time.perf_counter() - t0:.1f} s)", file=sys.stderr, flush=True)


class Steps:
    """A sequence of named steps, each shown as a :func:`stage` line with its own clock:
    ``steps.next("measures of 8 pole sets")`` ends the previous step and starts this one."""

    def __init__(self, args, prefix: str):
        self.args, self.prefix, self.k, self._cm = args, prefix, 0, None

    def next(self, text: str) -> None:
        self.close()
        self.k += 1
        self._cm = stage(self.args, f"{self.prefix} [{self.k}] {text}")
        self._cm.__enter__()

    def close(self, failed: bool = False) -> None:
        if self._cm is not None:
            cm, self._cm = self._cm, None
            if failed:
                try:
                    cm.__exit__(RuntimeError, RuntimeError(), None)
                except RuntimeError:
                    pass
            else:
                cm.__exit__(None, None, None)

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        self.close(failed=exc_type is not None)
        return False
