"""The sets of initial states: the box the controller should catch, its scrambled-Sobol samples, and the
plane grids of the region maps.

One home for the states every measure is taken on (issue 19, item 3): the search trains and validates
on :func:`sobol_states` of :data:`DEFAULT_REGION`, and the rig's robust measures
(:func:`ripjax.search.rig_measures.rig_measures`) use the same sets, so "4096 states, seed 0" means the same starts
in ``ripjax measure``, ``ripjax measure --rig`` and ``ripjax optimize``.  :func:`plane_states` is the
one plane grid of starts (two state components on a grid, the others 0) that the report's and the search
figures' region maps, ``ripjax sweep`` and the designer simulate.

Default region: the 4-D box ``x1 in [-pi, pi]``, ``x2 in [-pi/2, pi/2]``, ``x3 in [-5, 5]``,
``x4 in [-10, 10]`` (rad, rad/s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.stats import qmc

from .errors import InputError

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

__all__ = ["RegionBox", "DEFAULT_REGION", "sobol_states", "plane_states", "plane_grid"]

_AXIS_NAMES = ("x1", "x2", "x3", "x4")


@dataclass(frozen=True)
class RegionBox:
    """A box of initial states: ``lower[i] <= x_i(0) <= upper[i]``."""

    lower: tuple = (-math.pi, -math.pi / 2, -5.0, -10.0)
    upper: tuple = (math.pi, math.pi / 2, 5.0, 10.0)

    def __post_init__(self):
        lo, hi = np.asarray(self.lower, float), np.asarray(self.upper, float)
        if lo.shape != (4,) or hi.shape != (4,):
            raise InputError(f"region bounds need 4 entries each, got {lo.shape} and {hi.shape}")
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(lo < hi)):
            raise InputError(f"region box is empty or not finite: lower={self.lower}, upper={self.upper}")

    def to_dict(self) -> dict:
        return {"lower": list(self.lower), "upper": list(self.upper)}


DEFAULT_REGION = RegionBox()


def sobol_states(n: int, region: RegionBox = DEFAULT_REGION, seed: int = 0) -> np.ndarray:
    """Exactly ``n`` scrambled-Sobol states in ``region``, (n, 4) float64: the first ``n`` points of the
    seeded sequence of ``2**ceil(log2 n)`` points (for a power of two, the whole balanced set; fewer
    points are a prefix of it, so a smaller set is a subset of a larger one with the same seed)."""
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
        raise InputError(f"the number of states must be a whole number >= 1, got {n!r}")
    m = int(math.ceil(math.log2(n)))
    pts = qmc.Sobol(d=4, scramble=True, seed=seed).random_base2(m)[: int(n)]
    return qmc.scale(pts, region.lower, region.upper)


def _axis_index(axis: int | str) -> int:
    if isinstance(axis, str) and axis in _AXIS_NAMES:
        return _AXIS_NAMES.index(axis)
    if not isinstance(axis, bool) and isinstance(axis, int | np.integer) and 0 <= axis < 4:
        return int(axis)
    raise InputError(f"a plane axis must be one of {', '.join(_AXIS_NAMES)} (or 0-3), got {axis!r}")


def plane_states(x_axis: int | str, y_axis: int | str, xs: ArrayLike, ys: ArrayLike) -> np.ndarray:
    """The plane grid of starts, ``(len(ys) * len(xs), 4)`` float64 in ``numpy.meshgrid(xs, ys)`` order:
    start ``X[j * len(xs) + i]`` has ``x_axis = xs[i]``, ``y_axis = ys[j]`` and the other components 0, so
    a batch's results ``.reshape(len(ys), len(xs))`` are a region map with rows along ``y_axis``.
    The axes are ``"x1"``..``"x4"`` or indices 0-3, and must differ.

        >>> from ripjax.states import plane_states
        >>> plane_states("x2", "x4", [0.1, 0.2], [-1.0, 1.0]).tolist()
        [[0.0, 0.1, 0.0, -1.0], [0.0, 0.2, 0.0, -1.0], [0.0, 0.1, 0.0, 1.0], [0.0, 0.2, 0.0, 1.0]]
    """
    i, j = _axis_index(x_axis), _axis_index(y_axis)
    if i == j:
        raise InputError(f"a plane needs two different axes, got {_AXIS_NAMES[i]} twice")
    gx, gy = np.meshgrid(np.asarray(xs, dtype=np.float64), np.asarray(ys, dtype=np.float64))
    X = np.zeros((gx.size, 4))
    X[:, i], X[:, j] = gx.ravel(), gy.ravel()
    return X


def plane_grid(x_axis: int | str, y_axis: int | str, x_range: tuple[float, float], y_range: tuple[float, float],
               nx: int, ny: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(xs (nx,), ys (ny,), X (ny * nx, 4))``: ``nx`` evenly spaced values over ``x_range`` (ends included),
    ``ny`` over ``y_range``, and their :func:`plane_states`."""
    xs, ys = np.linspace(*x_range, nx), np.linspace(*y_range, ny)
    return xs, ys, plane_states(x_axis, y_axis, xs, ys)
