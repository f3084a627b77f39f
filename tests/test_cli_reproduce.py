"""``ripjax reproduce`` end to end, as a user runs it, in this process on the suite's one reproduction
(``conftest.shared_reproduction``; test_paper checks its numbers): the tables and figures, the record
beside them (run.json, params.toml, PNG metadata), a short summary on the terminal, and that the command
asks the library for exactly the paper's settings."""

import csv
import json

import pytest
from conftest import run_captured, run_here, shared_reproduction
from PIL import Image

import ripjax
import ripjax.paper.reproduce as paper_reproduce

pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("reproduction")]

FIGURES = ("fig11_mp_arm.png", "fig12_response_arm.png", "fig13_mp_pendulum.png", "fig14_response_pendulum.png")
TABLES = ("experiment1_mp.csv", "experiment2_mp.csv", "linearization_check.csv", "paper_vs_ripjax.md", "summary.json")


@pytest.fixture(scope="module")
def repro(tmp_path_factory):
    rep, steps = shared_reproduction()
    calls = []

    def compute(**kw):  # the shared result, once the command asked for the paper's own settings
        calls.append(kw)
        for msg in steps:
            kw["progress"](msg)
        return rep

    out = tmp_path_factory.mktemp("repro") / "paper"
    mp = pytest.MonkeyPatch()
    mp.setattr(paper_reproduce, "compute_reproduction", compute)
    mp.setenv("COLUMNS", "80")
    try:
        res = run_captured(["reproduce", "--out", out])
    finally:
        mp.undo()
    assert res.returncode == 0, res.stderr
    assert len(calls) == 1 and {k: v for k, v in calls[0].items() if k != "progress"} == \
        {"params": ripjax.PAPER_PARAMS, "dt": 1e-3, "t_final": 5.0}
    return out, res.stdout


def test_writes_tables_and_figures(repro):
    out, _ = repro
    names = {p.name for p in out.iterdir()}
    assert names == {*FIGURES, *TABLES, "run.json", "params.toml"}
    for f in FIGURES + TABLES:
        assert (out / f).stat().st_size > 200
    rows = list(csv.DictReader(open(out / "experiment2_mp.csv")))
    assert len(rows) == 21
    fell_c1 = sorted(float(r["d_rad"]) for r in rows if r["C1_fell"] == "1")
    assert fell_c1 == [-1.0, -0.9, -0.8, -0.7, -0.6, 0.6, 0.7, 0.8, 0.9, 1.0]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["precision"] == "float64"
    assert summary["linearization"]["mismatches"] == ["A[4,1]"]
    assert 0.54 <= summary["reach"]["C1"]["x2"] < 0.55 and 0.84 <= summary["reach"]["C2"]["x2"] < 0.86
    table = (out / "paper_vs_ripjax.md").read_text()
    assert table.count("\n|") >= 10 and "-20.6959" in table


def test_records_the_run_like_the_other_commands(repro):
    out, _ = repro
    record = json.loads((out / "run.json").read_text())
    assert record["command"] == f"ripjax reproduce --out {out}" and record["precision"] == "float64"
    assert record["settings"] == {"t_final": 5.0, "dt": 1e-3, "u_max": None}
    assert set(record["files"]) == {p.name for p in out.iterdir()}
    summary = json.loads((out / "summary.json").read_text())
    assert {c["label"]: c["K"] for c in record["controllers"]} == summary["gains"]
    assert record["results"]["reach"] == summary["reach"]
    assert ripjax.load_params(out / "params.toml") == ripjax.PAPER_PARAMS
    for name in FIGURES:
        png = Image.open(out / name)
        png.load()
        assert png.info["Source"] == record["command"] and json.loads(png.info["Comment"]) == record["settings"]


def test_prints_a_short_summary(repro):
    out, stdout = repro
    lines = stdout.strip().splitlines()
    assert 3 <= len(lines) <= 10 and max(map(len, lines)) <= 80
    assert "|---" not in stdout and "| claim |" not in stdout  # the table stays in the file
    assert lines[0] == "linearisation: 23/24 printed numbers match (mismatch: A[4,1])"
    assert any(line.startswith("experiment 2 (pendulum starts): C1 held 11/21, C2 held 17/21") for line in lines)
    assert lines[-1] == f"wrote 11 files to {out}"
    assert f"{out}/paper_vs_ripjax.md" in stdout


def test_refuses_to_overwrite_without_force(repro, capsys):
    out, _ = repro
    assert run_here(["reproduce", "--out", out, "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "--force" in err and len(err.strip().splitlines()) == 1


def test_help(capsys):
    assert run_here(["reproduce", "--help"]) == 0
    assert "example" in capsys.readouterr().out
