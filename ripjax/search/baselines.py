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

import numpy as np

from ..errors import InputError
from .driver import CMASampler, RandomSampler, ZerothState, run_zeroth_order
from .gradient import IdealProblem, SearchSettings, hard_objective, initial_theta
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
    problem = IdealProblem(s, validate=False)

    # the same start as the gradient search (for "random" its best-of-draws is computed again here)
    if progress:
        print(f"{method}: scoring the start on {s.n_train} training and {s.n_validation} validation states "
              "(compiles first)", file=sys.stderr, flush=True)
    t_start = time.perf_counter()
    theta0 = initial_theta(s.init, s.seed, s.box, score=problem.train_score)
    state = ZerothState.start(theta0, problem.score(theta0), time.perf_counter() - t_start)

    def record(st: ZerothState) -> dict:
        return {"evals": st.evals, "generation": st.generation, "wall_s": st.wall_s, "train_hard": st.score,
                "validation": hard_objective(problem.gain(st.theta), problem.V, s)}

    def report(st: ZerothState):
        print(f"{method}: {st.evals} evals ({st.wall_s:.0f} s): best train {s.objective} {st.score:.3f}, "
              f"its validation {s.objective} {st.history[-1]['validation']:.3f}", file=sys.stderr, flush=True)

    state = state._replace(history=[record(state)])
    sampler = (RandomSampler(popsize, s.seed) if method == "random"
               else CMASampler(theta0, sigma0, popsize, s.seed + 1))
    state, stopped_by = run_zeroth_order(problem, sampler, state, evaluations=evaluations, budget_s=budget_s,
                                         record_every=eval_every, record=record, progress=report if progress else None)
    K = problem.gain(state.theta)
    result = {
        "method": {"random": "random search", "cmaes": "CMA-ES"}[method],
        "budget_s": budget_s,
        "evaluations": evaluations,
        "stopped_by": stopped_by,
        "wall_s": state.wall_s,
        "evals": state.evals,
        "chosen_by": f"training {s.objective} (hard fraction of the {s.n_train} training states)",
        "improved": bool(state.score > state.start_score),
        "start_train_hard": state.start_score,
        "theta": np.asarray(state.theta).tolist(),
        "poles": [[float(p.real), float(p.imag)] for p in theta_to_poles(np.asarray(state.theta), s.box)],
        "K": np.asarray(K, dtype=float).tolist(),
        "u_max": s.u_max,
        "objective": s.objective,
        "train_hard": state.score,
        "history": state.history,
    }
    if final_measures:
        result["measures"] = problem.announced_measures(K, progress, method)
    return result
