"""The search space: an unconstrained vector ``theta`` (4,) mapped smoothly to 4 conjugate-closed poles
inside a design box ``lo <= Re p <= hi < 0``, ``|Im p| <= im_max``.

The four poles are two *pairs*; pair ``j`` is the quadratic factor ``(s - c_j)^2 + q_j |q_j|``:

* ``q_j > 0``: a complex pair ``c_j +/- i q_j``;
* ``q_j < 0``: two real poles ``c_j +/- |q_j|``;
* ``q_j = 0``: a double real pole ``c_j``.

So every structure is covered (four real; two real and a complex pair; two complex pairs), and the
characteristic polynomial's coefficients, hence ``K`` (affine in them, see :mod:`ripjax.place`), are
smooth in ``theta`` across the real/complex switch.  Each pair uses two entries of ``theta``:

    c = lo + (hi - lo) (1 + sin theta_c) / 2                          in [lo, hi]
    q = -m(c) + (im_max + m(c)) (1 + sin theta_q) / 2,  m(c) = min(c - lo, hi - c)

so the real poles ``c +/- |q|`` stay in ``[lo, hi]`` and ``|Im| <= im_max``.  The sine maps reach the box
edges at finite ``theta`` (``+/- pi/2``), so sets with poles on the edge, such as C1's ``-1``, map to
``theta`` and back exactly (to rounding).  They are periodic, so any ``theta`` is valid.

Why a box at all: the paper wants settling in about 4 s (so no pole slower than about -1), and without
a bound on speed the search drives poles towards -infinity and 0, which is not a design.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import jax.numpy as jnp
import numpy as np

if TYPE_CHECKING:
    import jax
    from numpy.typing import ArrayLike

__all__ = ["DesignBox", "DEFAULT_BOX", "theta_to_poles", "theta_to_coefficients", "poles_to_theta", "N_THETA"]

N_THETA = 4


@dataclass(frozen=True)
class DesignBox:
    """Allowed closed-loop poles: ``re_min <= Re p <= re_max < 0`` and ``|Im p| <= im_max``."""

    re_min: float = -50.0
    re_max: float = -1.0
    im_max: float = 50.0

    def __post_init__(self):
        vals = (self.re_min, self.re_max, self.im_max)
        if not all(np.isfinite(v) for v in vals):
            raise ValueError(f"design box bounds must be finite, got {vals}")
        if not self.re_max < 0:
            raise ValueError(f"design box must lie strictly in the left half-plane: re_max < 0, got {self.re_max}")
        if not self.re_min < self.re_max:
            raise ValueError(f"design box is empty: need re_min < re_max, got {self.re_min} >= {self.re_max}")
        if not self.im_max >= 0:
            raise ValueError(f"design box needs im_max >= 0, got {self.im_max}")

    def contains(self, poles: ArrayLike, tol: float = 1e-9) -> bool:
        p = np.asarray(poles, dtype=complex)
        return bool(
            np.all(p.real >= self.re_min - tol) and np.all(p.real <= self.re_max + tol)
            and np.all(np.abs(p.imag) <= self.im_max + tol)
        )

    def to_dict(self) -> dict:
        return {"re_min": self.re_min, "re_max": self.re_max, "im_max": self.im_max}


DEFAULT_BOX = DesignBox()


def _unit(t):
    return 0.5 * (1.0 + jnp.sin(t))


def _pairs(theta, box: DesignBox):
    theta = jnp.asarray(theta)
    if theta.shape[-1] != N_THETA:
        raise ValueError(f"theta must have {N_THETA} entries, got shape {theta.shape}")
    lo, hi = box.re_min, box.re_max
    out = []
    for j in range(2):
        c = lo + (hi - lo) * _unit(theta[..., 2 * j])
        m = jnp.minimum(c - lo, hi - c)
        q = -m + (box.im_max + m) * _unit(theta[..., 2 * j + 1])
        out.append((c, q))
    return out


def theta_to_coefficients(theta: ArrayLike, box: DesignBox = DEFAULT_BOX) -> jax.Array:
    """``[alpha_1..alpha_4]`` of the closed-loop polynomial (real arithmetic only; smooth in theta)."""
    (c1, q1), (c2, q2) = _pairs(theta, box)
    # factor j: s^2 + b_j s + d_j with b_j = -2 c_j, d_j = c_j^2 + q_j |q_j|
    b1, d1 = -2.0 * c1, c1 * c1 + q1 * jnp.abs(q1)
    b2, d2 = -2.0 * c2, c2 * c2 + q2 * jnp.abs(q2)
    return jnp.stack([b1 + b2, d1 + d2 + b1 * b2, b1 * d2 + b2 * d1, d1 * d2], axis=-1)


def theta_to_poles(theta: ArrayLike, box: DesignBox = DEFAULT_BOX) -> np.ndarray:
    """The 4 poles (complex, conjugate-closed) for ``theta``: pair 1 then pair 2."""
    poles = []
    for c, q in _pairs(theta, box):
        c, q = float(c), float(q)
        if q >= 0:
            poles += [complex(c, q), complex(c, -q)]
        else:
            poles += [complex(c - q, 0.0), complex(c + q, 0.0)]
    return np.array(poles)


def _inv_unit(u):
    return float(np.arcsin(np.clip(2.0 * u - 1.0, -1.0, 1.0)))


def poles_to_theta(poles: ArrayLike, box: DesignBox = DEFAULT_BOX) -> np.ndarray:

    """``theta`` with ``theta_to_poles(theta) == poles`` (as a set); poles must lie in the box.

    Complex pairs become pairs with ``q > 0``; the real poles are sorted and paired neighbour with
    neighbour (``q <= 0``).
    """
    p = np.asarray(poles, dtype=complex).ravel()
    if p.size != 4:
        raise ValueError(f"expected 4 poles, got {p.size}")
    if not box.contains(p):
        raise ValueError(f"poles {p.tolist()} are outside the design box {box.to_dict()}")
    upper = sorted([z for z in p if z.imag > 1e-12], key=lambda z: (z.real, z.imag))
    lower = [z for z in p if z.imag < -1e-12]
    reals = sorted(z.real for z in p if abs(z.imag) <= 1e-12)
    if len(upper) != len(lower):
        raise ValueError(f"poles must be closed under complex conjugation, got {p.tolist()}")
    pairs = [(z.real, z.imag) for z in upper]
    for k in range(0, len(reals), 2):
        a, b = reals[k], reals[k + 1]
        pairs.append(((a + b) / 2.0, -(b - a) / 2.0))
    lo, hi = box.re_min, box.re_max
    theta = []
    for c, q in pairs:
        m = min(c - lo, hi - c)
        theta.append(_inv_unit((c - lo) / (hi - lo)))
        theta.append(_inv_unit((q + m) / (box.im_max + m)) if box.im_max + m > 0 else 0.0)
    return np.array(theta)
