"""The smooth surrogate: bounds, NaN safety, smooth clip, forward-mode gradients vs central differences."""

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import T_FALL, WIRING_T

import ripjax
from ripjax.closed_loop import make_loop
from ripjax.search.gradient import SearchSettings, gain_from_theta, make_value_and_grad
from ripjax.search.problem import sobol_states
from ripjax.search.space import poles_to_theta
from ripjax.search.surrogate import SurrogateConfig, chunking, smooth_clip, soft_outcome, surrogate_batch

CFG = SurrogateConfig()


@functools.partial(jax.jit, static_argnames=("u_max",))
def _soft(K, x0, u_max=None, width=0.5):
    """One start's soft outcome, jitted here: one compiled program per saturation for every call of this file
    (and one for its forward-mode derivative) instead of the scan's eager ops per call (issue 18)."""
    loop = make_loop(K, u_max=u_max, sat_width=width if u_max is not None else None)
    return soft_outcome(loop, jnp.asarray(x0, loop.K.dtype), 5000, CFG)[:3]


def test_soft_mp_bounds(gains):
    n_chunks, _ = chunking(5000)
    bound = math.sqrt(CFG.eps) + math.log(n_chunks + 1) / CFG.beta
    for x0 in ([0.3, 0.0, 0.0, 0.0], [0.0, 0.5, 0.0, 0.0], [0.2, -0.3, 1.0, 2.0]):
        # an array, as test_fallen_runs' start: one compiled program (a list is four scalar arguments)
        S, mp, _ = _soft(gains["C2"], jnp.asarray(x0))
        true = float(ripjax.max_pendulum_angle(gains["C2"], x0))
        assert float(mp) == pytest.approx(true, abs=1e-9)
        assert true - 1e-9 <= float(S) <= true + bound


def test_fallen_runs_are_finite_with_finite_gradients(gains):
    x0 = jnp.array([0.0, 1.2, 0.0, 0.0])  # C1 loses this one
    S, mp, xf = _soft(gains["C1"], x0)
    assert float(mp) == pytest.approx(CFG.fall_angle) and float(S) >= CFG.fall_angle
    g = jax.jacfwd(lambda k: _soft(k, x0)[0])(gains["C1"])
    assert bool(jnp.all(jnp.isfinite(g)))
    g = jax.jacfwd(lambda k: _soft(k, x0, u_max=10.0)[0])(gains["C1"])
    assert bool(jnp.all(jnp.isfinite(g)))
    # blow-up (absurd gain) is frozen and finite
    S, mp, _ = _soft(jnp.array([0.0, 1e5, 0.0, 1e5]), x0)
    assert np.isfinite(float(S)) and float(mp) == pytest.approx(CFG.fall_angle)


def test_smooth_clip():
    u = np.linspace(-30.0, 30.0, 601)
    # jitted, the widths as arguments (one compiled program for the three widths and the infinite limit, and
    # one for the slope) and the checks in NumPy: eagerly every op compiled a program of its own (issue 18)
    clip = jax.jit(smooth_clip)
    slopes = jax.jit(jax.vmap(jax.grad(smooth_clip), in_axes=(0, None, None)))
    for w in (1.0, 0.1, 0.01):
        y = np.asarray(clip(u, 10.0, w))
        assert np.max(np.abs(y - np.clip(u, -10.0, 10.0))) <= w * math.log(2) + 1e-6
        assert np.all(np.diff(y) >= -1e-12)  # monotone
        near = np.linspace(-10.0 - 5 * w, 10.0 + 5 * w, 101)  # a non-zero slope through the corners
        slope = np.asarray(slopes(near, 10.0, w))
        assert np.all(slope > 1e-3)
    np.testing.assert_array_equal(np.asarray(clip(u, np.inf, 0.5)), u)


def test_hard_fraction_matches_the_paper_loop(gains):
    X = jnp.asarray(sobol_states(16, seed=3))  # 16: the MP batch of test_soft_mp_bounds' program
    sur, hard, S, mp, _ = surrogate_batch(make_loop(gains["C2"]), X, CFG.tau, CFG.softness, n_steps=5000, config=CFG,
                                       objective="held")
    true = np.asarray(ripjax.max_pendulum_angle(gains["C2"], X))
    assert float(hard) == pytest.approx(float(np.mean(true < CFG.fall_angle)))
    assert float(hard) == pytest.approx(float(np.mean(true < math.pi)))
    assert 0.0 < float(sur) < 1.0


@pytest.mark.parametrize("objective,where,u_max,t_final", [
    *[("caught", w, 10.0, T_FALL) for w in ("C1", "C2", "random")],
    *[("held", w, None, WIRING_T) for w in ("C1", "C2", "random", "slow")],
])
def test_gradient_through_the_whole_chain_matches_central_differences(objective, where, u_max, t_final):
    """theta -> poles -> K -> rollouts -> surrogate, forward mode against central differences (float64).

    Each (objective, saturation, horizon) compiles its own gradient kernel (~7 CPU-s), so two kernels cover
    each part once, at C1, C2 and a random point: the caught indicator with the smoothed clip over T_FALL (a
    catch takes time), and the held indicator without a limit over WIRING_T (some starts fall; also at
    test_population's slower design), which is test_population's full-batch reference kernel (the same
    settings and 16 states; issue 18)."""
    settings = SearchSettings(init="C2", u_max=u_max, n_train=16, t_final=t_final, objective=objective,
                              grad_clip_quantile=None)  # the exact gradient of the surrogate
    X = jnp.asarray(sobol_states(16, settings.region, seed=5))
    vg = make_value_and_grad(settings, X)
    if where == "random":
        # a seeded random point in the part of the box where some starts are caught (a gradient exists)
        theta = jnp.asarray(poles_to_theta(ripjax.C2) + np.random.default_rng(7).normal(scale=0.3, size=4))
    elif where == "slow":  # test_population's slower design
        theta = jnp.asarray(poles_to_theta(np.array([-2.0, -3.0, -1.5 + 1j, -1.5 - 1j])))
    else:
        theta = jnp.asarray(poles_to_theta(getattr(ripjax, where)))
    # float64 arrays, not weakly typed ones: the program of test_population's reference (the same types)
    tau, width, softness = (jnp.asarray(v, X.dtype) for v in (0.3, 0.5, 0.5))
    grad, (val, _) = vg(theta, tau, width, softness)
    f = lambda t: float(vg(t, tau, width, softness)[1][0])  # noqa: E731
    h = 1e-6
    fd = np.array([(f(theta + h * e) - f(theta - h * e)) / (2 * h) for e in np.eye(4)])
    # chunk maxima are piecewise smooth: a start whose argmax step switches within h costs a little
    np.testing.assert_allclose(np.asarray(grad), fd, rtol=1e-2, atol=1e-5)
    assert np.abs(fd).max() > 1e-4  # a real, non-zero gradient
    assert float(val) == pytest.approx(f(theta))


def test_gain_from_theta_is_place(lin):
    theta = jnp.asarray(poles_to_theta(ripjax.C2))
    np.testing.assert_allclose(np.asarray(gain_from_theta(theta)), np.asarray(ripjax.place(lin[0], lin[1], ripjax.C2)),
                               rtol=1e-10)
