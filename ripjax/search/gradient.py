"""Gradient search over pole locations that enlarges the region of initial states with MP < pi.

The chain is ``theta -> poles (pole_params) -> K (Ackermann, place) -> rollouts -> surrogate``,
differentiated end to end in *forward* mode: ``theta`` has only 4 entries, so ``jax.jacfwd`` carries 4
tangents along the ``lax.scan`` and memory stays O(N) (reverse mode would store every one of the
5000 steps of every start: 2^10 starts x 5000 steps x ~60 intermediates x 4 bytes ~ 1.2 GB, growing
with ``t_final``).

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

import dataclasses
import functools
import hashlib
import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import optax

from .. import _checks
from .._checks import positive_float
from ..closed_loop import make_loop
from ..errors import InputError
from ..linearize import linearize
from ..metrics import DEFAULT_SETTLE, SettleTolerance, verdicts
from ..params import PAPER_PARAMS, Params
from ..place import C1, C2, place_from_coefficients
from ..poles import format_poles, parse_poles
from .checkpoint import read_checkpoint, seal, validate_checkpoint, write_json_atomic
from .driver import SearchState, Step, run_gradient
from .problem import DEFAULT_REGION, RegionBox, measures, sobol_states
from .space import DEFAULT_BOX, DesignBox, poles_to_theta, theta_to_coefficients, theta_to_poles
from .surrogate import SurrogateConfig, surrogate_batch

__all__ = ["SearchSettings", "run_search", "gain_from_theta", "initial_theta", "normalise_init", "checkpoint_path",
           "make_value_and_grad", "surrogate_jacobian", "robust_mean_gradient", "hard_scores", "hard_objective",
           "INITS", "OBJECTIVES"]

INITS = ("C1", "C2", "random")
"""Named starts; ``init`` may also be a pole string inside the design box."""

OBJECTIVES = ("caught", "held")
"""``caught`` (default): held and settled at t_f; ``held``: MP < pi only (the paper's criterion)."""


MAX_LR = 100.0
"""The largest Adam learning rate a search takes: beyond it one step throws theta (the design space, where
the poles span the box over a few units) past any pole the box holds, and float32 past its range."""


@dataclass(frozen=True)
class SearchSettings:
    """Everything that determines a search run (its fingerprint guards ``resume``)."""

    init: str = "C2"
    objective: str = "caught"
    u_max: float | None = None
    steps: int = 100
    seed: int = 0
    lr: float = 0.05
    n_train: int = 1024
    train_seed: int = 1
    n_validation: int = 2**14
    eval_every: int = 10
    tau_start: float = 0.3
    tau_end: float = 0.1
    width_start: float = 1.0
    width_end: float = 0.05
    t_final: float = 5.0
    dt: float = 1e-3
    box: DesignBox = DEFAULT_BOX
    region: RegionBox = DEFAULT_REGION
    surrogate: SurrogateConfig = field(default_factory=SurrogateConfig)
    params: Params = PAPER_PARAMS
    settle: SettleTolerance = DEFAULT_SETTLE
    arm_limit: float | None = None
    softness_start: float = 0.5
    softness_end: float = 0.15
    grad_clip_quantile: float | None = 0.9

    def __post_init__(self):
        object.__setattr__(self, "init", normalise_init(self.init, self.box))
        if self.objective not in OBJECTIVES:
            raise InputError(f"objective must be one of {', '.join(OBJECTIVES)}, got {self.objective!r}")
        if self.u_max is not None:
            object.__setattr__(self, "u_max", positive_float("u_max", self.u_max))
        if self.arm_limit is not None:
            object.__setattr__(self, "arm_limit", positive_float("arm_limit", self.arm_limit))
        for name in ("steps", "n_train", "eval_every", "n_validation"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 1:
                raise InputError(f"{name} must be a whole number >= 1, got {v!r}")
        for name in ("seed", "train_seed"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 0:
                raise InputError(f"{name} must be a whole number >= 0, got {v!r}")
        for name in ("lr", "tau_start", "tau_end", "width_start", "width_end", "softness_start", "softness_end"):
            positive_float(name, getattr(self, name))
        if float(self.lr) > MAX_LR:
            raise InputError(f"lr must be at most {MAX_LR:g} (a step in the design space theta; default 0.05), got "
                             f"{self.lr!r}")
        q = self.grad_clip_quantile
        if q is not None and not (isinstance(q, int | float) and 0.0 < q <= 1.0):
            raise InputError(f"grad_clip_quantile must be in (0, 1] or None, got {q!r}")
        _checks.n_steps(self.t_final, self.dt)
        for name, typ in (("box", DesignBox), ("region", RegionBox), ("surrogate", SurrogateConfig),
                          ("params", Params), ("settle", SettleTolerance)):
            if not isinstance(getattr(self, name), typ):
                raise InputError(f"{name} must be a {typ.__name__}, got {type(getattr(self, name)).__name__}")

    def to_dict(self) -> dict:
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        d["box"], d["region"] = self.box.to_dict(), self.region.to_dict()
        d["surrogate"], d["params"] = self.surrogate.to_dict(), self.params.to_dict()
        d["settle"] = self.settle.to_dict()
        d["precision"] = "float64" if jax.config.jax_enable_x64 else "float32"
        return d

    def fingerprint(self) -> str:
        return hashlib.sha256(json.dumps(self.to_dict(), sort_keys=True).encode()).hexdigest()[:16]

    def schedule(self, k: int):
        """``(tau, width, softness)`` at step ``k``: geometric from start to end over the run."""
        f = k / max(1, self.steps - 1)
        tau = self.tau_start * (self.tau_end / self.tau_start) ** f
        width = self.width_start * (self.width_end / self.width_start) ** f
        softness = self.softness_start * (self.softness_end / self.softness_start) ** f
        return tau, width, softness


def checkpoint_path(out) -> Path:
    out = Path(out)
    return out.with_name(out.stem + ".ckpt.json")


def random_thetas(seed: int, n: int) -> np.ndarray:
    """``n`` seeded draws of ``theta``, uniform over the whole design box's parameterisation."""
    return np.random.default_rng(seed).uniform(-np.pi / 2, np.pi / 2, size=(n, 4))


def normalise_init(init, box: DesignBox = DEFAULT_BOX) -> str:
    """``init`` as stored in the settings: ``"C1"``, ``"C2"``, ``"random"`` (any case), or a pole string
    (anything :func:`ripjax.parse_poles` reads) whose poles all lie in ``box``; refused otherwise."""
    if not isinstance(init, str):
        raise InputError(f"init must be C1, C2, random or a pole string, got {type(init).__name__}")
    key = init.strip().lower()
    if key in ("c1", "c2", "random"):
        return key.upper() if key != "random" else "random"
    try:
        poles = parse_poles(init)
    except ValueError as exc:
        raise InputError(f"init must be one of C1, C2, random or a pole string: {exc}") from None
    for p in poles:
        if not box.contains([p]):
            raise InputError(f"init pole {format_poles([p])} lies outside the design box (re in [{box.re_min:g}, "
                             f"{box.re_max:g}], |im| <= {box.im_max:g}); move it inside or widen the box")
    return format_poles(poles)


def initial_theta(init: str, seed: int, box: DesignBox = DEFAULT_BOX, score=None, n_draws: int = 16) -> np.ndarray:
    """``theta`` of C1, C2 or a pole string (exact), or a seeded random start.

    For ``"random"``: most of the box holds fast poles whose loops fail from almost every start, where
    the surrogate is flat; so ``n_draws`` seeded draws are scored with ``score(theta)`` (the training
    hard fraction) and the best one is the start.  Without ``score`` the first draw is returned.
    """
    if init == "C1":
        return poles_to_theta(C1, box)
    if init == "C2":
        return poles_to_theta(C2, box)
    if init == "random":
        draws = random_thetas(seed, n_draws if score is not None else 1)
        if score is None:
            return draws[0]
        return draws[int(np.argmax([score(t) for t in draws]))]
    return poles_to_theta(parse_poles(normalise_init(init, box)), box)


def gain_from_theta(theta, params: Params = PAPER_PARAMS, box: DesignBox = DEFAULT_BOX, lin=None):
    """``K`` for the poles of ``theta`` (differentiable)."""
    A, B, _, _ = linearize(params) if lin is None else lin
    return place_from_coefficients(A, B, theta_to_coefficients(theta, box))


def robust_mean_gradient(J, quantile):
    """The mean of the per-start gradients ``J`` (N, 4), each clipped to the ``quantile`` of their norms.

    Forward mode gives every start's gradient at no extra cost (4 tangents, whatever the number of
    outputs).  Over a 5 s horizon a few starts near the boundary have tangents that grew
    exponentially along the rollout and would otherwise set the direction alone (measured: without
    clipping the caught search climbed for 25 steps, then the surrogate fell from 0.50 to 0.27 while
    Adam followed those starts).  ``quantile=None``: the exact gradient of the mean.
    """
    J = jnp.where(jnp.isfinite(J), J, 0.0)
    if quantile is None:
        return jnp.mean(J, axis=0)
    norm = jnp.sqrt(jnp.sum(J * J, axis=1) + 1e-30)
    cap = jnp.quantile(norm, quantile)
    return jnp.mean(J * jnp.minimum(1.0, cap / norm)[:, None], axis=0)


def surrogate_jacobian(settings: SearchSettings):
    """``g(theta, tau, width, softness, X) -> (J (N, 4), (surrogate, train_hard))``, not jitted: the per-start
    forward-mode derivatives of the smooth indicator of ``settings.objective`` over the states ``X``
    (the building block of :func:`make_value_and_grad` and of the population search, which vmaps it
    over its members, :mod:`ripjax.search.population`)."""
    s, cfg = settings, settings.surrogate
    lin = linearize(s.params)
    n_steps = _checks.n_steps(s.t_final, s.dt)
    dtype = jnp.result_type(float)

    def per_start(theta, tau, width, softness, X):
        K = gain_from_theta(theta, s.params, s.box, lin)
        loop = make_loop(K, params=s.params, dt=s.dt, u_max=s.u_max, sat_width=width, dtype=dtype)
        sur, hard, _, _, p = surrogate_batch(loop, X, tau, softness, n_steps=n_steps, config=cfg,
                                             objective=s.objective, settle=s.settle, arm_limit=s.arm_limit)
        return p, (sur, hard)

    return jax.jacfwd(per_start, has_aux=True)


def make_value_and_grad(settings: SearchSettings, X):
    """``f(theta, tau, width, softness) -> (grad, (surrogate, train_hard))``: jitted forward-mode derivative
    of the surrogate fraction of ``settings.objective`` (``train_hard``: the share that never reached
    the surrogate's fall angle, a by-product of the same rollouts).  With
    ``settings.grad_clip_quantile`` the per-start gradients are clipped first
    (:func:`robust_mean_gradient`); with ``None`` it is the exact gradient of the surrogate."""
    f = _jitted_value_and_grad(settings, jnp.result_type(float))
    return lambda theta, tau, width, softness: f(theta, tau, width, softness, X)


@functools.lru_cache(maxsize=16)
def _jitted_value_and_grad(s: SearchSettings, dtype):
    """The jitted kernel of :func:`make_value_and_grad`, one per settings and precision: a second search
    with the same settings (a resume, the designer's next "optimise from here", the suite's runs) reuses
    its trace and compiled program instead of tracing the derivative of the batched scan again (about
    5 s of Python per search, measured with cProfile on ``ripjax optimize``)."""
    jac = surrogate_jacobian(s)

    @jax.jit
    def f(theta, tau, width, softness, X):
        # X is an argument, not a closed-over constant: XLA then compiles it as data (a constant batch
        # was compiled for one device, and cannot be sharded across processes), measured 4.6x -> 3.9x
        # the forward time at N = 1024 (docs/benchmarks.md)
        J, aux = jac(theta, tau, width, softness, X)
        return robust_mean_gradient(J, s.grad_clip_quantile), aux

    return f


def hard_scores(K, X, s: SearchSettings) -> dict:
    """``{"held": f, "caught": f}``: the true fractions of ``X`` under ``K`` with the settings' loop."""
    v = verdicts(K, X, params=s.params, t_final=s.t_final, dt=s.dt, u_max=s.u_max, settle=s.settle,
                 arm_limit=s.arm_limit)
    return {"held": float(np.mean(v.held)), "caught": float(np.mean(v.caught))}


def hard_objective(K, X, s: SearchSettings) -> float:
    """The hard version of the search objective (held or caught fraction of ``X``)."""
    return hard_scores(K, X, s)[s.objective]


def _poles_json(theta, box):
    return [[float(p.real), float(p.imag)] for p in theta_to_poles(np.asarray(theta, dtype=np.float64), box)]


class IdealProblem:
    """The search on the ideal loop (a :class:`~ripjax.search.driver.GradientProblem`): ``settings``' training
    states ``X`` and validation states ``V``, schedule, surrogate (``vg``, default :func:`make_value_and_grad`)
    and hard scores: ``score`` is the training fraction with (unless ``validate=False``) the validation ones."""

    def __init__(self, settings: SearchSettings, *, vg=None, validate: bool = True):
        s = self.settings = settings
        self.dtype = jnp.result_type(float)
        self.X = jnp.asarray(sobol_states(s.n_train, s.region, seed=s.train_seed), self.dtype)
        self.lin = linearize(s.params)
        self.validate = validate
        self._vg, self._V = vg, None

    @property
    def V(self):  # made on first use: the designer's problem never needs it
        if self._V is None:
            self._V = jnp.asarray(sobol_states(self.settings.n_validation, self.settings.region, seed=0), self.dtype)
        return self._V

    def gain(self, theta):
        return gain_from_theta(jnp.asarray(theta, self.dtype), self.settings.params, self.settings.box, self.lin)

    def train_score(self, theta) -> float:
        return hard_objective(self.gain(theta), self.X, self.settings)

    def validation_scores(self, theta) -> dict:
        val = hard_scores(self.gain(theta), self.V, self.settings)
        return {"validation": val[self.settings.objective], "validation_held": val["held"],
                "validation_caught": val["caught"]}

    def score(self, theta):
        return self.train_score(theta), (self.validation_scores(theta) if self.validate else {})

    def temperatures(self, k: int, fraction=None):
        return self.settings.schedule(k)

    @property
    def vg(self):  # make_value_and_grad on the training states, made on first use
        if self._vg is None:
            self._vg = make_value_and_grad(self.settings, self.X)
        return self._vg

    def value_and_grad(self, theta, temperatures):
        grad, (sur, _) = self.vg(theta, *(jnp.asarray(v, self.dtype) for v in temperatures))
        return grad, sur

    def announced_measures(self, K, progress: bool, who: str = "optimize") -> dict:
        """:meth:`measures` of ``K``, with one line on stderr first when ``progress``."""
        if progress:
            print(f"{who}: measuring the result on {self.settings.n_validation} validation states, reaches and "
                  "settling", file=sys.stderr, flush=True)
        return self.measures(K)

    def measures(self, K) -> dict:
        s = self.settings
        return measures(K, u_max=s.u_max, params=s.params, n_validation=s.n_validation, region=s.region,
                        t_final=s.t_final, dt=s.dt, settle=s.settle, arm_limit=s.arm_limit)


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
