"""The nonlinear rotary-inverted-pendulum model, eqs. (4)-(8), exactly as the Fig. 3 s-function.

State ``x = [x1, x2, x3, x4]``: arm angle, pendulum angle (0 = upright), arm rate, pendulum rate
(rad, rad, rad/s, rad/s).  Input ``u``: motor voltage (V).

    d/dt [x1, x2] = [x3, x4]                                   (4)
    d/dt [x3, x4] = D(x2)^-1 (G u - H(x))                      (5)
    D(x2) = [[-m L r cos x2,      4/3 m L^2    ],
             [ Je + m r^2,       -m L r cos x2 ]]              (6)
    H(x)  = [ -m g L sin x2,
               m L r x4^2 sin x2 + Be x3 + Kf x1 ]             (7)
    G     = [0, Km]^T                                          (8)

Equilibria (eqs. 10-11): ``x3 = x4 = 0`` and ``u = 0``; the first row of (11) forces
``sin x2 = 0``, i.e. ``x2 = n pi`` (``n`` even: pendulum up, ``n`` odd: hanging down), and because
``Kf > 0`` the second row forces ``x1 = 0``.  The paper notes the linearisation is the same for any
arm angle; that holds for the reference-shifted loop ``u = -K (x - x_ref)`` with ``Kf = 0``; with
Table 1's ``Kf`` the spring term makes ``x1 = 0`` the only resting arm angle at ``u = 0``
(``x = [d, 0, 0, 0]`` rests only under ``u = Kf d / Km``).  The Jacobian itself is the same at every
arm angle, because ``x1`` enters ``H`` linearly.

The 2x2 system of (5) is solved in closed form (Cramer's rule).  ``det D = (m L r cos x2)^2 -
4/3 m L^2 (Je + m r^2)`` is strictly negative for every ``x2`` because ``4/3 (Je + m r^2) > m r^2``,
so the solve is well conditioned everywhere (for Table 1, ``|det D|`` >= 4.4e-5 against entries of
order 1e-2; the condition number of ``D`` stays below 10).

``sin x2`` and ``cos x2`` of :func:`dynamics` come from :func:`sincos`, a branch-free Cody-Waite
reduction plus the Cephes minimax polynomials (absolute error below one machine epsilon for
``|x| < 1e4`` in float32 and ``|x| < 1e6`` in float64, bounded by 1 in magnitude beyond), written in plain
``jax.numpy`` so that XLA vectorises it: XLA:CPU lowers ``jnp.sin``/``jnp.cos`` to one scalar libm
call per element, which dominated the cost of the batched RK4 kernel.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import jax
import jax.numpy as jnp
import numpy as np

from . import _checks
from .furuta import FurutaConstants, furuta_accelerations, furuta_constants
from .params import Params

if TYPE_CHECKING:
    from jax.typing import ArrayLike

__all__ = [
    "dynamics",
    "accelerations",
    "model_constants",
    "sincos",
]


def dynamics(x: ArrayLike, u: ArrayLike, params: Params) -> jax.Array:
    """``f(x, u)`` of eqs. (4)-(5): the time derivative of the state.

    Args:
        x: state, shape (4,), real.
        u: motor voltage, a real scalar.
        params: plant parameters.

    Returns:
        ``dx/dt``, shape (4,).  Pure and unbatched: use ``jax.vmap`` for batches.

    Raises:
        InputError: ``x`` is not a finite real vector of shape (4,), ``u`` not a real scalar, or ``params``
            not a :class:`~ripjax.Params` (shapes and dtypes are checked also for traced values, finiteness
            only for concrete ones).

    Example:
        >>> import jax.numpy as jnp
        >>> from ripjax import dynamics, PAPER_PARAMS
        >>> dynamics(jnp.zeros(4), 0.0, PAPER_PARAMS).tolist()
        [0.0, 0.0, 0.0, 0.0]
    """
    x = _checks.state_vector("x", x)
    u = _checks.real_scalar("u", u)
    if not isinstance(params, Params):
        raise _checks.InputError(f"params must be a ripjax.Params, got {type(params).__name__}")
    x1, x2, x3, x4 = x[0], x[1], x[2], x[3]
    x3dot, x4dot = accelerations(x1, x2, x3, x4, u, model_constants(params))
    return jnp.stack([x3, x4, x3dot, x4dot])


def model_constants(params: Params) -> tuple | FurutaConstants:
    """The parameter products of the plant's model, computed once per call (outside any time loop).

    The plant seam: the static ``params.model`` chooses the model here, and :func:`accelerations`
    dispatches on the type of what this returns: a plain tuple for the paper's eqs. (6)-(8), a
    :class:`~ripjax.furuta.FurutaConstants` for the full model (:mod:`ripjax.furuta`).  The choice is made
    in Python while tracing, so the paper's loop compiles to exactly what it did before.
    """
    if params.model != "paper":
        return furuta_constants(params)
    m, L, r = params.m, params.L, params.r
    return (
        m * L * r,  # mLr: -mLr cos x2 is the diagonal of D, mLr x4^2 sin x2 is in H
        4.0 / 3.0 * m * L**2,  # b = D[0, 1]
        params.Je + m * r**2,  # e = D[1, 0]
        m * params.g * L,  # mgL
        params.Km,
        params.Be,
        params.Kf,
    )


def accelerations(x1: ArrayLike, x2: ArrayLike, x3: ArrayLike, x4: ArrayLike, u: ArrayLike,
                  consts: Any) -> tuple[jax.Array, jax.Array]:
    """``(dx3/dt, dx4/dt)`` of eq. (5) from the state components (scalars or same-shape arrays).

    ``consts`` is :func:`model_constants`.  This is the body of :func:`dynamics`, written on
    components so that the batched kernels carry the state as four arrays (structure of arrays).
    The full model's constants (:class:`~ripjax.furuta.FurutaConstants`) go to
    :func:`ripjax.furuta.furuta_accelerations`.
    """
    if isinstance(consts, FurutaConstants):
        s, c = sincos(x2)
        return furuta_accelerations(x1, s, c, x3, x4, u, consts)
    mLr, b, e, mgL, Km, Be, Kf = consts
    s, c = sincos(x2)
    # D = [[a, b], [e, a]] with a = -m L r cos x2 (eq. 6)
    a = -mLr * c
    # rhs = G u - H (eqs. 7-8)
    rhs1 = mgL * s
    rhs2 = Km * u - (mLr * (x4 * x4) * s + Be * x3 + Kf * x1)
    # one reciprocal instead of two divisions: under forward-mode differentiation the tangents then
    # need multiplications only (d(1/det) = -(1/det)^2 d det, the square shared by all tangents)
    inv_det = 1.0 / (a * a - b * e)
    return (a * rhs1 - b * rhs2) * inv_det, (a * rhs2 - e * rhs1) * inv_det


# Cephes sinf/cosf and sin/cos: minimax polynomials on [-pi/4, pi/4] and the Cody-Waite split of pi/2
# (the leading parts have trailing zero bits, so j * part is exact for the reduction's range).
_SIN32 = (-1.9515295891e-4, 8.3321608736e-3, -1.6666654611e-1)
_COS32 = (2.443315711809948e-5, -1.388731625493765e-3, 4.166664568298827e-2)
_PIO2_32 = (1.5703125, 4.837512969970703125e-4, 7.54978995489188216e-8)
_SIN64 = (
    1.58962301576546568060e-10,
    -2.50507477628578072866e-8,
    2.75573136213857245213e-6,
    -1.98412698295895385996e-4,
    8.33333333332211858878e-3,
    -1.66666666666666307295e-1,
)
_COS64 = (
    -1.13585365213876817300e-11,
    2.08757008419747316778e-9,
    -2.75573141792967388112e-7,
    2.48015872888517045348e-5,
    -1.38888888888730564116e-3,
    4.16666666666665929218e-2,
)
_PIO2_64 = (1.57079625129699707031, 7.54978941586159635336e-8, 5.39030285815811905290e-15)


def _horner(z, coeffs):
    p = coeffs[0]
    for c in coeffs[1:]:
        p = p * z + c
    return p


@jax.custom_jvp
def sincos(x: ArrayLike) -> tuple[jax.Array, jax.Array]:

    """``(sin x, cos x)`` elementwise, vectorisable (see the module docstring); NaN for inf/NaN.

    Float64 inputs use the double-precision polynomials, everything else is computed in float32 and
    cast back.  Differentiable to any order (``d sin = cos dx``, ``d cos = -sin dx``).
    """
    x = jnp.asarray(x)
    dtype = x.dtype if jnp.issubdtype(x.dtype, jnp.floating) else jnp.result_type(float)
    wide = dtype == np.float64
    xc = x.astype(dtype if wide else jnp.float32)
    (p1, p2, p3), S, C = (_PIO2_64, _SIN64, _COS64) if wide else (_PIO2_32, _SIN32, _COS32)
    j = jnp.round(xc * (2.0 / np.pi))
    r = ((xc - j * p1) - j * p2) - j * p3  # x - j pi/2, |r| <= pi/4
    z = r * r
    s = r + r * z * _horner(z, S)
    c = 1.0 - 0.5 * z + z * z * _horner(z, C)
    q = j.astype(jnp.int32) & 3  # quadrant; saturating conversion keeps huge |x| bounded below
    odd, neg_s, neg_c = (q & 1) == 1, q >= 2, (q == 1) | (q == 2)
    sin = jnp.where(odd, c, s)
    cos = jnp.where(odd, s, c)
    sin = jnp.clip(jnp.where(neg_s, -sin, sin), -1.0, 1.0)  # clip: bounded even far outside the range
    cos = jnp.clip(jnp.where(neg_c, -cos, cos), -1.0, 1.0)
    return sin.astype(dtype), cos.astype(dtype)


@sincos.defjvp
def _sincos_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    s, c = sincos(x)
    dx = jnp.asarray(dx, s.dtype)
    return (s, c), (c * dx, -s * dx)
