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

from typing import Any, NamedTuple

import jax.numpy as jnp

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


def furuta_constants(params) -> FurutaConstants:
    """:class:`FurutaConstants` of a :class:`~ripjax.Params` whose model is ``"furuta"`` or
    ``"furuta_point_mass"``."""
    m, L, r = params.m, params.L, params.r
    b = 4.0 / 3.0 * m * L**2
    b2 = m * L**2 if params.model == "furuta_point_mass" else b
    return FurutaConstants(m * L * r, b, b2, params.Je + m * r**2, m * params.g * L, params.Km, params.Be,
                           params.Kf, params.Bp, params.tau_c_arm, params.tau_c_pend, params.u_deadband)


def smooth_sign(v, eps=COULOMB_EPS):
    """``v / sqrt(v^2 + eps^2)``: the sign for ``|v| >> eps``, smooth through 0."""
    return v * jnp.reciprocal(jnp.sqrt(v * v + eps * eps))


def deadband(u, width):
    """``u - clip(u, -width, width)``: no torque below ``width`` volts, the identity for ``width = 0`` (also
    in derivative at ``u = 0``, so the linearisation's ``B`` is ``Km`` times the paper's)."""
    return jnp.where(jnp.abs(u) >= width, u - width * jnp.sign(u), jnp.zeros_like(u))


def furuta_accelerations(x1, s, co, x3, x4, u, k: FurutaConstants):
    """``(dx3/dt, dx4/dt)`` of the full model from the state components, ``s = sin x2``, ``co = cos x2``."""
    m12 = -k.a * co
    b2s = k.b2 * s
    m11 = k.c + b2s * s
    tau = k.Km * deadband(u, k.u_deadband)
    rhs1 = tau - k.Be * x3 - k.tau_c_arm * smooth_sign(x3) - k.Kf * x1 - k.a * s * (x4 * x4) \
        - 2.0 * b2s * co * x3 * x4
    rhs2 = k.mgL * s - k.Bp * x4 - k.tau_c_pend * smooth_sign(x4) + b2s * co * (x3 * x3)
    inv_det = 1.0 / (m11 * k.b - m12 * m12)
    return (k.b * rhs1 - m12 * rhs2) * inv_det, (m11 * rhs2 - m12 * rhs1) * inv_det


def energy(x, params):
    """Kinetic + potential energy (J) of the full model, with the arm spring ``Kf x1^2 / 2`` (NumPy or JAX)."""
    k = furuta_constants(params)
    x1, x2, x3, x4 = x[..., 0], x[..., 1], x[..., 2], x[..., 3]
    s, co = jnp.sin(x2), jnp.cos(x2)
    kinetic = 0.5 * (k.c + k.b2 * s * s) * x3 * x3 - k.a * co * x3 * x4 + 0.5 * k.b * x4 * x4
    return kinetic + k.mgL * co + 0.5 * k.Kf * x1 * x1
