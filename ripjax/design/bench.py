"""Latency benchmark of ``ripjax design`` (float32, all CPU cores): ``python -m ripjax.design.bench``.

Two parts:

1. **engine** (in this process): the region map + numbers at 41 x 41 and 81 x 81 and the time response,
   timed after compilation, median over several pole sets (each one a "drag");
2. **browser** (needs playwright and Chromium): a real server in a subprocess and headless Chromium.
   Page load to the first complete view (twice: the first start fills the persistent compile cache, the
   second finds it warm), then drags of a pole: the time from releasing the mouse until the page shows
   the map and numbers for the new poles, at 41 x 41 and 81 x 81, and the time from a click on the map
   until the response from there is shown.

Prints a table and, with ``--json FILE``, writes the numbers.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import sys
import time


def _cpu() -> str:
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return f"{line.split(':', 1)[1].strip()}, {os.cpu_count()} cores"
    except OSError:
        pass
    return f"{platform.machine()}, {os.cpu_count()} cores"


def engine_part(repeats: int) -> dict:
    import numpy as np

    import ripjax

    from .engine import Engine

    eng = Engine()
    t0 = time.perf_counter()
    eng.warm_up(grids=(41, 81))
    compile_s = time.perf_counter() - t0
    rng = np.random.default_rng(0)
    out = {"compile_and_first_runs_s": compile_s}
    sets = [ripjax.C2 + rng.uniform(-0.5, 0.5) for _ in range(repeats)]
    for n in (41, 81):
        ts = []
        for p in sets:
            t = time.perf_counter()
            eng.evaluate(p, "x1x2", n)
            ts.append(time.perf_counter() - t)
        out[f"map_numbers_{n}_s"] = statistics.median(ts)
        out[f"map_numbers_{n}_max_s"] = max(ts)
    ts = []
    for p in sets:
        t = time.perf_counter()
        eng.response(p, [0.0, 0.5, 0.0, 0.0])
        ts.append(time.perf_counter() - t)
    out["response_s"] = statistics.median(ts)
    out["response_max_s"] = max(ts)
    return out


READY = """() => { const d = window.Bokeh && Bokeh.documents.length && Bokeh.documents[0]; if (!d) return false;
  const s = d.get_model_by_name('status'); return !!s && s.text.includes("data-state='ready'"); }"""
POS = """([name, x, y]) => { const m = Bokeh.documents[0].get_model_by_name(name); const pv = Bokeh.index.find_one(m);
  const el = pv.canvas_view.events_el || pv.canvas_view.el; const r = el.getBoundingClientRect();
  return [r.left + pv.frame.x_scale.compute(x), r.top + pv.frame.y_scale.compute(y)]; }"""
SHOWS = """(k) => { const d = Bokeh.documents[0]; const n = d.get_model_by_name('numbers').text;
  return d.get_model_by_name('status').text.includes("data-state='ready'") && n.includes(k); }"""


def browser_part(repeats: int, chromium: str) -> dict:
    from playwright.sync_api import sync_playwright

    from .testing import DesignServer

    out = {}
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=chromium, args=["--no-sandbox"])
        for label in ("page_load_first_start_s", "page_load_cache_warm_s"):
            srv = DesignServer()
            try:
                pg = browser.new_page(viewport={"width": 1400, "height": 1100})
                t = time.perf_counter()
                pg.goto(srv.url)
                pg.wait_for_function(READY, timeout=120_000)
                out[label] = time.perf_counter() - t
                pg.close()
            finally:
                if label != "page_load_cache_warm_s":
                    srv.stop()
        try:
            pg = browser.new_page(viewport={"width": 1400, "height": 1100})
            pg.goto(srv.url)
            pg.wait_for_function(READY, timeout=120_000)
            out.update(_time_drags(pg, repeats))
            out.update(_time_clicks(pg, repeats))
        finally:
            srv.stop()
            browser.close()
    return out


def _time_drags(pg, repeats: int) -> dict:
    """Drag a real pole ``repeats`` times on a 41 x 41 and an 81 x 81 map: seconds until the map and the
    numbers show the new gain (median and maximum)."""
    out = {}
    for n in (41, 81):
        if n != 41:
            pg.locator("select[name=grid]").select_option(label=f"{n} × {n}")
            pg.wait_for_function(f"() => Bokeh.documents[0].get_model_by_name('status').text"
                                 f".includes('{n} × {n} grid') && ({READY})()", timeout=120_000)
        ts = []
        for k in range(repeats):
            # drag the real pole at -4.1 to a new place on the real axis; K changes with every drag
            src = pg.evaluate("() => Bokeh.documents[0].get_model_by_name('poles_src').data")
            i = max(range(4), key=lambda j: src["x"][j] if src["kind"][j] == "real" else -1e9)
            x_from = src["x"][i]
            # at least 0.6 from the last position: a shorter move can read as a tap, not a drag
            x_to = round(-2.5 - 0.6 * ((k + (n == 81)) % 4) - 0.05 * k, 2)
            a = pg.evaluate(POS, ["splane", x_from, 0.0])
            b = pg.evaluate(POS, ["splane", x_to, 0.0])
            pg.mouse.move(*a)
            pg.mouse.down()
            for s in range(1, 6):
                pg.mouse.move(a[0] + (b[0] - a[0]) * s / 5, a[1])
                pg.wait_for_timeout(20)
            pg.mouse.up()
            t = time.perf_counter()
            pg.wait_for_timeout(1)
            # done when the numbers panel shows the gain of the new poles and nothing is pending
            import numpy as np

            import ripjax

            from .testing import gain

            p = ripjax.parse_poles(pg.evaluate(
                "() => Bokeh.documents[0].get_model_by_name('pole_input').value"))
            deadline = time.time() + 60
            while not np.any(np.isclose(p, x_to)) and time.time() < deadline:
                pg.wait_for_timeout(5)
                p = ripjax.parse_poles(pg.evaluate(
                    "() => Bokeh.documents[0].get_model_by_name('pole_input').value"))
            K = gain(p)
            key = f"{K[0]:.4g}"
            pg.wait_for_function(SHOWS, arg=key, timeout=60_000, polling=5)
            ts.append(time.perf_counter() - t)
        out[f"drag_to_map_numbers_{n}_s"] = statistics.median(ts)
        out[f"drag_to_map_numbers_{n}_max_s"] = max(ts)
    return out


def _time_clicks(pg, repeats: int) -> dict:
    """Click the region map ``repeats`` times: seconds until the time response is the new start's."""
    out = {}
    ts = []
    for k in range(repeats):
        x = 0.2 + 0.15 * k
        pg.wait_for_timeout(400)  # a quicker second click would be a double tap
        title = pg.evaluate("() => Bokeh.documents[0].get_model_by_name('resp_angles').title.text")
        a = pg.evaluate(POS, ["region_map", x, 0.4])
        pg.mouse.click(*a)
        t = time.perf_counter()
        try:
            pg.wait_for_function(f"(old) => Bokeh.documents[0].get_model_by_name('resp_angles').title.text"
                                 f" !== old && ({READY})()", arg=title, timeout=20_000, polling=5)
        except Exception:
            pg.screenshot(path="/tmp/bench_fail.png")
            print(a, title, pg.evaluate("() => Bokeh.documents[0].get_model_by_name('status').text"))
            raise
        ts.append(time.perf_counter() - t)
    out["click_to_response_s"] = statistics.median(ts)
    out["click_to_response_max_s"] = max(ts)
    return out

def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m ripjax.design.bench", description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--json", metavar="FILE")
    ap.add_argument("--no-browser", action="store_true", help="only the engine part")
    args = ap.parse_args(argv)

    from . import _configure_jax

    _configure_jax(False)
    import jax

    res = {"machine": _cpu(), "devices": len(jax.devices()), "precision": "float32",
           "load_average": os.getloadavg() if hasattr(os, "getloadavg") else None}
    res["engine"] = engine_part(args.repeats)
    chromium = next((shutil.which(n) for n in ("chromium", "chromium-browser") if shutil.which(n)), None)
    if not args.no_browser:
        try:
            import playwright  # noqa: F401
        except ImportError:
            chromium = None
        if chromium is None:
            print("browser part skipped: needs the playwright package and Chromium", file=sys.stderr)
        else:
            res["browser"] = browser_part(args.repeats, chromium)
    res["load_average_after"] = os.getloadavg() if hasattr(os, "getloadavg") else None
    targets = {"map_numbers_41_s": 0.5, "map_numbers_81_s": 1.5, "response_s": 0.2,
               "drag_to_map_numbers_41_s": 0.5, "drag_to_map_numbers_81_s": 1.5, "click_to_response_s": 0.2,
               "page_load_cache_warm_s": 5.0}
    print(f"ripjax design latency ({res['machine']}, {res['devices']} JAX CPU devices, float32; "
          f"load average before {res['load_average']})")
    for part in ("engine", "browser"):
        for k, v in res.get(part, {}).items():
            t = targets.get(k)
            mark = "" if t is None else (f"  (target {t:g} s: {'met' if v <= t else 'MISSED'})")
            print(f"  {part:7s} {k:32s} {v:7.3f} s{mark}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(res, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
