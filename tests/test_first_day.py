"""What a new user's first day found (issue 23): counts used as asked, one meaning per word, numbers up
to the fall, the optimiser's choice named, small gaps."""

import numpy as np

from ripjax.search.problem import sobol_states


def test_sobol_sets_have_exactly_the_count_asked_for():
    from ripjax.rig import _default_states

    for n in (1, 3, 96, 128):
        assert sobol_states(n).shape == (n, 4) and _default_states(n, seed=1).shape == (n, 4)
    # a power of two is the whole balanced set as before; fewer points are its prefix
    np.testing.assert_array_equal(sobol_states(96, seed=1), sobol_states(128, seed=1)[:96])


def test_help_and_argument_errors_do_not_import_jax():
    """`ripjax --help`, `ripjax measure --help` and an argument error build the parser without JAX, NumPy
    or the ripjax core (one fresh interpreter; benchmarks/startup.py times it)."""
    import subprocess
    import sys

    code = """
import sys, contextlib, io
from ripjax.cli.app import main
for argv in (["--help"], ["measure", "--help"], ["optimize", "--help"], ["measure", "--n-validation", "x"],
             ["sweep", "--bogus"]):
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        try:
            main(argv)
        except SystemExit:
            pass
print(sorted(m for m in ("jax", "numpy", "scipy", "matplotlib", "ripjax.closed_loop") if m in sys.modules))
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]", out.stdout


def test_a_fall_reports_numbers_up_to_the_fall_and_settling_is_named_apart_from_caught(here, capsys):
    import json
    import re

    from conftest import rows, run_here

    assert run_here(["simulate", "--poles", "C1", "--poles", "C2", "--x0", "0,0.6,0,0", "--t-final", "2.5",
                     "--out", "s"]) == 0
    out = capsys.readouterr().out.splitlines()
    fell = next(line for line in out if line.startswith("C1 from"))
    m = re.fullmatch(r"C1 from \[0\.0, 0\.6, 0\.0, 0\.0\]: fell at t = (\S+) s; up to the fall: "
                     r"peak \|u\| = (\S+) V, arm travel (\S+) rad", fell)
    assert m, fell
    assert "MP" not in fell and float(m.group(2)) < 25  # 196 V counting the whirl after the fall
    held = next(line for line in out if line.startswith("C2 from"))
    assert ", held, caught, 2 % settling time " in held and "settled" not in held
    rec = json.loads((here / "s" / "run.json").read_text())["results"]
    r = rec["trajectory_C1.csv"]
    table = rows(here / "s" / "trajectory_C1.csv")
    before = [abs(float(row["u_V"])) for row in table if float(row["t_s"]) <= r["event_time_s"]]
    assert abs(r["peak_abs_u_V"] - max(before)) < 1e-9 and r["peak_and_travel_until"] == "event"
    # the sweep's CSV says when a start fell, beside eq. (27)'s MP
    assert run_here(["sweep", "--poles", "C1", "--axis", "x2", "--range", "0.5", "0.6", "--points", "2",
                     "--t-final", "2.5", "--out", "w", "--quiet"]) == 0
    table = rows(here / "w" / "sweep.csv")
    assert table[0]["C1_fell_at_s"] == "" and abs(float(table[1]["C1_fell_at_s"]) - r["event_time_s"]) < 1e-5
