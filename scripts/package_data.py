"""Copy the package data that is made from results into the package: the one step between ``results/``
and ``ripjax/data/`` (experiments write only under ``results/``).

    python scripts/package_data.py            # copy results/optimized_poles.json -> ripjax/data/
    python scripts/package_data.py --check    # exit 1 (and say which) if a packaged copy differs

``ripjax/data/optimized_poles.json`` is what ``optimized:NAME`` reads in an installed package (no
``results/`` folder beside it); it is a byte-for-byte copy of ``results/optimized_poles.json``, which
``experiments/optimize_poles.py`` and ``experiments/robust_search.py`` write.  The other files of
``ripjax/data/`` (Table 1, the presets and rig profiles) are written by hand, not derived from results.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
COPIES = {ROOT / "results" / "optimized_poles.json": ROOT / "ripjax" / "data" / "optimized_poles.json"}
"""Each result file and its packaged copy."""


def stale() -> list[Path]:
    """The packaged copies that differ from their result file."""
    return [dst for src, dst in COPIES.items() if not dst.is_file() or dst.read_bytes() != src.read_bytes()]


def copy() -> list[Path]:
    """Copy every result file whose packaged copy differs (atomically: temporary file, then rename)."""
    done = []
    for src, dst in COPIES.items():
        if dst in stale():
            fd, tmp = tempfile.mkstemp(prefix=dst.name + ".", suffix=".tmp", dir=dst.parent)
            os.close(fd)
            shutil.copyfile(src, tmp)
            os.replace(tmp, dst)
            done.append(dst)
    return done


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="only check that the packaged copies are up to date")
    args = ap.parse_args(argv)
    if args.check:
        bad = stale()
        for dst in bad:
            print(f"{dst.relative_to(ROOT)} differs from its result file; run python scripts/package_data.py")
        return 1 if bad else 0
    for dst in copy():
        print(f"copied into {dst.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
