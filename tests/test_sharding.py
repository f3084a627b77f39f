"""A sweep sharded over two CPU devices equals the one-device sweep (padding and trimming included).

The two-device run needs ``jax_num_cpu_devices`` set before JAX starts, so it runs in a subprocess;
the one-device reference is computed here (the test session runs on JAX's default single CPU device).
"""

import json
import math
import subprocess
import sys

import jax
import numpy as np
import pytest
from conftest import WIRING_T

import ripjax

T_FINAL = WIRING_T  # the suite's wiring horizon: the one-device reference reuses its compiled programs
SIZES = (7, 8, 1, 13, 40)  # padded with copies of the last row to 16 rows per device (sharding.ALIGN), 40 to
# 32 per device (the next size, 2 x ALIGN), and trimmed


def starts(n):
    x0 = np.zeros((n, 4))
    x0[:, 1] = np.linspace(-1.0, 1.0, n) if n > 1 else 0.4
    x0[:, 3] = 3.0 * x0[:, 1]  # 8 of the 40 fall within 0.5 s under C2
    return x0


CODE = f"""
import json
import jax
jax.config.update("jax_num_cpu_devices", 2)
jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp
import numpy as np
from jax.sharding import NamedSharding, PartitionSpec
import ripjax
from ripjax import sharding as batch
from ripjax.closed_loop import make_loop
from ripjax.metrics import mp_batch

assert len(jax.devices()) == 2, jax.devices()
A, B, _, _ = ripjax.linearize()
K = ripjax.place(A, B, ripjax.C2)
out = {{}}
for n in {SIZES!r}:
    x0 = np.zeros((n, 4))
    x0[:, 1] = np.linspace(-1.0, 1.0, n) if n > 1 else 0.4
    x0[:, 3] = 3.0 * x0[:, 1]
    mp = ripjax.max_pendulum_angle(K, x0, t_final={T_FINAL})  # the public call: sharded, gathered, trimmed
    assert mp.shape == (n,), mp.shape

    # the jitted kernel on the padded batch really produces a sharded result
    loop, n_steps = make_loop(K), int(round({T_FINAL} / 1e-3))
    sharded, n_true = batch.shard_batch(jnp.asarray(x0))
    padded = 32 if n <= 32 else 64  # two shares of 16 rows (ALIGN), or of 32 (the next bucket)
    assert n_true == n and sharded.shape == (padded, 4), (n_true, sharded.shape)
    assert len(sharded.sharding.device_set) == 2
    y = mp_batch(loop, sharded, n_steps=n_steps)[0]
    assert isinstance(y.sharding, NamedSharding), y.sharding
    assert y.sharding.spec == PartitionSpec(batch.AXIS), y.sharding.spec
    assert y.sharding.device_set == set(jax.devices()), y.sharding.device_set
    shards = sorted(((s.index[0].start or 0), s.data.shape, s.device.id) for s in y.addressable_shards)
    assert [sh for _, sh, _ in shards] == [(padded // 2,)] * 2, shards
    assert len({{d for _, _, d in shards}}) == 2, shards
    y_host = np.asarray(y)
    assert np.array_equal(y_host[n:], np.repeat(y_host[n - 1 : n], padded - n)), y_host  # padding rows
    assert np.array_equal(y_host[:n], np.asarray(mp)), (y_host, mp)  # gather trims the padding
    # several calls: at most 2 rows per device and call (1 call of 4 rows for up to 4, else ceil(n/4) of 4,
    # the last one padded): the cap wins over the padding to ALIGN
    kernel = lambda xs: mp_batch(loop, xs, n_steps=n_steps)[0]
    rows, calls = batch.chunk_rows(n, 2, chunk_per_device=2)
    assert (rows, calls) == ((4, 1) if n <= 4 else (4, -(-n // 4))), (n, rows, calls)
    chunked = batch.map_sharded(kernel, jnp.asarray(x0), chunk_per_device=2)
    assert chunked.shape == (n,), chunked.shape
    out[str(n)] = {{
        "mp": [float(v).hex() for v in np.asarray(mp)],
        "chunked": [float(v).hex() for v in np.asarray(chunked)],
    }}
print("RESULT " + json.dumps(out))
"""


@pytest.fixture(scope="module")
def two_device_results():
    proc = subprocess.run([sys.executable, "-c", CODE], capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0, proc.stderr[-4000:]
    line = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")][-1]
    return {
        (int(k), which): np.array([float.fromhex(v) for v in vals])
        for k, res in json.loads(line[7:]).items()
        for which, vals in res.items()
    }


@pytest.mark.parametrize("which", ["mp", "chunked"])
@pytest.mark.parametrize("n", SIZES)
def test_two_devices_equal_one_device(gains, two_device_results, n, which):
    assert len(jax.devices()) == 1, "the reference must run on one device"
    assert jax.config.jax_enable_x64
    mp1 = np.asarray(ripjax.max_pendulum_angle(gains["C2"], starts(n), t_final=T_FINAL))
    mp2 = two_device_results[n, which]
    assert mp2.shape == mp1.shape == (n,)
    held = mp1 < math.pi
    # same kernel, same float64 arithmetic; only the split of the batch differs
    np.testing.assert_allclose(mp2[held], mp1[held], rtol=1e-12, atol=0)
    assert np.array_equal(mp2 >= math.pi, mp1 >= math.pi)  # the fallen ones (chaotic after the fall)
    if n > 1:
        assert held.any() and (~held).any(), mp1  # both kinds are exercised
