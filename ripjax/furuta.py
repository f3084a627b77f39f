"""The full rigid-body model of the rotary (Furuta) pendulum: motor, friction, dead-band.

Derived from the Lagrangian in docs/furuta.md.  State and input as in :mod:`ripjax.model` (``x2 = 0``
upright).  With ``a = m L r``, ``b = 4/3 m L^2`` (the uniform rod about its joint), ``c = Je + m r^2``,
``s = sin x2``, ``co = cos x2`` and ``b2`` the rod's inertia in the arm's ``sin^2`` term and the couplings
(``b2 = b`` for the uniform rod, ``model="furuta"``; ``b2 = m L^2`` for the point mass of Quanser's
workbook and gym-brt, ``model="furuta_point_mass"``)::

    arm:      (c + b2 s^2) x1'' - a co x2'' + a s x4^2 + 2 b2 s co x3 x4
                  = Km db(u) - Be x3 - tau_c_arm sgn(x3) - Kf x1
    pendulum: -a co x1'' + b x2'' - b2 s co x3^2 - m g L s = -Bp x4 - tau_c_pend sgn(x4)

``db(u) = u - clip(u, -u_deadband, u_deadband)`` is the voltage dead-band (the identity for
``u_deadband = 0``).  ``sgn`` is the smooth sign ``v / sqrt(v^2 + eps^2)`` with ``eps =``
:data:`COULOMB_EPS` (differentiable; the NumPy reference of :mod:`ripjax.search.verify` uses the exact sign
and the tests compare verdicts).  With ``b2 = 0`` the equations are the paper's eqs. (4)-(8) exactly.

The 2x2 mass matrix ``[[c + b2 s^2, -a co], [-a co, b]]`` has determinant ``(c + b2 s^2) b - a^2 co^2 >=
c b - a^2 > 0`` (because ``4/3 (Je + m r^2) > m r^2``), so Cramer's rule is well conditioned everywhere.
This module is pure algebra on components; :func:`ripjax.model.accelerations` computes ``sin``/``cos`` and
dispatches here for the full model.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, NamedTuple

import jax.numpy as jnp

if TYPE_CHECKING:
    import jax
    from jax.typing import ArrayLike

    from .params import Params

__all__ = ["COULOMB_EPS", "FurutaConstants", "furuta_constants", "furuta_accelerations", "deadband",
           "smooth_sign"]

COULOMB_EPS = 1e-2
"""Velocity scale (rad/s) of the smooth sign of the Coulomb torques: ``v / sqrt(v^2 + eps^2)``."""


class FurutaConstants(NamedTuple):
    """The parameter products of the full model, computed once per rollout (a PyTree; its type is
    what :func:`ripjax.model.accelerations` dispatches on)."""

    a: Any  # m L r: the arm-pendulum coupling
    b: Any  # 4/3 m L^2: the pendulum's inertia about its joint
    b2: Any  # b (uniform rod) or m L^2 (point mass): the rod's inertia in the arm's sin^2 term and couplings
    c: Any  # Je + m r^2: the arm's inertia with the pendulum upright
    mgL: Any
    Km: Any
    Be: Any
    Kf: Any
    Bp: Any
    tau_c_arm: Any
    tau_c_pend: Any
    u_deadband: Any
    two_b2: Any  # 2 b2
    d0: Any  # c b - a^2: det M at the upright
    d1: Any  # b2 b + a^2: det M = d0 + d1 sin^2 x2 (co^2 = 1 - s^2)
    friction: bool = True  # static: False when the Coulomb torques and the dead-band are known to be 0


def furuta_constants(params: Params, b2: float | None = None) -> FurutaConstants:
    """:class:`FurutaConstants` of a :class:`~ripjax.Params` whose model is ``"furuta"`` or
    ``"furuta_point_mass"``; ``b2`` overrides the lean inertia (``b2=0`` gives the paper's eqs. 4-8).
    ``friction`` is ``False`` when ``params.has_coulomb_or_deadband()`` says the
    Coulomb torques and the dead-band are all known to be 0 (their terms are then left out of the compiled
    step)."""
    m, L, r = params.m, params.L, params.r
    b = 4.0 / 3.0 * m * L**2
    if b2 is None:
        b2 = m * L**2 if params.model == "furuta_point_mass" else b
    a, c = m * L * r, params.Je + m * r**2
    return FurutaConstants(a, b, b2, c, m * params.g * L, params.Km, params.Be, params.Kf, params.Bp,
                           params.tau_c_arm, params.tau_c_pend, params.u_deadband, 2.0 * b2, c * b - a * a,
                           b2 * b + a * a, params.has_coulomb_or_deadband())


def smooth_sign(v: ArrayLike, eps: float = COULOMB_EPS) -> jax.Array:
    """``v / sqrt(v^2 + eps^2)``: the sign for ``|v| >> eps``, smooth through 0."""
    return v * jnp.reciprocal(jnp.sqrt(v * v + eps * eps))


def deadband(u: ArrayLike, width: ArrayLike) -> jax.Array:
    """``u - clip(u, -width, width)``: no torque below ``width`` volts, the identity for ``width = 0`` (also
    in derivative at ``u = 0``, so the linearisation's ``B`` is ``Km`` times the paper's)."""
    return jnp.where(jnp.abs(u) >= width, u - width * jnp.sign(u), jnp.zeros_like(u))


def furuta_accelerations(x1: ArrayLike, s: ArrayLike, co: ArrayLike, x3: ArrayLike, x4: ArrayLike, u: ArrayLike,
                         k: FurutaConstants) -> tuple[jax.Array, jax.Array]:
    """``(dx3/dt, dx4/dt)`` of the full model from the state components, ``s = sin x2``, ``co = cos x2``.

    Written for few operations (it is the inner loop): ``det = (c b - a^2) + (b2 b + a^2) s^2`` (with
    ``co^2 = 1 - s^2``), the shared ``co x3``, and Cramer's rule with one reciprocal."""
    w = co * x3
    aco = k.a * co
    rhs1 = k.Km * u - k.Be * x3 - k.Kf * x1 - s * x4 * (k.a * x4 + k.two_b2 * w)
    rhs2 = s * (k.mgL + k.b2 * w * x3) - k.Bp * x4
    if k.friction:  # static: the Coulomb torques and the dead-band
        rhs1 = rhs1 - k.Km * (u - deadband(u, k.u_deadband)) - k.tau_c_arm * smooth_sign(x3)
        rhs2 = rhs2 - k.tau_c_pend * smooth_sign(x4)
    s2 = s * s
    inv_det = 1.0 / (k.d0 + k.d1 * s2)
    return (k.b * rhs1 + aco * rhs2) * inv_det, ((k.c + k.b2 * s2) * rhs2 + aco * rhs1) * inv_det


def energy(x: ArrayLike, params: Params) -> jax.Array:

    """Kinetic + potential energy (J) of the full model, with the arm spring ``Kf x1^2 / 2`` (NumPy or JAX)."""
    k = furuta_constants(params)
    x1, x2, x3, x4 = x[..., 0], x[..., 1], x[..., 2], x[..., 3]
    s, co = jnp.sin(x2), jnp.cos(x2)
    kinetic = 0.5 * (k.c + k.b2 * s * s) * x3 * x3 - k.a * co * x3 * x4 + 0.5 * k.b * x4 * x4
    return kinetic + k.mgL * co + 0.5 * k.Kf * x1 * x1
