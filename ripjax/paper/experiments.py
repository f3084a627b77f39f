"""The paper's two experiments (Section III) and their generalisation to axis sweeps.

* Experiment 1: ``x_ini = [d, 0, 0, 0]`` (arm angle), ``d = -1:0.1:1`` rad (Fig. 9, Fig. 11-12);
* Experiment 2: ``x_ini = [0, d, 0, 0]`` (pendulum angle), same ``d`` (Fig. 13-14);
* ``t_f = 5 s``, cost MP of eq. (27).

Each experiment is one vmapped call over all 21 starts and both controllers
(:func:`ripjax.metrics.max_pendulum_angle_table`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import jax.numpy as jnp
import numpy as np

from ..linearize import linearize
from ..metrics import FAIL_ANGLE, axis_states, max_pendulum_angle_table
from ..params import PAPER_PARAMS, Params
from ..place import C1, C2, place

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

__all__ = ["PAPER_ANGLES", "EXPERIMENT_AXIS", "paper_gains", "ExperimentResult", "run_experiment"]

PAPER_ANGLES = np.round(np.arange(-10, 11) * 0.1, 10)
"""``d = -1:0.1:1`` rad, the 21 initial angles of both experiments."""

EXPERIMENT_AXIS = {1: "x1", 2: "x2"}


def paper_gains(params: Params = PAPER_PARAMS) -> dict:
    """``{"C1": K1, "C2": K2}``, placed on the linearisation of ``params``."""
    A, B, _, _ = linearize(params)
    return {"C1": place(A, B, C1), "C2": place(A, B, C2)}


@dataclass
class ExperimentResult:
    """MP of every start (``angles``) for every controller (``mp[name]``)."""

    number: int
    axis: str
    angles: np.ndarray
    mp: dict = field(default_factory=dict)

    def failures(self, name: str) -> np.ndarray:
        """The starts where controller ``name`` let the pendulum fall (MP >= pi)."""
        return self.angles[self.mp[name] >= FAIL_ANGLE]

    def caught_range(self, name: str) -> float:
        """Largest ``d`` of the grid with every ``|d'| <= d`` caught (MP < pi)."""
        ok = self.mp[name] < FAIL_ANGLE
        best = 0.0
        for a in np.sort(np.unique(np.abs(self.angles))):
            if np.all(ok[np.abs(self.angles) <= a + 1e-12]):
                best = float(a)
            else:
                break
        return best


def run_experiment(
    number: int,
    gains: dict | None = None,
    *,
    params: Params = PAPER_PARAMS,
    angles: ArrayLike = PAPER_ANGLES,
    t_final: float = 5.0,
    dt: float = 1e-3,
    u_max: float | None = None,
) -> ExperimentResult:
    """Run experiment 1 (arm angle) or 2 (pendulum angle) for all gains in one vmapped call."""
    if number not in EXPERIMENT_AXIS:
        raise ValueError(f"experiment number must be 1 or 2, got {number!r}")
    gains = paper_gains(params) if gains is None else gains
    names = list(gains)
    Ks = jnp.stack([jnp.asarray(gains[n]) for n in names])
    axis = EXPERIMENT_AXIS[number]
    angles = np.asarray(angles, dtype=np.float64)
    mp = max_pendulum_angle_table(
        Ks, axis_states(axis, angles), params=params, t_final=t_final, dt=dt, u_max=u_max
    )
    mp = np.asarray(mp, dtype=np.float64)
    return ExperimentResult(number, axis, angles, {n: mp[i] for i, n in enumerate(names)})

