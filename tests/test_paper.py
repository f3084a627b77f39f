"""The reproduction as data (ripjax.paper.reproduce) and Figs. 11-14 drawn from it (ripjax.viz.paper_figures)."""

import csv
import json
import math

import numpy as np
import pytest
from conftest import shared_reproduction

from ripjax.paper.reproduce import (
    DATA_FILES,
    RESPONSE_STARTS,
    Claim,
    claims_markdown,
    write_data,
)
from ripjax.viz.paper_figures import FIGURE_FILES, mp_figure, response_figure, write_figures

# the full reproduction, once per run: test_cli_reproduce shares it (same xdist group, same worker)
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("reproduction")]


@pytest.fixture(scope="module")
def rep():
    r, steps = shared_reproduction()
    assert steps == ["linearisation check", "experiment 1: 21 starts x 2 controllers",
                     "experiment 2: 21 starts x 2 controllers", "boundaries at 1 mrad resolution",
                     "responses (Figs. 12 and 14)"]
    return r


def _claim(rep, start):
    return next(c for c in rep.claims if c.claim.startswith(start))


def test_claims_are_checked_against_the_measurements(rep):
    assert all(isinstance(c, Claim) and isinstance(c.agrees, (bool, type(None))) for c in rep.claims)
    # the verdicts follow from the numbers, not from fixed text
    c1, c2 = rep.reach["C1"]["x2"], rep.reach["C2"]["x2"]
    assert 0.54 <= c1 < 0.55 and 0.84 <= c2 < 0.86
    assert _claim(rep, "Exp. 2: C1 fails from about ±0.5").agrees is True
    c2_claim = _claim(rep, "Exp. 2: C2 fails from about ±0.6")
    assert c2_claim.agrees is False and f"{c2:.3f}" in c2_claim.ripjax_value
    assert _claim(rep, "A[4,1]").agrees is False and "misprint" in _claim(rep, "A[4,1]").note
    assert _claim(rep, "All printed numbers").agrees is True
    e1 = rep.experiments[1]
    assert _claim(rep, "Exp. 1: MP grows").agrees is bool(e1.mp["C2"][-1] > e1.mp["C1"][-1])
    assert all(c.agrees is None and c.paper_value == "—" for c in rep.claims if c.claim.startswith("(not in"))
    # caught is at most held: the caught reach never exceeds the held reach
    for r in rep.reach.values():
        assert r["x2_caught"] <= r["x2"] and r["x1_caught"] <= r["x1"]


def test_data_files_and_markdown_come_from_the_records(rep, tmp_path):
    written = write_data(rep, tmp_path)
    assert sorted(p.name for p in written) == sorted(DATA_FILES)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["claims"] == [c.to_dict() for c in rep.claims]
    assert summary["linearization"]["mismatches"] == ["A[4,1]"]
    runs = summary["responses"]["2"]["runs"]
    assert runs["C1"][1]["verdict"] == "fell" and runs["C2"][1]["verdict"] == "held"
    assert runs["C1"][1]["event_time_s"] == pytest.approx(float(rep.responses[2]["C1"][1].event_time))
    md = (tmp_path / "paper_vs_ripjax.md").read_text().splitlines()
    assert len(md) == 2 + len(rep.claims)
    for line, c in zip(md[2:], rep.claims, strict=True):
        cells = [x.strip() for x in line.strip("|").split(" | ")]
        assert cells[0] == c.claim and cells[-1] == {True: "agrees", False: "disagrees", None: "—"}[c.agrees]
    rows = list(csv.DictReader(open(tmp_path / "experiment2_mp.csv")))
    assert [float(r["d_rad"]) for r in rows if r["C1_fell"] == "1"] == [-1.0, -0.9, -0.8, -0.7, -0.6, 0.6, 0.7,
                                                                         0.8, 0.9, 1.0]


def test_claims_markdown_escapes_pipes():
    md = claims_markdown([Claim("a | b", "1", "2", None, "n")])
    assert md.splitlines()[2] == "| a \\| b | 1 | 2 | n | — |"


def test_fig14_keeps_c1s_fall_off_the_scale_and_marks_it(rep):
    fig = response_figure(rep, 2)
    c1, c2 = rep.responses[2]["C1"][1], rep.responses[2]["C2"][1]  # the 0.6 rad column
    assert bool(c1.fell) and not bool(c2.fell)
    axes = np.asarray(fig.axes[:6]).reshape(3, 2)
    for row, y in ((0, c2.x[:, 0]), (2, c2.u)):
        lo, hi = axes[row, 1].get_ylim()
        span = y.max() - y.min()
        assert y.min() - 0.2 * span <= lo and hi <= y.max() + 0.2 * span  # C2's range, not C1's spin (-345 rad)
    texts = [t.get_text() for ax in fig.axes for t in ax.texts]
    assert f"C1 fell at t = {float(c1.event_time):.2f} s" in texts
    assert "+π: fell " in texts and "−π: fell " in texts


def test_fig13_explains_its_rings_and_shows_both_controllers(rep):
    fig = mp_figure(rep, 2)
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert [f"start of Fig. 14, {s} ({d:g} rad)" for s, d in zip(("left", "right"), RESPONSE_STARTS, strict=True)] \
        == [lab for lab in labels if lab.startswith("start of")]
    ax = fig.axes[0]
    assert ax.get_ylim()[1] < 1.3 * math.pi
    held_series = [line for line in ax.get_lines() if line.get_marker() == "o" and line.get_markersize() < 15]
    assert len(held_series) == 2 and held_series[0].get_markersize() > held_series[1].get_markersize()


def test_write_figures(rep, tmp_path):
    paths = write_figures(rep, tmp_path)
    assert sorted(p.name for p in paths) == sorted(FIGURE_FILES)
    assert all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 10_000 for p in paths)
