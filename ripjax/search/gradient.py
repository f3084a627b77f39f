"""Gradient search over pole locations that enlarges the region of initial states with MP < pi.

The chain ``theta -> poles -> K -> rollouts -> surrogate`` is differentiated in forward mode on the
ideal loop's problem (:mod:`ripjax.search.ideal`: :class:`~ripjax.search.ideal.IdealProblem`,
:func:`~ripjax.search.ideal.make_value_and_grad`); the settings and the start are
:mod:`ripjax.search.settings`.  Both are re-exported here.

The optimiser is optax's Adam on ``theta`` (ascent on the surrogate fraction), seeded and deterministic.
Two temperatures are annealed geometrically over the run: the success temperature ``tau`` (broad
first, so that starts far from the boundary still pull; sharp at the end, so the surrogate tracks the
hard fraction) and, with a voltage limit, the width of the smoothed saturation corners.  The iterate
reported is the one with the best *training* hard fraction (the validation set is never used for a
decision); validation fractions are recorded every ``eval_every`` steps for the curves only.

Every ``checkpoint_every`` steps the whole state (theta, Adam state, history, best) is written
atomically to ``<out>.ckpt.json``; ``resume=True`` continues from it bit for bit, and refuses a
checkpoint made with different settings.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import optax

from .._checks import positive_float
from ..errors import InputError
from ..poles import format_poles
from .checkpoint import read_checkpoint, seal, validate_checkpoint, write_json_atomic
from .driver import SearchState, Step, run_gradient
from .ideal import (
    IdealProblem,
    gain_from_theta,
    hard_objective,
    hard_scores,
    make_value_and_grad,
    robust_mean_gradient,
    surrogate_jacobian,
)
from .settings import INITS, MAX_LR, OBJECTIVES, SearchSettings, initial_theta, normalise_init, random_thetas
from .space import theta_to_poles

__all__ = ["SearchSettings", "run_search", "gain_from_theta", "initial_theta", "normalise_init", "checkpoint_path",
           "make_value_and_grad", "surrogate_jacobian", "robust_mean_gradient", "hard_scores", "hard_objective",
           "INITS", "OBJECTIVES", "MAX_LR", "random_thetas", "IdealProblem"]


def checkpoint_path(out) -> Path:
    out = Path(out)
    return out.with_name(out.stem + ".ckpt.json")


def _poles_json(theta, box):
    return [[float(p.real), float(p.imag)] for p in theta_to_poles(np.asarray(theta, dtype=np.float64), box)]


def _resume_state(s: SearchSettings, ckpt: Path, opt, dtype) -> SearchState:
    data = read_checkpoint(ckpt)
    validate_checkpoint(data, ckpt, n_steps=s.steps)
    if data.get("fingerprint") != s.fingerprint():
        theirs = data.get("settings", {})
        diff = sorted(k for k in set(theirs) | set(s.to_dict()) if theirs.get(k) != s.to_dict().get(k))
        raise InputError(
            f"checkpoint {ckpt} belongs to different settings (differs in: {', '.join(diff) or 'fingerprint'}); "
            "refusing to resume it"
        )
    return SearchState.from_checkpoint(data, opt, dtype)


def _start_state(problem: IdealProblem, opt, progress: bool) -> SearchState:
    s = problem.settings
    if progress:
        print(f"optimize: scoring the start on {s.n_train} training and {s.n_validation} validation states "
              "(compiles first)", file=sys.stderr, flush=True)
    t_start = time.perf_counter()  # the start (and, for "random", its draws) counts in the wall-clock
    theta = jnp.asarray(initial_theta(s.init, s.seed, s.box, score=problem.train_score), problem.dtype)
    train = problem.train_score(theta)
    wall = time.perf_counter() - t_start
    rec = {"step": 0, "wall_s": wall, "surrogate": None, "train_hard": train, **problem.validation_scores(theta),
           "poles": _poles_json(theta, s.box)}
    best = {"step": 0, "train_hard": train, "theta": np.asarray(theta).tolist()}
    return SearchState(theta, opt.init(theta), 0, wall, best, [rec])


def _step_record(box):
    def record(step: Step) -> dict:
        tau, width, softness = step.temperatures
        rec = {"step": step.step, "wall_s": step.wall_s, "surrogate": float(step.value), "train_hard": None,
               "validation": None, "poles": _poles_json(step.theta, box), "tau": tau, "sat_width": width,
               "softness": softness}
        if step.scored is not None:
            rec["train_hard"] = step.scored[0]
            rec.update(step.scored[1])
        return rec

    return record


def _progress_bar(s: SearchSettings, initial: int):
    """A tqdm bar on stderr and the driver's progress callback that updates it."""
    from tqdm import tqdm

    bar = tqdm(total=s.steps, initial=initial, desc="optimize", unit="step", dynamic_ncols=True)
    bar.set_postfix_str("compiling the gradient (the first step takes longest)")

    def update(step: Step):
        best, history = step.state.best, step.state.history
        val = next((h["validation"] for h in reversed(history) if h["validation"] is not None), None)
        poles = format_poles(np.array([complex(a, b) for a, b in history[-1]["poles"]]), compact=True)
        bar.set_postfix_str(f"surrogate={float(step.value):.3f} best train {s.objective}={best['train_hard']:.3f} "
                            f"(step {best['step']}) validation {s.objective}={val:.3f} poles=[{poles}]")
        bar.update(1)

    return bar, update


def run_search(settings: SearchSettings, out, *, resume: bool = False, checkpoint_every: int = 1,
               progress: bool = False, final_measures: bool = True, stop_after: int | None = None,
               budget_s: float | None = None) -> dict:
    """Run (or resume) the gradient search and write the result JSON to ``out``.

    The budget is ``settings.steps`` Adam steps: deterministic, the same result on every machine.
    ``budget_s`` is an optional wall-clock cap on top: the run ends after the first step that takes it
    past ``budget_s`` seconds, not counting the first step of this call (which compiles); the result
    then says ``"stopped_by": "budget_s"`` and records the steps done.  ``result["improved"]`` is
    ``False`` when the kept iterate is the start (the search found nothing better on the training
    states).  ``progress=True``: the start's and the final measures' lines and a progress bar on stderr
    (quiet by default, as the library is; the CLI turns it on).

    ``stop_after`` ends the run early after that many steps *in this call* (for tests of resume);
    the checkpoint then lets a later call finish it.  Returns the result dictionary.  The loop is
    :func:`ripjax.search.driver.run_gradient` on :class:`IdealProblem`.
    """
    if budget_s is not None:
        budget_s = positive_float("budget_s", budget_s)
    s = settings
    out = Path(out)
    ckpt = checkpoint_path(out)
    problem = IdealProblem(s)
    opt = optax.adam(s.lr)
    state = _resume_state(s, ckpt, opt, problem.dtype) if resume else _start_state(problem, opt, progress)

    def save(state: SearchState):
        write_json_atomic(ckpt, seal({"fingerprint": s.fingerprint(), "settings": s.to_dict(),
                                      **state.to_checkpoint()}))

    bar, update = _progress_bar(s, state.step) if progress else (None, None)
    try:
        state, stopped_by = run_gradient(problem, opt, state, steps=s.steps, budget_s=budget_s,
                                         stop_after=stop_after, score_every=s.eval_every, record=_step_record(s.box),
                                         checkpoint=save, checkpoint_every=checkpoint_every, progress=update)
    finally:
        if bar is not None:
            bar.close()
    if stopped_by == "stop_after":
        return {"steps": state.step, "complete": False, "checkpoint": str(ckpt)}
    result = _result(problem, state, stopped_by, budget_s)
    if final_measures:
        if progress:
            print(f"optimize: measuring the result on {s.n_validation} validation states, reaches and settling",
                  file=sys.stderr, flush=True)
        result["measures"] = problem.measures(problem.gain(state.best["theta"]))
    write_json_atomic(out, result)
    return result


def _result(problem: IdealProblem, state: SearchState, stopped_by: str, budget_s) -> dict:
    s, best, history = problem.settings, state.best, state.history
    theta_best = jnp.asarray(best["theta"], problem.dtype)
    K = problem.gain(theta_best)
    return {
        "method": "gradient (Adam, forward mode)",
        "settings": s.to_dict(),
        "steps": state.step,
        "steps_requested": s.steps,
        "complete": True,
        "stopped_by": stopped_by,
        "budget_s": budget_s,
        "wall_s": state.wall_s,
        "best_step": best["step"],
        "chosen_by": f"training {s.objective} (hard fraction of the {s.n_train} training states)",
        "improved": best["step"] > 0,
        "start_train_hard": history[0]["train_hard"],
        "theta": best["theta"],
        "poles": _poles_json(theta_best, s.box),
        "K": np.asarray(K, dtype=float).tolist(),
        "u_max": s.u_max,
        "objective": s.objective,
        "train_hard": best["train_hard"],
        "history": history,
    }
