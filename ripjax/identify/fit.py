"""The fit of ``ripjax identify``: the plant's identifiable combinations from logged angles (issue 21).

**Residual.**  The simulation error of the logged angles over multiple shooting segments, and its
Gauss-Newton normal equations: :mod:`ripjax.identify.shooting` (the problem, :func:`make_problem`,
:func:`residuals`, :func:`normal_equations`, re-exported here).

**Why Levenberg-Marquardt on ``jax.jacfwd``.**  The problem is a small nonlinear least-squares problem
(tens of unknowns per second of log, a few dozen thousand residuals), where Gauss-Newton converges
quadratically near the solution and needs no learning rate, and its ``J^T J`` *is* the covariance the
standard errors need.  Forward mode fits the shape: each segment's residuals depend on ``p + 4``
unknowns only (the coordinates and its own start), so ``jax.jacfwd`` pushes ``p + 4`` tangents through one
scan per segment (``vmap`` over segments), with no reverse pass storing the trajectory.  Levenberg's damping
``(J^T J + lambda diag(J^T J)) delta = -J^T r`` (Marquardt's scaling, so the step does not depend on units)
with ``lambda`` divided by 3 on an accepted step and multiplied by 4 on a rejected one makes it robust far
from the solution.  An optax optimiser (Adam) would need thousands of steps and a tuned rate for what
Gauss-Newton does in ten.

**Standard errors.**  The Gauss-Newton covariance with the residual variance, ``s^2 [(J^T J)^-1]_theta`` with
``s^2 = |r_y|^2 / (2 N - n_unknowns)`` (as MATLAB's ``nlgreyest`` reports it: :attr:`FitResult.se_gn`), assumes
independent measurement errors.  Encoder quantisation errors are not: an angle that moves slowly, or rests,
stays on one count for many samples (seconds, when the arm stops during the free swing).  The reported
:attr:`FitResult.se` is therefore the larger of that and the sandwich ``[A^-1 M A^-1]_theta 2N / (2N -
n_unknowns)``, ``A = J^T J``, ``M = sum_b S_b S_b^T`` with ``S_b`` the score ``J^T r`` summed over a block ``b``
(by default one shooting segment, at most ``N / 20`` samples: the cluster-robust covariance; with few blocks it
can come out below the Gauss-Newton one by chance, while correlated errors only widen the true spread), and the
correlation matrix comes from the sandwich.  The recovery study
(``results/identify/``) measures how often each covers the actual error.

Not converged (``max_iter`` iterations, or the damping grew without bound): :class:`~ripjax.errors.InputError`,
so the CLI keeps nothing.
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from ..errors import InputError
from ..params import Params

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

    from .logs import Log
from .coords import combinations, raw_jacobian, raw_values
from .shooting import (
    DEFAULT_SETTINGS,
    FitSettings,
    Problem,
    make_problem,
    normal_equations,
    residuals,
    simulated_angles,
    total_cost,
)

__all__ = ["FitSettings", "DEFAULT_SETTINGS", "FitResult", "Problem", "make_problem", "fit", "residuals",
           "normal_equations", "NotConverged", "NON_NEGATIVE"]


class NotConverged(InputError):
    """The fit did not converge (a one-line error: the CLI writes nothing)."""


class FitResult(NamedTuple):
    """What :func:`fit` returns.

    Attributes:
        names: the fitted combinations; ``estimate``, ``se`` (standard errors), ``corr`` (correlation matrix)
            and ``cov`` in the same order and in physical units.
        params: the fitted plant (raw values: the fixed ones at the template); ``raw_se`` the delta-method
            standard errors of the raw values the combinations determine.
        combinations: ``a, b, c, mgL, Km, ...`` of the fitted plant (``b`` derived).
        fixed: the raw parameters kept at the template, with why.
        sigma: the residual standard deviation (rad); ``rms`` per log ``{"x1": ..., "x2": ...}``.
        simulated: per log the simulated angles (N, 2) of the fitted segments.
        iterations: accepted Levenberg-Marquardt steps; ``converged`` (always true: otherwise :class:`NotConverged`).
        wall_s: the fit's wall-clock (s); ``history`` the cost after each accepted iteration.
        n_residuals: angle residuals (2 per sample); ``n_unknowns`` coordinates + 4 per segment; ``segments``.
        X0: the segments' fitted starts; ``z`` the dimensionless coordinates.
        clipped: estimates below 0 of keys that cannot be negative, set to 0 in ``params``.
        se_gn: the Gauss-Newton standard errors (residual variance, independent errors); ``se`` is the larger of
            these and the cluster-robust sandwich's.
    """

    names: tuple
    estimate: np.ndarray
    se: np.ndarray
    corr: np.ndarray
    cov: np.ndarray
    params: Params
    raw_se: dict
    combinations: dict
    fixed: dict
    sigma: float
    rms: list
    simulated: list
    iterations: int
    converged: bool
    wall_s: float
    history: list
    n_residuals: int
    n_unknowns: int
    segments: int
    X0: np.ndarray
    z: np.ndarray
    clipped: dict
    se_gn: np.ndarray

    def table(self) -> dict:
        """``{name: {"estimate", "se", "rel_se"}}`` for the records."""
        return {n: {"estimate": float(v), "se": float(s), "rel_se": float(s / abs(v)) if v else None,
                    "se_gauss_newton": float(sg)}
                for n, v, s, sg in zip(self.names, self.estimate, self.se, self.se_gn, strict=True)}


_WHY_FIXED = {
    "m": "the scale: every torque constant scaled by one factor gives the same angles, so the logs cannot "
         "determine it; kept at the template (weigh the pendulum)",
    "g": "known",
}


def fit(logs: Log | Sequence[Log], template: Params, fit_keys: Sequence[str] | None = None,
        settings: FitSettings | None = None, progress: Callable[[int, float, float], None] | None = None,
        problem: Problem | None = None) -> FitResult:
    """Fit the plant to ``logs`` (:class:`~ripjax.identify.logs.Log`, one or several experiments) from ``template``.

    ``fit_keys``: raw parameter names to free (default: all of the template's model keys but ``g``; the rigid
    body's ``m, r, L, Je`` become the combinations ``a, c, m g L``, see :mod:`ripjax.identify.coords`).
    ``progress(iteration, cost, lambda)`` is called after each iteration.

    Raises:
        InputError: bad logs or keys (:func:`make_problem`); :class:`NotConverged`.

    A worked example (a log, the fit, the robust design on it): docs/identify.md and ``examples/identify/``.
    """
    t_start = time.perf_counter()
    settings = DEFAULT_SETTINGS if settings is None else settings
    problem = make_problem(logs, template, fit_keys, settings) if problem is None else problem
    coords = problem.coords
    p = len(coords.names)
    z = np.zeros(p)
    X0 = problem.X0.copy()
    cost, A, g = normal_equations(problem, z, X0)
    if not math.isfinite(cost):
        raise NotConverged("the fit cannot start: the template's simulation of the logs is not finite")
    lam = settings.lambda0
    history, converged, it = [cost], False, 0
    for it in range(1, settings.max_iter + 1):
        D = np.maximum(np.diag(A), 1e-12 * max(np.diag(A).max(), 1e-300))
        accepted = False
        while lam < 1e12:
            try:
                delta = np.linalg.solve(A + lam * np.diag(D), -g)
            except np.linalg.LinAlgError:
                lam *= 4
                continue
            z_new, X_new = z + delta[:p], X0 + delta[p:].reshape(-1, 4)
            c_new = total_cost(problem, z_new, X_new)
            if c_new < cost:
                accepted = True
                break
            lam *= 4
        if not accepted:
            converged = _small(A, g, cost)
            break
        decrease = (cost - c_new) / cost
        z, X0 = z_new, X_new
        cost, A, g = normal_equations(problem, z, X0)
        history.append(cost)
        lam = max(lam / 3, 1e-12)
        if progress is not None:
            progress(it, cost, lam)
        if decrease < settings.rtol or np.max(np.abs(delta[:p])) < 1e-10:
            converged = True
            break
    if not converged:
        raise NotConverged(f"the fit did not converge in {it} iterations (cost {cost:.3g} rad^2, damping "
                           f"{lam:.2g}); nothing was kept. Check that the template is within a factor of 2 of the "
                           "rig, that the logs are in radians (or give --counts-per-rev) and x2 = 0 is upright")
    return _result(problem, z, X0, A, cost, it, history, time.perf_counter() - t_start)


def _small(A, g, cost) -> bool:
    """No decrease possible: converged when the gradient is negligible relative to the cost's scale."""
    return float(np.max(np.abs(g) / np.sqrt(np.maximum(np.diag(A), 1e-300)))) < 1e-6 * math.sqrt(max(cost, 1e-300))


def _result(problem: Problem, z, X0, A, cost, iterations, history, wall) -> FitResult:
    coords = problem.coords
    p = len(coords.names)
    ry, rc = residuals(problem, z, X0)
    ssr = float(np.sum(ry**2))
    dof = problem.n_residuals - problem.n_unknowns
    s2 = ssr / dof
    Ainv = np.linalg.pinv(A, rcond=1e-14, hermitian=True)
    _, _, _, M = normal_equations(problem, z, X0, meat=True)
    scale2 = np.outer(coords.scale, coords.scale)
    cov_gn = s2 * Ainv[:p, :p] * scale2
    cov_sw = (Ainv @ M @ Ainv)[:p, :p] * scale2 * (problem.n_residuals / dof)
    theta = coords.template + coords.scale * z
    se_sw = np.sqrt(np.maximum(np.diag(cov_sw), 0.0))
    se_gn = np.sqrt(np.maximum(np.diag(cov_gn), 0.0))
    d = np.where(se_sw > 0, se_sw, 1.0)
    corr = cov_sw / np.outer(d, d)
    se = np.maximum(se_sw, se_gn)  # correlated errors only widen; the sandwich of few blocks can come out below
    cov = corr * np.outer(se, se)
    raw = raw_values(coords, theta)
    keys, Jr = raw_jacobian(coords, theta)
    raw_cov = Jr @ cov @ Jr.T
    raw_se = {k: float(math.sqrt(max(raw_cov[i, i], 0.0))) for i, k in enumerate(keys) if k not in coords.fixed}
    clipped = {k: v for k, v in raw.items() if k in NON_NEGATIVE and v < 0}
    params = _plant({**raw, **dict.fromkeys(clipped, 0.0)}, coords.model)
    if params is None:
        bad = ", ".join(f"{k} = {v:.3g}" for k, v in raw.items() if k in ("m", "r", "L", "Je") and v <= 0)
        raise NotConverged(f"the fit converged to a plant that is not physical ({bad}); nothing was kept. "
                           "Check the template and the logs, or fix these keys at the template (--fit without them)")
    sim = simulated_angles(problem, z, X0)
    rms = []
    for g, s in zip(problem.logs, sim, strict=True):
        rms.append({"x1": float(np.sqrt(np.mean((s[:, 0] - g.x1) ** 2))),
                    "x2": float(np.sqrt(np.mean((s[:, 1] - g.x2) ** 2)))})
    fixed = {k: {"value": v, "why": _WHY_FIXED.get(k, "not in --fit")} for k, v in coords.fixed.items()}
    return FitResult(coords.names, theta, se, corr, cov, params, raw_se, combinations(params), fixed,
                     math.sqrt(s2), rms, sim, iterations, True, wall, history, problem.n_residuals,
                     problem.n_unknowns, problem.H.shape[0], X0, z, clipped, se_gn)


NON_NEGATIVE = ("Be", "Kf", "Bp", "tau_c_arm", "tau_c_pend", "u_deadband")
"""Keys that cannot be negative: an estimate below 0 (noise about a true 0) is set to 0 in :attr:`FitResult.params`
and listed in :attr:`FitResult.clipped` (the estimate and its standard error are reported as they came)."""


def _plant(raw, model):
    try:
        return Params(**raw, model=model)
    except InputError:
        return None
