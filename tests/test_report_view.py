"""The HTML report readable at a glance at 1280 px (issue 23, item 10): the optimiser's record as a table,
region maps whose text is drawn at the size shown, MP curves one panel per pole set."""

from __future__ import annotations

import json
import os
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from ripjax.poles import packaged_optimized_path
from ripjax.viz.report import plot_mp_panels, recorded_table

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.xdist_group("report")  # with test_report.py: one worker, the measures' kernels once


def test_the_optimisers_record_is_a_table_with_one_row_per_set():
    entries = json.loads(Path(packaged_optimized_path()).read_text())
    table = recorded_table(entries)
    assert table.startswith("<table class='recorded'>") and " = " not in table  # no key = value dump
    assert table.count("<tr>") == 1 + len(entries)
    for header in ("objective", "method", "held", "caught", "budget", "command"):
        assert f"<th>{header}</th>" in table
    row = re.search(r"<b>caught</b>.*?</tr>", table).group(0)
    assert "<td>caught</td>" in row and f"<td>{entries['caught']['held']:.3f}</td>" in row
    assert f"<td>{entries['caught']['evaluations']:g} evaluations</td>" in row  # the budget the search recorded


def test_mp_curves_get_one_panel_per_set_with_its_intervals():
    v = np.linspace(-1.5, 1.5, 31)
    mp = {"C1": np.where(np.abs(v) < 0.55, np.abs(v), 6.0), "C2": np.where(np.abs(v) < 0.86, np.abs(v), 6.0),
          "opt": np.where(np.abs(v) < 1.2, np.abs(v), 6.0)}
    caught = {n: m < 0.5 for n, m in mp.items()}
    fig = plot_mp_panels(v, mp, caught, title="t")
    shown = [ax for ax in fig.axes if ax.get_visible()]
    assert len(shown) == 3
    titles = [ax.get_title() for ax in shown]
    assert titles[0].startswith("C1\nheld [-0.50, 0.50]") and titles[2].startswith("opt\nheld [-1.10, 1.10]")


CHROMIUM = next((shutil.which(n) for n in ("chromium", "chromium-browser", "google-chrome") if shutil.which(n)),
                None)


@pytest.mark.slow
@pytest.mark.skipif(CHROMIUM is None, reason="Chromium is not installed (apt-get install -y chromium)")
def test_at_1280_px_the_figures_are_shown_at_their_drawn_size(tmp_path):
    sync_api = pytest.importorskip("playwright.sync_api")
    from ripjax.cli.report import make_report

    # two of the packaged sets (every set is measured for the page: the view, not the number of sets, is
    # the subject here), at test_report.py's sizes: the same compiled programs (measured alone, smaller
    # grids cost 11.8 CPU-s against 15.7, but in one process after test_report 10.5 against 8.6)
    shipped = json.loads(Path(packaged_optimized_path()).read_text())
    two = tmp_path / "two.json"
    two.write_text(json.dumps({k: shipped[k] for k in ("caught", "caught_u_max_10")}))
    page = make_report(tmp_path / "r", reproduction_dir=ROOT / "results" / "paper", optimized_path=two,
                       reach_resolution=0.05, n_box=64, region_points=(9, 7))
    shots = Path(os.environ.get("RIPJAX_SCREENSHOTS", tmp_path / "shots"))
    shots.mkdir(parents=True, exist_ok=True)
    with sync_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        view = browser.new_page(viewport={"width": 1280, "height": 900})
        view.goto(page.as_uri())
        view.wait_for_load_state("load")
        scale = view.evaluate("""() => [...document.querySelectorAll('figure img')]
            .filter(i => /Caught \\/ held \\/ fell|one panel per pole set/.test(i.alt))
            .map(i => i.getBoundingClientRect().width / i.naturalWidth)""")
        rows = view.evaluate("() => document.querySelectorAll('table.recorded tbody tr').length")
        for i, heading in enumerate(("As recorded", "Region maps", "MP against")):
            view.evaluate("(s) => [...document.querySelectorAll('h3')].find(h => h.textContent.includes(s))"
                          ".scrollIntoView()", heading)
            view.screenshot(path=str(shots / f"report_1280_{i}.png"))
        browser.close()
    assert rows == 2
    assert len(scale) == 4 and min(scale) >= 0.95, scale  # region maps and MP panels, both limits: not shrunk
