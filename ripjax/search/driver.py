"""One search driver for every pole search, in the style of optax: problems differ, loops do not.

A search is three things:

* a **problem**: what is searched.  A gradient problem gives the schedule's temperatures at step ``k``
  (``temperatures(k, fraction)``, ``fraction`` the share of the budget done: ``k / (steps - 1)``, or the
  share of ``budget_s`` spent when there is no step count, or ``None``), the value and gradient of the
  smooth objective at ``theta`` under them (``value_and_grad(theta, temperatures) -> (grad, value)``)
  and the hard score (``score(theta) -> (score, extras)``, the number the kept iterate is chosen by, and
  what else was measured with it).  A zeroth-order problem needs only ``score``.  The final measures
  of a result are the caller's (they depend on the loop: ideal or rig).
* a **state**: :class:`SearchState` (``theta``, the optimiser's state, the step count, the timed
  seconds, the best scored iterate and the history), a PyTree; the checkpoint of a search is that state
  flattened (:meth:`SearchState.to_checkpoint`, sealed and checked by :mod:`ripjax.search.checkpoint`)
  and :meth:`SearchState.from_checkpoint` restores it bit for bit.  The zeroth-order state is
  :class:`ZerothState` (its sampler, CMA-ES, keeps no checkpoint).
* a **driver**: :func:`run_gradient` (Adam's loop, or any optax transformation) and
  :func:`run_zeroth_order` (CMA-ES or random search through an ask/tell :class:`Sampler`).  Each has a
  step or evaluation budget (deterministic), an optional wall-clock cap ``budget_s`` that does not count
  the first step of a call (which compiles), a checkpoint hook (the gradient driver) and one progress
  callback (``None``, quiet, by default; the CLI passes a progress bar).

The best iterate is the scored one with the highest hard score (ties keep the earlier one), so the kept
result never depends on the validation data.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, NamedTuple, Protocol

import jax
import jax.numpy as jnp
import numpy as np
import optax

from .. import _testhook
from ..errors import InputError

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

__all__ = ["GradientProblem", "ZerothOrderProblem", "SearchState", "Step", "run_gradient", "ZerothState",
           "Sampler", "RandomSampler", "CMASampler", "run_zeroth_order"]

Scored = tuple[float, dict]
"""A hard score and what was measured with it."""


class GradientProblem(Protocol):
    def temperatures(self, k: int, fraction: float | None) -> Any: ...

    def value_and_grad(self, theta: Any, temperatures: Any) -> tuple[Any, Any]: ...

    def score(self, theta: Any) -> Scored: ...


class ZerothOrderProblem(Protocol):
    def score(self, theta: Any) -> Scored: ...


class SearchState(NamedTuple):
    """The whole state of a gradient search; ``best`` is ``{"step", "train_hard", "theta"}`` (or what
    :func:`run_gradient`'s ``best_of`` keeps instead of ``theta``; ``None`` before the first score),
    ``history`` the list of the caller's records."""

    theta: Any
    opt_state: Any
    step: int
    wall_s: float
    best: dict | None
    history: list

    def to_checkpoint(self) -> dict:
        """The state as JSON data: ``step``, ``wall_s``, ``state`` (``theta`` and the optimiser's leaves),
        ``history`` and ``best``, in the layout :func:`ripjax.search.checkpoint.validate_checkpoint` checks."""
        leaves = jax.tree_util.tree_leaves(self.opt_state)
        return {"step": self.step, "wall_s": self.wall_s,
                "state": {"theta": np.asarray(self.theta).tolist(),
                          "opt_leaves": [np.asarray(v).tolist() for v in leaves]},
                "history": self.history, "best": self.best}

    @classmethod
    def from_checkpoint(cls, data: dict, optimizer: optax.GradientTransformation, dtype: Any) -> SearchState:
        """The state of a (validated) checkpoint; the optimiser's state takes the structure of
        ``optimizer.init(theta)``.  A state that does not fit is a one-line :class:`InputError`."""
        try:
            theta = jnp.asarray(data["state"]["theta"], dtype)
            leaves, treedef = jax.tree_util.tree_flatten(optimizer.init(theta))
            loaded = data["state"]["opt_leaves"]
            if len(loaded) != len(leaves):
                raise ValueError("optimizer state has the wrong structure")
            new = [jnp.asarray(v, dtype=t.dtype).reshape(t.shape) for v, t in zip(loaded, leaves, strict=True)]
            opt_state = jax.tree_util.tree_unflatten(treedef, new)
        except (KeyError, TypeError, ValueError, OverflowError) as exc:
            raise InputError(f"checkpoint is corrupt: cannot restore the optimiser state ({str(exc)[:200]})") from None
        return cls(theta, opt_state, int(data["step"]), float(data["wall_s"]), data["best"], data["history"])


@dataclass(frozen=True)
class Step:
    """What one gradient step did, for the caller's ``record`` and ``progress``: ``step`` (steps done
    after it), ``theta`` (the new iterate), the ``value`` of the objective at the old one and the
    ``temperatures`` used, ``scored`` (the hard score of iterate ``scored_step``, or ``None``),
    ``wall_before`` / ``wall_s`` (timed seconds before and after the step), and ``state`` (after it)."""

    step: int
    theta: Any
    value: Any
    temperatures: Any
    scored: Scored | None
    scored_step: int
    wall_before: float
    wall_s: float
    state: SearchState | None = None


def _kept(scored: Scored | None, best: dict | None, idx: int, theta, best_of) -> dict | None:
    """The best after iterate ``idx`` (``theta``) scored ``scored``: it, if its score is higher (ties and NaN keep
    the earlier); a new best is ``{"step", "train_hard"}`` and ``best_of(theta, scored)`` (default ``{"theta"}``)."""
    if scored is None or not (best is None or scored[0] > best["train_hard"]):
        return best
    extra = {"theta": np.asarray(theta).tolist()} if best_of is None else best_of(theta, scored)
    return {"step": idx, "train_hard": scored[0], **extra}


def _score_held(problem, state: SearchState, best_of, after_score) -> SearchState:
    """``state`` after scoring the iterate it holds (index ``state.step``) outside a step, as a step's would be."""
    scored = problem.score(state.theta)
    state = state._replace(best=_kept(scored, state.best, state.step, state.theta, best_of))
    if after_score is None:
        return state
    held = Step(state.step, state.theta, None, None, scored, state.step, state.wall_s, state.wall_s, state)
    new = after_score(held)
    return state if new is None else new


def _gradient_step(problem, optimizer, state: SearchState, k, fraction, score_before, scoring, hyperparams, best_of):
    temps = problem.temperatures(k, fraction)
    opt_state = state.opt_state
    if hyperparams is not None:  # optax.inject_hyperparams: the schedule sets them, in a new state
        opt_state = opt_state._replace(hyperparams={**opt_state.hyperparams, **hyperparams(k, fraction)})
    t0 = time.perf_counter()
    pre = problem.score(state.theta) if score_before and scoring else None
    grad, value = problem.value_and_grad(state.theta, temps)
    grad = jnp.where(jnp.isfinite(grad), grad, 0.0)
    updates, opt_state = optimizer.update(-grad, opt_state, state.theta)  # ascent
    theta = optax.apply_updates(state.theta, updates)
    jax.block_until_ready(theta)
    wall = state.wall_s + time.perf_counter() - t0
    scored = pre if score_before else (problem.score(theta) if scoring else None)
    idx = k if score_before else k + 1
    best = _kept(scored, state.best, idx, state.theta if score_before else theta, best_of)
    return Step(k + 1, theta, value, temps, scored, idx, state.wall_s, wall), opt_state, best


def _capped_or_stopped(capped: float, budget_s, should_stop) -> str | None:
    """Either driver's last two budgets: ``"budget_s"`` once the timed seconds ``capped`` reach ``budget_s``,
    ``"stopped"`` when ``should_stop()`` says so, else ``None``."""
    if budget_s is not None and capped >= budget_s:
        return "budget_s"
    if should_stop is not None and should_stop():
        return "stopped"
    return None


def _why_stop(k: int, done_here: int, capped: float, steps, stop_after, budget_s, should_stop) -> str | None:
    """Why :func:`run_gradient` stops before step ``k`` (the budgets in its order), or ``None``."""
    if steps is not None and k >= steps:
        return "steps"
    if stop_after is not None and done_here >= stop_after:
        return "stop_after"
    return _capped_or_stopped(capped, budget_s, should_stop)


def run_gradient(problem: GradientProblem, optimizer: optax.GradientTransformation, state: SearchState, *,
                 steps: int | None = None, budget_s: float | None = None, stop_after: int | None = None,
                 should_stop: Callable[[], bool] | None = None, score_every: int = 1, score_before: bool = False,
                 record: Callable[[Step], dict] | None = None,
                 hyperparams: Callable[[int, float | None], dict] | None = None,
                 checkpoint: Callable[[SearchState], None] | None = None, checkpoint_every: int = 1,
                 progress: Callable[[Step], None] | None = None, score_start: bool = False,
                 score_on_stop: bool = False, best_of: Callable[[Any, Scored], dict] | None = None,
                 after_score: Callable[[Step], SearchState | None] | None = None) -> tuple[SearchState, str]:
    """Gradient ascent with ``optimizer`` (an optax transformation) from ``state``; returns ``(state,
    stopped_by)``, ``stopped_by`` one of ``"steps"``, ``"budget_s"``, ``"stop_after"``, ``"stopped"``.

    Budgets, checked before each step in this order: ``steps`` (in all), ``stop_after`` (steps in this
    call), ``budget_s`` (timed seconds of this call, not counting its first step, which compiles) and
    ``should_stop()``.  Non-finite gradient entries are zeroed.  The iterate scored at step ``k`` is the
    new one (``k + 1``), or with ``score_before`` the one the step leaves (``k``); it is scored when its
    index is a multiple of ``score_every`` or ``k`` is the last step.  ``record(step) -> dict`` makes the
    history record of each step (default: none kept); ``hyperparams(k, fraction) -> dict`` sets the
    hyperparameters of an ``optax.inject_hyperparams`` state before each step.  ``checkpoint(state)`` is
    called every ``checkpoint_every`` steps, at the last step, on an early stop and on Ctrl-C;
    ``progress(step)`` after every step.

    Options for searches that score more than one iterate at a time (the population): ``score_start``
    scores the state's iterate before the first step (index ``state.step``; meant with ``score_before``
    off), ``score_on_stop`` scores the last iterate on a stop before ``steps`` unless a scoring of this
    call did; ``best_of(theta, scored) -> dict`` is what a new best keeps besides ``step`` and
    ``train_hard`` (default ``{"theta": theta as a list}``); ``after_score(step)`` is called after each
    scoring with the committed state as ``step.state`` (inside the timed seconds of a step) and may
    return the state to go on from (``None``: unchanged).  Scorings outside a step (start, stop) pass
    ``after_score`` a :class:`Step` with ``value`` and ``temperatures`` ``None``.
    """
    done_here, capped, stopped_by, saved, last_scored = 0, 0.0, None, None, None
    if score_start:
        state, last_scored = _score_held(problem, state, best_of, after_score), state.step
    try:
        while (stopped_by := _why_stop(state.step, done_here, capped, steps, stop_after, budget_s,
                                       should_stop)) is None:
            k = state.step
            if steps is not None:
                fraction = min(1.0, k / max(1, steps - 1))
            else:
                fraction = None if budget_s is None else min(1.0, capped / budget_s)
            scoring = (k if score_before else k + 1) % score_every == 0 or (steps is not None and k == steps - 1)
            t0 = time.perf_counter()
            step, opt_state, best = _gradient_step(problem, optimizer, state, k, fraction, score_before, scoring,
                                                   hyperparams, best_of)
            history = state.history if record is None else [*state.history, record(step)]
            # commit the step in one assignment: a Ctrl-C before it leaves the previous step intact
            state = SearchState(step.theta, opt_state, step.step, step.wall_s, best, history)
            if step.scored is not None:
                last_scored = step.scored_step
                new = None if after_score is None else after_score(dataclasses.replace(step, state=state))
                state = state if new is None else new
            if done_here:  # the first step of a call compiles: not counted against budget_s
                capped += time.perf_counter() - t0
            done_here += 1
            if checkpoint is not None and (state.step % checkpoint_every == 0 or state.step == steps):
                checkpoint(state)
                saved = state.step
                _testhook.pause("checkpoint")
            if progress is not None:
                progress(dataclasses.replace(step, state=state))
    except KeyboardInterrupt:
        if checkpoint is not None:
            checkpoint(state)
        raise
    if score_on_stop and stopped_by != "steps" and last_scored != state.step:
        state, saved = _score_held(problem, state, best_of, after_score), None
    if checkpoint is not None and stopped_by != "steps" and saved != state.step:
        checkpoint(state)
    return state, stopped_by


# ----------------------------------------------------------------------------------------------
# zeroth order


class Sampler(Protocol):
    popsize: int

    def ask(self) -> np.ndarray: ...

    def tell(self, candidates: np.ndarray, scores: ArrayLike) -> None: ...


class RandomSampler:
    """``popsize`` candidates a generation, uniform over the whole ``theta`` box ``[-pi/2, pi/2]^4``."""

    def __init__(self, popsize: int, seed: int):
        self.popsize = popsize
        self._rng = np.random.default_rng(seed)

    def ask(self) -> np.ndarray:
        return self._rng.uniform(-np.pi / 2, np.pi / 2, size=(self.popsize, 4))

    def tell(self, candidates: np.ndarray, scores: ArrayLike) -> None:
        pass


class CMASampler:
    """CMA-ES (``cma``) from ``theta0`` with step ``sigma0``, maximising the scores it is told."""

    def __init__(self, theta0, sigma0: float, popsize: int, seed: int):
        import cma

        self.popsize = popsize
        self._es = cma.CMAEvolutionStrategy(list(theta0), sigma0, {"popsize": popsize, "seed": seed, "verbose": -9})

    def ask(self) -> np.ndarray:
        return np.asarray(self._es.ask())

    def tell(self, candidates: np.ndarray, scores: ArrayLike) -> None:
        self._es.tell(list(candidates), [-v for v in scores])


class ZerothState(NamedTuple):
    """The best candidate so far (``theta``, its ``score`` and ``extras``), the candidates scored
    (``evals``, the start included), the ``generation``, the timed seconds, the start's score and the
    history."""

    theta: np.ndarray
    score: float
    extras: dict
    evals: int
    generation: int
    wall_s: float
    start_score: float
    history: list

    @classmethod
    def start(cls, theta0: ArrayLike, scored: Scored, wall_s: float) -> ZerothState:

        return cls(np.asarray(theta0), scored[0], scored[1], 1, 0, wall_s, scored[0], [])


def run_zeroth_order(problem: ZerothOrderProblem, sampler: Sampler, state: ZerothState, *,
                     evaluations: int | None = None, budget_s: float | None = None, record_every: int = 1,
                     record: Callable[[ZerothState], dict] | None = None,
                     progress: Callable[[ZerothState], None] | None = None,
                     should_stop: Callable[[], bool] | None = None) -> tuple[ZerothState, str]:
    """Whole generations
 of ``sampler`` scored by ``problem.score``; returns ``(state, stopped_by)``.

    Stops before a generation that would take the count past ``evaluations`` (``"evaluations"``) or once
    the generations' timed seconds reach ``budget_s`` (``"budget_s"``; the start's evaluation, which
    compiles, is not counted), or when ``should_stop()`` says so before a generation (``"stopped"``).
    ``record(state)`` is appended to the history every ``record_every`` generations and after the last
    one (outside the timed budget), then ``progress(state)`` is called.
    """
    capped = 0.0

    def why_stop(evals):
        if evaluations is not None and evals + sampler.popsize > evaluations:
            return "evaluations"
        return _capped_or_stopped(capped, budget_s, should_stop)

    while (stopped_by := why_stop(state.evals)) is None:
        t0 = time.perf_counter()
        cands = sampler.ask()
        scored = [problem.score(c) for c in cands]
        sampler.tell(cands, [v[0] for v in scored])
        i = int(np.argmax([v[0] for v in scored]))
        best = (cands[i], *scored[i]) if scored[i][0] > state.score else (state.theta, state.score, state.extras)
        dt = time.perf_counter() - t0
        capped += dt
        state = state._replace(theta=best[0], score=best[1], extras=best[2], evals=state.evals + len(cands),
                               generation=state.generation + 1, wall_s=state.wall_s + dt)
        if record is not None and (state.generation % record_every == 0 or why_stop(state.evals) is not None):
            state = state._replace(history=[*state.history, record(state)])
            if progress is not None:
                progress(state)
    return state, stopped_by
