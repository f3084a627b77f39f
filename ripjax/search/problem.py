"""The region of initial states the controller should catch, and its measures.

Default region (configurable): the 4-D box ``x1 in [-pi, pi]``, ``x2 in [-pi/2, pi/2]``,
``x3 in [-5, 5]``, ``x4 in [-10, 10]`` (rad, rad/s).  For a gain ``K``, :func:`measures` reports on a
scrambled Sobol validation set (2^14 states by default, seed 0; the search trains on a different
scramble) the fractions **held** (MP < pi over t_f) and **caught** (held and settled at t_f, see
:mod:`ripjax.metrics`), the reaches along x1 and x2 for both criteria (the paper's experiments
generalised: the largest ``d`` with every start ``+/- d' e_axis``, ``d' <= d``, held or caught), and
for the caught starts the peak voltage, the arm travel and the 2 % settling time.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from .._checks import positive_float
from ..metrics import DEFAULT_SETTLE, SettleTolerance, axis_grid, reach_from_mask, verdicts
from ..params import PAPER_PARAMS, Params
from ..states import DEFAULT_REGION, RegionBox, sobol_states

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

__all__ = ["RegionBox", "DEFAULT_REGION", "sobol_states", "measures", "axis_reaches", "format_reach"]


def _percentiles(values) -> dict | None:
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return None
    p50, p90 = np.percentile(v, [50, 90])
    return {"p50": float(p50), "p90": float(p90), "max": float(v.max())}


def _reaches(d, held, caught) -> dict:
    n = d.size
    return {name: reach_from_mask(ok[:n], ok[n:], d) for name, ok in (("held", held), ("caught", caught))}


def axis_reaches(K: ArrayLike, axis: str, d_max: float, *, resolution: float = 1e-3, **kw: Any) -> dict:
    """Reach along ``axis`` for both criteria from one batch of runs: ``{"held": d, "caught": d}``.

    ``d`` is the largest ``d`` with every start ``+/- d' e_axis``, ``d' <= d``, held (or caught) on a grid
    of spacing ``resolution``; ``d == d_max`` means *at least* ``d_max`` (the searched limit).
    ``kw`` goes to :func:`ripjax.metrics.verdicts`.
    """
    d, x0 = axis_grid(axis, d_max, resolution)
    v = verdicts(K, x0, **kw)
    return _reaches(d, v.held, v.caught)


def measures(
    K: ArrayLike,
    *,
    u_max: float | None = None,
    params: Params = PAPER_PARAMS,
    states: ArrayLike | None = None,
    n_validation: int = 2**14,
    region: RegionBox = DEFAULT_REGION,
    t_final: float = 5.0,
    dt: float = 1e-3,
    reach_resolution: float = 1e-3,
    settle: SettleTolerance = DEFAULT_SETTLE,
    arm_limit: float | None = None,
) -> dict:

    """The measures of a gain ``K`` on the validation set (see the module docstring).

    Returns a dict: ``held`` and ``caught`` (fractions of the validation states; ``fraction`` is
    ``held``, the name the MP-optimal results were stored under), ``reach_x2_held``,
    ``reach_x2_caught``, ``reach_x1_held``, ``reach_x1_caught`` (rad; ``reach_limit_x1/x2`` is the
    searched limit: a reach equal to it means "at least"), and over the *caught* starts the
    percentiles ``{p50, p90, max}`` of ``peak_u_V``, ``arm_travel_rad`` and ``settling_time_s``
    (2 % band), with ``not_settled_2pct``: the share of caught starts still outside the 2 % band
    at t_f.  ``reach_x2``/``reach_x1`` repeat the held reaches (the MP-optimal results' names).
    """
    X = sobol_states(n_validation, region, seed=0) if states is None else np.asarray(states)
    reach_resolution = positive_float("reach_resolution", reach_resolution)
    d2, x2 = axis_grid("x2", float(region.upper[1]), reach_resolution)
    d1, x1 = axis_grid("x1", float(region.upper[0]), reach_resolution)
    # one batch, one compiled kernel: the validation states and both axis sweeps together
    allv = verdicts(K, np.concatenate([X, x2, x1]), params=params, t_final=t_final, dt=dt, u_max=u_max,
                    settle=settle, arm_limit=arm_limit)
    n, m = X.shape[0], x2.shape[0]
    v = type(allv)(*(a[:n] for a in allv))
    r2 = _reaches(d2, allv.held[n : n + m], allv.caught[n : n + m])
    r1 = _reaches(d1, allv.held[n + m :], allv.caught[n + m :])
    c = v.caught
    return {
        "held": float(np.mean(v.held)),
        "caught": float(np.mean(c)),
        "fraction": float(np.mean(v.held)),
        "settled": float(np.mean(v.settled)),
        "reach_x2_held": r2["held"],
        "reach_x2_caught": r2["caught"],
        "reach_x1_held": r1["held"],
        "reach_x1_caught": r1["caught"],
        "reach_x2": r2["held"],
        "reach_x1": r1["held"],
        "reach_limit_x2": float(region.upper[1]),
        "reach_limit_x1": float(region.upper[0]),
        "peak_u_V": _percentiles(v.peak_u[c]),
        "arm_travel_rad": _percentiles(v.arm_travel[c]),
        "settling_time_s": _percentiles(v.settling_time[c]),
        "not_settled_2pct": float(np.mean(np.isnan(v.settling_time[c]))) if c.any() else None,
        "n_validation": int(X.shape[0]),
        "t_final": float(t_final),
        "u_max": u_max,
        "arm_limit": arm_limit,
        "settle_tolerance": settle.to_dict(),
    }


def format_reach(value: float, limit: float) -> str:
    """``"1.234"``, or ``">= 1.571 (the searched limit)"`` when the reach hit the searched range."""
    return f"≥ {limit:.3f} (the searched limit)" if value >= limit - 1e-12 else f"{value:.3f}"
