"""End-to-end tests of ``ripjax design`` in a real browser: headless Chromium driven by Playwright.

The server runs in a subprocess in float64 on a 21 x 21 grid with 256 Sobol starts
(:data:`ripjax.design.testing.SHARED_ARGS`: the one server of this file and ``test_design_server.py``,
which run in one xdist worker, one after the other); every number the page shows is compared with the
library's own computation for the same poles (in this process, also float64).  Screenshots go to
``$RIPJAX_DESIGN_SCREENSHOTS`` (default: pytest's temporary folder).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import urllib.request
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("bokeh", reason='needs the design extra: pip install ".[design]"')
sync_api = pytest.importorskip("playwright.sync_api", reason="needs the playwright Python package")

import ripjax  # noqa: E402
from ripjax.design.testing import (  # noqa: E402
    SHARED_ARGS,
    reference,
    reference_response,
    release_shared_server,
    shared_server,
)


def _chromium():
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


CHROMIUM = _chromium()
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("design"),  # the server of test_design_server.py too
              pytest.mark.skipif(CHROMIUM is None, reason="Chromium is not installed (apt-get install -y chromium)")]

GRID, SOBOL = 21, 256

READY = """() => { const d = window.Bokeh && Bokeh.documents.length && Bokeh.documents[0]; if (!d) return false;
  const s = d.get_model_by_name('status'); return !!s && s.text.includes("data-state='ready'"); }"""
POS = """([name, x, y]) => { const m = Bokeh.documents[0].get_model_by_name(name); const pv = Bokeh.index.find_one(m);
  const el = pv.canvas_view.events_el || pv.canvas_view.el; const r = el.getBoundingClientRect();
  return [r.left + pv.frame.x_scale.compute(x), r.top + pv.frame.y_scale.compute(y)]; }"""
MODEL = """(name) => { const m = Bokeh.documents[0].get_model_by_name(name);
  return m.text !== undefined ? m.text : m.value; }"""
POLL = {"polling": 100}
"""How the waits poll: every 100 ms.  Playwright's default ("raf", on every animation frame) keeps the
page producing frames for as long as a test waits: Chromium used 0.76 CPU-s per 10 s of waiting so, 0.19
polling every 100 ms (and 0.01-0.05 idle: the page itself does not burn CPU)."""
MAP = """() => { const d = Bokeh.documents[0].get_model_by_name('map_src').data; const img = d.image[0];
  return {shape: img.shape, values: Array.from(img)}; }"""


@pytest.fixture(scope="module")
def shots(tmp_path_factory):
    d = os.environ.get("RIPJAX_DESIGN_SCREENSHOTS")
    path = Path(d) if d else tmp_path_factory.mktemp("design_screenshots")
    path.mkdir(parents=True, exist_ok=True)
    print(f"\nscreenshots: {path}")
    return path


@pytest.fixture(scope="module")
def server(request):
    assert SHARED_ARGS == ("--grid", str(GRID), "--sobol", str(SOBOL), "--float64")
    srv = shared_server(*SHARED_ARGS)
    yield srv
    release_shared_server(request, *SHARED_ARGS)


@pytest.fixture(scope="module")
def browser():
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        yield b
        b.close()


@pytest.fixture(scope="module")
def page(server, browser):
    ctx = browser.new_context(viewport={"width": 1400, "height": 1100})
    pg = ctx.new_page()
    errors = []
    pg.on("pageerror", lambda e: errors.append(str(e)))
    pg.goto(server.url)
    pg.wait_for_function(READY, timeout=90_000, **POLL)
    pg.errors = errors
    yield pg
    ctx.close()


def _wait_ready(pg, timeout=60_000):
    pg.wait_for_timeout(150)
    pg.wait_for_function(READY, timeout=timeout, **POLL)


def _shown(pg) -> dict:
    """The numbers as the page shows them (parsed from the numbers panel's HTML)."""
    html = pg.evaluate(MODEL, "numbers")

    def attr(name):
        m = re.search(rf"data-{name}='([^']*)'", html)
        assert m, f"{name} not on the page: {html[:300]}"
        return m.group(1)

    caught, n = (int(v) for v in attr("caught").split("/"))
    held, _ = (int(v) for v in attr("held").split("/"))
    out = {"K": np.array(json.loads(attr("k"))), "caught": caught, "held": held, "n_sobol": n,
           "reach_x2": float(attr("reach-x2")), "reach_x1": float(attr("reach-x1")), "html": html}
    if "data-peak-u" in html:
        out.update(peak_u=float(attr("peak-u")), settling=float(attr("settling")), verdict=attr("verdict"))
    m = pg.evaluate(MAP)
    out["classes"] = np.array(m["values"], dtype=float).reshape(m["shape"]).astype(int)
    return out


def _poles(pg):
    return ripjax.parse_poles(pg.evaluate(MODEL, "pole_input"))


_REFERENCES: dict = {}


def _reference(poles):
    """:func:`reference` for the page's grid and Sobol set, computed once per pole set (C2 is checked by
    three tests; each reference costs its two axis reaches)."""
    key = tuple(np.sort_complex(np.round(np.asarray(poles, dtype=complex), 12)))
    if key not in _REFERENCES:
        _REFERENCES[key] = reference(poles, n=GRID, n_sobol=SOBOL)
    return _REFERENCES[key]


def _assert_matches_library(shown, poles):
    ref = _reference(poles)
    np.testing.assert_allclose(shown["K"], ref["K"], rtol=1e-9, atol=1e-12)
    assert shown["n_sobol"] == ref["n_sobol"] == SOBOL
    assert shown["caught"] == ref["caught"]
    assert shown["held"] == ref["held"]
    assert shown["reach_x2"] == pytest.approx(ref["reach_x2"], abs=1e-9)
    assert shown["reach_x1"] == pytest.approx(ref["reach_x1"], abs=1e-9)
    assert shown["classes"].shape == (GRID, GRID)
    differ = int(np.sum(shown["classes"] != ref["classes"]))
    assert differ == 0, f"{differ} map cells differ from the library's verdicts"
    return ref


def _drag(pg, fig, start, end, steps=12):
    x0, y0 = pg.evaluate(POS, [fig, *start])
    x1, y1 = pg.evaluate(POS, [fig, *end])
    pg.mouse.move(x0, y0)
    pg.mouse.down()
    for k in range(1, steps + 1):
        pg.mouse.move(x0 + (x1 - x0) * k / steps, y0 + (y1 - y0) * k / steps)
        pg.wait_for_timeout(25)
    pg.mouse.up()


def test_load_shows_the_library_values_for_c2(page, shots):
    assert np.allclose(np.sort_complex(_poles(page)), np.sort_complex(ripjax.C2))
    shown = _shown(page)
    _assert_matches_library(shown, ripjax.C2)
    assert (shown["classes"] == 2).any() and (shown["classes"] == 0).any()  # the map has both verdicts
    page.screenshot(path=str(shots / "design_load_1400.png"), full_page=True)
    assert not page.errors


def test_drag_moves_the_pair_and_the_views_follow(page, shots):
    before = _shown(page)
    _drag(page, "splane", (-5.0, 3.0), (-2.0, 1.5))
    page.wait_for_function("() => Bokeh.documents[0].get_model_by_name('pole_input').value.includes('-2±1.5j')",
                           timeout=30_000, **POLL)
    _wait_ready(page)
    p = _poles(page)
    # the conjugate moved along, the real poles stayed where they were
    assert np.allclose(np.sort_complex(p), np.sort_complex(np.array([-2 + 1.5j, -2 - 1.5j, -4.1, -5.0])))
    shown = _shown(page)
    ref = _assert_matches_library(shown, p)
    assert shown["caught"] != before["caught"] or (shown["classes"] != before["classes"]).any()
    assert ref["caught"] != _reference(ripjax.C2)["caught"]
    # a real pole stays on the real axis however it is dragged
    _drag(page, "splane", (-4.1, 0.0), (-3.0, 2.0))
    page.wait_for_function("() => Bokeh.documents[0].get_model_by_name('pole_input').value.includes('-3,') || "
                           "Bokeh.documents[0].get_model_by_name('pole_input').value.endsWith('-3')",
                           timeout=30_000, **POLL)
    _wait_ready(page)
    p = _poles(page)
    assert np.sum(np.abs(p.imag) == 0) == 2 and np.any(np.isclose(p, -3.0))
    _assert_matches_library(_shown(page), p)
    page.screenshot(path=str(shots / "design_after_drag_1400.png"), full_page=True)


def test_click_on_the_map_gives_the_response_from_there(page):
    x, y = page.evaluate(POS, ["region_map", 1.0, 0.6])
    page.mouse.click(x, y)
    page.wait_for_function("() => Bokeh.documents[0].get_model_by_name('resp_angles').title.text.includes('[1.0')",
                           timeout=30_000, **POLL)
    _wait_ready(page)
    start = page.evaluate("() => Bokeh.documents[0].get_model_by_name('start_src').data")
    x0 = [float(start["x"][0]), float(start["y"][0]), 0.0, 0.0]
    assert x0[0] == pytest.approx(1.0, abs=0.05) and x0[1] == pytest.approx(0.6, abs=0.05)
    shown = _shown(page)
    ref = reference_response(_poles(page), x0)
    assert shown["verdict"] == ref["verdict"]
    assert shown["peak_u"] == pytest.approx(ref["peak_u"], rel=1e-6)
    if np.isfinite(ref["settling"]):
        assert shown["settling"] == pytest.approx(ref["settling"], abs=1e-9)
    # the plotted trajectory is the library's
    traj = page.evaluate("() => { const d = Bokeh.documents[0].get_model_by_name('traj_src').data;"
                         " return [Array.from(d.t), Array.from(d.x2), Array.from(d.u)]; }")
    t, x2, u = (np.asarray(v) for v in traj)
    tr = ripjax.simulate(_shown(page)["K"], np.asarray(x0))
    idx = np.rint(t / 1e-3).astype(int)
    np.testing.assert_allclose(x2, np.asarray(tr.x)[idx, 1], rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(u, np.asarray(tr.u)[idx], rtol=1e-7, atol=1e-9)


def test_invalid_pole_strings_give_an_inline_error_and_the_server_lives_on(page, server):
    box = page.locator("input.bk-input[type=text]")
    good = page.evaluate(MODEL, "pole_input")
    for text, expect in [("-1,-5,-1+3j", "expected 4 poles"), ("-1,-5,-1+3j,-2-3j", "conjugate pairs"),
                         ("banana", "unknown pole set"), ("-1,-5,-1+3j,-1-3x", "cannot read")]:
        box.fill(text)
        box.press("Enter")
        page.wait_for_function("(e) => Bokeh.documents[0].get_model_by_name('pole_error').text.includes(e)",
                               arg=expect, timeout=15_000, **POLL)
        assert server.alive()
        with urllib.request.urlopen(server.url + "api/health", timeout=10) as r:
            assert json.load(r)["ok"] is True
    # the design is unchanged by bad input, and a good string still works
    assert np.allclose(np.sort_complex(ripjax.parse_poles(good)), np.sort_complex(_poles_after_error(page, good)))
    box.fill("C1")
    box.press("Enter")
    page.wait_for_function("() => Bokeh.documents[0].get_model_by_name('pole_error').text === ''",
                           timeout=15_000, **POLL)
    page.wait_for_function("() => Bokeh.documents[0].get_model_by_name('pole_input').value.startsWith('-1±3j')",
                           timeout=15_000, **POLL)
    _wait_ready(page)
    _assert_matches_library(_shown(page), ripjax.C1)


def _poles_after_error(page, good):
    # the server kept its poles: the JSON export still holds the last valid set
    exp = json.loads(page.evaluate(MODEL, "export"))
    return ripjax.parse_poles(exp["pole_string"])


IMPROVED = """() => { const t = Bokeh.documents[0].get_model_by_name('opt_progress').text;
  const m = t.match(/best ([0-9.]+) \\(start ([0-9.]+)\\)/); return !!m && parseFloat(m[1]) > parseFloat(m[2]); }"""


def test_optimise_from_here_moves_the_poles_and_keeps_the_caught_fraction(page, shots):
    """The optimiser's budget is wall-clock seconds (the page's choice); the test does not rely on how
    many steps a loaded machine takes in them: it asks for the longest budget (20 s) and presses Stop once
    the progress line shows a better caught fraction than the start's (at 5 s a loaded machine took too
    few steps to improve on C1's, and the poles stayed)."""
    before_poles = _poles(page)
    before = _shown(page)
    page.locator("select[name=opt_seconds]").select_option(label="for 20 s")
    page.get_by_role("button", name="Optimise from here").click()
    page.wait_for_function("() => Bokeh.documents[0].get_model_by_name('opt_progress').text.includes('step')",
                           timeout=120_000, **POLL)
    page.screenshot(path=str(shots / "design_optimising_1400.png"), full_page=True)
    page.wait_for_function(IMPROVED, timeout=120_000, **POLL)
    stop = page.get_by_role("button", name="Stop")
    if stop.is_enabled():  # not finished on its own meanwhile
        stop.click()
    page.wait_for_function("() => Bokeh.documents[0].get_model_by_name('opt_progress').text.includes('data-opt-done')",
                           timeout=120_000, **POLL)
    _wait_ready(page)
    done = page.evaluate(MODEL, "opt_progress")
    assert "data-opt-best" in done, done  # a better set was found and set
    after_poles = _poles(page)
    assert not np.allclose(np.sort_complex(after_poles), np.sort_complex(before_poles)), "the poles did not move"
    after = _shown(page)
    assert after["caught"] > before["caught"]
    _assert_matches_library(after, after_poles)
    page.screenshot(path=str(shots / "design_after_optimise_1400.png"), full_page=True)


def test_state_is_in_the_url_and_a_second_tab_opens_it(page, browser, shots):
    url = page.url
    assert "poles=" in url and "grid=21" in url
    ctx = browser.new_context(viewport={"width": 1000, "height": 1100})
    pg2 = ctx.new_page()
    pg2.goto(url)
    pg2.wait_for_function(READY, timeout=60_000, **POLL)
    assert np.allclose(np.sort_complex(_poles(pg2)), np.sort_complex(_poles(page)))
    pg2.wait_for_function("() => Bokeh.documents[0].get_model_by_name('tabs_note').text.includes('2 browser tabs')",
                          timeout=15_000, **POLL)
    pg2.screenshot(path=str(shots / "design_second_tab_1000.png"), full_page=True)
    ctx.close()


def test_bad_link_arguments_are_reported_on_the_page(server, browser):
    ctx = browser.new_context(viewport={"width": 1000, "height": 900})
    pg = ctx.new_page()
    pg.goto(server.url + "?poles=-1,-2,-3&grid=999&plane=zz&x0=a,b")
    pg.wait_for_function(READY, timeout=60_000, **POLL)
    msgs = pg.evaluate(MODEL, "messages")
    assert "expected 4 poles" in msgs
    assert "too large" in msgs
    assert "Unknown plane" in msgs
    assert "x0" in msgs
    _assert_matches_library(_shown(pg), ripjax.C2)  # the defaults are shown
    # poles outside the box and unstable ones are simulated, with a warning
    pg.goto(server.url + "?poles=-0.5,-5,-1%2B3j,-1-3j")
    pg.wait_for_function(READY, timeout=60_000, **POLL)
    assert "Outside the design box" in pg.evaluate(MODEL, "messages")
    pg.goto(server.url + "?poles=0.5,-5,-1%2B3j,-1-3j")
    pg.wait_for_function(READY, timeout=60_000, **POLL)
    assert "Unstable design" in pg.evaluate(MODEL, "messages")
    ctx.close()
