"""Robust measures of a gain on a rig: the caught fraction over plants drawn within the rig's tolerance,
and which parameter's tolerance matters (on the state sets of :mod:`ripjax.states`).

Measures over Sobol sets and sampled plants, so they live in the search layer beside the search's own
measures (issue 19, item 3), on top of the rig's loop in core (:func:`ripjax.rig.rig_verdicts`).  For
``M`` plants ``p_m`` drawn within the tolerance and the states ``X``:
``caught(p_m) = mean_x caught(x, p_m)``; :func:`rig_measures` reports their mean, minimum and 10 %
quantile; :func:`rig_sensitivity` the caught fraction with one parameter at ``(1 -/+ tol)`` times
nominal and ``drop = caught(nominal) - min(low, high)``.  Also ``ripjax.rig_measures`` and
``ripjax.rig_sensitivity``."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from ..errors import InputError
from ..metrics import DEFAULT_SETTLE, SettleTolerance, verdicts
from ..params import PAPER_PARAMS, Params
from ..rig.loop import is_batched, rig_verdicts
from ..rig.profile import DEFAULT_RIG, RigProfile, sample_plants, tolerant_fields
from ..states import sobol_states

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

__all__ = ["rig_measures", "rig_sensitivity"]


def rig_measures(K: ArrayLike, rig: RigProfile = DEFAULT_RIG, *, M: int = 16, seed: int = 0, n_states: int = 4096,
                 x0: ArrayLike | None = None, t_final: float = 5.0, dt: float = 1e-3,
                 settle: SettleTolerance = DEFAULT_SETTLE, params: Params = PAPER_PARAMS) -> dict:
    """Robust measures of ``K`` (designed on the nominal plant): the caught fraction on the rig over ``M``
    plants drawn within ``rig.tolerance`` (``seed``): mean, worst plant, 10 % quantile over plants; the
    nominal plant on the rig; and the ideal continuous loop (nominal plant, ``u_max`` of the rig) for
    reference.  States: ``x0``, or ``n_states`` Sobol states (seed 0) of the search's validation box.
    ``params``: the nominal plant (one :class:`~ripjax.params.Params`, Table 1 by default): the plants are
    drawn around it, and the nominal-plant and ideal-loop measures run on it."""
    if not isinstance(params, Params) or is_batched(params):
        raise InputError("rig_measures: params must be one nominal plant (a ripjax.Params of scalars), got "
                         f"{type(params).__name__}{' (a batch)' if isinstance(params, Params) else ''}")
    X = sobol_states(n_states) if x0 is None else np.asarray(x0, dtype=np.float64)
    plants = sample_plants(M, rig.tolerance_map(), seed, nominal=params)
    per_plant = rig_verdicts(K, X, rig=rig, params=plants, t_final=t_final, dt=dt, settle=settle).caught
    frac = per_plant.reshape(M, -1).mean(axis=1)
    nominal = rig_verdicts(K, X, rig=rig, params=params, t_final=t_final, dt=dt, settle=settle).caught.mean()
    ideal = verdicts(K, X, params=params, t_final=t_final, dt=dt,
                     u_max=None if math.isinf(rig.u_max) else rig.u_max, settle=settle)
    return {
        "caught_mean": float(frac.mean()),
        "caught_worst": float(frac.min()),
        "caught_q10": float(np.quantile(frac, 0.10)),
        "caught_nominal_rig": float(nominal),
        "caught_ideal": float(ideal.caught.mean()),
        "held_ideal": float(ideal.held.mean()),
        "caught_per_plant": frac.tolist(),
        "M": int(M), "seed": int(seed), "n_states": int(len(X)), "t_final": float(t_final), "dt": float(dt),
        "rig": rig.to_dict(),
    }


def rig_sensitivity(K: ArrayLike, rig: RigProfile = DEFAULT_RIG, *, n_states: int = 4096, x0: ArrayLike | None = None,
                    t_final: float = 5.0, dt: float = 1e-3, params: Params = PAPER_PARAMS,
                    settle: SettleTolerance = DEFAULT_SETTLE) -> dict:

    """Which tolerance matters: the caught fraction on the rig with one parameter at a time at either end
    of its tolerance (``(1 - tol)`` and ``(1 + tol)`` times nominal, every other parameter nominal).

    Returns ``{"nominal": caught on the nominal plant, "fields": {name: {"low": ..., "high": ...,
    "drop": nominal - min(low, high)}}, "ranking": names by drop, largest first, ...}``.  All
    ``2 * len(TOLERANT_FIELDS) + 1`` plants run in one batched call."""
    X = sobol_states(n_states) if x0 is None else np.asarray(x0, dtype=np.float64)
    if not isinstance(params, Params):
        raise InputError(f"params must be a ripjax.Params (the nominal plant), got {type(params).__name__}")
    tol = rig.tolerance
    fields_ = tolerant_fields(params.model)
    nom = {k: float(getattr(params, k)) for k in params.keys()}
    rows = [dict(nom)]
    for k in fields_:
        for f in (1.0 - rig.tolerance_of(k), 1.0 + rig.tolerance_of(k)):
            rows.append({**nom, k: nom[k] * f})
    for r in rows:
        Params(**r, model=params.model)  # each plant valid on its own
    plants = Params.tree_unflatten(params.model, [np.array([r[k] for r in rows]) for k in params.keys()])
    caught = rig_verdicts(K, X, rig=rig, params=plants, t_final=t_final, dt=dt, settle=settle).caught
    frac = caught.reshape(len(rows), -1).mean(axis=1)
    nominal = float(frac[0])
    fields = {}
    for j, k in enumerate(fields_):
        lo, hi = float(frac[1 + 2 * j]), float(frac[2 + 2 * j])
        fields[k] = {"low": lo, "high": hi, "drop": nominal - min(lo, hi)}
    ranking = sorted(fields, key=lambda k: -fields[k]["drop"])
    return {"nominal": nominal, "fields": fields, "ranking": ranking, "tolerance": tol, "n_states": int(len(X)),
            "t_final": float(t_final), "dt": float(dt), "rig": rig.to_dict()}
