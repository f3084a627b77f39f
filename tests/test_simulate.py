"""Closed-loop RK4 against scipy's DOP853 at tight tolerances, convergence order, MP semantics."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import T_FALL, reference_run

import ripjax
from ripjax.closed_loop import make_loop
from ripjax.metrics import mp_batch

STARTS = [
    [0.3, 0.0, 0.0, 0.0],
    [0.0, 0.3, 0.0, 0.0],
    [0.0, 0.5, 0.0, 0.0],
    [-0.5, 0.2, 1.0, -1.0],
    [0.0, -0.8, 0.0, 0.0],
]


# One horizon for the file (issue 18): conftest's T_FALL = 2 s.  The gradient tests below need it (their
# starts fall within it); over 2 s the DOP853 comparison sees the same falls (C1 and, at 2 V, C2 from
# -0.8 rad, by 1.05 s) and the same largest errors as over the paper's 5 s (the maxima lie in the first
# second: 9.08e-10 for C2 from -0.8 rad, 1.4e-5 with the 2 V clip, identical to three digits at 5 s).
def _dop853(K, x0, u_max):
    return reference_run(K, x0, t_final=T_FALL, u_max=u_max, n_eval=int(round(T_FALL / 1e-3)) + 1)


@pytest.mark.parametrize("name", ["C1", "C2"])
@pytest.mark.parametrize("u_max", [None, 10.0, 2.0])
def test_trajectories_and_mp_match_dop853(gains, name, u_max):
    K = gains[name]
    for x0 in STARTS:
        t_ref, x_ref = _dop853(K, x0, u_max)
        mp_ref = np.abs(x_ref[:, 1]).max()
        if mp_ref >= math.pi:  # fallen: compare only the verdict
            assert float(ripjax.max_pendulum_angle(K, x0, u_max=u_max, t_final=T_FALL)) >= math.pi
            continue
        traj = ripjax.simulate(K, x0, u_max=u_max, t_final=T_FALL)
        np.testing.assert_allclose(np.asarray(traj.t), t_ref, atol=1e-12)
        err = np.abs(np.asarray(traj.x) - x_ref).max()
        # saturation makes the field only Lipschitz: RK4 loses its order at the switching instants
        assert err < (1e-9 if u_max is None else 1e-4), err
        mp = float(ripjax.max_pendulum_angle(K, x0, u_max=u_max, t_final=T_FALL))
        assert mp == pytest.approx(mp_ref, abs=1e-6 if u_max is None else 1e-5)


def test_saturation_is_active_and_respected(gains):
    traj = ripjax.simulate(gains["C2"], [0.0, 0.5, 0.0, 0.0], u_max=2.0, t_final=T_FALL)
    u = np.asarray(traj.u)
    assert np.abs(u).max() == pytest.approx(2.0) and np.mean(np.abs(u) >= 2.0 - 1e-12) > 0.005
    free = ripjax.simulate(gains["C2"], [0.0, 0.5, 0.0, 0.0], t_final=T_FALL)
    assert np.abs(np.asarray(free.u)).max() > 2.0


def test_rk4_is_fourth_order(gains):
    K, x0 = gains["C2"], [0.2, 0.4, 0.5, -1.0]
    t_ref, x_ref = reference_run(K, x0, t_final=T_FALL, n_eval=2001)
    errs = []
    for dt in (0.02, 0.01, 0.005):
        tr = ripjax.simulate(K, x0, t_final=T_FALL, dt=dt)
        stride = int(round(dt / 1e-3))
        errs.append(np.abs(np.asarray(tr.x) - x_ref[::stride]).max())
    ratios = [errs[0] / errs[1], errs[1] / errs[2]]
    assert all(13.0 < r < 19.0 for r in ratios), (errs, ratios)


def _mp(k, x):
    """MP over the file's horizon: the tests share its compiled programs (one start: its forward and reverse
    derivatives; a padded batch: the value), issue 18."""
    return ripjax.max_pendulum_angle(k, x, t_final=T_FALL)


def test_mp_includes_the_start_and_shapes(gains):
    K = gains["C2"]
    assert float(_mp(K, [0.0, 0.3, 0.0, 0.0])) == pytest.approx(0.3)
    x0 = np.zeros((2, 3, 4))
    x0[..., 1] = 0.1
    assert _mp(K, x0).shape == (2, 3)
    assert _mp(K, x0[0]).shape == (3,)
    assert _mp(K, x0[0, 0]).shape == ()


def test_fallen_runs_give_finite_mp_and_finite_gradients(gains):
    K = gains["C1"]
    x0 = jnp.array([[0.0, 1.0, 0.0, 0.0], [0.0, 1.5, 0.0, 30.0], [0.0, 3.0, 0.0, 0.0]])
    mp = _mp(K, x0)
    assert bool(jnp.all(jnp.isfinite(mp))) and bool(jnp.all(mp >= math.pi))  # all three fell within T_FALL
    for x in x0:  # forward and reverse mode, start by start, in K and in the start
        g = jax.jacfwd(_mp)(K, x)
        assert bool(jnp.all(jnp.isfinite(g)))
        g = jax.grad(_mp, argnums=(0, 1))(K, x)
        assert bool(jnp.all(jnp.isfinite(g[0]))) and bool(jnp.all(jnp.isfinite(g[1])))
    # an absurd gain blows up numerically: frozen, finite, counted as a fall
    assert float(_mp(jnp.array([0.0, 1e5, 0.0, 1e5]), x0[0])) >= math.pi


def test_gradients_match_central_differences(gains):
    K = gains["C2"]
    x0 = jnp.array([0.3, 0.05, 0.0, 0.5])  # the maximum of |x2| lies inside (0, t_f)
    f = _mp
    gK, gx = (np.asarray(g) for g in jax.grad(f, argnums=(0, 1))(K, x0))  # one reverse pass (one compile)
    gK_fwd = np.asarray(jax.jacfwd(f, argnums=0)(K, x0))
    np.testing.assert_allclose(gK, gK_fwd, rtol=1e-10)
    h = 1e-6
    fdK = np.array([(f(K + h * e, x0) - f(K - h * e, x0)) / (2 * h) for e in jnp.eye(4)])
    fdx = np.array([(f(K, x0 + h * e) - f(K, x0 - h * e)) / (2 * h) for e in jnp.eye(4)])
    np.testing.assert_allclose(gK, fdK, rtol=1e-5, atol=1e-8)
    np.testing.assert_allclose(gx, fdx, rtol=1e-5, atol=1e-8)
    assert np.abs(gK).max() > 1e-3  # the gradient is not trivially zero


def test_vmap_over_gains_equals_a_loop(gains):
    Ks = jnp.stack([gains["C1"], gains["C2"]])
    x0 = jnp.array([[0.0, 0.55, 0.0, 0.0], [0.0, 0.7, 0.0, 0.0]])
    batched = jax.vmap(lambda k: _mp(k, x0))(Ks)
    looped = jnp.stack([_mp(k, x0) for k in Ks])
    np.testing.assert_allclose(np.asarray(batched), np.asarray(looped), rtol=1e-12)
    table = ripjax.metrics.max_pendulum_angle_table(Ks, x0, t_final=T_FALL)
    np.testing.assert_allclose(np.asarray(table), np.asarray(looped), rtol=1e-12)


def test_memory_does_not_grow_with_the_number_of_steps(gains):
    """XLA's own accounting of the compiled MP kernel: temporaries independent of t_final/dt."""
    K, p = gains["C2"], ripjax.PAPER_PARAMS
    x0 = jnp.zeros((16, 4))  # one padded bucket: the first is the program _mp runs (the compilation cache's)
    loop = make_loop(K, params=p)

    def temp_bytes(n):
        return mp_batch.lower(loop, x0, n_steps=n).compile().memory_analysis().temp_size_in_bytes

    small, large = temp_bytes(int(round(T_FALL / 1e-3))), temp_bytes(50_000)  # 2000 and 50000 steps
    assert large <= small * 1.01 + 1024, (small, large)  # a stored trajectory of one start: 1.6 MB
    # and the reduction is linear in N (a trajectory of 5000 steps would be 5000x larger)
    big = mp_batch.lower(loop, jnp.zeros((2048, 4)), n_steps=5_000).compile()
    assert big.memory_analysis().temp_size_in_bytes < 2048 * 4 * 8 * 200


def test_mp_batch_is_the_kernel(gains):
    """The kernel called directly on 16 starts (one padded bucket: the program max_pendulum_angle runs)
    gives max_pendulum_angle's MP for each, and the first one's final state is simulate's."""
    K = gains["C2"]
    x0 = np.zeros((16, 4))
    x0[:, 1] = np.linspace(0.4, -1.4, 16)  # from 0.4 rad (the first) to starts that fall
    x0[:, 3] = np.linspace(0.0, -3.0, 16)
    direct, xf = mp_batch(make_loop(K), jnp.asarray(x0), n_steps=int(round(T_FALL / 1e-3)))
    np.testing.assert_allclose(np.asarray(direct), np.asarray(_mp(K, x0)), rtol=1e-12, atol=0)
    assert float(direct[0]) == pytest.approx(float(_mp(K, x0[0])), rel=1e-12)
    assert float(np.max(direct)) >= math.pi > float(np.min(direct))  # held and fallen starts
    np.testing.assert_allclose(np.asarray(xf[0]), np.asarray(ripjax.simulate(K, x0[0], t_final=T_FALL).x[-1]),
                               rtol=0, atol=1e-12)
