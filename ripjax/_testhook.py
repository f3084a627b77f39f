"""A pause point for the tests of interrupts (signals, Ctrl-C and resume, a second writer).

Set ``RIPJAX_TEST_PAUSE=<point>`` (or ``<point>:<n>`` for the n-th time the process reaches it) and the
process stops at that point: it prints ``ripjax: paused at <point>`` on stderr, creates the file named by
``RIPJAX_TEST_PAUSE_FILE`` (if set) and sleeps until it is signalled, for at most
``RIPJAX_TEST_PAUSE_S`` seconds (default 60), then carries on as if nothing happened.  A test then
signals the process at a known moment instead of sizing a run "long enough to outlast a loaded
machine".  The points:

* ``output-tmp``: :class:`ripjax.cli.output.OutputFolder` has made its temporary folder (and holds the
  ``--out`` lock);
* ``checkpoint``: the pole search has just written a checkpoint (:func:`ripjax.search.gradient.run_search`).

Unset (the normal case) :func:`pause` returns at once; it never changes what a run computes.
"""

from __future__ import annotations

import os
import sys
import time

_seen: dict[str, int] = {}


def pause(point: str) -> None:
    """Stop here if ``RIPJAX_TEST_PAUSE`` names ``point`` (see the module docstring)."""
    spec = os.environ.get("RIPJAX_TEST_PAUSE")
    if not spec:
        return
    name, _, nth = spec.partition(":")
    if name != point:
        return
    _seen[point] = _seen.get(point, 0) + 1
    if _seen[point] != (int(nth) if nth.strip().isdigit() else 1):
        return
    print(f"ripjax: paused at {point}", file=sys.stderr, flush=True)
    marker = os.environ.get("RIPJAX_TEST_PAUSE_FILE")
    if marker:
        with open(marker, "w") as fh:
            fh.write(f"{os.getpid()}\n")
    deadline = time.monotonic() + float(os.environ.get("RIPJAX_TEST_PAUSE_S", "60"))
    while time.monotonic() < deadline:
        time.sleep(0.05)
