"""The pole-set algebra: sets of four poles closed under conjugation in one canonical order, a pair split
into two real poles, two real poles merged into a pair, a set clipped into a design box (the designer's
structure buttons), every mistake one :class:`~ripjax.errors.InputError` line.  :mod:`ripjax.poles`
re-exports these names beside the pole text it reads and writes."""

from __future__ import annotations

import itertools
from typing import TYPE_CHECKING

import numpy as np

from .errors import InputError

if TYPE_CHECKING:
    from typing import Any

    from numpy.typing import ArrayLike

__all__ = ["canonical_order", "split_pair", "merge_reals", "clip_to_box"]

_N = 4


def canonical_order(p: ArrayLike) -> np.ndarray:
    """Pairs first (upper member, then its conjugate, slow pairs first), then the real poles, slow first."""
    p = np.asarray(p, dtype=np.complex128)
    upper = sorted([z for z in p if z.imag > 0], key=lambda z: (-z.real, z.imag))
    reals = sorted([complex(z.real, 0.0) for z in p if z.imag == 0], key=lambda z: -z.real)
    lower, out = [z for z in p if z.imag < 0], []
    for z in upper:
        lower.pop(int(np.argmin([abs(q - np.conj(z)) for q in lower])))
        out += [z, complex(z.real, -z.imag)]
    return np.array(out + reals, dtype=np.complex128)


def split_pair(p: ArrayLike, index: int | None = None) -> np.ndarray:
    """One complex pair as two real poles (the pair of ``index``, else the one nearest the axis): ``c +/- iq``
    becomes ``c +/- q`` (the design space's continuation through ``q = 0``), or ``1.5 c`` and ``0.5 c`` if
    that would put a pole at Re >= 0."""
    p = canonical_order(p)
    pairs = [i for i in range(_N) if p[i].imag > 0]
    if not pairs:
        raise InputError("there is no complex pair to split: all four poles are real")
    if index is not None and 0 <= index < _N and p[index].imag != 0:
        z = p[index] if p[index].imag > 0 else np.conj(p[index])
        i = min(pairs, key=lambda k: abs(p[k] - z))
    else:
        i = min(pairs, key=lambda k: p[k].imag)
    c, q = p[i].real, p[i].imag
    a, b = (c - q, c + q) if c + q < -0.05 else (1.5 * c, 0.5 * c)
    rest = [z for k, z in enumerate(p) if k not in (i, i + 1)]
    return canonical_order(np.array(rest + [complex(a, 0), complex(b, 0)]))


def merge_reals(p: ArrayLike, index: int | None = None) -> np.ndarray:
    """Two real poles as a complex pair, ``a, b`` -> ``(a+b)/2 +/- i |a-b|/2`` (``+/- i`` if a = b): the real
    pole ``index`` and its nearest real neighbour, else the closest two reals."""
    p = canonical_order(p)
    reals = [i for i in range(_N) if p[i].imag == 0]
    if len(reals) < 2:
        raise InputError("need two real poles to merge into a pair")
    if index is not None and index in reals:
        i, j = index, min((k for k in reals if k != index), key=lambda k: abs(p[k] - p[index]))
    else:
        i, j = min(itertools.combinations(reals, 2), key=lambda ij: abs(p[ij[0]] - p[ij[1]]))
    c, q = 0.5 * (p[i].real + p[j].real), 0.5 * abs(p[i].real - p[j].real)
    q = q if q > 1e-6 else 1.0
    rest = [z for k, z in enumerate(p) if k not in (i, j)]
    return canonical_order(np.array(rest + [complex(c, q), complex(c, -q)]))


def clip_to_box(p: ArrayLike, box: Any) -> np.ndarray:
    """The nearest conjugate-closed set inside ``box`` (anything with ``re_min``, ``re_max``, ``im_max``, such
    as :class:`ripjax.search.space.DesignBox`), clipped component-wise."""
    p = np.asarray(p, dtype=np.complex128)
    return canonical_order(np.clip(p.real, box.re_min, box.re_max) + 1j * np.clip(p.imag, -box.im_max, box.im_max))
