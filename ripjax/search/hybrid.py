"""Gradient first, CMA-ES to finish: the search that reaches CMA-ES's level first (issue 22).

Two phases on one budget of **evaluation equivalents** (one equivalent = one rollout of every training
state; deterministic):

1. the gradient phase: ``gradient_steps`` steps of the population search (:mod:`ripjax.search.population`:
   Adam on the surrogate, each member on a fresh minibatch of ``batch`` training states a step, the
   hard training fraction every ``score_every`` steps);
2. CMA-ES (``sigma`` around the gradient phase's best iterate, ``popsize`` candidates a generation) on
   the hard training fraction, for the rest of the budget.

Why this split (measured, float32, 1024 training states, the ideal loop without a voltage limit): the
gradient climbs the steep part fast: from C2 (0.49) a minibatch of 64 states a step reaches 0.78 in 60
steps, whose cost is about 20 evaluations; CMA-ES needs about 60 evaluations for the same level.
Near the top the gradient stalls although the hard fraction still rises: on the pole-space segment
from where it stops (0.785) to CMA-ES's optimum (0.809) the hard fraction rises monotonically, its
central difference along the segment is +0.047 per unit theta-step on 2^14 held-out states, yet the
surrogate's gradient there is 1e-4 and points the other way (the surrogate at a sharp temperature is
flat between the few starts near the boundary; smoothed in theta it points away from the cliff next
to the optimum).  CMA-ES on the hard fraction finishes that last part.  The gradient phase's share of
the improvement is in the result (``gradient_share``); the issue counts a hybrid as a gradient method
only when it is most of it.

Cost accounting: a forward-mode gradient of one rollout counts ``grad_cost`` equivalents of a rollout
(4 tangents; measured 3.8x the hard rollout's time at 1024 states on 2 cores), so a gradient step of
``P`` members x ``B`` states costs ``grad_cost * P * B / n_train`` evaluations and a scoring ``P``.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import numpy as np

from .._checks import positive_float
from ..errors import InputError
from .driver import CMASampler, ZerothState, run_zeroth_order
from .gradient import IdealProblem, SearchSettings, initial_theta
from .population import PopulationConfig, member_starts, run_members
from .space import theta_to_poles

__all__ = ["HybridConfig", "DEFAULT_HYBRID", "gradient_phase_cost", "gradient_steps_within", "run_hybrid"]


@dataclass(frozen=True)
class HybridConfig:
    """The two phases: the ``population`` and its ``gradient_steps`` (fewer when they would cost more than
    ``max_share`` of the budget: :func:`gradient_steps_within`); CMA-ES's ``sigma`` and ``popsize``;
    ``grad_cost``, the rollout-equivalents of one forward-mode gradient rollout."""

    population: PopulationConfig = field(default_factory=lambda: PopulationConfig(
        members=1, batch=64, spread=0.0, prune=0.0, score_every=10))
    gradient_steps: int = 60
    sigma: float = 0.15
    popsize: int = 8
    grad_cost: float = 4.0
    max_share: float = 0.5

    def __post_init__(self):
        if not isinstance(self.population, PopulationConfig):
            raise InputError(f"population must be a PopulationConfig, got {type(self.population).__name__}")
        for name in ("gradient_steps", "popsize"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 1:
                raise InputError(f"{name} must be a whole number >= 1, got {v!r}")
        positive_float("sigma", self.sigma)
        positive_float("grad_cost", self.grad_cost)
        if not (isinstance(self.max_share, int | float) and 0.0 < self.max_share <= 1.0):
            raise InputError(f"max_share must be in (0, 1], got {self.max_share!r}")

    def to_dict(self) -> dict:
        d = asdict(self)
        d["population"] = self.population.to_dict()
        return d


DEFAULT_HYBRID = HybridConfig()


def gradient_phase_cost(config: HybridConfig, n_train: int, steps: int | None = None) -> float:
    """Evaluation equivalents of ``steps`` (default: all) gradient steps and their scorings."""
    steps = config.gradient_steps if steps is None else steps
    pop = config.population
    b = min(pop.batch, n_train)
    scorings = 1 + math.ceil(steps / pop.score_every)
    return config.grad_cost * steps * pop.members * b / n_train + scorings * pop.members


def gradient_steps_within(config: HybridConfig, n_train: int, evaluations: int) -> int:
    """The gradient phase's steps: ``config.gradient_steps``, or the most whose cost stays within
    ``config.max_share * evaluations`` (0 when not even one step fits)."""
    steps = config.gradient_steps
    while steps > 0 and gradient_phase_cost(config, n_train, steps) > config.max_share * evaluations:
        steps -= 1
    return steps


def run_hybrid(settings: SearchSettings, config: HybridConfig = DEFAULT_HYBRID, *, evaluations: int = 161,
               budget_s: float | None = None, final_measures: bool = True, progress: bool = False,
               record: Callable[[dict], None] | None = None, t_start: float | None = None) -> dict:
    """The two phases of the module docstring on the ideal loop of ``settings`` (its ``init``, training
    states, objective and learning rate; ``settings.steps`` is not used: the gradient phase has
    ``config.gradient_steps``), within ``evaluations`` evaluation equivalents.  ``budget_s``: an optional
    wall-clock cap on the CMA-ES phase.  ``record(entry)`` (outside the timed seconds) after every
    scoring of either phase with ``{"phase", "wall_s", "evals" (equivalents spent), "train_hard", "theta"}``
    (the best so far); ``t_start``: the ``perf_counter`` the wall-clock counts from (default: now).
    Returns the result dict (``run_search``'s keys, ``"method": "hybrid"``, the two phases' figures and
    ``gradient_share``)."""
    steps = _gradient_budget(settings, config, evaluations)
    s, pop = settings, config.population
    t_start = time.perf_counter() if t_start is None else t_start
    problem = IdealProblem(s, validate=False)
    theta0 = initial_theta(s.init, s.seed, s.box, score=problem.train_score)
    if progress:
        print(f"optimize: hybrid, {steps} gradient steps ({pop.members} x "
              f"{min(pop.batch, s.n_train)} states a step) then CMA-ES, {evaluations} evaluation equivalents of "
              f"{s.n_train} training states, from {s.init} (compiles first)", file=sys.stderr, flush=True)
    history: list = []
    run = _gradient_phase(problem, config, theta0, steps, t_start, history, record, progress)
    spent = gradient_phase_cost(config, s.n_train, steps)
    state, stopped_by = _cmaes_phase(problem, config, run, spent, evaluations, budget_s, record, progress)
    history.extend(state.history)
    theta_best = np.asarray(state.theta, float)
    K = problem.gain(theta_best)
    result = _result(s, config, run, state, stopped_by, theta_best, K, evaluations=evaluations, spent=spent,
                     budget_s=budget_s, history=history)
    if final_measures:
        result["measures"] = problem.announced_measures(K, progress)
    return result


def _gradient_budget(settings: SearchSettings, config: HybridConfig, evaluations) -> int:
    """The checks of :func:`run_hybrid`'s arguments and the gradient phase's steps (at least one, or refused)."""
    if isinstance(evaluations, bool) or not isinstance(evaluations, int | np.integer) or evaluations < 1:
        raise InputError(f"evaluations must be a whole number >= 1, got {evaluations!r}")
    if not isinstance(config, HybridConfig):
        raise InputError(f"config must be a HybridConfig, got {type(config).__name__}")
    s = settings
    steps = gradient_steps_within(config, s.n_train, evaluations)
    if steps < 1:
        raise InputError(f"evaluations ({evaluations}) are too few for the hybrid search: one gradient step and its "
                         f"scoring cost {gradient_phase_cost(config, s.n_train, 1):.1f} evaluation equivalents of "
                         f"{s.n_train} training states, and may take at most {config.max_share:g} of the budget")
    return steps


def _gradient_phase(problem: IdealProblem, config: HybridConfig, theta0, steps: int, t_start: float,
                    history: list, record, progress: bool) -> dict:
    """Phase 1: the population's ``steps`` gradient steps from ``theta0`` (:func:`run_members`); every scoring
    is appended to ``history`` (and passed to ``record``)."""
    s, pop = problem.settings, config.population

    def grad_record(entry):
        e = {"phase": "gradient", "step": entry["step"], "wall_s": entry["wall_s"],
             "evals": gradient_phase_cost(config, s.n_train, entry["step"]), "train_hard": entry["best_train_hard"],
             "theta": entry["best_theta"]}
        history.append(e)
        if record is not None:
            record(e)
        if progress:
            print(f"  gradient step {entry['step']}/{steps} ({entry['wall_s']:.0f} s): best train "
                  f"{s.objective} {entry['best_train_hard']:.4f}", file=sys.stderr, flush=True)

    return run_members(problem, member_starts(theta0, pop), pop, steps, record=grad_record,
                       t_start=t_start)


def _cmaes_phase(problem: IdealProblem, config: HybridConfig, run: dict, spent: float, evaluations: int,
                 budget_s, record, progress: bool):
    """Phase 2: CMA-ES from the gradient phase's best within the ``evaluations - spent`` left;
    ``(ZerothState, stopped_by)``."""
    s, g = problem.settings, run["best"]

    def cma_record(st: ZerothState):
        e = {"phase": "cmaes", "generation": st.generation, "wall_s": st.wall_s, "evals": spent + st.evals - 1,
             "train_hard": st.score, "theta": np.asarray(st.theta, float).tolist()}
        if record is not None:
            record(e)
        if progress:
            print(f"  cma-es {e['evals']:.0f}/{evaluations} evaluations ({st.wall_s:.0f} s): best train "
                  f"{s.objective} {st.score:.4f}", file=sys.stderr, flush=True)
        return e

    # the CMA-ES phase starts from the gradient's best, already scored: no evaluation for its start
    state = ZerothState.start(np.asarray(g["theta"]), (g["train_hard"], {}), run["wall_s"])
    sampler = CMASampler(np.asarray(g["theta"]), config.sigma, config.popsize, s.seed + 1)
    left = int(math.floor(evaluations - spent))
    return run_zeroth_order(problem, sampler, state, evaluations=left + 1, budget_s=budget_s, record=cma_record)


def _result(s: SearchSettings, config: HybridConfig, run: dict, state: ZerothState, stopped_by, theta_best, K, *,
            evaluations: int, spent: float, budget_s, history: list) -> dict:
    """The result dict of :func:`run_hybrid` (without the final measures)."""
    g = run["best"]
    start_score = run["history"][0]["scores"][0]
    final = state.score
    share = (g["train_hard"] - start_score) / (final - start_score) if final > start_score else None
    return {
        "method": "hybrid (population gradient, then CMA-ES)", "settings": s.to_dict(), "hybrid": config.to_dict(),
        "evaluations": evaluations, "evals": spent + state.evals - 1, "gradient_evals": spent,
        "gradient_steps": run["steps"], "stopped_by": stopped_by, "budget_s": budget_s,
        "wall_s": state.wall_s, "gradient_wall_s": run["wall_s"],
        "chosen_by": f"training {s.objective} (hard fraction of the {s.n_train} training states)",
        "improved": bool(final > start_score), "start_train_hard": start_score,
        "gradient_train_hard": g["train_hard"], "gradient_share": share, "theta": theta_best.tolist(),
        "poles": [[float(p.real), float(p.imag)] for p in theta_to_poles(theta_best, s.box)],
        "K": np.asarray(K, dtype=float).tolist(), "u_max": s.u_max, "objective": s.objective, "train_hard": final,
        "history": history,
    }
