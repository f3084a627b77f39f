"""Refresh ``tests/file_seconds.json`` (how ``conftest`` orders the files for the two workers) from a
``RIPJAX_TEST_TIMES`` run of the whole suite::

    RIPJAX_TEST_TIMES=/tmp/times.tsv RIPJAX_TEST_CACHE_DIR=$(mktemp -d) python -m pytest -q
    python tests/file_seconds.py /tmp/times.tsv

Each file's number is the wall seconds of its tests (setup, call and teardown) in that run.
"""

import collections
import json
import sys
from pathlib import Path


def file_seconds(lines):
    """``{file name: seconds}``, the most expensive first, from the lines of a ``RIPJAX_TEST_TIMES`` file."""
    total = collections.Counter()
    for line in lines:
        fields = line.rstrip("\n").split("\t")
        if len(fields) >= 3 and fields[1] == "all":
            total[Path(fields[0].split("::")[0]).name] += float(fields[2])
    return {name: round(s, 2) for name, s in sorted(total.items(), key=lambda kv: (-kv[1], kv[0]))}


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: python tests/file_seconds.py TIMES  (a RIPJAX_TEST_TIMES file of a whole-suite run)")
    seconds = file_seconds(Path(sys.argv[1]).read_text().splitlines())
    if not seconds:
        sys.exit(f"{sys.argv[1]}: no RIPJAX_TEST_TIMES lines (nodeid, all, wall, ...)")
    out = Path(__file__).with_name("file_seconds.json")
    out.write_text(json.dumps(seconds, indent=1) + "\n")
    print(f"{out}: {len(seconds)} files, {sum(seconds.values()):.0f} s")
