import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import numpy_dynamics

from ripjax import PAPER_PARAMS, dynamics
from ripjax.errors import InputError


def mass_matrix(x2, p):
    """``D(x2)`` of eq. (6), written out from the paper (the library solves (5) in closed form)."""
    c = p.m * p.L * p.r * np.cos(x2)
    return np.array([[-c, 4.0 / 3.0 * p.m * p.L**2], [p.Je + p.m * p.r**2, -c]])


def bias_vector(x, p):
    """``H(x)`` of eq. (7)."""
    s = np.sin(x[1])
    return np.array([-p.m * p.g * p.L * s, p.m * p.L * p.r * x[3] ** 2 * s + p.Be * x[2] + p.Kf * x[0]])


def input_vector(p):
    """``G`` of eq. (8)."""
    return np.array([0.0, p.Km])


def test_matches_the_s_function_at_random_states():
    rng = np.random.default_rng(0)
    for _ in range(50):
        x = rng.uniform([-3, -3, -20, -20], [3, 3, 20, 20])
        u = rng.uniform(-20, 20)
        np.testing.assert_allclose(np.asarray(dynamics(jnp.array(x), u, PAPER_PARAMS)), numpy_dynamics(x, u),
                                   rtol=1e-12, atol=1e-12)


def test_building_blocks_are_eqs_6_to_8():
    x = np.array([0.3, 0.4, 1.0, -2.0])
    D, H, G = mass_matrix(x[1], PAPER_PARAMS), bias_vector(x, PAPER_PARAMS), input_vector(PAPER_PARAMS)
    np.testing.assert_allclose(np.linalg.solve(np.asarray(D), np.asarray(G) * 2.0 - np.asarray(H)),
                               np.asarray(dynamics(jnp.array(x), 2.0, PAPER_PARAMS))[2:], rtol=1e-12)


@pytest.mark.parametrize("n", [-2, -1, 0, 1, 2])
def test_equilibria_are_x2_equal_n_pi(n):
    x = jnp.array([0.0, n * math.pi, 0.0, 0.0])
    np.testing.assert_allclose(np.asarray(dynamics(x, 0.0, PAPER_PARAMS)), 0.0, atol=1e-12)


def test_arm_offset_rests_only_with_u_equal_kf_d_over_km():
    d = 0.4
    x = jnp.array([d, 0.0, 0.0, 0.0])
    assert abs(float(dynamics(x, 0.0, PAPER_PARAMS)[2])) > 1e-3
    u = PAPER_PARAMS.Kf * d / PAPER_PARAMS.Km
    np.testing.assert_allclose(np.asarray(dynamics(x, u, PAPER_PARAMS)), 0.0, atol=1e-12)


def test_mass_matrix_is_well_conditioned_everywhere():
    for x2 in np.linspace(-math.pi, math.pi, 101):
        assert np.linalg.cond(np.asarray(mass_matrix(x2, PAPER_PARAMS))) < 10


def test_jit_vmap_grad_friendly():
    xs = jnp.array(np.random.default_rng(1).normal(size=(7, 4)))
    out = jax.jit(jax.vmap(dynamics, in_axes=(0, None, None)))(xs, 0.5, PAPER_PARAMS)
    assert out.shape == (7, 4)
    g = jax.grad(lambda x: dynamics(x, 0.5, PAPER_PARAMS)[3])(xs[0])
    assert g.shape == (4,) and bool(jnp.all(jnp.isfinite(g)))


@pytest.mark.parametrize("x, u, match", [
    (np.zeros(3), 0.0, r"x must have shape \(4,\), got shape \(3,\)"),
    (np.zeros(5), 0.0, r"x must have shape \(4,\), got shape \(5,\)"),
    (np.zeros((2, 4)), 0.0, r"got shape \(2, 4\)"),
    (np.array([0, 1j, 0, 0]), 0.0, "x must be real"),
    (["a", "b", "c", "d"], 0.0, "x must be an array of real numbers"),
    (np.zeros(4), np.zeros(2), r"u must be a real scalar, got shape \(2,\)"),
    (np.zeros(4), 1j, "u must be a real number, got a complex value"),
    (np.zeros(4), True, "u must be a real number, got a bool"),
    (np.zeros(4), "1", "u must be an array of real numbers"),
])
def test_wrong_shapes_and_types_are_refused(x, u, match):
    with pytest.raises(InputError, match=match):
        dynamics(x, u, PAPER_PARAMS)


def test_shapes_are_checked_also_under_jit_and_params_must_be_params():
    with pytest.raises(InputError, match=r"x must have shape \(4,\), got shape \(3,\)"):
        jax.jit(dynamics)(jnp.zeros(3), 0.0, PAPER_PARAMS)
    with pytest.raises(InputError, match="params must be a ripjax.Params"):
        dynamics(jnp.zeros(4), 0.0, {"m": 0.125})
