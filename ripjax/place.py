"""Pole placement for the single-input plant, differentiable with respect to the poles.

``place(A, B, poles)`` returns the gain ``K`` (shape (n,)) such that ``eig(A - B K)`` equals
``poles``; the control law is ``u = -K x`` (eq. 22).  The construction is Ackermann's formula

    K = e_n^T W_c^{-1} phi(A),   phi(s) = prod_i (s - p_i) = s^n + alpha_1 s^(n-1) + ... + alpha_n,

evaluated as ``K = q^T A^n + sum_i alpha_i q^T A^(n-i)`` with ``q`` the solution of
``W_c^T q = e_n`` (a linear solve, no explicit inverse).  ``K`` is affine in the characteristic
polynomial's coefficients, and those are polynomials in the poles, so ``K`` is smooth in the poles,
repeated poles included (which ``control.place``, based on ``scipy.signal.place_poles``, refuses for
a single input).  On the paper's plant the gain agrees with an exact rational evaluation of the formula
to ~4e-16 relative even for poles at -1e4, and with ``control.place`` to ~1e-12 for ordinary poles.

Precision policy.

* **Concrete inputs** (nothing traced: NumPy or JAX arrays, lists): the gain is computed
  in NumPy float64 and returned as a float64 ``numpy.ndarray``, whatever JAX's ``jax_enable_x64`` says.
  The result is then *checked*: see below.
* **Traced inputs** (``place`` inside ``jit``/``vmap``/``grad``, in any calling style: poles traced with
  ``A``, ``B`` closed over, or everything traced as in ``jax.jit(place)``): the gain is a JAX array in
  JAX's working precision.  When ``A`` and ``B`` are concrete their part of the formula (``q^T A^k``) is
  still computed in float64 and only the affine combination with the traced coefficients runs in the
  working precision.  With ``jax_enable_x64`` off and float64 concrete ``A``/``B`` (e.g. ``P.A, P.B`` of
  :func:`ripjax.to_statespace`), ``place`` warns once per process that the traced result is float32.

Accuracy check.

The placement is verified by :func:`placement_error`: the relative distance between the characteristic
polynomial of the achieved ``eig(A - B K)`` and the requested one, both written in ``s / rho`` with
``rho = max |p|`` (coefficient-wise, relative to the largest requested coefficient).  This is the
backward error of the placement: a simple pole moves by about ``error * rho`` times its condition number,
a pole repeated ``m`` times by ``rho * error^(1/m)``, so comparing the eigenvalues one by one would refuse
every repeated set although the gain is right.  The default tolerance :data:`PLACE_RTOL` is ``1e-6``
(float64) and :data:`PLACE_RTOL_FLOAT32` = ``1e-3`` for a float32 traced gain.  For concrete input a
gain beyond it raises :class:`~ripjax.errors.PlacementError` (one line: requested and achieved poles,
the error, a hint) instead of being returned; ``rtol=`` changes the tolerance.  On the paper's plant
this happens for very fast poles: at ``-1e4, -1.1e4, -1.2e4, -1.3e4`` the gain reaches ``1e13``,
the closed loop's eigenvalues are so sensitive that ``eig(A - B K)`` in float64 reports a pole at
``+2.7e4`` (``control.place``: ``+4.6e3``), and any float64 simulation of that loop is unreliable;
``-1e3`` four times gives an error of ~2e-5 (poles off by 7 %); ``-100 ... -130`` passes (~5e-10).

Under tracing nothing can be raised: ``place(A, B, poles, return_error=True)`` returns
``(K, error)`` with the error computed in the graph (``jnp.linalg.eigvals`` on the stopped-gradient
closed loop, in the working precision: in float32 the eigenvalue solver's own rounding makes it an upper
estimate, e.g. 5e-2 in the graph for the poles -100..-130 whose float32 gain is off by 3e-6) for the caller
to test against :func:`default_rtol`; with
concrete input ``return_error=True`` returns ``(K, error)`` without raising.  Also a pole set that is not
closed under conjugation can only be detected this way when the poles are traced (the gain then
places the roots of the real part of the polynomial and the error is large).

A concrete pole set with a pole at ``Re >= 0`` is placed, with a warning (the loop will not be stable).

``C1`` and ``C2`` are the paper's two closed-loop pole sets.
"""

from __future__ import annotations

import warnings
from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp
import numpy as np

from ._checks import is_traced
from .errors import InputError, PlacementError
from .linearize import controllability_matrix
from .pole_check import C1, C2, _fmt_all, check_conjugate_pairs, check_pole_set

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, DTypeLike

    from .params import Params

__all__ = ["place", "place_from_coefficients", "placement_error", "characteristic_coefficients", "default_rtol",
           "check_conjugate_pairs", "check_pole_set", "plant_matrices", "PLACE_RTOL", "PLACE_RTOL_FLOAT32", "C1", "C2"]


PLACE_RTOL = 1e-6
"""Largest accepted :func:`placement_error` of a float64 gain (every concrete call)."""

PLACE_RTOL_FLOAT32 = 1e-3
"""Largest accepted :func:`placement_error` of a gain computed in float32 (traced, ``jax_enable_x64`` off).
Measured on the paper's plant: ~1e-6 for C1/C2 and random stable sets with |p| <= 20."""

_warned_float32 = False


def _is_64bit(dtype) -> bool:
    dtype = np.dtype(dtype)
    return bool(np.issubdtype(dtype, np.inexact) and np.finfo(dtype).bits >= 64)


def default_rtol(dtype: DTypeLike) -> float:
    """The documented tolerance for a gain of this dtype: :data:`PLACE_RTOL` or :data:`PLACE_RTOL_FLOAT32`."""
    return PLACE_RTOL if _is_64bit(dtype) else PLACE_RTOL_FLOAT32


def characteristic_coefficients(poles: ArrayLike) -> jax.Array:
    """``[alpha_1, ..., alpha_n]`` of ``prod_i (s - p_i) = s^n + alpha_1 s^(n-1) + ... + alpha_n``.

    Real for a conjugate-closed set (the imaginary round-off is dropped).  Differentiable.
    """
    return jnp.real(_monic(poles)[1:])


def _monic(poles):
    """The complex coefficients ``[1, alpha_1, ..., alpha_n]`` of ``prod_i (s - p_i)`` (JAX)."""
    poles = jnp.asarray(poles)
    coeffs = jnp.ones((1,), dtype=jnp.result_type(poles.dtype, jnp.complex64))
    for i in range(poles.shape[0]):
        coeffs = jnp.concatenate([coeffs, jnp.zeros((1,), coeffs.dtype)]) - poles[i] * jnp.concatenate(
            [jnp.zeros((1,), coeffs.dtype), coeffs]
        )
    return coeffs


def place_from_coefficients(A: ArrayLike, B: ArrayLike, alpha: ArrayLike) -> jax.Array:
    """Ackermann gain for a desired characteristic polynomial given by its coefficients (JAX, any precision).

    Args:
        A: (n, n) state matrix.
        B: (n, 1) or (n,) input matrix.
        alpha: (n,) real coefficients ``alpha_1..alpha_n`` (see :func:`characteristic_coefficients`).

    Returns:
        ``K``, shape (n,), with ``u = -K x``.  No checks: see :func:`place`.
    """
    A = jnp.asarray(A)
    return _combine(_ackermann_rows_jax(A, B), jnp.asarray(alpha, dtype=A.dtype))


def _ackermann_rows_jax(A, B):
    """``[q^T A^0, ..., q^T A^n]`` with ``W_c^T q = e_n`` (JAX)."""
    n = A.shape[0]
    W = controllability_matrix(A, B)
    e_n = jnp.zeros((n,), A.dtype).at[n - 1].set(1.0)
    rows = [jnp.linalg.solve(W.T, e_n)]  # last row of W^-1
    for _ in range(n):
        rows.append(rows[-1] @ A)
    return jnp.stack(rows)


def _ackermann_rows_numpy(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    n = A.shape[0]
    W = _ctrb(A, B)
    rows = [np.linalg.solve(W.T, np.eye(n)[n - 1])]
    for _ in range(n):
        rows.append(rows[-1] @ A)
    return np.stack(rows)


def _ctrb(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    cols = [B.reshape(A.shape[0], 1)]
    for _ in range(A.shape[0] - 1):
        cols.append(A @ cols[-1])
    return np.concatenate(cols, axis=1)


def _combine(rows, alpha):
    """``K = q^T A^n + sum_i alpha_i q^T A^(n-i)`` from the stacked rows (NumPy or JAX)."""
    n = rows.shape[0] - 1
    K = rows[n]
    for i in range(1, n + 1):
        K = K + alpha[i - 1] * rows[n - i]
    return K


def _poly_error_numpy(achieved: np.ndarray, requested: np.ndarray) -> float:
    rho = float(np.abs(requested).max()) or 1.0
    scale = rho ** -np.arange(requested.size + 1, dtype=np.float64)
    want = np.poly(requested) * scale  # complex where the request is not conjugate-closed
    got = np.poly(achieved) * scale
    return float(np.abs(got - want).max() / np.abs(want).max())


def _poly_error_jax(achieved, requested):
    rho = jnp.max(jnp.abs(requested))
    rho = jnp.where(rho > 0, rho, 1.0)
    scale = rho ** -jnp.arange(requested.shape[0] + 1, dtype=rho.dtype)
    want = _monic(requested) * scale  # complex where the request is not conjugate-closed
    got = _monic(achieved) * scale
    return jnp.max(jnp.abs(got - want)) / jnp.max(jnp.abs(want))


def placement_error(A: ArrayLike, B: ArrayLike, K: ArrayLike, poles: ArrayLike) -> float | jax.Array:
    """How far ``eig(A - B K)`` is from ``poles``: the relative characteristic-polynomial error.

    Both polynomials are written in ``s / rho`` (``rho = max |poles|``) and compared coefficient-wise,
    relative to the largest requested coefficient (see the module docstring for why the polynomial and
    not the poles one by one).  NumPy float64 for concrete input (a float); for traced input a JAX scalar
    computed in the working precision, without gradient.
    """
    if not is_traced((A, B, K, poles)):
        A = np.asarray(A, np.float64)
        B = np.asarray(B, np.float64).reshape(A.shape[0], 1)
        K = np.asarray(K, np.float64).reshape(1, A.shape[0])
        return _poly_error_numpy(np.linalg.eigvals(A - B @ K), np.asarray(poles, np.complex128).ravel())
    A, B, K, poles = (jax.lax.stop_gradient(jnp.asarray(v)) for v in (A, B, K, poles))
    Acl = A - B.reshape(A.shape[0], 1) @ K.reshape(1, A.shape[0])
    return _poly_error_jax(jnp.linalg.eigvals(Acl), poles.astype(jnp.result_type(poles.dtype, jnp.complex64)))


def _controllability(A: np.ndarray, B: np.ndarray) -> tuple[int, float]:
    """``(rank, condition number)`` of the controllability matrix with its columns scaled to unit length.

    The scaling makes the test independent of units: a plant whose ``B``, ``AB``, ... differ by many orders
    of magnitude (small masses, fast poles) is not called uncontrollable for that alone; its condition
    number says how nearly uncontrollable it is."""
    W = _ctrb(A, B)
    norms = np.linalg.norm(W, axis=0)
    if not np.all(np.isfinite(norms)):
        return 0, np.inf
    if np.any(norms == 0):
        return int(np.linalg.matrix_rank(W)), np.inf
    sv = np.linalg.svd(W / norms, compute_uv=False)
    tol = sv[0] * W.shape[0] * np.finfo(np.float64).eps
    return int(np.sum(sv > tol)), float(sv[0] / sv[-1]) if sv[-1] > 0 else np.inf


def _concrete_matrices(A, B):
    """``A`` (n, n) and ``B`` (n, 1) as checked float64 NumPy arrays (plus the 64-bit flag)."""
    from ._checks import real_array

    A64 = np.asarray(real_array("A", A), dtype=np.float64)
    B64 = np.asarray(real_array("B", B), dtype=np.float64)
    if A64.ndim != 2 or A64.shape[0] != A64.shape[1]:
        raise InputError(f"A must be a square matrix, got shape {A64.shape}")
    n = A64.shape[0]
    if B64.size != n or B64.ndim > 2:
        raise InputError(f"B must have shape ({n}, 1) or ({n},) for a single input, got shape {B64.shape}")
    if not (np.all(np.isfinite(A64)) and np.all(np.isfinite(B64))):
        raise InputError("A and B must be finite")
    B64 = B64.reshape(n, 1)
    rank, _ = _controllability(A64, B64)
    if rank < n:
        raise InputError(f"(A, B) is not controllable: rank of [B AB ... A^{n - 1}B] is {rank}, expected {n}; "
                         "pole placement is impossible")
    return A64, B64, any(_is_64bit(np.asarray(v).dtype) for v in (A, B))


def _concrete_poles(poles, n: int) -> np.ndarray:
    try:
        np.asarray(poles, dtype=np.complex128)
    except (TypeError, ValueError, OverflowError):
        raise InputError(f"poles must be {n} numbers (pole text such as 'C2' is read by ripjax.parse_poles), got "
                         f"{type(poles).__name__}") from None
    return check_pole_set(poles, n)


def _warn_unstable(p: np.ndarray) -> None:
    bad = p[p.real >= 0]
    if bad.size:
        warnings.warn(f"ripjax.place: requested pole(s) {_fmt_all(bad)} have Re >= 0: the closed loop will not be "
                      "stable", UserWarning, stacklevel=3)


def _failure(A, B, K, p, achieved, err, rtol) -> PlacementError:
    rho = float(np.abs(p).max())
    _, cond = _controllability(A, B)
    open_loop = float(np.abs(np.linalg.eigvals(A)).max())
    worst = max(min(abs(a - q) for a in achieved) for q in p) / max(rho, 1e-300)
    if cond > 1e8:
        hint = (f"the plant is nearly uncontrollable (condition number {cond:.2g} of the column-scaled "
                "controllability matrix [B AB A^2B A^3B]): check the parameters")
    elif rho > 10 * max(open_loop, 1.0):
        hint = (f"poles this fast (|p| up to {rho:.3g}, the open loop's up to {open_loop:.3g}) are ill-conditioned "
                f"(|K| up to {np.abs(K).max():.2g}): choose slower poles")
    else:
        hint = "the placement is ill-conditioned for this plant (nearly uncontrollable?)"
    return PlacementError(
        f"cannot place the poles {_fmt_all(p)} accurately: eig(A - B K) = {_fmt_all(achieved)}, "
        f"relative error {err:.2g} (characteristic polynomial; tolerance {rtol:g}; worst pole off by "
        f"{worst:.2g} of |p|); {hint}, or pass rtol= / return_error=True to accept it"
    )


def _warn_float32_once() -> None:
    global _warned_float32
    if not _warned_float32 and not jax.config.jax_enable_x64:
        _warned_float32 = True
        warnings.warn("ripjax.place: traced call with 64-bit input while jax_enable_x64 is off: the gain is "
                      "float32 (placement errors ~1e-6..1e-3); call place outside jit for a float64 NumPy gain, "
                      "or enable x64", UserWarning, stacklevel=3)


def plant_matrices(params: Params | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``(A, B)`` of the plant's linearisation in NumPy float64 whatever JAX's precision, for placement.

    The paper's model: the closed form :func:`ripjax.linearize.linearize_float64` (a float32 ``jacfwd`` of a
    small plant, m = r = L = g = Je = 1e-6, gives NaN rows); another model: :func:`ripjax.linearize` (jitted)
    in the working precision, as float64.  Used by the CLI and the designer before :func:`place`."""
    from .linearize import linearize, linearize_float64
    from .params import PAPER_PARAMS

    params = PAPER_PARAMS if params is None else params
    if getattr(params, "model", "paper") == "paper":
        A, B, _, _ = linearize_float64(params)
    else:
        A, B, _, _ = jax.jit(linearize)(params)
    A, B = np.asarray(A, np.float64), np.asarray(B, np.float64)
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B))):
        raise InputError("the plant's linearisation is not finite in this precision; check the parameters or run "
                         "in float64")
    return A, B


def place(A: ArrayLike, B: ArrayLike, poles: ArrayLike | str, *, rtol: float | None = None,
          return_error: bool = False) -> np.ndarray | jax.Array | tuple:
    """State-feedback gain ``K`` placing ``eig(A - B K)`` at ``poles`` (single input).

    Args:
        A: (n, n) state matrix, e.g. from :func:`ripjax.linearize` or ``control.StateSpace.A``.
        B: (n, 1) or (n,) input matrix.
        poles: n desired closed-loop poles, closed under complex conjugation (repeats allowed), as
            numbers (an array, a list).  Pole text (``"C2"``, ``"[-1 -5 -1+3i -1-3i]"``) is read by the
            pole module only: ``place(A, B, ripjax.parse_poles("C2"))`` (issue 19: one place parses it).
        rtol: the largest accepted :func:`placement_error`; default :func:`default_rtol` of the gain's
            dtype (1e-6 for float64).
        return_error: return ``(K, error)`` and do not raise :class:`~ripjax.errors.PlacementError`
            (the way to get the check under ``jit``/``vmap``).

    Returns:
        ``K`` with shape (n,), for ``u = -K x``: a float64 ``numpy.ndarray`` for concrete input, a JAX
        array in the working precision for traced input (see the module docstring).  Differentiable with
        respect to ``poles`` (and ``A``, ``B``) when traced.

    Raises:
        InputError: pole text instead of numbers, wrong number of poles, poles not closed under
            conjugation, non-finite input, a bad shape, or an uncontrollable pair ``(A, B)`` (each checked
            when the input is concrete).
        PlacementError: concrete input whose placement error exceeds ``rtol`` (very fast poles).

    Warns:
        UserWarning: a concrete pole with ``Re >= 0``; a traced float32 gain from 64-bit input (once).

    Example:
        >>> from ripjax import linearize, place, C2
        >>> A, B, _, _ = linearize()
        >>> K = place(A, B, C2)
        >>> K.shape, K.dtype
        ((4,), dtype('float64'))
    """
    if isinstance(poles, str):
        raise InputError(f"place takes the poles as numbers, got the pole text {poles!r}: read it with "
                         f"ripjax.parse_poles({poles!r}) first (ripjax.poles)")
    if rtol is not None and not (isinstance(rtol, int | float) and rtol > 0):
        raise InputError(f"rtol must be a positive number or None, got {rtol!r}")
    traced_ab, traced_p = is_traced((A, B)), is_traced(poles)
    A64, B64, n, wide = _checked_matrices(A, B, traced_ab)
    if traced_p:
        if jnp.shape(poles) != (n,):
            raise InputError(f"expected {n} poles (one per state), got shape {jnp.shape(poles)}")
    else:
        p = _concrete_poles(poles, n)
        _warn_unstable(p)
    if not (traced_ab or traced_p):  # concrete: NumPy float64, checked
        return _place_concrete(A64, B64, p, rtol, return_error)
    if wide:
        _warn_float32_once()
    return _place_traced(A, B, A64, B64, traced_ab, jnp.asarray(poles) if traced_p else jnp.asarray(p), return_error)


def _checked_matrices(A, B, traced: bool) -> tuple:
    """``(A64, B64, n, wide)``: the state count, and for concrete ``(A, B)`` their checked float64 copies
    and whether the input was wider than float32 (:func:`_concrete_matrices`); traced: shapes only."""
    if not traced:
        A64, B64, wide = _concrete_matrices(A, B)
        return A64, B64, A64.shape[0], wide
    A_j = jnp.asarray(A)
    if A_j.ndim != 2 or A_j.shape[0] != A_j.shape[1]:
        raise InputError(f"A must be a square matrix, got shape {A_j.shape}")
    n = A_j.shape[0]
    if jnp.size(B) != n:
        raise InputError(f"B must have shape ({n}, 1) or ({n},) for a single input, got shape {jnp.shape(B)}")
    return None, None, n, False


def _place_concrete(A64: np.ndarray, B64: np.ndarray, p: np.ndarray, rtol, return_error: bool):
    """Ackermann in NumPy float64, the achieved poles checked against ``rtol`` (see :func:`place`)."""
    K = _combine(_ackermann_rows_numpy(A64, B64), np.real(np.poly(p))[1:])
    achieved = np.linalg.eigvals(A64 - B64 @ K[None, :])
    err = _poly_error_numpy(achieved, p)
    if return_error:
        return K, err
    tol = PLACE_RTOL if rtol is None else float(rtol)
    if not err <= tol:
        raise _failure(A64, B64, K, p, achieved, err, tol)
    return K


def _place_traced(A, B, A64, B64, traced_ab: bool, poles: jax.Array, return_error: bool):
    """Ackermann in JAX, in the working precision (at least float32), differentiable in ``poles``
    (and in ``A``, ``B`` when they are traced); with ``return_error`` also :func:`placement_error`."""
    if traced_ab:
        A_j = jnp.asarray(A)
        dtype = jnp.promote_types(jnp.result_type(A_j, B), jnp.float32)
        A_w = A_j.astype(dtype)
        rows = _ackermann_rows_jax(A_w, jnp.asarray(B, dtype))
    else:
        dtype = jnp.promote_types(jnp.result_type(A, B), jnp.float32)
        rows = jnp.asarray(_ackermann_rows_numpy(A64, B64), dtype)
    alpha = characteristic_coefficients(poles).astype(dtype)
    K = _combine(rows, alpha)
    if not return_error:
        return K
    A_e, B_e = (A_w, B) if traced_ab else (jnp.asarray(A64, dtype), jnp.asarray(B64, dtype))
    return K, placement_error(A_e, B_e, K, poles)
