"""Screenshots of an HTML page (the report) in headless Chromium, to check its layout at given widths.

    python -m ripjax.viz.screenshot report/report.html --out shots --width 1000 --width 1400

writes ``shots/report_1000.png`` and ``shots/report_1400.png`` (full page height up to ``--height``)
and prints, per width, whether the page is wider than the window (a table or figure overflowing).

Needs a Chromium binary (``chromium``, ``chromium-browser`` or ``google-chrome`` on ``PATH``, or
``--chromium PATH``; on Debian/Ubuntu ``apt-get install -y chromium``).  Nothing else of ripjax uses
it; the test suite calls :func:`screenshot` when a Chromium is installed and skips otherwise.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import os

__all__ = ["find_chromium", "screenshot", "page_width", "main"]

_NAMES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")


def find_chromium() -> str | None:
    """The first Chromium-like browser on ``PATH``, or ``None``."""
    for name in _NAMES:
        found = shutil.which(name)
        if found:
            return found
    return None


def _run(browser: str, args: list, timeout: float) -> subprocess.CompletedProcess:
    with tempfile.TemporaryDirectory() as profile:
        cmd = [browser, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
               f"--user-data-dir={profile}", *args]
        return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)


def screenshot(html_path: str | os.PathLike[str], png_path: str | os.PathLike[str], *, width: int = 1000,
               height: int = 2000, chromium: str | None = None, timeout: float = 120.0) -> Path:
    """Render ``html_path`` at ``width`` x ``height`` CSS pixels into ``png_path``; returns the PNG path."""
    browser = chromium or find_chromium()
    if browser is None:
        raise FileNotFoundError("no Chromium found on PATH (install it with 'apt-get install -y chromium')")
    png = Path(png_path).resolve()
    png.parent.mkdir(parents=True, exist_ok=True)
    url = Path(html_path).resolve().as_uri()
    res = _run(browser, [f"--screenshot={png}", f"--window-size={width},{height}", url], timeout)
    if not png.is_file():
        raise RuntimeError(f"chromium wrote no screenshot (exit {res.returncode}): {res.stderr.strip()[-300:]}")
    return png


def page_width(html_path: str | os.PathLike[str], *, width: int = 1000, chromium: str | None = None,
               timeout: float = 120.0) -> tuple:
    """``(page, hidden)`` in a window ``width`` CSS px wide: the page's scroll width (larger than ``width``
    means the page overflows the window) and the most any element's content overflows its own box
    (a table wider than its scrolling column; 0 when everything fits)."""
    browser = chromium or find_chromium()
    if browser is None:
        raise FileNotFoundError("no Chromium found on PATH (install it with 'apt-get install -y chromium')")
    probe = ("<script>window.onload=function(){var h=0;document.querySelectorAll('body *').forEach(function(e){"
             "var s=getComputedStyle(e).overflowX;if(s=='auto'||s=='scroll'||s=='hidden'){"
             "h=Math.max(h,e.scrollWidth-e.clientWidth)}});"
             "document.title='W'+document.documentElement.scrollWidth+':'+h}</script>")
    src = Path(html_path).read_text(encoding="utf-8").replace("</body>", probe + "</body>", 1)
    with tempfile.TemporaryDirectory() as tmp:
        page = Path(tmp) / "probe.html"
        page.write_text(src, encoding="utf-8")
        res = _run(browser, [f"--window-size={width},1000", "--dump-dom", page.as_uri()], timeout)
    import re

    m = re.search(r"<title>W(\d+):(-?\d+)</title>", res.stdout)
    if m is None:
        raise RuntimeError(f"could not measure the page width (exit {res.returncode}): {res.stderr.strip()[-300:]}")
    return int(m.group(1)), int(m.group(2))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m ripjax.viz.screenshot", description=__doc__.split("\n\n")[0])
    ap.add_argument("html", help="the page to render (e.g. report/report.html)")
    ap.add_argument("--out", default=".", help="folder for the PNGs (default: here)")
    ap.add_argument("--width", type=int, action="append", help="window width in CSS px (repeatable; default 1000 1400)")
    ap.add_argument("--height", type=int, default=2000, help="window height in CSS px (default 2000)")
    ap.add_argument("--chromium", help="the browser binary (default: the first of chromium, chromium-browser, "
                                       "google-chrome on PATH)")
    args = ap.parse_args(argv)
    stem = Path(args.html).stem
    for w in args.width or [1000, 1400]:
        png = screenshot(args.html, Path(args.out) / f"{stem}_{w}.png", width=w, height=args.height,
                         chromium=args.chromium)
        page, hidden = page_width(args.html, width=w, chromium=args.chromium)
        print(f"{png}: page {page} px wide in a {w} px window" + (" (overflows)" if page > w else "")
              + (f"; a box hides {hidden} px of its content (scroll to see it)" if hidden > 0 else "; every box fits"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
