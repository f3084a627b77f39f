"""A population of gradient searches in one compiled call, the losers pruned (issue 22).

Why: on the caught objective one gradient search stops in a local optimum of the surrogate, not at a
biased copy of the hard optimum.  Measured (float32, 1024 training states, the ideal loop): at the end of
the single Adam search from C2 (held-out caught 0.775) the surrogate at its final temperatures is 0.774
and its gradient is ~1e-4; at CMA-ES's result (0.805) the same surrogate is *higher*, 0.799, with a
gradient of ~0.07.  So the surrogate ranks the two designs as the hard fraction does; what one search
lacks is a way out of its basin.

The search: ``P`` members ``theta_i`` (member 0 at the start, the others drawn around it,
``theta_0 + spread * N(0, I)``), each an Adam ascent on the surrogate of
:func:`ripjax.search.gradient.surrogate_jacobian` with its own temperatures (the schedule's, times
``temperature_scales[i % len]``) and its own minibatch of ``batch`` training states per step (drawn
without replacement, seeded by ``(seed, member id, step)``).  The ``P`` derivatives are one
``jax.vmap`` of the single-member derivative, so one step of ``P`` members on ``batch`` states costs one
compiled call over ``P * batch`` rollouts (the cost of one single search on that many states).  Adam
is elementwise, so Adam on the ``(P, 4)`` array is ``P`` independent Adams: with pruning off the
population equals ``P`` independent single searches (tested).

Every ``score_every`` steps each member's *hard* training fraction (all training states, the true
clipped loop) is measured; the best scored iterate is the result (ties keep the earlier), so, as for
every search here, nothing is chosen on validation data.  Then the worst ``prune`` share of the members
is replaced by copies of the best (their ``theta`` and Adam moments; a copy keeps its slot's
temperatures and minibatch stream, so it does not retrace its parent's path).

The loop is the one gradient driver, :func:`ripjax.search.driver.run_gradient` (optax Adam), on
:class:`PopulationProblem`, whose iterate is the ``(P, 4)`` array: the driver scores the start too
(``score_start``), keeps the winning member's id and row as the best (``best_of``) and calls the pruning
after each scoring (``after_score``, which returns the pruned state).

Budget: ``steps`` population steps (deterministic); ``budget_s`` an optional wall-clock cap, the
driver's: the seconds of this call's steps (their scorings, pruning and ``record`` included) not
counting the first step (which compiles); on such a stop the last iterate is scored too
(``score_on_stop``).  The reported ``wall_s`` is not the driver's timed seconds but, as before, the
seconds from ``t_start`` (the caller's start: :func:`run_population` counts building the problem and
choosing the start) to the end, less the time spent in ``record``.
"""

from __future__ import annotations

import functools
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass

import jax
import jax.numpy as jnp
import numpy as np
import optax

from .._checks import positive_float
from ..errors import InputError
from .driver import SearchState, Step, run_gradient
from .gradient import IdealProblem, SearchSettings, initial_theta, robust_mean_gradient, surrogate_jacobian
from .ideal import kernel_settings
from .space import theta_to_poles

__all__ = ["PopulationConfig", "DEFAULT_POPULATION", "member_batches", "population_value_and_grad", "PopulationProblem",
           "prune_members", "run_members", "run_population"]


def _whole(name, v, lo):
    if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < lo:
        raise InputError(f"{name} must be a whole number >= {lo}, got {v!r}")


@dataclass(frozen=True)
class PopulationConfig:
    """The population: ``members`` searches, ``batch`` training states per member and step, starts drawn
    with ``spread`` (theta units) around the start, temperatures scaled by ``temperature_scales`` (cycled
    over the members), hard scores every ``score_every`` steps after which the worst ``prune`` share
    is replaced by copies of the best, and the ``seed`` of the starts and minibatches."""

    members: int = 8
    batch: int = 128
    spread: float = 0.5
    temperature_scales: tuple = (1.0,)
    score_every: int = 5
    prune: float = 0.5
    seed: int = 0

    def __post_init__(self):
        _whole("members", self.members, 1)
        _whole("batch", self.batch, 1)
        _whole("score_every", self.score_every, 1)
        _whole("seed", self.seed, 0)
        if not (isinstance(self.spread, int | float) and np.isfinite(self.spread) and self.spread >= 0):
            raise InputError(f"spread must be a number >= 0, got {self.spread!r}")
        if not (isinstance(self.prune, int | float) and 0.0 <= self.prune < 1.0):
            raise InputError(f"prune must be in [0, 1), got {self.prune!r}")
        scales = tuple(self.temperature_scales)
        if not scales:
            raise InputError("temperature_scales needs at least one value")
        object.__setattr__(self, "temperature_scales",
                           tuple(positive_float("temperature_scales", v) for v in scales))

    def to_dict(self) -> dict:
        d = asdict(self)
        d["temperature_scales"] = list(self.temperature_scales)
        return d


DEFAULT_POPULATION = PopulationConfig()


def member_batches(n_train: int, batch: int, seed: int, ids, step: int) -> np.ndarray:
    """``(len(ids), min(batch, n_train))`` indices of the training states member ``ids[i]`` uses at
    ``step``: all of them (in order) when ``batch >= n_train``, else a draw without replacement seeded
    by ``(seed, id, step)`` (so a member's stream does not depend on the others)."""
    if batch >= n_train:
        return np.tile(np.arange(n_train), (len(ids), 1))
    return np.stack([np.random.default_rng([seed, int(i), int(step)]).choice(n_train, batch, replace=False)
                     for i in ids])


def population_value_and_grad(settings: SearchSettings):
    """``f(thetas (P, 4), temps (P, 3), idx (P, B), X (N, 4)) -> (grads (P, 4), surrogates (P,))``, jitted:
    :func:`ripjax.search.gradient.make_value_and_grad`'s clipped forward-mode gradient, vmapped over the
    members, member ``i`` on the states ``X[idx[i]]`` with its ``(tau, width, softness)``; one per
    :func:`~ripjax.search.ideal.kernel_settings` and precision (later populations reuse its trace)."""
    return _population_kernel(kernel_settings(settings), jnp.result_type(float))


@functools.lru_cache(maxsize=16)
def _population_kernel(settings: SearchSettings, dtype):
    jac = surrogate_jacobian(settings)
    q = settings.grad_clip_quantile

    def one(theta, temps, idx, X):
        J, (sur, _) = jac(theta, temps[0], temps[1], temps[2], X[idx])
        return robust_mean_gradient(J, q), sur

    return jax.jit(jax.vmap(one, in_axes=(0, 0, 0, None)))


def _copy_rows(tree, src, dst):
    """Rows ``dst`` of every (P, ...) leaf of ``tree`` replaced by rows ``src`` (scalars kept)."""
    def f(a):
        a = jnp.asarray(a)
        return a.at[dst].set(a[src]) if a.ndim >= 1 else a

    return jax.tree_util.tree_map(f, tree)


def prune_members(state: SearchState, scores, share: float) -> SearchState:
    """``state`` with its worst ``share`` of members (by ``scores``, a tie counting the later member as the
    worse) replaced by copies of the best ones: their rows of ``theta`` and of the optimiser's moments."""
    P = len(scores)
    n_rep = int(share * P)
    if not n_rep:
        return state
    order = np.argsort(-np.asarray(scores), kind="stable")
    src, dst = order[:n_rep], order[P - n_rep:][::-1]  # best -> worst
    return state._replace(theta=_copy_rows(state.theta, src, dst), opt_state=_copy_rows(state.opt_state, src, dst))


class PopulationProblem:
    """The population as a :class:`~ripjax.search.driver.GradientProblem` on ``(P, 4)`` iterates: member
    ``i`` (stream ``ids[i]``) at step ``k`` has the schedule's temperatures at the share ``fraction`` of the
    run times its scale, and its minibatch (:func:`member_batches`); ``temperatures`` returns both, one
    PyTree ``(temps (P, 3), idx (P, B))``.  ``score`` is the best member's hard training fraction, with
    ``{"scores" (P,), "member" (its id), "theta" (its row)}``."""

    def __init__(self, problem: IdealProblem, config: PopulationConfig, ids, vg=None):
        self.problem, self.config, self.ids = problem, config, np.asarray(ids)
        scales = config.temperature_scales
        self.scales = np.asarray([scales[int(i) % len(scales)] for i in self.ids])
        self.vg = population_value_and_grad(problem.settings) if vg is None else vg

    def temperatures(self, k: int, fraction: float | None):
        s, cfg = self.problem.settings, self.config
        base = np.asarray(s.schedule(int(round((fraction or 0.0) * (s.steps - 1)))), float)
        temps = jnp.asarray(base[None, :] * self.scales[:, None], self.problem.dtype)
        idx = jnp.asarray(member_batches(int(self.problem.X.shape[0]), cfg.batch, cfg.seed, self.ids, k))
        return temps, idx

    def value_and_grad(self, thetas, temperatures):
        temps, idx = temperatures
        return self.vg(thetas, temps, idx, self.problem.X)

    def score(self, thetas):
        th = np.asarray(thetas, np.float64)
        scores = np.array([self.problem.train_score(t) for t in th])
        i = int(np.argmax(scores))  # the first of the best
        return float(scores[i]), {"scores": scores, "member": int(self.ids[i]), "theta": th[i].tolist()}


def _member_best(theta, scored) -> dict:
    """What the population's best keeps: the winning member's id and row (not the whole population)."""
    return {"member": scored[1]["member"], "theta": scored[1]["theta"]}


def run_members(problem: IdealProblem, starts, config: PopulationConfig, steps: int, *, ids=None, vg=None,
                budget_s: float | None = None, record: Callable[[dict], None] | None = None,
                t_start: float | None = None) -> dict:
    """The population loop from the members' ``starts`` (P, 4); ``ids`` name their minibatch streams
    (default ``0..P-1``).  Returns ``{"best": {"step", "member", "train_hard", "theta"}, "thetas" (final),
    "steps", "stopped_by", "wall_s", "scores" (the last scoring's, per member), "history"}``.

    ``record(entry)`` is called after each scoring with ``{"step", "wall_s", "scores", "best_train_hard",
    "best_theta"}``; its own time is not counted (the caller may measure validation data in it).
    ``t_start``: the ``perf_counter`` the wall-clock counts from (default: now).  The loop is
    :func:`ripjax.search.driver.run_gradient` (optax Adam) on :class:`PopulationProblem`: the start and,
    on a ``budget_s`` stop, the last iterate scored too; after each scoring :func:`prune_members`."""
    t_start = time.perf_counter() if t_start is None else t_start
    thetas = jnp.asarray(np.atleast_2d(np.asarray(starts, float)), problem.dtype)
    pop = PopulationProblem(problem, config, np.arange(thetas.shape[0]) if ids is None else ids, vg)
    opt = optax.adam(problem.settings.lr)
    excluded = [0.0]  # seconds spent in record (not the search's)

    def after_score(step: Step) -> SearchState:
        state = prune_members(step.state, step.scored[1]["scores"], config.prune)
        entry = {"step": step.scored_step, "wall_s": time.perf_counter() - t_start - excluded[0],
                 "scores": step.scored[1]["scores"].tolist(), "best_train_hard": state.best["train_hard"],
                 "best_theta": state.best["theta"]}
        t0 = time.perf_counter()
        if record is not None:
            record(entry)
        excluded[0] += time.perf_counter() - t0
        return state._replace(history=[*state.history, entry])

    state, stopped_by = run_gradient(pop, opt, SearchState(thetas, opt.init(thetas), 0, 0.0, None, []), steps=steps,
                                     budget_s=budget_s, score_every=config.score_every, score_start=True,
                                     score_on_stop=True, best_of=_member_best, after_score=after_score)
    return {"best": state.best, "thetas": np.asarray(state.theta, np.float64).tolist(), "steps": state.step,
            "stopped_by": stopped_by, "wall_s": time.perf_counter() - t_start - excluded[0],
            "scores": state.history[-1]["scores"], "history": state.history}


def member_starts(theta0, config: PopulationConfig) -> np.ndarray:
    """Member 0 at ``theta0``; the others at ``theta0 + spread * N(0, I)`` (seeded by ``config.seed``)."""
    theta0 = np.asarray(theta0, float).reshape(4)
    rng = np.random.default_rng([config.seed, 7])
    noise = rng.normal(size=(config.members, 4)) * config.spread
    noise[0] = 0.0
    return theta0[None, :] + noise


def run_population(settings: SearchSettings, config: PopulationConfig = DEFAULT_POPULATION, *,
                   budget_s: float | None = None, final_measures: bool = True, progress: bool = False,
                   validate_every: int | None = None) -> dict:
    """The population search on the ideal loop for ``settings.steps`` steps; the result dict (the keys of
    :func:`ripjax.search.gradient.run_search`'s result, ``"method": "population gradient"``, the
    ``population`` config and per-scoring ``history``).  ``validate_every``: the best iterate's
    validation fraction is recorded at every that-many-th scoring (outside the timed seconds)."""
    if budget_s is not None:
        budget_s = positive_float("budget_s", budget_s)
    if not isinstance(config, PopulationConfig):
        raise InputError(f"config must be a PopulationConfig, got {type(config).__name__}")
    s = settings
    t_start = time.perf_counter()
    problem = IdealProblem(s, validate=False)
    theta0 = initial_theta(s.init, s.seed, s.box, score=problem.train_score)
    starts = member_starts(theta0, config)
    if progress:
        print(f"optimize: population of {config.members} gradient searches x {min(config.batch, s.n_train)} "
              f"states a step, {s.steps} steps from {s.init} (compiles first)", file=sys.stderr, flush=True)
    n_scored = [0]

    def record(entry):
        n_scored[0] += 1
        if validate_every is not None and (n_scored[0] - 1) % validate_every == 0:
            entry["validation"] = problem.validation_scores(entry["best_theta"])["validation"]
        if progress:
            print(f"  step {entry['step']}/{s.steps} ({entry['wall_s']:.0f} s): best train {s.objective} "
                  f"{entry['best_train_hard']:.4f}, members {min(entry['scores']):.3f}..{max(entry['scores']):.3f}",
                  file=sys.stderr, flush=True)

    run = run_members(problem, starts, config, s.steps, budget_s=budget_s, record=record, t_start=t_start)
    best = run["best"]
    theta_best = np.asarray(best["theta"])
    K = problem.gain(theta_best)
    result = {
        "method": "population gradient (Adam, forward mode, vmapped members, pruned)",
        "settings": s.to_dict(), "population": config.to_dict(), "steps": run["steps"], "steps_requested": s.steps,
        "complete": True, "stopped_by": run["stopped_by"], "budget_s": budget_s, "wall_s": run["wall_s"],
        "best_step": best["step"], "best_member": best["member"],
        "chosen_by": f"training {s.objective} (hard fraction of the {s.n_train} training states)",
        "improved": bool(best["step"] > 0 or best["member"] != 0), "start_train_hard": run["history"][0]["scores"][0],
        "theta": best["theta"],
        "poles": [[float(p.real), float(p.imag)] for p in theta_to_poles(theta_best, s.box)],
        "K": np.asarray(K, dtype=float).tolist(), "u_max": s.u_max, "objective": s.objective,
        "train_hard": best["train_hard"], "history": run["history"],
        "evaluations": {"member_steps": run["steps"] * config.members,
                        "hard_scores": len(run["history"]) * config.members,
                        "rollouts": run["steps"] * config.members * min(config.batch, s.n_train)
                        + len(run["history"]) * config.members * s.n_train},
    }
    if final_measures:
        result["measures"] = problem.announced_measures(K, progress)
    return result
