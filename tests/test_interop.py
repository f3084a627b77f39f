"""python-control interop, checked against ripjax.linearize and control.place / control.feedback."""

import warnings

import control
import numpy as np
import pytest

import ripjax
from ripjax import closed_loop_statespace, to_statespace
from ripjax.errors import InputError
from ripjax.linearize import linearize_float64


def assert_same_poles(got, want, atol):
    got, want = list(np.asarray(got, complex)), np.asarray(want, complex)
    assert len(got) == len(want)
    for p in want:  # match each wanted pole to its nearest remaining one
        k = int(np.argmin([abs(g - p) for g in got]))
        assert abs(got.pop(k) - p) < atol, (p, got)


@pytest.fixture(scope="module")
def plant():
    A, B, C, D = (np.asarray(M, dtype=np.float64) for M in ripjax.linearize())
    return A, B, C, D


def test_to_statespace_is_the_linearisation_with_named_signals(plant):
    P = to_statespace()
    A, B, C, D = plant
    for got, want in ((P.A, A), (P.B, B), (P.C, C), (P.D, D)):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-14)
    assert P.input_labels == ["u"] and P.output_labels == ["x1", "x2"]
    assert P.state_labels == ["x1", "x2", "x3", "x4"]
    assert_same_poles(P.poles(), ripjax.open_loop_poles(), atol=1e-10)


def test_other_parameters(plant):
    heavy = ripjax.PAPER_PARAMS.replace(m=0.3)
    np.testing.assert_allclose(to_statespace(heavy).A, np.asarray(ripjax.linearize(heavy)[0]), atol=1e-14)
    assert not np.allclose(to_statespace(heavy).A, plant[0])


@pytest.mark.parametrize("poles", [ripjax.C1, ripjax.C2])
def test_closed_loop_matches_control_place_and_feedback(plant, poles):
    A, B, C, _ = plant
    K = control.place(A, B, poles).ravel()  # independent: scipy's place_poles behind python-control
    cl = closed_loop_statespace(poles)
    np.testing.assert_allclose(cl.A, A - B @ K[None, :], rtol=1e-9, atol=1e-9)
    assert_same_poles(cl.poles(), poles, atol=1e-8)
    # u = -K x + K1 r: the same as feedback of the full-state plant through K, fed by K1 r.
    full = control.ss(A, B, np.eye(4), np.zeros((4, 1)))
    ref = control.feedback(full, control.ss([], [], [], K[None, :])) * K[0]
    for w in (0.1, 1.0, 10.0):
        np.testing.assert_allclose(cl.C[:2] @ np.linalg.solve(1j * w * np.eye(4) - cl.A, cl.B),
                                   np.asarray(ref(1j * w))[:2], rtol=1e-8)
    np.testing.assert_allclose(cl.C[2], -K, rtol=1e-9)
    np.testing.assert_allclose(cl.D.ravel(), [0, 0, K[0]], rtol=1e-9)
    assert cl.input_labels == ["r"] and cl.output_labels == ["x1", "x2", "u"]


def test_gain_string_and_kind(plant):
    A, B, _, _ = plant
    K = np.asarray(ripjax.place(A, B, ripjax.C2), dtype=np.float64)
    by_gain = closed_loop_statespace(K, kind="K")
    by_string = closed_loop_statespace(ripjax.parse_poles("-5, -4.1, -5+3i, -5-3i"))  # text: the pole module
    np.testing.assert_allclose(by_gain.A, closed_loop_statespace(ripjax.C2).A, atol=1e-12)
    np.testing.assert_allclose(by_string.A, by_gain.A, atol=1e-12)
    real = closed_loop_statespace([-1.0, -2.0, -3.0, -4.0], kind="poles")
    assert_same_poles(real.poles(), [-1, -2, -3, -4], atol=1e-8)
    arm = closed_loop_statespace(K, kind="K", reference="x2")
    np.testing.assert_allclose(arm.B.ravel(), B.ravel() * K[1])


def test_reference_step_settles_where_the_dc_gain_says(plant):
    cl = closed_loop_statespace(ripjax.C2)
    t = np.linspace(0, 6, 601)
    resp = control.step_response(cl, t)
    x1 = np.asarray(resp.outputs)[0].ravel()
    assert abs(x1[-1] - control.dcgain(cl)[0, 0]) < 1e-3


@pytest.mark.parametrize("arg, kw, match", [
    ([1.0, 2.0, 3.0], {}, "4 values"),
    (ripjax.C2, {"kind": "K"}, "must be real"),
    ([1.0, np.nan, 0.0, 0.0], {"kind": "K"}, "finite"),
    (np.zeros((2, 4)), {}, r"got shape \(2, 4\)"),
    ("C2", {"kind": "K"}, r"got the text 'C2': read pole text with ripjax.parse_poles\('C2', params=params\)"),
    (ripjax.C2, {"kind": "gain"}, "kind must be"),
    (ripjax.C2, {"reference": "x5"}, "reference must be"),
    ("-1,-5,-1+3j,-1-3j", {}, "read pole text with ripjax.parse_poles"),
    ([-1.0, -5.0], {"kind": "poles"}, r"got shape \(2,\)"),
])
def test_errors(arg, kw, match):
    with pytest.raises(InputError, match=match):
        closed_loop_statespace(arg, **kw)


def test_linearisation_is_float64_closed_form_equal_to_jacfwd():
    for params in (ripjax.PAPER_PARAMS, ripjax.PAPER_PARAMS.replace(m=0.3, Kf=0.0, Be=0.02, Km=-0.2)):
        for got, want in zip(linearize_float64(params), ripjax.linearize(params), strict=True):
            assert got.dtype == np.float64
            np.testing.assert_allclose(got, np.asarray(want), rtol=1e-15, atol=1e-15)
    with pytest.raises(InputError, match="params must be a ripjax.Params"):
        linearize_float64({"m": 1.0})


@pytest.mark.parametrize("shape", [(1, 4), (4, 1)])
def test_gains_as_python_control_returns_them(plant, shape):
    A, B, _, _ = plant
    Kc = control.place(A, B, ripjax.C2)  # (1, 4)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a 2-D gain is not ambiguous: no warning
        cl = closed_loop_statespace(Kc.reshape(shape))
    assert_same_poles(cl.poles(), ripjax.C2, atol=1e-8)
    np.testing.assert_allclose(cl.C[2], -Kc.ravel(), rtol=1e-12)


def test_an_all_real_vector_warns_which_way_it_is_taken(plant):
    A, B, _, _ = plant
    K = ripjax.place(A, B, ripjax.C2)
    with pytest.warns(UserWarning, match=r"is taken as a gain K \(kind='auto'\); pass kind='K' .* kind='poles'"):
        cl = closed_loop_statespace(K)
    assert_same_poles(cl.poles(), ripjax.C2, atol=1e-8)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        closed_loop_statespace(K, kind="K")
        closed_loop_statespace([-1.0, -2.0, -3.0, -4.0], kind="poles")
        closed_loop_statespace(ripjax.C2)  # complex: poles, unambiguous


def test_lqr_is_control_lqr_on_the_linearisation(plant):
    A, B, _, _ = plant
    Q, R = np.diag([10.0, 10.0, 1.0, 1.0]), 1.0
    K, poles = ripjax.lqr(Q, R)
    Kc, _, Ec = control.lqr(to_statespace(), Q, R)  # on the StateSpace object: an independent path
    assert K.shape == (4,) and K.dtype == np.float64 and poles.dtype == np.complex128
    np.testing.assert_allclose(K, np.asarray(Kc).ravel(), rtol=1e-10)
    assert_same_poles(poles, Ec, atol=1e-9)
    assert_same_poles(np.linalg.eigvals(A - B @ K[None, :]), poles, atol=1e-9)
    # a single-input gain is fixed by its poles: placing the LQR poles gives the LQR gain back
    np.testing.assert_allclose(ripjax.place(A, B, poles), K, rtol=1e-8)
    np.testing.assert_allclose(ripjax.lqr([10.0, 10.0, 1.0, 1.0], np.array([[1.0]]))[0], K, rtol=1e-14)
    cl = closed_loop_statespace(ripjax.parse_poles("lqr:Q=diag(10,10,1,1),R=1"))
    np.testing.assert_allclose(cl.C[2], -K, rtol=1e-8)


@pytest.mark.parametrize("Q, R, match", [
    (np.eye(3), 1.0, r"Q must be a \(4, 4\) matrix"),
    (np.triu(np.ones((4, 4))), 1.0, "Q must be symmetric"),
    (-np.eye(4), 1.0, "positive semi-definite"),
    (np.eye(4), 0.0, "R must be a positive"),
    (np.eye(4), [1.0, 2.0], "R must be one positive number"),
    (np.full((4, 4), np.nan), 1.0, "Q must be finite"),
    (np.eye(4) * 1j, 1.0, "Q must be real"),
])
def test_lqr_errors(Q, R, match):
    with pytest.raises(InputError, match=match):
        ripjax.lqr(Q, R)
