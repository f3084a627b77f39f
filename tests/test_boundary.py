"""The boundary-integral gradient of the hard caught fraction (issue 22, ripjax.search.boundary) against
central finite differences of the hard fraction on the same lines, the crossings found again at theta +/- h,
the library's verdicts on the grid points, and its input checks.

One short horizon (1 s), C2, 32 lines of 12 grid points, float64 (conftest): three compiled kernels, shared
by every test through the module-scoped estimate.
"""

import dataclasses

import jax.numpy as jnp
import numpy as np
import optax
import pytest

from ripjax import C2
from ripjax.errors import InputError
from ripjax.metrics import verdicts
from ripjax.search.boundary import (
    BoundaryGradient,
    BoundaryProblem,
    Lines,
    boundary_estimate,
    boundary_gradient,
    line_lengths,
    line_states,
    make_lines,
    margin_kernels,
)
from ripjax.search.driver import SearchState, run_gradient
from ripjax.search.ideal import gain_from_theta, hard_objective
from ripjax.search.settings import SearchSettings
from ripjax.search.space import poles_to_theta

T_FINAL = 1.0
N_LINES, M_GRID, N_BISECT = 32, 12, 24
H = 1e-4
"""The finite-difference step in theta.  Measured on these lines: at 1e-2 and 2e-3 some lines gain or lose a
crossing pair inside +/- h (the margin hovers a few 1e-2 below 0 over stretches of some lines); at 5e-4 none
does, but the one grazing crossing (dt/dtheta ~ -13) is still 5 % off by its curvature; at 1e-4 (25 times
less central-difference error) every crossing agrees to 1 %.  The bisection's bracket, 1/11/2^24 ~ 5e-9 in
t, adds ~3e-5 to a difference quotient."""


@pytest.fixture(scope="module")
def case():
    s = SearchSettings(t_final=T_FINAL)
    theta = poles_to_theta(C2)
    est = boundary_estimate(theta, s, n_lines=N_LINES, m_grid=M_GRID, n_bisect=N_BISECT, seed=0)
    return s, theta, est, make_lines(N_LINES, 0)


def test_the_gradient_equals_central_differences_of_the_hard_fraction_on_the_same_lines(case):
    s, theta, est, lines = case
    assert est.n_crossings >= 10 and est.n_dropped == 0 and est.n_discontinuous == 0
    for i in range(4):
        e = np.eye(4)[i] * H
        plus, _, c_plus = line_lengths(theta + e, s, lines, m_grid=M_GRID, n_bisect=N_BISECT)
        minus, _, c_minus = line_lengths(theta - e, s, lines, m_grid=M_GRID, n_bisect=N_BISECT)
        fd = (plus - minus) / (2 * H)
        # no crossing is born or lost within +/- h on the grid, so both sides measure the same crossings
        assert np.array_equal(np.diff(c_plus, axis=1).sum(axis=1), np.diff(c_minus, axis=1).sum(axis=1))
        # per line: what is left is the O(h^2) curvature of t_k(theta) (bisection brackets ~5e-9)
        np.testing.assert_allclose(est.line_grads[:, i], fd, atol=0.05, rtol=0.02)
        # the mean: far inside the estimate's own standard error (~0.1), so a wrong sign, scale or
        # missing crossing would show
        assert abs(est.grad[i] - fd.mean()) <= 0.01 + 0.02 * abs(fd.mean()), (i, est.grad[i], fd.mean())
        assert est.se[i] > 0


def test_each_crossing_moves_as_the_implicit_function_theorem_says(case):
    """Brute force: bisect every crossing again at theta +/- h inside a bracket around it (wide enough for
    three times the move the estimate predicts: some crossings move 14 times as fast as theta)."""
    s, theta, est, lines = case
    cr = est.crossings
    kern = margin_kernels(s, jnp.float64)
    li, t = cr["line"], cr["t"]
    # the estimate's batch shapes (its crossings' power of two, its grid), so nothing compiles again
    pad = max(8, 1 << (li.size - 1).bit_length())
    idx = np.resize(np.arange(li.size), pad)
    sub = Lines(lines.axis[li[idx]], lines.base[li[idx]])
    axis, base = jnp.asarray(sub.axis), jnp.asarray(sub.base)
    for i in range(4):
        w = 3 * H * np.abs(cr["dt_dtheta"][idx, i]) + 1e-4
        lo, hi = t[idx] - w, t[idx] + w
        ends = jnp.concatenate([line_states(sub, jnp.asarray(v), s.region) for v in (lo, hi)])
        ends = jnp.resize(ends, (N_LINES * M_GRID, 4))
        found = []
        for sign in (1, -1):
            th = jnp.asarray(theta + sign * H * np.eye(4)[i])
            g, c = (np.asarray(a)[: 2 * pad] for a in kern.grid(th, ends))
            assert np.all(c[:pad] != c[pad:]), "the crossing left its bracket"
            a, b, _, _ = kern.bisect(th, axis, base, jnp.asarray(lo), jnp.asarray(hi), jnp.asarray(g[:pad]),
                                     jnp.asarray(g[pad:]), jnp.asarray(c[:pad]), n_bisect=N_BISECT)
            found.append(0.5 * (np.asarray(a) + np.asarray(b))[: li.size])
        fd = (found[0] - found[1]) / (2 * H)
        np.testing.assert_allclose(cr["dt_dtheta"][:, i], fd, atol=2e-3, rtol=1e-2)
    # the sign of each crossing from the indicator agrees with the margin's slope (g rises out of caught)
    assert np.all(np.sign(cr["g_t"]) == cr["s"])


def test_the_grid_is_the_librarys_verdicts_and_the_value_its_monte_carlo_fraction(case):
    s, theta, est, lines = case
    lengths, t, caught = line_lengths(theta, s, lines, m_grid=M_GRID, n_bisect=N_BISECT)
    x0 = np.asarray(line_states(lines, np.broadcast_to(np.linspace(0, 1, M_GRID), (N_LINES, M_GRID)), s.region))
    v = verdicts(gain_from_theta(jnp.asarray(theta)), x0.reshape(-1, 4), t_final=T_FINAL)
    np.testing.assert_array_equal(caught, v.caught.reshape(N_LINES, M_GRID))
    np.testing.assert_allclose(lengths, est.lengths, atol=1e-12)
    assert est.grid_fraction == pytest.approx(v.caught.mean())
    # per line the refined length and the grid's mean differ by at most half an interval per crossing
    # and two intervals for the end points
    n_cross = np.bincount(est.crossings["line"], minlength=N_LINES)
    assert np.all(np.abs(lengths - caught.mean(axis=1)) <= (0.5 * n_cross + 2) / (M_GRID - 1))
    assert abs(est.value - est.grid_fraction) < 0.05
    g = boundary_gradient(theta, s, n_lines=N_LINES, m_grid=M_GRID, n_bisect=N_BISECT, seed=0)
    assert isinstance(g, BoundaryGradient) and g.n_crossings == est.n_crossings
    np.testing.assert_array_equal(g.grad, est.grad)


def test_the_search_driver_ascends_the_boundary_gradient_and_counts_its_rollouts(case):
    """One Adam step of run_gradient with BoundaryProblem: the gradient is the estimate of the same lines, the
    step goes up it (Adam's first step is lr sign(g)), the kept iterate is scored on the training states."""
    s, theta, est, _ = case
    s = dataclasses.replace(s, n_train=N_LINES * M_GRID)  # the grid's batch: the kernels compiled above serve
    pr = BoundaryProblem(s, n_lines=N_LINES, m_grid=M_GRID, n_bisect=N_BISECT, seed=0)
    opt = optax.adam(0.05)
    th0 = jnp.asarray(theta)
    state, why = run_gradient(pr, opt, SearchState(th0, opt.init(th0), 0, 0.0, None, []), steps=1)
    assert why == "steps" and state.step == 1
    np.testing.assert_allclose(np.asarray(state.theta) - theta, 0.05 * np.sign(est.grad), atol=1e-6)
    K = gain_from_theta(state.theta)
    assert state.best["train_hard"] == hard_objective(K, pr.X, s)
    assert pr.rollouts == est.rollouts + N_LINES * M_GRID
    with pytest.raises(InputError, match="n_lines must be a whole number >= 1, got 0"):
        BoundaryProblem(s, n_lines=0)


@pytest.mark.parametrize("kw, match", [
    (dict(theta=[0.0, 0.0, 0.0]), r"theta must have shape \(4,\), got shape \(3,\)"),
    (dict(theta=[0.0, 0.0, np.nan, 0.0]), "theta"),
    (dict(settings="caught"), "settings must be a ripjax.search.settings.SearchSettings, got str"),
    (dict(n_lines=0), "n_lines must be a whole number >= 1, got 0"),
    (dict(n_lines=2.5), "n_lines must be a whole number >= 1, got 2.5"),
    (dict(m_grid=1), "m_grid must be a whole number >= 2, got 1"),
    (dict(n_bisect=0), "n_bisect must be a whole number >= 1, got 0"),
    (dict(n_bisect=61), "n_bisect must be at most 60"),
    (dict(seed=-1), "seed must be a whole number >= 0, got -1"),
])
def test_bad_input_is_one_line_before_any_work(kw, match):
    args = dict(theta=[0.0] * 4, settings=SearchSettings(t_final=T_FINAL), n_lines=4, m_grid=4, n_bisect=2, seed=0)
    args.update(kw)
    theta, settings = args.pop("theta"), args.pop("settings")
    with pytest.raises(InputError, match=match) as exc:
        boundary_gradient(theta, settings, **args)
    assert "\n" not in str(exc.value)
