"""``ripjax design`` without a server: pole handling, the verdicts adapter, the engine against the library,
the compute thread, and that importing the package changes nothing global."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

import ripjax
from ripjax.design.engine import (
    DesignSettings,
    Engine,
    Worker,
    check_grid,
    check_poles,
    parse_pole_text,
    pole_warnings,
)
from ripjax.design.testing import reference
from ripjax.errors import InputError
from ripjax.poles import canonical_order, clip_to_box, merge_reals, split_pair
from ripjax.search.space import DesignBox


@pytest.mark.parametrize("text, message", [
    ("-1,-5,-1+3j", "expected 4 poles"),
    ("-1,-5,-1+3j,-2-3j", "conjugate pairs"),
    ("-1,-5,-1+3j,-1-3x", "cannot read"),
    ("nonsense", "unknown pole set"),
    ("-5000,-5,-1+3j,-1-3j", "too fast"),
    ("x" * 600, "too long"),
])
def test_bad_pole_text_gives_one_line(text, message):
    with pytest.raises(InputError, match=message):
        parse_pole_text(text)


def test_pole_text_accepts_what_the_cli_accepts():
    assert np.allclose(np.sort_complex(parse_pole_text("c1")), np.sort_complex(ripjax.C1))
    assert np.allclose(np.sort_complex(parse_pole_text("[-2, -3, -2+2i, -2-2i]")),
                       np.sort_complex(np.array([-2, -3, -2 + 2j, -2 - 2j])))
    p = parse_pole_text(ripjax.format_poles(ripjax.C2))
    assert ripjax.format_poles(p) == ripjax.format_poles(canonical_order(ripjax.C2))


def test_canonical_order_and_structure_changes():
    p = canonical_order(ripjax.C2)
    assert p[0].imag > 0 and p[1] == np.conj(p[0]) and p[2].imag == 0 and p[3].imag == 0
    s = split_pair(ripjax.C2)  # -5 +/- 3j -> -8 and -2
    assert np.all(s.imag == 0)
    assert np.allclose(np.sort(s.real), [-8, -5, -4.1, -2])
    m = merge_reals(s)  # the closest two reals: -5 and -4.1 -> -4.55 +/- 0.45j
    assert np.sum(m.imag > 0) == 1
    assert np.isclose(m[0], -4.55 + 0.45j)
    # the other two poles are untouched and the polynomial keeps real coefficients
    assert np.allclose(np.sort(m[m.imag == 0].real), [-8, -2])
    assert np.allclose(np.poly(m).imag, 0)
    with pytest.raises(InputError, match="no complex pair"):
        split_pair(np.array([-1.0, -2, -3, -4]))
    with pytest.raises(InputError, match="two real poles"):
        merge_reals(np.array([-1 + 1j, -1 - 1j, -2 + 1j, -2 - 1j]))
    near = split_pair(np.array([-0.5 + 2j, -0.5 - 2j, -3, -4]))  # c + q would be unstable: 1.5c, 0.5c
    assert np.all(near.real < 0)


def test_warnings_for_unstable_and_outside_the_box():
    box = DesignBox()  # the default design box
    assert pole_warnings(ripjax.C2, box) == []
    assert any("Unstable" in w for w in pole_warnings([0.5, -5, -1 + 3j, -1 - 3j], box))
    assert any("Outside the design box" in w for w in pole_warnings([-0.5, -5, -1 + 3j, -1 - 3j], box))
    inside = clip_to_box([-0.5, -60, -1 + 70j, -1 - 70j], box)
    assert box.contains(inside)
    with pytest.raises(InputError):
        check_poles([-1, -2, -3])
    with pytest.raises(InputError, match="finite"):
        check_poles([np.nan, -2, -3, -4])


@pytest.mark.parametrize("n, ok", [(5, True), (121, True), (4, False), (122, False), ("x", False)])
def test_grid_limits(n, ok):
    if ok:
        assert check_grid(n) == n
    else:
        with pytest.raises(InputError):
            check_grid(n)





def test_the_designer_uses_the_library_verdicts(engine):
    X = np.array([[0.0, 0.3, 0.0, 0.0], [0.63, -0.686, -0.829, 1.293], [0.0, 1.2, 0.0, 0.0]])
    v = ripjax.metrics.verdicts(engine.gain(ripjax.C1), X)
    got = [engine.response(ripjax.C1, x) for x in X]
    assert [r.held for r in got] == v.held.tolist() == [True, True, False]
    assert [r.caught for r in got] == v.caught.tolist() == [True, False, False]  # the second: held, arm not home
    np.testing.assert_array_equal([r.mp for r in got], v.mp)


GRID = 8
"""The maps' grid here: 64 cells, with the 64 Sobol starts one batch of 128 in :func:`reference`."""
REACH = 0.21
"""The reaches' grid step (rad) here (the page's is 0.01 rad: 318 + 632 runs per pair; 0.21: 18 + 32, both
in the batch bucket of 32 rows, so the reference's two :func:`ripjax.metrics.axis_reach` calls share one
compiled program): the check, the engine's reaches are the library's on the same grid, needs only a grid
(C2-like poles' x2 reach, 0.785 rad here, lies inside it)."""


@pytest.fixture(scope="module")
def engine():
    return Engine(DesignSettings(n_sobol=64, reach_resolution=REACH))


def test_engine_map_and_numbers_equal_the_library(engine, plane="x2x4"):
    p = np.array([-2 + 1.5j, -2 - 1.5j, -4.1, -5.0])
    r = engine.evaluate(p, plane, GRID)
    ref = reference(p, plane=plane, n=GRID, n_sobol=64, resolution=REACH)
    np.testing.assert_allclose(r.K, ref["K"], rtol=1e-12)
    assert np.array_equal(r.classes, ref["classes"])
    assert round(r.numbers["caught_fraction"] * 64) == ref["caught"]
    assert round(r.numbers["held_fraction"] * 64) == ref["held"]
    assert r.numbers["reach_x2"] == ref["reach_x2"] and r.numbers["reach_x1"] == ref["reach_x1"]


def test_engine_response_and_overlay(engine):
    resp = engine.response(ripjax.C2, [0.0, 0.3, 0.0, 0.0])
    tr = ripjax.simulate(engine.gain(ripjax.C2), [0.0, 0.3, 0.0, 0.0])
    assert resp.peak_u == pytest.approx(float(np.abs(np.asarray(tr.u)).max()))
    assert resp.caught and 0 < resp.settling < 5
    lines = engine.overlay("C1", "x1x2", GRID)
    assert lines and all(len(xs) == len(ys) >= 2 for xs, ys in lines)
    # C1's held boundary on the (x1, x2) plane lies near |x2| = 0.54 (the paper's experiment 2)
    ys = np.concatenate([np.abs(y) for _, y in lines])
    assert 0.3 < np.median(ys) < 0.8


def test_worker_keeps_only_the_latest_job_per_key():
    w = Worker()
    gate = threading.Event()
    done = []
    w.submit(("a", "block"), gate.wait, lambda r, e: None)
    time.sleep(0.05)
    for k in range(5):
        w.submit(("a", "map"), lambda k=k: k, lambda r, e: done.append(r))
    w.submit(("a", "boom"), lambda: 1 / 0, lambda r, e: done.append(type(e).__name__))
    gate.set()
    deadline = time.time() + 5
    while len(done) < 2 and time.time() < deadline:
        time.sleep(0.01)
    w.stop()
    assert sorted(map(str, done)) == ["4", "ZeroDivisionError"]  # the stale jobs were dropped; errors come back


def test_after_a_fall_the_designer_reports_when_and_the_numbers_up_to_it(engine):
    """C1 lets the pendulum fall from 0.7 rad: the response says "fell at t = ..." (the library's event
    time) instead of a post-fall MP, and peak |u| is taken up to the fall, not over the spin after it."""
    from ripjax.design.panels import html_numbers

    x0 = [0.0, 0.7, 0.0, 0.0]
    resp = engine.response(ripjax.C1, x0)
    v = ripjax.metrics.verdicts(engine.gain(ripjax.C1), [x0])
    tr = ripjax.simulate(engine.gain(ripjax.C1), x0)
    t, u = np.asarray(tr.t), np.asarray(tr.u)
    assert not resp.held and resp.fell_at == pytest.approx(float(v.event_time[0]))
    assert resp.peak_u == pytest.approx(float(np.abs(u[t <= resp.fell_at]).max()))
    assert resp.peak_u < float(np.abs(u).max())  # the spin after the fall asks for more
    page = html_numbers(engine.evaluate(ripjax.C1, "x2x4", GRID), resp, engine.settings)
    assert f"fell at t = {resp.fell_at:.2f} s" in page and "MP =" not in page and "up to the fall" in page
    held = engine.response(ripjax.C1, [0.0, 0.3, 0.0, 0.0])
    assert held.fell_at is None and "MP = 0.300 rad" in html_numbers(engine.evaluate(ripjax.C1, "x2x4", GRID), held,
                                                                     engine.settings)
