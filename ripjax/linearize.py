"""Linearisation at the upright equilibrium, eqs. (12)-(19), by ``jax.jacfwd``.

``A = df/dx``, ``B = df/du`` at ``x = 0, u = 0`` (eqs. 13-14), ``C = dh/dx``, ``D = dh/du`` with
``h(x, u) = [x1, x2]`` (eqs. 15-16, 19).  The paper's printed matrices are eqs. (17)-(18); see the
docs/reproduction.md ("Notes on the disagreements") for the one printed entry that does not match its own model.

:func:`linearize` follows JAX's precision (float32 unless ``jax_enable_x64``) and is differentiable with
respect to the parameters; :func:`linearize_float64` is the same Jacobian at the upright origin in
closed form, in NumPy float64 whatever JAX's configuration (for python-control, LQR and placement of
concrete plants).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp
import numpy as np

from .errors import InputError
from .model import dynamics
from .params import PAPER_PARAMS, Params

if TYPE_CHECKING:
    from jax.typing import ArrayLike

__all__ = [
    "linearize",
    "linearize_float64",
    "output",
    "controllability_matrix",
    "controllability_rank",
    "open_loop_poles",
]


def output(x: ArrayLike, u: ArrayLike) -> jax.Array:
    """``h(x, u) = [x1, x2]``: the measured arm and pendulum angles (eq. 9)."""
    del u
    return x[:2]


def linearize(params: Params = PAPER_PARAMS, x_eq: ArrayLike | None = None,
              u_eq: float = 0.0) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
    """The state-space matrices of eqs. (13)-(16).

    Args:
        params: plant parameters (Table 1 by default).
        x_eq: operating point, shape (4,); the upright origin by default.
        u_eq: input at the operating point (V).

    Returns:
        ``(A, B, C, D)`` with shapes (4, 4), (4, 1), (2, 4), (2, 1).  Differentiable with respect
        to ``params``.

    Example:
        >>> from ripjax import linearize
        >>> A, B, C, D = linearize()
        >>> round(float(A[3, 1]), 4)
        94.7608
    """
    if not isinstance(params, Params):
        raise InputError(f"params must be a ripjax.Params, got {type(params).__name__}")
    x_eq = jnp.zeros(4) if x_eq is None else jnp.asarray(x_eq)
    if x_eq.shape != (4,):
        raise InputError(f"x_eq must have shape (4,), got shape {x_eq.shape}")
    u_eq = jnp.asarray(u_eq, dtype=x_eq.dtype)
    A = jax.jacfwd(dynamics, argnums=0)(x_eq, u_eq, params)
    B = jax.jacfwd(dynamics, argnums=1)(x_eq, u_eq, params)[:, None]
    C = jax.jacfwd(output, argnums=0)(x_eq, u_eq)
    D = jax.jacfwd(output, argnums=1)(x_eq, u_eq)[:, None]
    return A, B, C, D


def linearize_float64(params: Params = PAPER_PARAMS) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(A, B, C, D)`` of eqs. (13)-(16) at the upright origin as NumPy float64, for concrete ``params``.

    The Jacobian of :func:`ripjax.dynamics` at ``x = 0, u = 0`` in closed form: with ``sin x2 ~ x2``,
    ``cos x2 ~ 1`` and ``x4^2 sin x2`` of second order, eq. (5) becomes ``[x3', x4'] = D(0)^-1 (G u - H' x)``
    with ``H' = [[0, -m g L, 0, 0], [Kf, 0, Be, 0]]``; ``D(0)^-1`` is applied by the same Cramer's rule
    as :func:`ripjax.model.accelerations`.  It equals :func:`linearize` under ``jax_enable_x64`` to
    rounding (checked in the tests) and is float64 also when JAX runs in float32.

    Example:
        >>> from ripjax.linearize import linearize_float64
        >>> A, B, C, D = linearize_float64()
        >>> A.dtype, round(float(A[3, 1]), 4)
        (dtype('float64'), 94.7608)
    """
    if not isinstance(params, Params):
        raise InputError(f"params must be a ripjax.Params, got {type(params).__name__}")
    try:
        m, r, L, g, Je, Be, Km, Kf = (float(getattr(params, k)) for k in ("m", "r", "L", "g", "Je", "Be", "Km", "Kf"))
    except (TypeError, jax.errors.ConcretizationTypeError):
        raise InputError("linearize_float64 needs concrete parameters; use linearize() under tracing") from None
    a = -m * L * r  # D(0)[0, 0] = D(0)[1, 1]
    b = 4.0 / 3.0 * m * L**2
    e = Je + m * r**2
    inv_det = 1.0 / (a * a - b * e)
    # rhs = G u - H' x: rhs1 = m g L x2, rhs2 = Km u - Kf x1 - Be x3
    d_rhs1 = np.array([0.0, m * g * L, 0.0, 0.0, 0.0])  # d/d[x1, x2, x3, x4, u]
    d_rhs2 = np.array([-Kf, 0.0, -Be, 0.0, Km])
    acc3 = (a * d_rhs1 - b * d_rhs2) * inv_det
    acc4 = (a * d_rhs2 - e * d_rhs1) * inv_det
    AB = np.zeros((4, 5))
    AB[0, 2] = AB[1, 3] = 1.0
    AB[2], AB[3] = acc3, acc4
    C = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]])
    return AB[:, :4].copy(), AB[:, 4:].copy(), C, np.zeros((2, 1))


def controllability_matrix(A: ArrayLike, B: ArrayLike) -> jax.Array:
    """``M = [B, AB, A^2 B, A^3 B]`` (n x n for a single input), as in the paper's rank test."""
    A = jnp.asarray(A)
    B = jnp.asarray(B).reshape(A.shape[0], -1)
    cols = [B]
    for _ in range(A.shape[0] - 1):
        cols.append(A @ cols[-1])
    return jnp.concatenate(cols, axis=1)


def controllability_rank(A: ArrayLike, B: ArrayLike, rtol: float | None = None) -> int:
    """Numerical rank of the controllability matrix (``numpy.linalg.matrix_rank``, float64)."""
    M = np.asarray(controllability_matrix(A, B), dtype=np.float64)
    return int(np.linalg.matrix_rank(M, tol=None if rtol is None else rtol * np.abs(M).max()))


def open_loop_poles(params: Params = PAPER_PARAMS) -> np.ndarray:

    """Eigenvalues of ``A`` (the paper prints -9.4328, 8.9784, -0.3069 +/- 3.3250i)."""
    A, _, _, _ = linearize(params)
    return np.linalg.eigvals(np.asarray(A, dtype=np.float64))
