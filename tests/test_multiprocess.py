"""Two JAX processes on localhost (``jax.distributed``, a local coordinator, gloo CPU collectives) give
the one-process results: a sweep and the search objective's value-and-gradient over a batch sharded
across both processes.

The processes run ``benchmarks/multiprocess.py`` (the same script a cluster runs, docs/cluster.md),
each with one CPU device, under a timeout so that a stuck collective fails the test instead of hanging.
Compared (float64):

* the sweep (MP of 64 starts, 1 s): bit for bit against this process (one process, one device);
* value and gradient against this process's ``make_value_and_grad`` (one device, one reduction over
  the whole batch, where the two processes add two partial sums: another summation order) to rtol
  1e-13 (measured: the value bit for bit, the gradient within one ulp, 2e-16 relative).  Against one
  process with two devices (the same partial sums) they agree bit for bit; the benchmark checks that
  (``python benchmarks/multiprocess.py launch``, ``run.py``'s "several processes" table).

The processes run under the entry point's XLA option (``ripjax.sharding.MULTI_OUTPUT_FUSION_FLAG``: the
script adds it), which conftest sets for this test process too, so that even the fallen (chaotic) loops
agree bit for bit.
"""

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

import ripjax
from ripjax.search import space
from ripjax.search.gradient import SearchSettings, make_value_and_grad
from ripjax.search.problem import sobol_states

pytestmark = pytest.mark.slow  # two processes and a coordinator

N, N_TRAIN, T_FINAL = 64, 16, 0.5  # the wiring horizon of the suite (conftest.WIRING_T); 16 training states:
# the search derivative of test_search.TINY (same settings and shape), so the one-process reference reuses it
SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "multiprocess.py"


def load_script():
    spec = importlib.util.spec_from_file_location("bench_multiprocess", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def floats(hexes):
    return np.asarray([float.fromhex(h) for h in hexes])


def one_process_reference(mp_script):
    A, B, _, _ = ripjax.linearize()
    K = ripjax.place(A, B, ripjax.C2)
    mp = np.asarray(ripjax.max_pendulum_angle(K, mp_script.starts(N), t_final=T_FINAL))
    s = SearchSettings(t_final=T_FINAL, n_train=N_TRAIN)
    X = np.asarray(sobol_states(N_TRAIN, s.region, seed=s.train_seed))
    theta = np.asarray(space.poles_to_theta(np.asarray(ripjax.C2), s.box))
    grad, (value, hard) = make_value_and_grad(s, X)(theta, *s.schedule(0))
    return mp, float(value), float(hard), np.asarray(grad)


def test_two_processes_match_one_process():
    mp_script = load_script()
    # the script's XLA flags are the entry point's, which this test process has too (conftest): even fallen
    # (chaotic) loops match bitwise
    kw = dict(n=N, n_train=N_TRAIN, t_final=T_FINAL, dtype="float64", timeout=100.0)
    two = mp_script.launch(2, 1, **kw)  # 2 processes x 1 CPU device, batch sharded across both
    assert (two["process_count"], two["device_count"], two["x64"]) == (2, 2, True), two
    assert "'batch'" in two["X_sharding"], two["X_sharding"]

    mp, value, hard, grad = one_process_reference(mp_script)
    assert 0 < np.mean(mp >= math.pi) < 1  # some starts fall, some are held: both branches are compared
    np.testing.assert_array_equal(floats(two["mp"]), mp)  # bitwise

    np.testing.assert_allclose(floats(two["value"]), [value], rtol=1e-13, atol=0)
    np.testing.assert_allclose(floats(two["grad"]), grad, rtol=1e-13, atol=1e-16)
    assert floats(two["hard"])[0] == hard
