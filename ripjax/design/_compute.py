"""The one adapter between the pole designer and ripjax's internals.

Everything ``ripjax design`` needs from modules that are not part of the public API (``ripjax.*``)
is imported here and nowhere else, so a rename of the internals is one edit in this file.  It also
takes the per-start verdicts "held" and "caught" from the library (:func:`ripjax.metrics.verdicts`).

Definitions (the same as the library's, ``t_f`` = 5 s by default):

* **held**: ``MP < pi`` over ``[0, t_f]`` (eq. 27) and the run did not blow up numerically (a blown-up
  run is frozen with ``MP >= 2 pi`` by the library, so ``MP < pi`` covers both);
* **settled at t_f**: ``|x1(t_f) - x1_ref| <= 0.1`` rad, ``|x2(t_f)| <= 0.05`` rad,
  ``|x3(t_f)| <= 0.5`` rad/s, ``|x4(t_f)| <= 0.5`` rad/s;
* **caught**: held and settled at ``t_f``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

import ripjax

# --- internal imports (the layered layout): the only place the designer names ripjax's internals ---
from ripjax.metrics import FAIL_ANGLE, Category, axis_reach, categories, settling_seconds, settling_time, verdicts
from ripjax.poles import resolve_poles
from ripjax.search.driver import SearchState, run_gradient
from ripjax.search.gradient import IdealProblem, SearchSettings, gain_from_theta, make_value_and_grad
from ripjax.search.problem import DEFAULT_REGION, RegionBox, sobol_states
from ripjax.search.space import DEFAULT_BOX, DesignBox, poles_to_theta, theta_to_poles
from ripjax.sharding import use_all_cpu_cores

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from ..params import Params

__all__ = [
    "FAIL_ANGLE",
    "Category",
    "categories",
    "DEFAULT_BOX",
    "DEFAULT_REGION",
    "DesignBox",
    "IdealProblem",
    "RegionBox",
    "SearchSettings",
    "SearchState",
    "axis_reach",
    "evaluate_starts",
    "gain_from_theta",
    "make_value_and_grad",
    "settling_time",
    "settling_seconds",
    "poles_to_theta",
    "reach_line",
    "reach_from_held",
    "resolve_poles",
    "run_gradient",
    "sobol_states",
    "theta_to_poles",
    "trajectory",
    "use_all_cpu_cores",
    "verdicts",
]

def evaluate_starts(K: ArrayLike, X: ArrayLike, *, params: Params = ripjax.PAPER_PARAMS, u_max: float | None = None,
                    t_final: float = 5.0, dt: float = 1e-3) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(held, caught, mp)`` for every start of ``X`` (N, 4) under ``u = -K x``: one batched call of the
    library's :func:`ripjax.metrics.verdicts` (the same definitions as everywhere else)."""
    v = verdicts(K, np.asarray(X), params=params, t_final=t_final, dt=dt, u_max=u_max)
    return v.held, v.caught, np.asarray(v.mp, dtype=float)


def reach_line(axis: int, d_max: float, resolution: float) -> tuple[np.ndarray, np.ndarray]:
    """The starts that :func:`axis_reach` uses: ``(d (n+1,), X (2n+2, 4))`` for ``+d`` then ``-d``."""
    n = int(np.ceil(d_max / resolution))
    d = np.linspace(0.0, d_max, n + 1)
    X = np.zeros((2 * (n + 1), 4))
    X[: n + 1, axis] = d
    X[n + 1 :, axis] = -d
    return d, X


def reach_from_held(d: ArrayLike, held: ArrayLike) -> float:
    """Largest ``d`` with every start ``+/- d' e_axis``, ``d' <= d``, held (as :func:`axis_reach`)."""
    held = np.asarray(held, dtype=bool)
    n1 = len(d)
    ok = held[:n1] & held[n1:]
    if ok.all():
        return float(d[-1])
    first_bad = int(np.argmin(ok))
    return float(d[first_bad - 1]) if first_bad > 0 else 0.0


def trajectory(K: ArrayLike, x0: ArrayLike, *, params: Params = ripjax.PAPER_PARAMS, u_max: float | None = None,
               t_final: float = 5.0, dt: float = 1e-3) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(t, x (T, 4), u (T,))`` as numpy arrays, from the public :func:`ripjax.simulate`."""
    tr = ripjax.simulate(K, np.asarray(x0, dtype=float), params=params, t_final=t_final, dt=dt, u_max=u_max)
    return np.asarray(tr.t, dtype=float), np.asarray(tr.x, dtype=float), np.asarray(tr.u, dtype=float)
