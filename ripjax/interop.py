"""python-control interop: the linearisation and the closed loop as ``control.StateSpace`` objects.

Continue in python-control from ripjax's model (eqs. 13-19) and pole placement::

    import control, ripjax
    P = ripjax.to_statespace()                      # x' = Ax + Bu, y = [x1, x2] (float64)
    K = control.place(P.A, P.B, ripjax.C2)          # shape (1, 4): accepted wherever ripjax takes a gain
    K, poles = ripjax.lqr(np.diag([10, 10, 1, 1]), 1.0)   # control.lqr on the linearisation
    cl = ripjax.closed_loop_statespace(ripjax.C2)   # u = -K (x - [r, 0, 0, 0])
    control.step_response(cl["x1", "r"])

The matrices are the float64 closed form :func:`ripjax.linearize.linearize_float64`, whatever JAX's
precision.  Signals are named (states ``x1..x4``, input ``u`` or ``r``, outputs ``x1``, ``x2`` and, for the
closed loop, ``u``) when the installed python-control supports names (0.9.4 and later).
"""

from __future__ import annotations

import warnings
from typing import TYPE_CHECKING

import numpy as np

from . import _checks
from .errors import InputError
from .linearize import linearize_float64
from .params import PAPER_PARAMS, Params
from .place import place

if TYPE_CHECKING:
    import control
    from numpy.typing import ArrayLike

__all__ = ["to_statespace", "closed_loop_statespace", "lqr", "STATE_NAMES"]

STATE_NAMES = ("x1", "x2", "x3", "x4")
"""Arm angle, pendulum angle (rad), arm rate, pendulum rate (rad/s)."""

_REFERENCES = {"x1": 0, "x2": 1, "x3": 2, "x4": 3}


def _ss(A, B, C, D, *, states, inputs, outputs, name):
    import control

    try:
        return control.ss(A, B, C, D, states=list(states), inputs=list(inputs), outputs=list(outputs), name=name)
    except TypeError:  # pragma: no cover - python-control without signal names
        return control.ss(A, B, C, D)


def _matrices(params: Params):
    return linearize_float64(params)


def to_statespace(params: Params = PAPER_PARAMS) -> control.StateSpace:
    """The linearisation at the upright equilibrium (eqs. 13-19) as a ``control.StateSpace``.

    Input ``u`` (motor voltage, V); outputs ``x1`` and ``x2`` (arm and pendulum angle, rad); states
    ``x1..x4``.  Float64 whatever JAX's precision (:func:`ripjax.linearize.linearize_float64`).

    Example:
        >>> import ripjax
        >>> P = ripjax.to_statespace()
        >>> P.nstates, P.ninputs, P.noutputs
        (4, 1, 2)
    """
    A, B, C, D = _matrices(params)
    return _ss(A, B, C, D, states=STATE_NAMES, inputs=["u"], outputs=["x1", "x2"], name="rip")


def _gain(poles_or_K, kind: str, A, B, params) -> np.ndarray:
    if kind not in ("auto", "poles", "K"):
        raise InputError(f"kind must be 'auto', 'poles' or 'K', got {kind!r}")
    if isinstance(poles_or_K, str):
        raise InputError(f"closed_loop_statespace takes poles or a gain as numbers, got the text {poles_or_K!r}: "
                         f"read pole text with ripjax.parse_poles({poles_or_K!r}, params=params) first")
    try:
        v = np.asarray(poles_or_K)
    except (TypeError, ValueError):
        raise InputError(f"poles_or_K must be 4 poles or a gain K, got {type(poles_or_K).__name__}"
                         ) from None
    if v.shape not in ((4,), (1, 4), (4, 1)):
        raise InputError(f"poles_or_K must hold 4 values (4 poles or the gain K, shape (4,), (1, 4) or (4, 1)), "
                         f"got shape {v.shape}")
    if kind == "poles" or (kind == "auto" and np.iscomplexobj(v)):
        return place(A, B, v.ravel())
    if np.iscomplexobj(v):
        raise InputError("a gain K must be real; pass kind='poles' for a pole set")
    if kind == "auto" and v.shape == (4,):
        warnings.warn(f"closed_loop_statespace: the real array {np.array2string(v, precision=4, separator=', ')} "
                      "is taken as a gain K (kind='auto'); pass kind='K' to say so, or kind='poles' for an all-real "
                      "pole set", UserWarning, stacklevel=3)
    return np.asarray(_checks.gain("K", v), dtype=np.float64)


def lqr(Q: ArrayLike, R: ArrayLike | float, params: Params = PAPER_PARAMS) -> tuple[np.ndarray, np.ndarray]:
    """The LQR gain of the linearisation (``control.lqr``) and its closed-loop poles.

    Minimises ``integral x^T Q x + R u^2 dt`` on ``x' = A x + B u`` (eqs. 13-14, float64).

    Args:
        Q: state weight, a symmetric positive semi-definite (4, 4) matrix, or its diagonal (4,).
        R: input weight, a positive number (or a (1, 1) array).
        params: plant parameters (Table 1 by default).

    Returns:
        ``(K, poles)``: the gain, shape (4,) float64, for ``u = -K x``, and ``eig(A - B K)``, shape (4,)
        complex128.  The same gain is :func:`ripjax.place` of these poles (a single-input gain is fixed by
        its poles); the pole spec ``"lqr:Q=diag(10,10,1,1),R=1"`` of :func:`ripjax.parse_poles` gives them.

    Raises:
        InputError: a weight of the wrong shape, not symmetric, not semi-definite (``Q``) or not positive
            (``R``), not finite; or weights for which ``control.lqr`` has no stabilising solution.

    Example:
        >>> import numpy as np, ripjax
        >>> K, poles = ripjax.lqr(np.diag([10.0, 10.0, 1.0, 1.0]), 1.0)
        >>> K.shape, bool(np.all(poles.real < 0))
        ((4,), True)
    """
    import control

    Q = np.asarray(_checks.real_array("Q", Q), dtype=np.float64)
    if Q.shape == (4,):
        Q = np.diag(Q)
    if Q.shape != (4, 4):
        raise InputError(f"Q must be a (4, 4) matrix or its diagonal (4,), got shape {Q.shape}")
    _checks.check_finite("Q", Q)
    scale = max(float(np.abs(Q).max()), 1e-300)
    if not np.allclose(Q, Q.T, rtol=0, atol=1e-12 * scale):
        raise InputError(f"Q must be symmetric, got Q - Q^T up to {np.abs(Q - Q.T).max():.3g}")
    lowest = float(np.linalg.eigvalsh(Q).min())
    if lowest < -1e-12 * scale:
        raise InputError(f"Q must be positive semi-definite, got an eigenvalue {lowest:.3g}")
    R = np.asarray(_checks.real_array("R", R), dtype=np.float64)
    if R.size != 1:
        raise InputError(f"R must be one positive number for the single input, got shape {R.shape}")
    r = float(R.ravel()[0])
    if not (np.isfinite(r) and r > 0):
        raise InputError(f"R must be a positive finite number, got {r!r}")
    A, B, _, _ = _matrices(params)
    try:
        K, _, E = control.lqr(A, B, Q, np.array([[r]]))
    except (ValueError, np.linalg.LinAlgError, control.ControlArgument) as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise InputError(f"control.lqr has no stabilising solution for these weights ({first}); "
                         "make Q positive on the states that matter (e.g. diag(10,10,1,1))") from None
    K = np.asarray(K, dtype=np.float64).reshape(4)
    E = np.asarray(E, dtype=np.complex128).reshape(4)
    # what the gain really does (control.lqr's own E is not checked against it): refuse a non-stabilising one
    achieved = np.linalg.eigvals(A - B.reshape(4, 1) @ K.reshape(1, 4)) if np.all(np.isfinite(K)) else E
    if not (np.all(np.isfinite(K)) and np.all(np.isfinite(achieved)) and np.all(achieved.real < 0)):
        worst = max(achieved, key=lambda z: z.real) if np.all(np.isfinite(achieved)) else complex("nan")
        raise InputError(f"control.lqr has no stabilising solution for these weights (its gain leaves a closed-loop "
                         f"pole at {worst.real:.3g}{worst.imag:+.3g}j); make Q positive on the states that matter "
                         "and R moderate (e.g. Q=diag(10,10,1,1), R=1)")
    return K, E


def closed_loop_statespace(poles_or_K: ArrayLike, params: Params = PAPER_PARAMS, *, kind: str = "auto",
                           reference: str = "x1") -> control.StateSpace:
    """The closed loop ``u = -K (x - r e_ref)`` on the linearisation, as a ``control.StateSpace``.

    Args:
        poles_or_K: the controller: four poles (a complex array such as :data:`ripjax.C2`), placed on
            the linearisation of ``params``; or a real gain ``K`` of shape (4,), (1, 4) or (4, 1) (as
            ``control.place``/``control.lqr`` return it).  Pole text (``"C2"``,
            ``"lqr:Q=diag(10,10,1,1),R=1"``) is read by the pole module only:
            ``closed_loop_statespace(ripjax.parse_poles(text, params=params), params)``.
        params: plant parameters (Table 1 by default).
        kind: ``"auto"`` (complex arrays are poles, real arrays are gains: a real (4,) array
            is ambiguous and warns that it is taken as a gain), ``"poles"`` (also for an all-real pole
            set such as ``[-1, -2, -3, -4]``) or ``"K"``.
        reference: the state the reference input ``r`` sets (``"x1"``: the arm angle, as in the
            paper's change of coordinates after eq. 19).

    Returns:
        ``control.StateSpace`` with ``A - B K``, input ``r`` (``B K[ref]``), outputs ``x1``, ``x2``
        (rad) and ``u`` (V, ``-K x + K[ref] r``).  For poles the gain is ``ripjax.place(A, B, poles)``.

    Example:
        >>> import numpy as np, ripjax
        >>> cl = ripjax.closed_loop_statespace(ripjax.C2)
        >>> bool(np.allclose(np.poly(cl.poles()), np.poly(ripjax.C2)))  # same characteristic polynomial
        True
    """
    if reference not in _REFERENCES:
        raise InputError(f"reference must be one of {list(_REFERENCES)}, got {reference!r}")
    A, B, C, _ = _matrices(params)
    K = _gain(poles_or_K, kind, A, B, params)
    k_ref = K[_REFERENCES[reference]]
    Acl = A - B @ K[None, :]
    Bcl = B * k_ref
    Ccl = np.vstack([C, -K[None, :]])
    Dcl = np.array([[0.0], [0.0], [k_ref]])
    return _ss(Acl, Bcl, Ccl, Dcl, states=STATE_NAMES, inputs=["r"], outputs=["x1", "x2", "u"], name="rip_closed_loop")
