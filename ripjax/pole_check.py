"""The one pole-set validation: ``n`` finite poles closed under complex conjugation, near-real poles made
exactly real and each pair made exact conjugates (:func:`check_pole_set`), every mistake one
:class:`~ripjax.errors.InputError` line.  Used by :func:`ripjax.place.place` (which re-exports both
names), :func:`ripjax.parse_poles` and so the CLI's ``--poles``, the designer and the export.  The paper's
two pole sets live here too (re-exported by :mod:`ripjax.place`), so that reading pole text
(:mod:`ripjax.poles`) needs NumPy only: a command's mistake in ``--poles`` is reported before JAX loads."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .errors import InputError

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

__all__ = ["check_pole_set", "check_conjugate_pairs", "C1", "C2"]


C1 = np.array([-1.0, -5.0, -1.0 + 3.0j, -1.0 - 3.0j])
"""Controller C1 of the paper: poles {-1, -5, -1 +/- 3i}."""

C2 = np.array([-5.0, -4.1, -5.0 + 3.0j, -5.0 - 3.0j])
"""Controller C2 of the paper: poles {-5, -4.1, -5 +/- 3i}."""


def _fmt(p) -> str:
    p = complex(p)
    if p.imag == 0:
        return f"{p.real:.4g}"
    return f"{p.real:.4g}{p.imag:+.4g}j"


def _fmt_all(poles) -> str:
    return "[" + ", ".join(_fmt(p) for p in np.sort_complex(np.asarray(poles, np.complex128))) + "]"


def _pair_up(p: np.ndarray, where: str | None) -> np.ndarray:
    """``p`` with near-real poles made real and every complex pole's partner its exact conjugate; raises
    :class:`~ripjax.errors.InputError` when a complex pole has no partner (tolerance ``1e-8 max(1, |p|)``)."""
    p = np.array(p, np.complex128).ravel()
    tol = 1e-8 * max(1.0, float(np.abs(p).max())) if p.size else 0.0
    near_real = np.abs(p.imag) <= tol
    p[near_real] = p[near_real].real  # a pole within the tolerance of the real axis IS real
    free = ~near_real  # complex poles not yet paired
    for i in np.flatnonzero(free):
        if not free[i]:
            continue
        free[i] = False
        dist = np.where(free, np.abs(p - np.conj(p[i])), np.inf)
        j = int(np.argmin(dist))
        if not dist[j] <= tol:
            raise InputError(f"poles must come in conjugate pairs (closed under complex conjugation): {_fmt(p[i])} "
                             f"has no partner {_fmt(np.conj(p[i]))} in {where or _fmt_all(p)}")
        free[j] = False
        mid = complex((p[i].real + p[j].real) / 2, (abs(p[i].imag) + abs(p[j].imag)) / 2)
        p[i], p[j] = (mid, mid.conjugate()) if p[i].imag > 0 else (mid.conjugate(), mid)
    return p


def check_conjugate_pairs(poles: np.ndarray, where: str | None = None) -> None:
    """Raise :class:`~ripjax.errors.InputError` unless every pole has a conjugate partner (a real pole is
    its own; tolerance ``1e-8 max(1, |p|)``).  ``where`` names the set in the message."""
    _pair_up(poles, where)


def check_pole_set(poles: ArrayLike, n: int = 4, where: str | None = None) -> np.ndarray:
    """The one pole-set validation (``place``, ``parse_poles`` and so the CLI's ``--poles``, the designer).

    ``n`` finite poles closed under complex conjugation; returns them as a (n,) complex array in which a
    pole within ``1e-8 max(1, |p|)`` of the real axis is exactly real (``-1+1e-10j`` *is* ``-1``) and the
    members of each pair are exact conjugates.  One-line :class:`~ripjax.errors.InputError` otherwise.
    """
    try:
        p = np.asarray(poles, dtype=np.complex128)
    except (TypeError, ValueError, OverflowError):
        raise InputError(f"poles must be {n} numbers, got {type(poles).__name__}") from None
    p = p.ravel() if p.ndim == 2 and 1 in p.shape else p
    if p.ndim != 1 or p.shape[0] != n:
        raise InputError(f"expected {n} poles (one per state), got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise InputError(f"poles must be finite, got {where or p.tolist()}")
    return _pair_up(p, where)
