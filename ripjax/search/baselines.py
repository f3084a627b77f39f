"""Zeroth-order baselines over the same ``theta`` space and box: random search and CMA-ES (``cma``).

Each candidate is scored by the *hard* training objective (the held or caught fraction of the training
states of the gradient search, with the true clipped loop: ``SearchSettings.objective``), so all methods
see the same data and the same goal; the
best candidate's validation fraction is recorded for the curves (outside the timed budget, as for the
gradient search).  The budget is a number of evaluations (deterministic), with an optional
wall-clock cap ``budget_s``.
"""

from __future__ import annotations

import sys
import time

import jax.numpy as jnp
import numpy as np

from ..errors import InputError
from ..linearize import linearize
from .gradient import SearchSettings, gain_from_theta, hard_objective, initial_theta
from .problem import measures, sobol_states
from .space import theta_to_poles

__all__ = ["run_baseline", "METHODS"]

METHODS = ("random", "cmaes")


def run_baseline(method: str, settings: SearchSettings, budget_s: float | None = None, *,
                 evaluations: int | None = None, eval_every: int = 5, popsize: int = 8, sigma0: float = 0.5,
                 final_measures: bool = True, progress: bool = False, eval_every_s: float | None = None) -> dict:
    """Run ``method`` ("random" or "cmaes"); returns the result dict.

    The budget is ``evaluations``: at most that many scored candidates (the start counts as one, then
    whole generations of ``popsize``), deterministic.  ``budget_s`` is an optional wall-clock cap (alone,
    the only budget): the run stops after the generation that takes it past ``budget_s`` seconds, not
    counting the start's evaluation (which compiles).  The best candidate's validation fraction is
    recorded every ``eval_every`` generations and at the end (outside the timed budget).
    ``result["improved"]`` is ``False`` when the result is the start.  ``eval_every_s`` is accepted for
    old callers and ignored (the curve is recorded by generations, so it does not depend on the machine).
    """
    if method not in METHODS:
        raise InputError(f"method must be one of {METHODS}, got {method!r}")
    if evaluations is None and budget_s is None:
        raise InputError("give evaluations (a whole number >= 1) or budget_s (seconds), or both")
    if evaluations is not None and (isinstance(evaluations, bool) or not isinstance(evaluations, int | np.integer)
                                    or evaluations < 1):
        raise InputError(f"evaluations must be a whole number >= 1, got {evaluations!r}")
    if budget_s is not None and not (isinstance(budget_s, int | float) and budget_s > 0):
        raise InputError(f"budget_s must be > 0, got {budget_s!r}")
    for name, v in (("eval_every", eval_every), ("popsize", popsize)):
        if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 1:
            raise InputError(f"{name} must be a whole number >= 1, got {v!r}")
    s = settings
    dtype = jnp.result_type(float)
    X = jnp.asarray(sobol_states(s.n_train, s.region, seed=s.train_seed), dtype)
    V = jnp.asarray(sobol_states(s.n_validation, s.region, seed=0), dtype)
    lin = linearize(s.params)
    rng = np.random.default_rng(s.seed)

    def score(theta, data):
        return hard_objective(gain_from_theta(jnp.asarray(theta, dtype), s.params, s.box, lin), data, s)

    # the same start as the gradient search (for "random" its best-of-draws is computed again here)
    if progress:
        print(f"{method}: scoring the start on {s.n_train} training and {s.n_validation} validation states "
              "(compiles first)", file=sys.stderr, flush=True)
    t_start = time.perf_counter()
    theta0 = initial_theta(s.init, s.seed, s.box, score=lambda t: score(t, X))
    best_theta, best = theta0, score(theta0, X)
    start_score = best
    wall = time.perf_counter() - t_start
    history = [{"evals": 1, "generation": 0, "wall_s": wall, "train_hard": best, "validation": score(theta0, V)}]
    es = None
    if method == "cmaes":
        import cma

        es = cma.CMAEvolutionStrategy(list(theta0), sigma0, {"popsize": popsize, "seed": s.seed + 1, "verbose": -9})
    evals, gen, capped, stopped_by = 1, 0, 0.0, "evaluations"
    while True:
        if evaluations is not None and evals + popsize > evaluations:
            break
        if budget_s is not None and capped >= budget_s:
            stopped_by = "budget_s"
            break
        t0 = time.perf_counter()
        if es is None:
            cands = rng.uniform(-np.pi / 2, np.pi / 2, size=(popsize, 4))
        else:
            cands = np.asarray(es.ask())
        scores = [score(c, X) for c in cands]
        if es is not None:
            es.tell(list(cands), [-v for v in scores])
        k = int(np.argmax(scores))
        if scores[k] > best:
            best, best_theta = scores[k], cands[k]
        evals += len(cands)
        gen += 1
        dt_gen = time.perf_counter() - t0
        wall += dt_gen
        capped += dt_gen
        last = ((evaluations is not None and evals + popsize > evaluations)
                or (budget_s is not None and capped >= budget_s))
        if gen % eval_every == 0 or last:
            history.append({"evals": evals, "generation": gen, "wall_s": wall, "train_hard": best,
                            "validation": score(best_theta, V)})
            if progress:
                print(f"{method}: {evals} evals ({wall:.0f} s): best train {s.objective} {best:.3f}, "
                      f"its validation {s.objective} {history[-1]['validation']:.3f}", file=sys.stderr, flush=True)
    K = gain_from_theta(jnp.asarray(best_theta, dtype), s.params, s.box, lin)
    result = {
        "method": {"random": "random search", "cmaes": "CMA-ES"}[method],
        "budget_s": budget_s,
        "evaluations": evaluations,
        "stopped_by": stopped_by,
        "wall_s": wall,
        "evals": evals,
        "chosen_by": f"training {s.objective} (hard fraction of the {s.n_train} training states)",
        "improved": bool(best > start_score),
        "start_train_hard": start_score,
        "theta": np.asarray(best_theta).tolist(),
        "poles": [[float(p.real), float(p.imag)] for p in theta_to_poles(np.asarray(best_theta), s.box)],
        "K": np.asarray(K, dtype=float).tolist(),
        "u_max": s.u_max,
        "objective": s.objective,
        "train_hard": best,
        "history": history,
    }
    if final_measures:
        if progress:
            print(f"{method}: measuring the result on {s.n_validation} validation states, reaches and settling",
                  file=sys.stderr, flush=True)
        result["measures"] = measures(K, u_max=s.u_max, params=s.params, n_validation=s.n_validation,
                                      region=s.region, t_final=s.t_final, dt=s.dt, settle=s.settle,
                                      arm_limit=s.arm_limit)
    return result
