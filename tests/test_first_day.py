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
