"""A proposed JAX kernel for ripjax's MP sweep: the library's arithmetic with less work per step (issue #14).

Measured against the library's kernel by ``benchmarks/scratch/kernel_variants.py`` (in the git history,
commit 3d0c9e0) and, side by side, in the benchmark table (the "ripjax lean kernel" rows).  It computes the same MP as
:func:`ripjax.max_pendulum_angle` for ``u = -K x`` with no saturation; the differences are:

1. specialised for that case: no ``x - x_ref`` (the library computes it at every stage, with
   ``x_ref = 0`` passed in as a runtime value; like the library since 70615ee, no clip without a limit);
2. no separate "frozen" flag in the carry and no ``x(t_f)`` output: a run is frozen exactly when its MP
   has reached 2 pi (every event that freezes a run also raises MP to at least 2 pi, and MP never
   decreases), so the flag is ``mp >= FREEZE_ANGLE``; one array fewer read and written per step;
3. sin/cos with the quadrant signs applied as multiplications by +-1 instead of two selects each
   (bit-identical: a sign flip is exact), and ``b * e`` of ``det D`` computed once;
4. ``lax.scan(..., unroll=k)`` as an option.

Everything else (the Cody-Waite reduction, the Cephes polynomials, the reciprocal of det D, RK4, the
freeze rules) is the library's, through :mod:`ripjax.model`'s constants and its RK4 (``rj.rk4_tuple``).
"""

from __future__ import annotations

import numpy as np
from harness import DT, T_FINAL


def sincos_signs(x):
    """ripjax.model.sincos with the quadrant signs as multiplications (float32 or float64 ``x``)."""
    import jax.numpy as jnp
    from rj import sincos_coefficients

    (p1, p2, p3), S, C, _horner = sincos_coefficients(x.dtype == np.float64)
    j = jnp.round(x * (2.0 / np.pi))
    r = ((x - j * p1) - j * p2) - j * p3
    z = r * r
    s = r + r * z * _horner(z, S)
    c = 1.0 - 0.5 * z + z * z * _horner(z, C)
    q = j.astype(jnp.int32) & 3
    odd = (q & 1) == 1
    sign_s, sign_c = (1 - (q & 2)).astype(x.dtype), (1 - ((q + 1) & 2)).astype(x.dtype)
    sin = jnp.clip(jnp.where(odd, c, s) * sign_s, -1.0, 1.0)
    cos = jnp.clip(jnp.where(odd, s, c) * sign_c, -1.0, 1.0)
    return sin, cos


def lean_kernel(unroll: int = 1):
    """``mp(K, x0 (N, 4), consts, dt, n_steps)``: the lean MP kernel, jitted (``n_steps`` static)."""
    import jax
    import jax.numpy as jnp
    from rj import BLOWUP, FREEZE_ANGLE, rk4_tuple

    @jax.jit(static_argnames=("n_steps",))
    def mp(K, x0, consts, dt, n_steps):
        mLr, b, e, mgL, Km, Be, Kf = consts
        be = b * e

        def f(y):
            y1, y2, y3, y4 = y
            u = -(K[0] * y1 + K[1] * y2 + K[2] * y3 + K[3] * y4)
            s, c = sincos_signs(y2)
            a = -mLr * c
            rhs1 = mgL * s
            rhs2 = Km * u - (mLr * (y4 * y4) * s + Be * y3 + Kf * y1)
            inv_det = 1.0 / (a * a - be)
            return y3, y4, (a * rhs1 - b * rhs2) * inv_det, (a * rhs2 - e * rhs1) * inv_det

        def body(carry, _):
            x, mp = carry
            new = rk4_tuple(f, x, dt)
            ok = (jnp.abs(new[0]) < BLOWUP) & (jnp.abs(new[1]) < BLOWUP)  # NaN compares False
            ok = ok & (jnp.abs(new[2]) < BLOWUP) & (jnp.abs(new[3]) < BLOWUP)
            frozen = mp >= FREEZE_ANGLE
            take = ok & ~frozen
            x = tuple(jnp.where(take, n, o) for n, o in zip(new, x, strict=True))
            m = jnp.maximum(mp, jnp.abs(x[1]))
            return (x, jnp.where(~ok & ~frozen, jnp.maximum(m, FREEZE_ANGLE), m)), None

        x = (x0[:, 0], x0[:, 1], x0[:, 2], x0[:, 3])
        (_, mp_final), _ = jax.lax.scan(body, (x, jnp.abs(x0[:, 1])), None, length=n_steps, unroll=unroll)
        return mp_final

    return mp


def make(variant: str, K, dtype, *, unroll: int = 1, t_final: float = T_FINAL):
    """``(kernel, lower)`` for ``variant`` "ripjax" (the library's kernel) or "lean" (this module's):
    ``kernel(x_sharded) -> MP`` is what ``sharding.map_sharded`` calls, ``lower(x_sharded)`` its AOT lowering."""
    import jax.numpy as jnp
    from rj import model_constants, mp_kernel

    import ripjax

    if variant == "ripjax":
        return mp_kernel(K, dtype, t_final, DT)
    if variant != "lean":
        raise ValueError(f"unknown variant {variant!r}")
    fn, n_steps = lean_kernel(unroll), int(round(t_final / DT))
    K = jnp.asarray(K, dtype)
    consts = tuple(jnp.asarray(c, dtype) for c in model_constants(ripjax.PAPER_PARAMS))
    dt = jnp.asarray(DT, dtype)
    return (lambda xs: fn(K, xs, consts, dt, n_steps=n_steps)), (
        lambda xs: fn.lower(K, xs, consts, dt, n_steps=n_steps)
    )
