"""Precision: the library leaves JAX's configuration alone (float32 by default, float64 when the caller
asks), and float64 input gives float64 results also when JAX runs in float32 (each check runs in a fresh
float32 interpreter)."""

import json
import subprocess
import sys

import pytest

FLOAT64_IN_FLOAT32 = """
import json, warnings
import jax, jax.numpy as jnp, numpy as np
import ripjax
from ripjax.linearize import linearize_float64
from ripjax.place import placement_error
assert not jax.config.jax_enable_x64, "importing ripjax changed jax_enable_x64"
A, B, _, _ = ripjax.linearize()
mp = ripjax.max_pendulum_angle(ripjax.place(A, B, ripjax.C2), [[0.0, 0.5, 0.0, 0.0], [0.0, 0.95, 0.0, 0.0]])
P = ripjax.to_statespace()
poles = np.array([-1.0, -1.0, -5.0, -50.0])  # issue #11: 1.6e-3 eigenvalue error in float32
K = ripjax.place(P.A, P.B, poles)
eig = np.sort(np.linalg.eigvals(P.A - P.B @ K[None, :]).real)
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    f = jax.jit(lambda p: ripjax.place(P.A, P.B, p, return_error=True))
    K32, e32 = f(jnp.asarray(poles, jnp.complex64))
    jax.jit(lambda p: ripjax.place(P.A, P.B, p))(jnp.asarray(poles, jnp.complex64))  # again: no second warning
Kl, El = ripjax.lqr(np.diag([10.0, 10.0, 1.0, 1.0]), 1.0)
A32 = np.asarray(ripjax.linearize()[0], np.float64)
print(json.dumps({
    "P_dtype": str(P.A.dtype), "P_is_float64_closed_form": bool(np.array_equal(P.A, linearize_float64()[0])),
    "float32_linearize_differs": float(np.abs(A32 - P.A).max()),
    "K_type": type(K).__name__, "K_dtype": str(K.dtype), "error": placement_error(P.A, P.B, K, poles),
    "eig_error": float(np.abs(eig - np.sort(poles)).max()),
    "traced_dtype": str(K32.dtype), "traced_error": float(e32),
    "traced_true_error": placement_error(P.A, P.B, np.asarray(K32, np.float64), poles),
    "warnings": [str(w.message) for w in caught],
    "lqr_dtype": str(Kl.dtype), "lqr_stable": bool(np.all(El.real < 0)),
    "mp_dtype": str(mp.dtype), "mp": [float(v) for v in mp],
}))
"""


@pytest.fixture(scope="module")
def float32_run():
    """One fresh float32 interpreter for every check of this file."""
    out = subprocess.run([sys.executable, "-c", FLOAT64_IN_FLOAT32], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_float32_by_default_and_import_has_no_side_effect(float32_run):
    r = float32_run
    assert r["mp_dtype"] == "float32"
    assert abs(r["mp"][0] - 0.5) < 1e-5 and r["mp"][1] >= 3.14159


def test_float64_input_gives_float64_results_under_float32_jax(float32_run):
    r = float32_run
    assert r["P_dtype"] == "float64" and r["P_is_float64_closed_form"]
    assert 0 < r["float32_linearize_differs"] < 1e-4  # linearize() itself follows JAX: float32
    # concrete: computed in NumPy float64 whatever JAX's precision
    assert r["K_type"] == "ndarray" and r["K_dtype"] == "float64"
    assert r["error"] < 1e-13 and r["eig_error"] < 1e-6  # was 1.6e-3 with the float32 gain
    # traced: float32, said once, and its error is reported within the documented float32 tolerance
    assert r["traced_dtype"] == "float32"
    assert r["traced_true_error"] < 1e-5 and r["traced_error"] < 1e-3
    assert len(r["warnings"]) == 1 and "jax_enable_x64 is off" in r["warnings"][0]
    assert r["lqr_dtype"] == "float64" and r["lqr_stable"]
