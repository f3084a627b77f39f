"""The derivative-free comparison of issue 21: CMA-ES on the fit's own residual, from the same start.

:func:`fit_cmaes` minimises exactly what :func:`ripjax.identify.fit.fit` minimises -- ``|r_y|^2 + |r_c|^2`` of
:func:`ripjax.identify.fit.residuals` over the dimensionless coordinates ``z`` and every segment's start
``X0`` -- from the same start (``z = 0``, the data's ``X0`` guesses), with the ``cma`` package (its default
population ``4 + 3 ln n``), until a wall-clock budget is spent.  The initial step sizes are per unknown:
``sigma_z`` for the coordinates (0.1: 10 % of the template), ``sigma_angle`` (rad) and ``sigma_rate`` (rad/s)
for the starts.  Every evaluation is one forward simulation of all segments (compiled once before the clock
starts).  The history records the best cost against the elapsed time, for the figure that puts both fits on one
axis.
"""

from __future__ import annotations

import math
import time

import numpy as np

from .shooting import Problem, residuals

__all__ = ["fit_cmaes"]


def _cost(problem: Problem, v, p) -> float:
    ry, rc = residuals(problem, v[:p], v[p:].reshape(-1, 4))
    c = float(np.sum(ry**2) + np.sum(rc**2))
    return c if math.isfinite(c) else 1e300


def fit_cmaes(problem: Problem, budget_s: float, *, seed: int = 0, sigma_z: float = 0.1, sigma_angle: float = 2e-3,
              sigma_rate: float = 0.1, popsize: int | None = None) -> dict:
    """CMA-ES on the fit's residual for ``budget_s`` seconds of wall-clock (after one compiling evaluation).

    Returns ``{"z", "X0", "cost", "evaluations", "generations", "seconds" (list), "best_cost" (list, the best
    cost at those times), "wall_s"}``.
    """
    import cma

    p = len(problem.coords.names)
    S = problem.X0.shape[0]
    v0 = np.concatenate([np.zeros(p), problem.X0.ravel()])
    stds = np.concatenate([np.full(p, sigma_z), np.tile([sigma_angle, sigma_angle, sigma_rate, sigma_rate], S)])
    best = _cost(problem, v0, p)  # compiles the forward model before the clock starts
    opts = {"CMA_stds": stds.tolist(), "seed": int(seed) + 1, "verbose": -9}
    if popsize is not None:
        opts["popsize"] = int(popsize)
    es = cma.CMAEvolutionStrategy(v0.tolist(), 1.0, opts)
    t0 = time.perf_counter()
    seconds, curve, evals, gens, best_v = [0.0], [best], 1, 0, v0
    while time.perf_counter() - t0 < budget_s and not es.stop():
        xs = es.ask()
        fs = [_cost(problem, np.asarray(x), p) for x in xs]
        es.tell(xs, fs)
        evals += len(xs)
        gens += 1
        k = int(np.argmin(fs))
        if fs[k] < best:
            best, best_v = fs[k], np.asarray(xs[k])
        seconds.append(time.perf_counter() - t0)
        curve.append(best)
    return {"z": best_v[:p], "X0": best_v[p:].reshape(-1, 4), "cost": best, "evaluations": evals, "generations": gens,
            "seconds": seconds, "best_cost": curve, "wall_s": time.perf_counter() - t0}
