"""Robust search on the rig: maximise a plant-robust caught fraction of the sampled rig loop
(:mod:`ripjax.rig`) over training plants and states, by forward-mode gradients and Adam, against CMA-ES
on the hard caught fraction at the same wall-clock.

**What is maximised** (:class:`PlantAggregate`): for each training plant ``m`` the caught fraction
``c_m`` over the training starts; then ``(1 - w) mean_m c_m + w CVaR_f(c)``, where ``CVaR_f`` is the
mean of the worst ``f`` share of the plants (default ``w = 0.5``, ``f = 0.25``).  The plain mean
(``w = 0``) lets a design trade its worst plants for its best ones: trained that way on 4 plants, the
best mean design caught 0.35 of the starts on its worst held-out plant (a plant with a weak motor, -7 %
Km, and a stiff arm spring, +10 % Kf, on which its slow arm pole slowed to -0.83 and the arm was not
home by 5 s).

**Gradients through the rig:** the encoder's ``round`` has zero derivative almost everywhere, so the rig
quantises with the straight-through estimate ``x + stop_gradient(q round(x/q) - x)`` (value quantised,
derivative of the identity); the voltage limit uses the smooth corners of the surrogate
(:func:`ripjax.closed_loop.smooth_clip`, width ``sat_width``); the per-run indicator is the surrogate's
``p_held * p_settled`` (:mod:`ripjax.search.surrogate`), the soft MP reduced with one log-sum-exp term
per sample.  Per-run gradients are clipped at their 90th-percentile norm (as
:func:`ripjax.search.gradient.robust_mean_gradient`), then weighted as the aggregate weights the runs
(the worst-plant set is the one the current surrogate values pick, constant between switches).  This
is an estimate of the gradient of a piecewise-constant (in K) objective, not its derivative; the
iterate kept is the one with the best *hard* training objective, measured every ``eval_every`` steps
inside the search.  Budgets are steps or evaluations (deterministic), with an optional wall-clock cap.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import numbers
import sys
import time
from typing import TYPE_CHECKING, Any

import jax
import jax.numpy as jnp
import numpy as np

from .. import _checks
from ..closed_loop import make_loop
from ..errors import InputError
from ..linearize import linearize
from ..params import PAPER_PARAMS
from ..rig import DEFAULT_RIG, RigProfile, rig_constants, rig_rollout, rig_verdicts
from .driver import CMASampler, SearchState, Step, ZerothState, run_gradient, run_zeroth_order
from .gradient import gain_from_theta
from .space import DEFAULT_BOX
from .surrogate import SoftMPReduction, SurrogateConfig, settled_probability, success_probability

if TYPE_CHECKING:
    from collections.abc import Callable

    from numpy.typing import ArrayLike

    from ..params import Params

__all__ = ["PlantAggregate", "DEFAULT_AGGREGATE", "make_rig_value_and_grad", "rig_caught_per_plant",
           "rig_hard_caught", "run_robust_gradient", "run_robust_cmaes"]


@dataclasses.dataclass(frozen=True)
class PlantAggregate:
    """``(1 - worst_weight) * mean + worst_weight * (mean of the worst worst_fraction of plants)``."""

    worst_weight: float = 0.5
    worst_fraction: float = 0.25

    def __post_init__(self):
        for name, lo_ok in (("worst_weight", True), ("worst_fraction", False)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, numbers.Real) or math.isnan(float(v)):
                raise InputError(f"{name} must be a number, got {v!r}")
            v = float(v)
            if not ((0.0 <= v) if lo_ok else (0.0 < v)) or v > 1.0:
                raise InputError(f"{name} must be in {'[0, 1]' if lo_ok else '(0, 1]'}, got {v!r}")
            object.__setattr__(self, name, v)

    def n_worst(self, M: int) -> int:
        return max(1, min(M, int(round(self.worst_fraction * M))))

    def weights(self, per_plant: ArrayLike) -> jax.Array:
        """Weights (M,), summing to 1, that the aggregate gives each plant (the worst set by value)."""
        per_plant = jnp.asarray(per_plant)
        M = per_plant.shape[-1]
        k = self.n_worst(M)
        rank = jnp.argsort(jnp.argsort(per_plant, axis=-1), axis=-1)  # 0 = worst
        return (1.0 - self.worst_weight) / M + self.worst_weight * (rank < k) / k

    def __call__(self, per_plant):
        return jnp.sum(self.weights(per_plant) * jnp.asarray(per_plant), axis=-1)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


DEFAULT_AGGREGATE = PlantAggregate()
MEAN = PlantAggregate(worst_weight=0.0)
"""The plain mean over plants."""


def _n_plants(plants) -> int:
    m = np.asarray(plants.m)
    if m.ndim != 1:
        raise InputError("plants must be a batch from ripjax.rig.sample_plants (leaves of shape (M,))")
    return int(m.shape[0])


@functools.partial(jax.jit, static_argnames=("n_samples", "n_sub", "delay", "dt", "u_max", "config", "aggregate"))
def _rig_grad(theta, X, plants, rc, tau, softness, width, clip_q, nominal=PAPER_PARAMS, *, n_samples, n_sub, delay,
              dt, u_max, config, aggregate):
    """The estimate of the gradient and the value of the aggregate surrogate (see the module docstring).
    Everything that changes between calls of one search (and between the searches of one shape) is an
    argument, so one shape compiles once."""
    lin = linearize(nominal)  # K is designed on the nominal plant's linearisation
    red = SoftMPReduction(config.beta, config.eps, config.fall_angle)
    N = X.shape[0]

    def per_run(theta):
        K = gain_from_theta(theta, PAPER_PARAMS, DEFAULT_BOX, lin)  # designed on the nominal plant
        loop = make_loop(K, dt=dt, u_max=u_max, sat_width=width, dtype=X.dtype)

        def one(p, x):
            out = rig_rollout(dataclasses.replace(loop, params=p), rc, x, n_samples, n_sub, delay,
                               freeze_angle=config.fall_angle, reduction=red)
            return success_probability(out.soft_mp, config.threshold, tau) * settled_probability(
                out.x_final, loop.x_ref, softness)

        P = jax.vmap(lambda p: jax.vmap(lambda x: one(p, x))(X))(plants)  # (M, N)
        return P.reshape(-1), P

    J, P = jax.jacfwd(per_run, has_aux=True)(theta)
    J = jnp.where(jnp.isfinite(J), J, 0.0)
    norm = jnp.sqrt(jnp.sum(J * J, axis=1) + 1e-30)
    J = J * jnp.minimum(1.0, jnp.quantile(norm, clip_q) / norm)[:, None]  # clip_q = 1: no clipping
    per_plant = jnp.mean(P, axis=1)
    w = jax.lax.stop_gradient(aggregate.weights(per_plant))  # (M,)
    run_w = jnp.repeat(w / N, N)
    return jnp.sum(J * run_w[:, None], axis=0), aggregate(per_plant)


def make_rig_value_and_grad(X: ArrayLike, plants: Params, rig: RigProfile = DEFAULT_RIG, *, t_final: float = 5.0,
                            dt: float = 1e-3, config: SurrogateConfig | None = None, tau: float = 0.15,
                            softness: float = 0.25, sat_width: float = 0.5, grad_clip_quantile: float = 0.9,
                            aggregate: PlantAggregate = MEAN, nominal: Params = PAPER_PARAMS) -> Callable:
    """``f(theta, tau=tau, softness=softness, sat_width=sat_width) -> (grad, surrogate)``: ``aggregate``
    over plants of the mean over starts of the rig's smooth caught indicator, and an estimate of its
    gradient (exact for a very fine encoder and ``grad_clip_quantile=None``); the three smoothing widths
    are arguments, so an annealing schedule does not recompile.  ``nominal``: the plant K is designed on (its
    linearisation; Table 1 under the paper's model by default)."""
    config = SurrogateConfig() if config is None else config
    if not isinstance(aggregate, PlantAggregate):
        raise InputError(f"aggregate must be a ripjax.search.robust.PlantAggregate, got {type(aggregate).__name__}")
    if grad_clip_quantile is not None and not 0 < float(grad_clip_quantile) <= 1:
        raise InputError(f"grad_clip_quantile must be in (0, 1] or None, got {grad_clip_quantile!r}")
    n_sub = rig.substeps(dt)
    n = _checks.n_steps(t_final, dt)
    if n % n_sub:
        raise InputError(f"t_final must be a whole number of rig samples Ts, got t_final/Ts = {t_final / rig.Ts:.6g}")
    dtype = jnp.result_type(float)
    X = _checks.states("X", X, dtype).reshape(-1, 4)
    _n_plants(plants)  # a batch of plants, or a one-line error
    plants = jax.tree_util.tree_map(lambda v: jnp.asarray(v, dtype), plants)
    rc = rig_constants(rig, dtype)
    nominal_d = jax.tree_util.tree_map(lambda v: jnp.asarray(v, dtype), nominal)
    clip_q = jnp.asarray(1.0 if grad_clip_quantile is None else grad_clip_quantile, dtype)
    static = dict(n_samples=n // n_sub, n_sub=n_sub, delay=rig.delay, dt=float(dt), u_max=float(rig.u_max),
                  config=config, aggregate=aggregate)

    def f(theta, tau=tau, softness=softness, sat_width=sat_width):
        return _rig_grad(jnp.asarray(theta, dtype), X, plants, rc, jnp.asarray(tau, dtype),
                         jnp.asarray(softness, dtype), jnp.asarray(sat_width, dtype), clip_q, nominal_d, **static)

    return f


def rig_caught_per_plant(K: ArrayLike, X: ArrayLike, plants: Params, rig: RigProfile = DEFAULT_RIG,
                         t_final: float = 5.0, dt: float = 1e-3) -> np.ndarray:
    """The hard caught fraction over the starts ``X``, per plant of ``plants``: (M,)."""
    M = _n_plants(plants)
    return rig_verdicts(K, X, rig=rig, params=plants, t_final=t_final, dt=dt).caught.reshape(M, -1).mean(axis=1)


def rig_hard_caught(K: ArrayLike, X: ArrayLike, plants: Params, rig: RigProfile = DEFAULT_RIG,
                    t_final: float = 5.0, dt: float = 1e-3) -> float:
    """The hard caught fraction over plants x starts on the rig."""
    return float(np.mean(rig_caught_per_plant(K, X, plants, rig, t_final, dt)))


def _gain(theta, lin):
    return np.asarray(gain_from_theta(jnp.asarray(theta), PAPER_PARAMS, DEFAULT_BOX, lin))


def _hard(theta, lin, X, plants, rig, t_final, dt, aggregate):
    c = rig_caught_per_plant(_gain(theta, lin), X, plants, rig, t_final, dt)
    return float(aggregate(c)), float(c.mean()), float(c.min())


def _check_budget(budget_s, count, count_name):
    if budget_s is None and count is None:
        raise InputError(f"give {count_name} (a whole number >= 1) or budget_s (seconds), or both")
    if count is not None and (isinstance(count, bool) or not isinstance(count, numbers.Integral) or count < 1):
        raise InputError(f"{count_name} must be a whole number >= 1, got {count!r}")
    if budget_s is not None and (isinstance(budget_s, bool) or not isinstance(budget_s, numbers.Real)
                                 or not budget_s > 0):
        raise InputError(f"budget_s must be > 0, got {budget_s!r}")


class RigProblem:
    """The robust search problem (:class:`ripjax.search.driver.GradientProblem`): the hard ``aggregate``
    of the rig's caught fractions over ``plants`` x ``X`` (``score``: the aggregate, with the mean and
    the worst plant), and the rig surrogate's value and gradient from ``X_grad`` x ``plants``
    (:func:`make_rig_value_and_grad`) with its widths annealed geometrically from their first to their
    second value (``anneal``: ``{"tau": (a, b), "softness": ..., "sat_width": ...}``)."""

    def __init__(self, X, plants, rig=DEFAULT_RIG, *, t_final=5.0, dt=1e-3, aggregate=DEFAULT_AGGREGATE,
                 nominal=PAPER_PARAMS, X_grad=None, anneal=None):
        self.X, self.plants, self.rig, self.t_final, self.dt = X, plants, rig, t_final, dt
        self.aggregate, self.anneal = aggregate, anneal
        self.lin = linearize(nominal)  # K designed on the nominal plant (Table 1 by default)
        self._f = None if anneal is None else make_rig_value_and_grad(
            X if X_grad is None else X_grad, plants, rig, t_final=t_final, dt=dt, aggregate=aggregate,
            nominal=nominal)

    def gain(self, theta: ArrayLike) -> np.ndarray:
        return _gain(theta, self.lin)

    def score(self, theta: ArrayLike) -> tuple[float, dict]:
        h, mean, worst = _hard(theta, self.lin, self.X, self.plants, self.rig, self.t_final, self.dt, self.aggregate)
        return h, {"train_mean": mean, "train_worst": worst}

    def temperatures(self, k: int, fraction: float) -> dict:
        return {name: float(a * (b / a) ** fraction) for name, (a, b) in self.anneal.items()}

    def value_and_grad(self, theta: ArrayLike, temperatures: dict) -> Any:
        return self._f(theta, **temperatures)


def run_robust_gradient(theta0: ArrayLike, X: ArrayLike, plants: Params, budget_s: float | None = None,
                        rig: RigProfile = DEFAULT_RIG, *, steps: int | None = None, lr: float = 0.05,
                        lr_end: float | None = None, t_final: float = 5.0, dt: float = 1e-3,
                        aggregate: PlantAggregate = DEFAULT_AGGREGATE, X_grad: ArrayLike | None = None,
                        eval_every: int = 5, tau: tuple[float, float] = (0.3, 0.1),
                        softness: tuple[float, float] = (0.5, 0.15), sat_width: tuple[float, float] = (1.0, 0.05),
                        progress: bool = False, nominal: Params = PAPER_PARAMS) -> dict:
    """Adam ascent on the rig surrogate for ``steps`` steps (deterministic), with ``budget_s`` as an
    optional wall-clock cap (alone, the only budget) that does not count the first step (which
    compiles).  Gradients from the starts ``X_grad`` (default ``X``) x ``plants``; every
    ``eval_every`` steps (and at the last step) the iterate's hard ``aggregate`` on ``X`` x ``plants`` is
    measured and the best such iterate is returned (``improved`` is ``False`` when that is the start).
    The surrogate's widths ``tau``, ``softness`` and ``sat_width`` are annealed geometrically from their
    first to their second value over the run (over the steps; with ``budget_s`` alone, over the
    seconds; as the ideal search anneals them: wide early, when most starts are far from caught, sharp
    at the end); the learning rate likewise from ``lr`` to ``lr_end`` (default: constant).  Measured
    (48 plants x 96 states, 300 s, from C2): at a constant 0.05 the hard score climbed to 0.700 in 100
    steps, then fell to 0.36 as the widths sharpened (the kept iterate is the best one); decayed to
    0.02 or 0.005 the search settled in a basin of four real poles at 0.642 and 0.637.  The loop is
    :func:`ripjax.search.driver.run_gradient` on :class:`RigProblem`, each iterate scored before its step."""
    _check_budget(budget_s, steps, "steps")
    lr_end = lr if lr_end is None else lr_end
    if not (lr > 0 and lr_end > 0):
        raise InputError(f"learning rates must be > 0, got lr={lr!r}, lr_end={lr_end!r}")
    import optax

    t0 = time.perf_counter()
    anneal = {"tau": tau, "softness": softness, "sat_width": sat_width}
    problem = RigProblem(X, plants, rig, t_final=t_final, dt=dt, aggregate=aggregate, nominal=nominal, X_grad=X_grad,
                         anneal=anneal)
    opt = optax.inject_hyperparams(optax.adam)(learning_rate=lr)
    theta = jnp.asarray(theta0, jnp.result_type(float))
    state = SearchState(theta, opt.init(theta), 0, time.perf_counter() - t0, None, [])

    def record(step: Step) -> dict:
        entry = {"step": step.step - 1, "wall_s": step.wall_before}
        if step.scored is not None:
            entry.update(train_hard=step.scored[0], **step.scored[1])
        entry["surrogate"] = float(step.value)
        return entry

    def report(step: Step):
        e, best = step.state.history[-1], step.state.best
        if "train_hard" in e:
            of = f"/{steps}" if steps is not None else ""
            print(f"  grad step {e['step']}{of}: surrogate {e['surrogate']:.4f}, hard {e['train_hard']:.4f}, "
                  f"best hard {best['train_hard']:.4f} (step {best['step']}) ({e['wall_s']:.0f} s)",
                  file=sys.stderr, flush=True)

    state, stopped_by = run_gradient(
        problem, opt, state, steps=steps, budget_s=budget_s, score_every=eval_every, score_before=True, record=record,
        hyperparams=lambda k, frac: {"learning_rate": jnp.asarray(lr * (lr_end / lr) ** frac)},
        progress=report if progress else None)
    best, history = state.best, state.history
    return {"method": "gradient (Adam, forward mode, straight-through quantiser)", "theta": best["theta"],
            "K": _gain(best["theta"], problem.lin).tolist(), "steps": state.step, "steps_requested": steps,
            "budget_s": budget_s, "stopped_by": stopped_by, "best_step": best["step"],
            "wall_s": time.perf_counter() - t0, "best_train_hard": best["train_hard"],
            "start_train_hard": history[0]["train_hard"], "improved": bool(best["step"] != 0),
            "chosen_by": "the hard training aggregate (measured every eval_every steps)",
            "aggregate": aggregate.to_dict(), "lr": [lr, lr_end],
            "anneal": {"tau": list(tau), "softness": list(softness), "sat_width": list(sat_width)}, "history": history}


def run_robust_cmaes(theta0: ArrayLike, X: ArrayLike, plants: Params, budget_s: float | None = None,
                     rig: RigProfile = DEFAULT_RIG, *, evaluations: int | None = None, popsize: int = 8,
                     sigma0: float = 0.5, seed: int = 1, t_final: float = 5.0, dt: float = 1e-3,
                     aggregate: PlantAggregate = DEFAULT_AGGREGATE, progress: bool = False,
                     nominal: Params = PAPER_PARAMS) -> dict:

    """CMA-ES on the hard ``aggregate`` of the same plants x starts, for at most ``evaluations`` scored
    candidates (the start, then whole generations of ``popsize``; deterministic), with ``budget_s`` as an
    optional wall-clock cap (alone, the only budget) that does not count the start's evaluation (which
    compiles).  ``improved`` is ``False`` when the result is the start.  The loop is
    :func:`ripjax.search.driver.run_zeroth_order` on :class:`RigProblem`."""
    _check_budget(budget_s, evaluations, "evaluations")
    t0 = time.perf_counter()
    problem = RigProblem(X, plants, rig, t_final=t_final, dt=dt, aggregate=aggregate, nominal=nominal)
    state = ZerothState.start(np.asarray(theta0, float), problem.score(theta0), 0.0)
    state = state._replace(wall_s=time.perf_counter() - t0)

    def record(st: ZerothState) -> dict:
        return {"evals": st.evals, "wall_s": st.wall_s, "train_hard": st.score, **st.extras}

    def report(st: ZerothState):
        of = f"/{evaluations}" if evaluations is not None else ""
        print(f"  cma-es {st.evals}{of} evals: best {st.score:.4f} ({st.wall_s:.0f} s)", file=sys.stderr, flush=True)

    state = state._replace(history=[record(state)])
    state, stopped_by = run_zeroth_order(problem, CMASampler(theta0, sigma0, popsize, seed), state,
                                         evaluations=evaluations, budget_s=budget_s, record=record,
                                         progress=report if progress else None)
    return {"method": "CMA-ES (hard caught on the rig)", "theta": np.asarray(state.theta, float).tolist(),
            "K": _gain(state.theta, problem.lin).tolist(), "evals": state.evals, "evaluations": evaluations,
            "budget_s": budget_s, "stopped_by": stopped_by, "wall_s": time.perf_counter() - t0,
            "best_train_hard": state.score, "start_train_hard": state.start_score,
            "improved": bool(state.score > state.start_score), "chosen_by": "the hard training aggregate",
            "aggregate": aggregate.to_dict(), "popsize": popsize, "sigma0": sigma0, "seed": seed,
            "history": state.history}
