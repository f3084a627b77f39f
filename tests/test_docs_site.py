"""The documentation site as a reader sees it (issue 23, item 9): built with mkdocs, opened in headless
Chromium at 1280 px with every request outside the site refused.  The math renders (the KaTeX served
with the site), and no table is cut off: each fits its column or scrolls inside it.  Screenshots go to
``$RIPJAX_DOCS_SCREENSHOTS`` (default: pytest's temporary folder)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("mkdocs", reason='needs the docs extra: pip install -e ".[docs]"')
sync_api = pytest.importorskip("playwright.sync_api", reason="needs the playwright Python package")

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = next((shutil.which(n) for n in ("chromium", "chromium-browser", "google-chrome") if shutil.which(n)),
                None)
pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(CHROMIUM is None, reason="Chromium is not installed (apt-get install -y chromium)")]

PAGES = ["rig.html", "search.html", "cli.html", "reproduction.html", "benchmarks.html"]

LAYOUT = """() => ({
  katex: document.querySelectorAll('.katex').length,
  raw_math: [...document.querySelectorAll('.arithmatex')].filter(e => !e.querySelector('.katex')).length,
  cut: [...document.querySelectorAll('.md-typeset table')].map((t, i) => {
      const w = t.closest('.md-typeset__scrollwrap') || t.parentElement;
      const scrolls = ['auto', 'scroll'].includes(getComputedStyle(w).overflowX);
      const fits = t.getBoundingClientRect().right <= w.getBoundingClientRect().right + 1;
      return (fits || scrolls) ? null : i; }).filter(i => i !== null),
  wider_than_window: [...document.querySelectorAll('.md-typeset table')].filter(t => {
      const w = t.closest('.md-typeset__scrollwrap') || t.parentElement;
      return w.getBoundingClientRect().right > window.innerWidth + 1; }).length,
  outside: window.__outside || 0,
})"""


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    """The site, built without --strict: the strict build (broken references) is CI's docs step."""
    out = tmp_path_factory.mktemp("site")
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    res = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--no-strict", "--clean", "--site-dir", str(out)],
                         cwd=ROOT, capture_output=True, text=True, timeout=300, env=env)
    assert res.returncode == 0, res.stderr[-3000:]
    return out


def test_math_renders_offline_and_tables_fit_or_scroll_at_1280_px(site, tmp_path):
    shots = Path(os.environ.get("RIPJAX_DOCS_SCREENSHOTS", tmp_path))
    shots.mkdir(parents=True, exist_ok=True)
    with sync_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        page = browser.new_page(viewport={"width": 1280, "height": 900})
        outside = []
        page.route("http*://**", lambda route: (outside.append(route.request.url), route.abort()))
        found = {}
        for name in PAGES:
            page.goto((site / name).as_uri())
            page.wait_for_load_state("load")
            page.wait_for_timeout(300)
            found[name] = page.evaluate(LAYOUT)
            page.screenshot(path=str(shots / f"{name}.png"), full_page=False)
        # the rig page's sensitivity table, whose last columns (Km, Kf) were cut off
        page.goto((site / "rig.html").as_uri())
        page.wait_for_load_state("load")
        kf = page.locator("table th", has_text="Kf").first
        kf.scroll_into_view_if_needed()
        box = kf.bounding_box()
        page.screenshot(path=str(shots / "rig_sensitivity.png"))
        browser.close()
    assert not outside, outside
    assert found["rig.html"]["katex"] >= 10 and found["rig.html"]["raw_math"] == 0, found["rig.html"]
    for name, f in found.items():
        assert f["cut"] == [] and f["raw_math"] == 0, (name, f)
    assert box is not None and box["x"] + box["width"] <= 1280, box  # Kf can be reached: the table scrolls in the page
