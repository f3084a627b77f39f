"""The HTML report: rendered from data (claim records, measures) of a small hand-made reproduction folder."""

import base64
import csv
import io
import json
import os
import re
from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure

from ripjax import PAPER_PARAMS
from ripjax.cli.report import make_report
from ripjax.search.measures import REGION_PLANE
from ripjax.viz import report as report_module
from ripjax.viz.report import build_report, check_reproduction_dir
from ripjax.viz.screenshot import find_chromium, page_width, screenshot

pytestmark = pytest.mark.xdist_group("report")  # with test_report_view.py: one worker, the measures' kernels once

CLAIMS = [
    {"claim": "Open-loop poles", "paper_value": "-9.4328", "ripjax_value": "-9.4328", "agrees": True, "note": ""},
    {"claim": "A[4,1] in eq. (17)", "paper_value": "-10.6959", "ripjax_value": "-20.6959", "agrees": False,
     "note": "misprint in the paper"},
    {"claim": "Exp. 2: C2 fails from about ±0.6 rad | **not** Markdown", "paper_value": "MP > 3 from ±0.6",
     "ripjax_value": "boundary 0.850 rad", "agrees": False, "note": "C2 holds up to 0.8"},
    {"claim": "(not in the paper) something", "paper_value": "—", "ripjax_value": "0.5", "agrees": None, "note": ""},
]


def _png(color):
    fig = Figure(figsize=(2, 1))
    fig.add_subplot().plot([0, 1], [0, 1], color=color)
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


@pytest.fixture(scope="module")
def repro(tmp_path_factory):
    """A reproduction folder as `ripjax reproduce` lays it out, with made-up numbers (fast)."""
    d = tmp_path_factory.mktemp("repro")
    rows = [{"entry": "A[3,1]", "printed": -21.498, "ripjax": -21.498018, "matches": True, "note": ""},
            {"entry": "A[4,1]", "printed": -10.6959, "ripjax": -20.695853, "matches": False,
             "note": "misprint in eq. (17); evidence in docs/reproduction.md"},
            {"entry": "eig(A)", "printed": [-0.3069, 3.325], "ripjax": [-0.306901, 3.324978], "matches": True,
             "note": ""}]
    summary = {
        "ripjax_version": "0.1.0", "jax_version": "0.0", "precision": "float64", "machine": "test", "dt": 1e-3,
        "t_final": 5.0, "params": PAPER_PARAMS.to_dict(),
        "linearization": {"A": [[0, 0, 1, 0], [0, 0, 0, 1], [-21.498, 52.806, -1.068, 0], [-20.696, 94.761, -1.028, 0]],
                          "B": [0, 0, 40.4056, 38.8979], "open_loop_poles": [[-9.4328, 0], [8.9784, 0]],
                          "controllability_rank": 4, "printed_entries_checked": 3, "printed_entries_matching": 2,
                          "mismatches": ["A[4,1]"], "rows": rows},
        "claims": CLAIMS,
    }
    (d / "summary.json").write_text(json.dumps(summary))
    (d / "paper_vs_ripjax.md").write_text("| not | read |\n|---|---|\n| by | the report |\n")
    with open(d / "linearization_check.csv", "w", newline="") as fh:
        csv.writer(fh).writerow(["entry", "printed", "ripjax", "matches", "note"])
    (d / "fig11_mp_arm.png").write_bytes(_png("tab:blue"))
    (d / "fig13_mp_pendulum.png").write_bytes(_png("black"))
    return d


@pytest.fixture(scope="module")
def optimized(tmp_path_factory):
    path = tmp_path_factory.mktemp("opt") / "optimized_poles.json"
    path.write_text(json.dumps({
        "unsaturated": {"poles": [[-3, 0], [-2.5, 0], [-4, 2], [-4, -2]], "K": [0, 0, 0, 0], "u_max": None,
                        "validation_fraction": 0.61},
        "caught_u_max_10": {"poles": [[-6, 0], [-3, 0], [-5, 1], [-5, -1]], "K": [0, 0, 0, 0], "u_max": 10.0,
                            "fraction": 0.7, "caught": 0.6},
    }))
    return path


SMALL = dict(reach_resolution=0.05, n_box=64, region_points=(9, 7))


@pytest.fixture(scope="module")
def measuring(optimized):
    """The search layer's measures of C1, C2 and the two sets (what ``ripjax report`` passes to viz), and
    the calls ``report_measures`` made to ``controller_measures`` (``[(sets, params, options, result)]``:
    the tests check the page against what it asked for and got, instead of computing it all again)."""
    import ripjax.search.measures as search_measures
    from ripjax.viz.recorded import load_optimized_sets

    calls = []
    real = search_measures.controller_measures

    def spy(sets, params, **options):
        result = real(sets, params, **options)
        calls.append((sets, params, options, result))
        return result

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(search_measures, "controller_measures", spy)
        measured = search_measures.report_measures(load_optimized_sets(optimized), PAPER_PARAMS,
                                                   resolution=SMALL["reach_resolution"], n_box=SMALL["n_box"],
                                                   region_points=SMALL["region_points"])
    return measured, calls


@pytest.fixture(scope="module")
def measured(measuring):
    return measuring[0]


@pytest.fixture
def measured_once(monkeypatch, measured):
    """``make_report`` answered from the module's measures (computed once, for the same poles and sizes):
    the search layer's ``report_measures`` is replaced by one that checks it is asked for the module's
    plant and :data:`SMALL`'s sizes, and returns, for every set it is given (C1, C2 and the file's), the
    measures already computed for the same poles; a set with other poles fails the test.  For the tests
    whose subject is which sets a page shows, not their numbers (those are
    ``test_report_shows_the_measured_numbers``')."""
    import ripjax.search.measures as search_measures

    def report_measures(entries, params, *, resolution, n_box, region_points, t_final, dt, step=None):
        assert params == PAPER_PARAMS and (t_final, dt) == (5.0, 1e-3)
        assert dict(reach_resolution=resolution, n_box=n_box, region_points=tuple(region_points)) == SMALL
        sets = {"C1": measured.sets["C1"], "C2": measured.sets["C2"], **entries}
        known = [(np.sort_complex(np.asarray(e["poles"], complex)), name) for name, e in measured.sets.items()]
        measures = {}
        for name, e in sets.items():
            same = [k for p, k in known if np.allclose(p, np.sort_complex(np.asarray(e["poles"], complex)))]
            assert same, f"{name}: poles {e['poles']} were not measured by the module's fixture"
            measures[name] = measured.measures[same[0]]
        return measured._replace(sets=sets, entries=entries, measures=measures)

    monkeypatch.setattr(search_measures, "report_measures", report_measures)


@pytest.fixture(scope="module")
def page(tmp_path_factory, repro, optimized, measured):
    path = build_report(tmp_path_factory.mktemp("r"), reproduction_dir=repro, optimized=measured,
                        optimized_path=optimized)
    return path.read_text()


def _images(page, mime="png"):
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:|//|file:)""", page)  # self-contained
    return [base64.b64decode(m) for m in re.findall(rf'src="data:image/{mime};base64,([A-Za-z0-9+/=]+)"', page)]


def _section(page, title):
    return page[page.index(f"<h2>{title}</h2>"):]


def test_claims_come_from_the_records_not_from_markdown(page):
    claims = _section(page, "The paper's claims beside what ripjax measures").split("<h2>")[1]
    assert "| not | read |" not in page
    assert "Exp. 2: C2 fails from about ±0.6 rad | **not** Markdown" in claims  # shown as written, not parsed
    assert claims.count("<td class='ok'>agrees</td>") == 1 and claims.count("<td class='bad'>disagrees</td>") == 2
    assert claims.count("<td class='na'>—</td>") == 1
    assert "1 of 3 checkable claims agree; 2 disagree" in claims
    lin = _section(page, "Linearisation check (eqs. 17-19)")
    assert "-0.3069+3.3250i" in lin and "misprint in eq. (17)" in lin and "2 of 3 printed numbers match" in lin


def test_report_shows_the_measured_numbers(page, optimized, measuring):
    section = _section(page, "Optimised poles")
    names = ("C1", "C2", "optimized:unsaturated", "optimized:caught_u_max_10")
    for name in names:
        assert f"<b>{name}</b>" in section
    # the optimiser's record is a table (issue 23.10): its validation_fraction and caught in their columns
    recorded = section.split("<table class='recorded'>")[1].split("</table>")[0]
    assert "-3, -2.5, -4±2j" in section and "<td>0.610</td>" in recorded and "<td>0.600</td>" in recorded
    from ripjax.place import C1, C2
    from ripjax.poles import load_optimized

    sets = {"C1": C1, "C2": C2, "optimized:unsaturated": load_optimized("unsaturated", optimized)["poles"],
            "optimized:caught_u_max_10": load_optimized("caught_u_max_10", optimized)["poles"]}
    # the page's numbers are controller_measures' of these sets at these sizes: the one call the report's
    # measures made, with what it returned
    [(asked, params, options, m)] = measuring[1]
    assert list(asked) == list(sets) and params == PAPER_PARAMS
    for name, poles in sets.items():
        np.testing.assert_array_equal(np.sort_complex(np.asarray(asked[name])), np.sort_complex(np.asarray(poles)))
    assert options == dict(resolution=0.05, n_box=64, region_points=(9, 7), t_final=5.0, dt=1e-3, step=None)
    tables = section.split("<h3>Measured with ")[1:]
    assert [t.split("</h3>")[0] for t in tables] == ["no voltage limit", "|u| ≤ 10 V"]
    for table, key in zip(tables, ("none", "10"), strict=True):
        for name in names:
            row = table[table.index(f"<b>{name}</b>"):].split("</tr>")[0]
            r = m[name]["by_limit"][key]
            cells = re.findall(r"<td class='num'>([^<]*)</td>", row)
            assert cells[:6] == [f"{100 * r['held_box']:.1f} %", f"{100 * r['caught_box']:.1f} %",
                                 f"{r['reach_x2_held']:.3f}", f"{r['reach_x2_caught']:.3f}",
                                 f"{r['reach_x1_held']:.2f}", f"{r['reach_x1_caught']:.2f}"]
            assert cells[-1] == f"{r['mp_x1_1.0_rad']:.4f}"
    # C1's pendulum-axis reach is 0.545 rad; on a 0.05 rad grid it reads 0.500; caught never exceeds held
    c1 = m["C1"]["by_limit"]["none"]
    assert c1["reach_x2_held"] == pytest.approx(0.5) and c1["reach_x2_caught"] <= c1["reach_x2_held"]
    assert c1["caught_box"] <= c1["held_box"]


def test_report_has_region_maps_and_sweeps_for_both_limits(page):
    images = _images(page)
    assert all(im.startswith(b"\x89PNG") for im in images)
    assert len(images) == 2 + 2 + 2  # the reproduction's two figures, region maps and MP sweeps per limit
    section = _section(page, "Optimised poles")
    assert section.count("<figcaption>Caught / held / fell over the initial pendulum angle and rate") == 2


def test_region_categories_of_the_report_match_verdicts(measuring):
    from ripjax.metrics import Category, reach_from_mask, verdicts
    from ripjax.search.measures import SWEEP_ANGLES
    from ripjax.states import sobol_states

    # C2's region map as controller_measures gave it to the module's report (its call, its sizes)
    [(_, _, options, measures)] = measuring[1]
    nx, ny = options["region_points"]
    m = measures["C2"]
    # the grid as the report describes it (REGION_PLANE: x axis, y axis and their ranges; rows are y)
    ax_x, ax_y, xr, yr = REGION_PLANE
    gx, gy = np.meshgrid(np.linspace(*xr, nx), np.linspace(*yr, ny))
    x0 = np.zeros((nx * ny, 4))
    x0[:, int(ax_x[1]) - 1], x0[:, int(ax_y[1]) - 1] = gx.ravel(), gy.ravel()
    # with it, in the same verdicts call, the report's box (n_box Sobol starts, seed 0), its MP sweep over the
    # pendulum angle and its arm-axis reach grid (max(resolution, 0.01) up to pi, both signs): 556 starts,
    # the batch bucket of the module's measures (620 starts), so this reuses their compiled program
    box = sobol_states(options["n_box"])
    sweep = np.zeros((SWEEP_ANGLES.size, 4))
    sweep[:, 1] = SWEEP_ANGLES
    d1 = np.linspace(0.0, np.pi, int(np.ceil(np.pi / max(options["resolution"], 1e-2))) + 1)
    arm = np.zeros((2 * d1.size, 4))
    arm[:, 0] = np.concatenate([d1, -d1])
    starts = np.concatenate([x0, box, sweep, arm])
    v = verdicts(np.asarray(m["K"]), starts)
    held, caught, mp = np.asarray(v.held), np.asarray(v.caught), np.asarray(v.mp)
    cut = np.cumsum([0, x0.shape[0], box.shape[0], sweep.shape[0], d1.size])
    cat = m["by_limit"]["none"]["regions"]
    assert cat.shape == (ny, nx)
    np.testing.assert_array_equal(cat.ravel() == Category.FELL, ~held[:cut[1]])
    np.testing.assert_array_equal(cat.ravel() == Category.CAUGHT, caught[:cut[1]])
    r = m["by_limit"]["none"]
    assert r["held_box"] == np.mean(held[cut[1]:cut[2]]) and r["caught_box"] == np.mean(caught[cut[1]:cut[2]])
    np.testing.assert_allclose(r["sweep"], mp[cut[2]:cut[3]], rtol=1e-12, atol=0)
    np.testing.assert_array_equal(r["sweep_caught"], caught[cut[2]:cut[3]])
    assert r["reach_x1_held"] == reach_from_mask(held[cut[3]:cut[4]], held[cut[4]:], d1)
    assert r["reach_x1_caught"] == reach_from_mask(caught[cut[3]:cut[4]], caught[cut[4]:], d1)


def test_missing_explicit_file_says_how_to_make_one(tmp_path, repro):
    page = make_report(tmp_path / "r", reproduction_dir=repro, optimized_path=tmp_path / "none.json").read_text()
    assert len(_images(page)) == 2
    assert "none.json" in page and "does not exist" in page and "ripjax optimize --init C2" in page
    assert "experiments/optimize_poles.py" not in page


def test_outside_the_checkout_the_packaged_sets_are_used(tmp_path, repro, optimized, monkeypatch, measured_once):
    monkeypatch.chdir(tmp_path)  # no results/optimized_poles.json here
    # one of the module's sets as the "packaged" file (which sets are shown is the subject: one set draws
    # fewer figures than two)
    one = tmp_path / "packaged.json"
    one.write_text(json.dumps({"caught_u_max_10": json.loads(optimized.read_text())["caught_u_max_10"]}))
    monkeypatch.setattr(report_module, "packaged_optimized_path", lambda: one)
    page = make_report(tmp_path / "r", reproduction_dir=repro, **SMALL).read_text()
    section = _section(page, "Optimised poles")
    assert "results/optimized_poles.json</code> does not exist here" in section
    assert "shipped with ripjax" in section and "<b>optimized:caught_u_max_10</b>" in section
    monkeypatch.setattr(report_module, "packaged_optimized_path", lambda: None)
    page = make_report(tmp_path / "r2", reproduction_dir=repro).read_text()
    assert "this installation ships no optimised sets" in page and "ripjax optimize" in page


def test_report_reads_a_single_ripjax_optimize_result(tmp_path, repro, measured_once):
    single = tmp_path / "unsat.json"
    # the poles of optimized:unsaturated (measured by the module's fixture)
    single.write_text(json.dumps({"method": "gradient", "poles": [[-3, 0], [-2.5, 0], [-4, 2], [-4, -2]],
                                  "K": [0, 0, 0, 0], "u_max": None, "theta": [1, 2],
                                  "measures": {"fraction": 0.53125, "reach_x2": 0.9008}}))
    page = make_report(tmp_path / "r", reproduction_dir=repro, optimized_path=single, **SMALL)
    section = page.read_text().split("<h2>Optimised poles</h2>")[1]
    assert "<b>optimized</b>" in section and "<td>0.531</td>" in section and "theta" not in section


def test_the_page_draws_the_measures_it_is_given(tmp_path, repro, optimized, measured, page):
    """viz computes nothing (issue 19): sets found without their measures is a clear error; the measures
    are drawn as given (a changed number shows on the page, in place of the measured one)."""
    import copy

    with pytest.raises(ValueError, match="need their measures: pass optimized=ripjax.search.measures.report_measures"):
        build_report(tmp_path / "r", reproduction_dir=repro, optimized_path=optimized)
    c1 = copy.deepcopy(measured.measures["C1"])  # C1 alone: fewer figures to draw
    mp = c1["by_limit"]["none"]["mp_x1_1.0_rad"]
    c1["by_limit"]["none"]["mp_x1_1.0_rad"] = 1.23456
    changed = measured._replace(sets={"C1": measured.sets["C1"]}, entries={}, measures={"C1": c1})
    assert f"<td class='num'>{mp:.4f}</td>" in page and mp != pytest.approx(1.23456, abs=1e-3)
    drawn = build_report(tmp_path / "r", reproduction_dir=repro, optimized=changed, optimized_path=optimized)
    assert "<td class='num'>1.2346</td>" in drawn.read_text()


def test_check_reproduction_dir(tmp_path, repro):
    assert check_reproduction_dir(repro) == repro
    with pytest.raises(ValueError, match="not found"):
        check_reproduction_dir(tmp_path / "missing")
    with pytest.raises(ValueError, match="summary.json, paper_vs_ripjax.md, linearization_check.csv missing"):
        check_reproduction_dir(tmp_path)
    old = tmp_path / "old"
    old.mkdir()
    for f in ("paper_vs_ripjax.md", "linearization_check.csv"):
        (old / f).write_text("")
    (old / "summary.json").write_text(json.dumps({"linearization": {}}))
    with pytest.raises(ValueError, match="older ripjax"):
        check_reproduction_dir(old)


@pytest.mark.slow
@pytest.mark.skipif(find_chromium() is None, reason="no Chromium on PATH (apt-get install -y chromium)")
def test_report_fits_1000_and_1400_px_windows(page, tmp_path):
    """Screenshots in headless Chromium; kept in $RIPJAX_SCREENSHOTS if set (else a temporary folder)."""
    html = tmp_path / "report.html"
    html.write_text(page, encoding="utf-8")
    keep = Path(os.environ.get("RIPJAX_SCREENSHOTS", tmp_path / "shots"))
    for width in (1000, 1400):
        png = screenshot(html, keep / f"report_{width}.png", width=width, height=2000)
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        whole, hidden = page_width(html, width=width)
        assert whole <= width and hidden <= 0  # no table or figure wider than its column
