"""The sets of initial states: the box the controller should catch and its scrambled-Sobol samples.

One home for the states every measure is taken on (issue 19, item 3): the search trains and validates
on :func:`sobol_states` of :data:`DEFAULT_REGION`, and the rig's robust measures
(:func:`ripjax.rig.rig_measures`) use the same sets, so "4096 states, seed 0" means the same starts
in ``ripjax measure``, ``ripjax measure --rig`` and ``ripjax optimize``.

Default region: the 4-D box ``x1 in [-pi, pi]``, ``x2 in [-pi/2, pi/2]``, ``x3 in [-5, 5]``,
``x4 in [-10, 10]`` (rad, rad/s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.stats import qmc

from .errors import InputError

__all__ = ["RegionBox", "DEFAULT_REGION", "sobol_states"]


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
