"""``ripjax measure`` and the new ``ripjax optimize`` options (issue #9): outputs and one-line errors."""

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import run_captured

import ripjax
from ripjax.search.problem import measures


def cli(*args, cwd=None):
    """The command in this process (the outputs are the subject, not the process)."""
    return run_captured(list(args), cwd=cwd)


def test_measure_writes_what_the_library_measures(tmp_path, gains):
    out = tmp_path / "m"
    res = cli("measure", "--poles", "C2", "--n-validation", "64", "--reach-resolution", "0.05", "--t-final", "2",
              "--out", out)
    assert res.returncode == 0, res.stderr
    data = json.loads((out / "measures.json").read_text())["C2"]
    ref = measures(np.asarray(gains["C2"]), n_validation=64, reach_resolution=0.05, t_final=2.0)
    for key in ("held", "caught", "reach_x2_held", "reach_x2_caught", "reach_x1_held"):
        assert data[key] == pytest.approx(ref[key], abs=1e-12), key
    assert "caught" in res.stdout and "(the searched limit)" in res.stdout
    header = (out / "measures.csv").read_text().splitlines()[0]
    assert header.startswith("controller,poles,held,caught")
    assert json.loads((out / "run.json").read_text())["command"].startswith("ripjax measure")


@pytest.mark.parametrize("args,msg", [
    (["--box", "-50", "1", "50"], "RE_MAX must be < 0"),
    (["--box", "-1", "-5", "50"], "--box is empty"),
    (["--objective", "fastest"], "--objective must be caught or held"),
    (["--arm-limit", "0"], "--arm-limit"),
    (["--init", "-1,-5,-1+3j"], "--init must be C1, C2, random or four poles"),
    (["--init", "-0.5,-5,-1+3j,-1-3j"], "init pole -0.5 lies outside the design box"),
    (["--t-final", "0.0015"], "--t-final"),
])
def test_optimize_refuses_bad_options_before_any_work(tmp_path, args, msg):
    out = tmp_path / "o.json"
    res = cli("optimize", *args, "--out", out, "--steps", "1")
    assert res.returncode == 2, res.stderr
    err = res.stderr.strip().splitlines()
    assert len(err) == 1 and msg in err[0] and err[0].startswith("ripjax optimize: error:"), err
    assert not out.exists()


def test_measure_refuses_bad_thresholds(tmp_path):
    res = cli("measure", "--arm-limit", "-1", "--out", tmp_path / "m")
    assert res.returncode == 2 and "--arm-limit" in res.stderr
    assert not (tmp_path / "m").exists()


def test_optimize_with_a_pole_string_init_and_a_params_file(tmp_path):
    params = tmp_path / "plant.toml"
    params.write_text(ripjax.params.params_to_toml(ripjax.PAPER_PARAMS.replace(m=0.13)))
    out = tmp_path / "o.json"
    res = cli("optimize", "--init", "-3,-4,-2+1j,-2-1j", "--box", "-30", "-2", "20", "--params", params,
              "--t-final", "0.5", "--steps", "2", "--n-train", "16", "--n-validation", "16", "--eval-every", "1",
              "--objective", "held", "--quiet", "--out", out)  # test_search's tiny search in float64 (issue 18)
    assert res.returncode == 0, res.stderr
    r = json.loads(out.read_text())
    s = r["settings"]
    assert s["params"]["m"] == pytest.approx(0.13) and s["box"] == {"re_min": -30.0, "re_max": -2.0, "im_max": 20.0}
    assert s["objective"] == "held" and s["t_final"] == 0.5 and s["init"].startswith("-3")
    assert all(-30 - 1e-6 <= re <= -2 + 1e-6 for re, _ in r["poles"])


def test_optimized_sets_are_found_outside_the_checkout(tmp_path):
    """The optimised sets ship with the package: optimized:caught works from any folder."""
    # the states and reach grid of test_measure_writes_what_the_library_measures: one padded batch, its
    # compiled verdicts (issue 18)
    res = cli("measure", "--poles", "optimized:caught", "--n-validation", "64", "--reach-resolution", "0.05",
              "--t-final", "0.5", "--out", tmp_path / "m", "--quiet", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    data = json.loads((tmp_path / "m" / "measures.json").read_text())
    shipped = json.loads((Path(ripjax.__file__).parent / "data" / "optimized_poles.json").read_text())["caught"]
    got = ripjax.parse_poles(list(data.values())[0]["poles"])
    want = np.array([complex(a, b) for a, b in shipped["poles"]])
    np.testing.assert_allclose(np.sort_complex(got), np.sort_complex(want), rtol=1e-6)


def test_simulate_and_sweep_say_held_and_caught_separately(tmp_path, gains):
    res = cli("simulate", "--poles", "C1", "--x0", "0.63,-0.686,-0.829,1.293", "--out", tmp_path / "s")
    assert res.returncode == 0, res.stderr
    assert "held, not caught (not home by t_f = 5 s)" in res.stdout
    res = cli("sweep", "--poles", "C1", "--axis", "x2", "--range", "-0.6", "0.6", "--points", "13", "--out",
              tmp_path / "w", "--quiet")
    assert res.returncode == 0, res.stderr
    import csv

    rows = list(csv.DictReader((tmp_path / "w" / "sweep.csv").open()))
    x0 = np.array([[0.0, float(r["x2_rad"]), 0.0, 0.0] for r in rows])
    v = ripjax.metrics.verdicts(gains["C1"], x0)
    assert [int(r["C1_caught"]) for r in rows] == v.caught.astype(int).tolist()
    assert [int(r["C1_fell"]) for r in rows] == (~v.held).astype(int).tolist()
    assert v.held.sum() > v.caught.sum() > 0  # C1 holds some starts it does not bring home by 5 s
