import warnings

import control
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import ripjax
from ripjax.errors import InputError, PlacementError
from ripjax.place import PLACE_RTOL, characteristic_coefficients, place_from_coefficients, placement_error

FAST = np.array([-1e4, -1.1e4, -1.2e4, -1.3e4])  # issue #10: a closed-loop eigenvalue at +27302
QUAD = np.array([-1e3, -1e3, -1e3, -1e3])  # issue #10: eigenvalues off by 7-13 %


def _random_stable_poles(rng):
    kind = rng.integers(3)
    re = -rng.uniform(0.5, 20.0, size=4)
    im = rng.uniform(0.5, 10.0, size=2)
    if kind == 0:
        return re
    if kind == 1:
        return np.array([re[0], re[1], re[2] + 1j * im[0], re[2] - 1j * im[0]])
    return np.array([re[0] + 1j * im[0], re[0] - 1j * im[0], re[1] + 1j * im[1], re[1] - 1j * im[1]])


def _closed_loop_eig(A, B, K):
    return np.linalg.eigvals(np.asarray(A) - np.asarray(B) @ np.asarray(K)[None, :])


def _same_set(a, b, tol):
    a, b = list(np.asarray(a)), list(np.asarray(b))
    for p in a:
        k = int(np.argmin([abs(p - q) for q in b]))
        assert abs(p - b[k]) < tol * max(1.0, abs(p)), (a, b)
        b.pop(k)


@pytest.mark.parametrize("name", ["C1", "C2"])
def test_agrees_with_control_place_for_paper_sets(lin, name):
    A, B, _, _ = lin
    poles = getattr(ripjax, name)
    K = np.asarray(ripjax.place(A, B, poles))
    Kc = control.place(np.asarray(A), np.asarray(B), poles).ravel()
    np.testing.assert_allclose(K, Kc, rtol=1e-8)
    _same_set(_closed_loop_eig(A, B, K), poles, 1e-8)


def test_agrees_with_control_place_for_random_stable_sets(lin):
    A, B, _, _ = lin
    rng = np.random.default_rng(1234)
    for _ in range(30):
        poles = _random_stable_poles(rng)
        K = np.asarray(ripjax.place(A, B, poles))
        Kc = control.place(np.asarray(A), np.asarray(B), poles).ravel()
        np.testing.assert_allclose(K, Kc, rtol=1e-8, atol=1e-8 * np.abs(Kc).max())


@pytest.mark.parametrize("poles", [[-2.0, -2.0, -2.0, -2.0], [-3.0, -3.0, -1 + 1j, -1 - 1j],
                                   [-2 + 1j, -2 - 1j, -2 + 1j, -2 - 1j]])
def test_repeated_poles_are_placed(lin, poles):
    A, B, _, _ = lin
    with pytest.raises(ValueError):
        control.place(np.asarray(A), np.asarray(B), poles)  # python-control refuses these
    K = ripjax.place(A, B, np.asarray(poles))
    # A repeated root of multiplicity m is sensitive at order eps^(1/m): compare the polynomial instead
    got = np.poly(np.asarray(A) - np.asarray(B) @ np.asarray(K)[None, :])
    np.testing.assert_allclose(got, np.real(np.poly(poles)), rtol=1e-9, atol=1e-9)
    _same_set(_closed_loop_eig(A, B, K), poles, 1e-3)


def test_gain_is_differentiable_in_the_poles(lin):
    A, B, _, _ = lin

    def k_of(theta):  # poles -a, -b, -c +/- i w
        a, b, c, w = theta
        return ripjax.place(A, B, jnp.stack([-a + 0j, -b + 0j, -c + 1j * w, -c - 1j * w]))

    theta = jnp.array([5.0, 4.1, 5.0, 3.0])
    # jitted: one compiled program per mode instead of every op of place compiled eagerly (4.4 -> 0.8 CPU-s,
    # issue 18); place runs on traced poles either way
    J = jax.jit(jax.jacfwd(k_of))(theta)
    Jr = jax.jit(jax.jacrev(k_of))(theta)
    h = 1e-6
    fd = np.stack([(np.asarray(k_of(theta + h * e)) - np.asarray(k_of(theta - h * e))) / (2 * h)
                   for e in np.eye(4)], axis=1)
    np.testing.assert_allclose(np.asarray(J), fd, rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(np.asarray(Jr), np.asarray(J), rtol=1e-10)


def test_place_from_coefficients_and_characteristic_coefficients(lin):
    A, B, _, _ = lin
    alpha = characteristic_coefficients(ripjax.C2)
    np.testing.assert_allclose(np.asarray(alpha), np.real(np.poly(ripjax.C2))[1:], rtol=1e-12)
    np.testing.assert_allclose(np.asarray(place_from_coefficients(A, B, alpha)),
                               np.asarray(ripjax.place(A, B, ripjax.C2)), rtol=1e-12)


def test_errors(lin):
    A, B, _, _ = lin
    with pytest.raises(InputError, match="expected 4 poles"):
        ripjax.place(A, B, [-1.0, -2.0, -3.0])
    with pytest.raises(InputError, match="conjugation"):
        ripjax.place(A, B, [-1.0, -2.0, -1 + 3j, -1 + 3j])
    with pytest.raises(InputError, match="finite"):
        ripjax.place(A, B, [-1.0, -2.0, np.nan, -3.0])
    with pytest.raises(InputError, match="not controllable"):
        ripjax.place(jnp.diag(jnp.array([1.0, 2.0, 3.0, 4.0])), jnp.array([1.0, 1.0, 0.0, 1.0]), ripjax.C1)
    with pytest.raises(InputError, match="single input"):
        ripjax.place(A, jnp.ones((4, 2)), ripjax.C1)
    with pytest.raises(InputError, match="square"):
        ripjax.place(jnp.ones((4, 3)), B, ripjax.C1)
    with pytest.raises(InputError, match="A must be real"):
        ripjax.place(A + 0j, B, ripjax.C1)
    with pytest.raises(InputError, match="rtol must be"):
        ripjax.place(A, B, ripjax.C1, rtol=-1.0)
    # pole text is read by the pole module only (issue 19): place names the reader, before any work
    with pytest.raises(InputError, match=r"got the pole text 'C2': read it with ripjax.parse_poles\('C2'\) first"):
        ripjax.place(A, B, "C2")
    with pytest.raises(InputError, match="cannot read 'x'"):
        ripjax.place(A, B, ripjax.parse_poles("-1,-5,-1+3j,x"))


def test_concrete_input_gives_a_float64_numpy_gain_matching_control_place():
    P = ripjax.to_statespace()
    for poles in (ripjax.C1, [-1, -1, -5, -50], ripjax.parse_poles("[-5 -4.1 -5+3i -5-3i]")):
        K = ripjax.place(P.A, P.B, poles)
        assert isinstance(K, np.ndarray) and K.dtype == np.float64 and K.shape == (4,)
        p = np.asarray(poles, complex)
        # independent: the polynomial of numpy's eigenvalues of the closed loop
        np.testing.assert_allclose(np.poly(P.A - P.B @ K[None, :]), np.real(np.poly(p)), rtol=1e-12)
    Kc = control.place(P.A, P.B, ripjax.C2)  # shape (1, 4) and (4, 1) poles: accepted as they come
    np.testing.assert_allclose(ripjax.place(P.A, P.B.ravel(), ripjax.C2[None, :]), Kc.ravel(), rtol=1e-10)


@pytest.mark.parametrize("poles", [FAST, QUAD])
def test_inaccurate_placement_raises_instead_of_returning_a_destabilising_gain(lin, poles):
    A, B, _, _ = lin
    A, B = np.asarray(A), np.asarray(B)
    with pytest.raises(PlacementError) as err:
        ripjax.place(A, B, poles)
    msg = str(err.value)
    assert "\n" not in msg and isinstance(err.value, InputError)
    assert f"cannot place the poles [{-abs(poles).max():.4g}" in msg and "eig(A - B K) = [" in msg
    assert "relative error" in msg and "tolerance 1e-06" in msg and "ill-conditioned" in msg and "slower" in msg
    # what the check saw, recomputed independently: numpy's eigenvalues of the gain's closed loop
    K, e = ripjax.place(A, B, poles, return_error=True)
    eig = np.linalg.eigvals(A - B @ K[None, :])
    assert e > PLACE_RTOL and e == pytest.approx(placement_error(A, B, K, poles))
    assert np.abs(np.sort_complex(eig) - np.sort_complex(poles)).max() > 0.05 * abs(poles).max()
    ripjax.place(A, B, poles, rtol=10 * e)  # a looser tolerance accepts it


def test_control_place_is_ill_conditioned_there_too(lin):
    A, B = (np.asarray(M) for M in lin[:2])
    Kc = control.place(A, B, FAST).ravel()
    # python-control's gain misses these poles too, by far; where its wrong eigenvalues land (one of them
    # unstable at +27302 with one LAPACK build, all stable but up to 3x off with numpy 2.4 / scipy 1.17)
    # is rounding, so only the size of the miss is asserted
    eig = np.linalg.eigvals(A - B @ Kc[None, :])
    assert np.abs(np.sort_complex(eig) - np.sort_complex(FAST)).max() > 0.5 * abs(FAST).max()
    assert placement_error(A, B, Kc, FAST) > PLACE_RTOL


def test_fast_but_placeable_poles_pass(lin):
    A, B = (np.asarray(M) for M in lin[:2])
    poles = np.array([-1e2, -1.1e2, -1.2e2, -1.3e2])
    K = ripjax.place(A, B, poles)
    # numpy's eig of this closed loop is itself only good to about 1e-6 here (its eigenvalues are
    # ill-conditioned: 1.3e-6 relative with numpy 2.4.6, while the characteristic polynomial matches to 4e-10)
    _same_set(_closed_loop_eig(A, B, K), poles, 1e-5)
    np.testing.assert_allclose(K, control.place(A, B, poles).ravel(), rtol=1e-7)


def test_placement_error_is_small_for_random_stable_sets_and_repeated_poles(lin):
    A, B = (np.asarray(M) for M in lin[:2])
    rng = np.random.default_rng(7)
    sets = [_random_stable_poles(rng) for _ in range(20)] + [np.full(4, -2.0), np.array([-1, -1, -5, -50.0])]
    for poles in sets:
        K, e = ripjax.place(A, B, poles, return_error=True)
        assert e < 1e-12, (poles, e)
    # the polynomial error, not the pole-by-pole one: a quadruple pole moves by ~eps^(1/4) in eig()
    K = ripjax.place(A, B, np.full(4, -2.0))
    assert np.abs(_closed_loop_eig(A, B, K) + 2).max() > 1e-6


def test_unstable_request_warns_and_is_placed(lin):
    A, B = (np.asarray(M) for M in lin[:2])
    with pytest.warns(UserWarning, match=r"requested pole\(s\) \[0\.5\] have Re >= 0: .*not be stable"):
        K = ripjax.place(A, B, [0.5, -5, -1 + 3j, -1 - 3j])
    _same_set(_closed_loop_eig(A, B, K), [0.5, -5, -1 + 3j, -1 - 3j], 1e-8)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ripjax.place(A, B, ripjax.C2)  # a stable set: no warning


def test_every_traced_calling_style_agrees_with_the_concrete_gain(lin):
    A, B, _, _ = lin
    poles = jnp.asarray(ripjax.C2)
    K = ripjax.place(A, B, ripjax.C2)
    styles = {
        "poles traced, A and B closed over": jax.jit(lambda p: ripjax.place(A, B, p))(poles),
        "everything traced": jax.jit(ripjax.place)(A, B, poles),
        "A and B traced": jax.jit(lambda a, b: ripjax.place(a, b, ripjax.C2))(A, B),
        "vmap": jax.vmap(lambda p: ripjax.place(A, B, p))(jnp.stack([poles, poles]))[1],
    }
    for name, got in styles.items():
        assert isinstance(got, jax.Array), name
        np.testing.assert_allclose(np.asarray(got), K, rtol=1e-12, err_msg=name)


def test_the_pipeline_users_write_first_compiles(lin, gains):
    A, B, _, _ = lin
    x0 = jnp.array([[0.0, 0.3, 0.0, 0.0], [0.0, 0.6, 0.0, 0.0]])
    mp = jax.jit(lambda p: ripjax.max_pendulum_angle(ripjax.place(A, B, p), x0))(jnp.asarray(ripjax.C2))
    np.testing.assert_allclose(np.asarray(mp), np.asarray(ripjax.max_pendulum_angle(gains["C2"], x0)), rtol=1e-9)


def test_return_error_under_jit_flags_what_the_concrete_check_refuses(lin):
    A, B, _, _ = lin
    f = jax.jit(lambda p: ripjax.place(A, B, p, return_error=True))
    K, e = f(jnp.asarray(ripjax.C2, complex))
    assert float(e) < 1e-12
    _, e_fast = f(jnp.asarray(FAST, complex))
    assert float(e_fast) > 1.0  # the same verdict as the concrete check (error ~10 there)
    # traced poles cannot be checked for conjugate pairs, but the error shows the mismatch
    _, e_bad = f(jnp.array([-1.0, -2.0, -1 + 3j, -1 + 3j]))
    assert float(e_bad) > 0.1
    # no gradient flows through the error; the gain stays differentiable
    g = jax.grad(lambda a: ripjax.place(A, B, jnp.array([-a, -5.0, -1 + 3j, -1 - 3j]), return_error=True)[1])(1.0)
    assert float(g) == 0.0
