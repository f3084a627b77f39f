"""The search problem on the ideal loop: the surrogate's forward-mode gradient, the hard scores and
:class:`IdealProblem` (what :func:`ripjax.search.gradient.run_search` and the other searches climb).

The chain is ``theta -> poles (pole_params) -> K (Ackermann, place) -> rollouts -> surrogate``,
differentiated end to end in *forward* mode: ``theta`` has only 4 entries, so ``jax.jacfwd`` carries 4
tangents along the ``lax.scan`` and memory stays O(N) (reverse mode would store every one of the
5000 steps of every start: 2^10 starts x 5000 steps x ~60 intermediates x 4 bytes ~ 1.2 GB, growing
with ``t_final``).
"""

from __future__ import annotations

import functools
import sys

import jax
import jax.numpy as jnp
import numpy as np

from .. import _checks
from ..closed_loop import make_loop
from ..linearize import linearize
from ..metrics import verdicts
from ..params import PAPER_PARAMS, Params
from ..place import place_from_coefficients
from .problem import measures, sobol_states
from .settings import SearchSettings
from .space import DEFAULT_BOX, DesignBox, theta_to_coefficients
from .surrogate import surrogate_batch

__all__ = ["IdealProblem", "gain_from_theta", "robust_mean_gradient", "surrogate_jacobian", "make_value_and_grad",
           "hard_scores", "hard_objective", "kernel_settings", "KERNEL_FIELDS"]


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
    f = _jitted_value_and_grad(kernel_settings(settings), jnp.result_type(float))
    return functools.partial(f, X=X)  # .func: the compiled derivative, shared by settings with one kernel


KERNEL_FIELDS = ("objective", "u_max", "t_final", "dt", "box", "surrogate", "params", "settle", "arm_limit",
                 "grad_clip_quantile")
"""The fields of :class:`~ripjax.search.settings.SearchSettings` the surrogate's derivative reads."""


def kernel_settings(settings: SearchSettings) -> SearchSettings:
    """``settings`` with every field the derivative does not read (the start, the schedule, the step
    count, the seeds, the state counts) at its default: the key of the compiled derivative, so searches
    that differ only in those (the suite's, a resume, the designer's next run) share one trace and program."""
    return SearchSettings(**{name: getattr(settings, name) for name in KERNEL_FIELDS})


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
