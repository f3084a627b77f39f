"""The least-squares problem of :func:`ripjax.identify.fit.fit`: the logs cut into shooting segments, the
residuals and their Gauss-Newton normal equations (issue 21).

**Residual: the simulation error of the angles.**  Each log is cut into shooting segments of about
``segment_s`` seconds (multiple shooting); segment ``j`` starts from its own unknown state ``x0_j`` and is
integrated through the logged input (held per sample, RK4 between samples: :mod:`ripjax.identify.openloop`).
With ``y_k`` the measured angles ``(x1, x2)`` and ``x_hat_k(theta, x0_j)`` the simulated state::

    r_y = [ x_hat_k[:2](theta, x0_j) - y_k ]                      every sample k of every segment j
    r_c = w (1, 1, tau, tau) * (x_hat_end_j(theta, x0_j) - x0_{j+1})   consecutive segments of one log

and the fit minimises ``|r_y|^2 + |r_c|^2`` over the coordinates ``theta`` (:mod:`ripjax.identify.coords`:
``a, c, m g L, Km, Be, Kf, Bp, ...``) and every segment's ``x0_j``.  The continuity residual ``r_c``
(weight ``w``, rates weighted by the time ``tau``) makes the converged segments one trajectory, while the
iterates may be discontinuous: that is what keeps a long log, or one that passes near the unstable upright,
from turning the fit into a search for a phase (single shooting from a start 20 % off drifts by whole
periods over 30 s and has many local minima).

The residuals and the normal-equation blocks are jitted per segment (``vmap`` over segments); the
Levenberg-Marquardt iteration on them and the standard errors are :mod:`ripjax.identify.fit`.
"""

from __future__ import annotations

import math
from functools import partial
from typing import TYPE_CHECKING, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..errors import InputError
from ..params import Params
from .coords import Coordinates, coordinates, params_of
from .logs import Log
from .openloop import open_loop_states

if TYPE_CHECKING:
    from collections.abc import Sequence

    from numpy.typing import ArrayLike

__all__ = ["FitSettings", "DEFAULT_SETTINGS", "MIN_BLOCKS", "Problem", "make_problem", "residuals", "total_cost",
           "normal_equations", "simulated_angles"]


class FitSettings(NamedTuple):
    """Settings of :func:`~ripjax.identify.fit.fit`: shooting ``segment_s`` (s), at most ``max_iter`` LM
    iterations, convergence when an accepted step lowers the cost by less than ``rtol`` (relative), continuity
    weight ``w`` and rate time
    ``tau`` (s), ``n_sub`` RK4 steps per sample, the initial damping ``lambda0``, and the run of ``block_s`` seconds
    over which the robust standard errors let the measurement errors be correlated (``None``: one shooting
    segment, the cluster-robust covariance with the segments as clusters)."""

    segment_s: float = 1.0
    max_iter: int = 60
    rtol: float = 1e-9
    w: float = 100.0
    tau: float = 0.02
    n_sub: int = 1
    lambda0: float = 1e-3
    block_s: float | None = None


DEFAULT_SETTINGS = FitSettings()

MIN_BLOCKS = 20
"""The robust standard errors use blocks of one segment, but never fewer than this many blocks in all."""


class Problem(NamedTuple):
    """The least-squares problem: the coordinates and the logs cut into padded segments."""

    coords: Coordinates
    H: np.ndarray  # (S, L) sample lengths (0: padding)
    U: np.ndarray  # (S, L) held inputs
    Y: np.ndarray  # (S, L, 2) measured angles
    W: np.ndarray  # (S, L) 1 for a sample, 0 for padding
    X0: np.ndarray  # (S, 4) initial guesses of the segments' starts
    pairs: np.ndarray  # (P, 2) consecutive segments (j, j + 1) of one log
    seg_log: np.ndarray  # (S,) which log
    seg_start: np.ndarray  # (S,) first sample in its log
    logs: tuple
    n_sub: int
    w: np.ndarray  # (4,) continuity weights
    block: int  # samples per block of the robust standard errors

    @property
    def n_unknowns(self) -> int:
        return len(self.coords.names) + 4 * self.H.shape[0]

    @property
    def n_residuals(self) -> int:
        return int(2 * self.W.sum())


def _rate_guess(t, y, k, half=10):
    lo, hi = max(0, k - half), min(len(t) - 1, k + half)
    return (y[hi] - y[lo]) / (t[hi] - t[lo])


def _cut(n: int, seg: int) -> list:
    """Segment starts: every ``seg`` samples; a last piece shorter than half a segment joins the one before."""
    starts = list(range(0, n, seg))
    if len(starts) > 1 and n - starts[-1] < max(2, seg // 2):
        starts.pop()
    return starts


def make_problem(logs: Log | Sequence[Log], template: Params, fit_keys: Sequence[str] | None = None,
                 settings: FitSettings | None = None) -> Problem:
    """Check the logs against the fit (before any work) and cut them into segments.

    Raises:
        InputError: JAX not in float64; a log whose pendulum angle never changes; fewer angle samples than unknowns;
            bad keys (:func:`~ripjax.identify.coords.coordinates`).
    """
    settings = DEFAULT_SETTINGS if settings is None else settings
    if jnp.result_type(float) != jnp.float64:
        raise InputError("the fit needs float64 (its standard errors are 1e-4 of the estimates and below): call "
                         "jax.config.update('jax_enable_x64', True) before the first array (the CLI runs in float64)")
    if isinstance(logs, Log):
        logs = [logs]
    logs = tuple(logs)
    if not logs or not all(isinstance(g, Log) for g in logs):
        raise InputError("logs must be one or more ripjax.identify.Log")
    coords = coordinates(template, fit_keys)
    for g in logs:
        if np.ptp(g.x2) == 0:
            raise InputError(f"{g.name}: the pendulum angle x2 never changes (it reads {g.x2[0]:g} rad throughout): "
                             "nothing to identify; record the pendulum swinging (ripjax excite)")
    starts, lens = [], []
    for i, g in enumerate(logs):
        h = float(np.median(np.diff(g.t)))
        seg = max(2, int(round(settings.segment_s / h)))
        s = _cut(g.n, seg)
        for j, s0 in enumerate(s):
            end = s[j + 1] if j + 1 < len(s) else g.n
            starts.append((i, s0, end))
            lens.append(end - s0)
    S, L = len(starts), max(lens)
    n_unknowns = len(coords.names) + 4 * S
    n_samples = sum(g.n for g in logs)
    if 2 * n_samples <= n_unknowns:
        raise InputError(f"fewer samples than parameters: {n_samples} samples ({2 * n_samples} angles) for "
                         f"{n_unknowns} unknowns ({len(coords.names)} combinations + 4 initial states of each of "
                         f"{S} segments); record a longer log")
    H, U, W = np.zeros((S, L)), np.zeros((S, L)), np.zeros((S, L))
    Y, X0 = np.zeros((S, L, 2)), np.zeros((S, 4))
    pairs, seg_log, seg_start = [], np.zeros(S, int), np.zeros(S, int)
    for j, (i, s0, end) in enumerate(starts):
        g = logs[i]
        n = end - s0
        W[j, :n] = 1.0
        U[j, :n] = g.u[s0:end]
        Y[j, :n, 0], Y[j, :n, 1] = g.x1[s0:end], g.x2[s0:end]
        H[j, : n - 1] = np.diff(g.t[s0:end])
        if end < g.n:  # the segment's last step reaches the next segment's start
            H[j, n - 1] = g.t[end] - g.t[end - 1]
            pairs.append((j, j + 1))
        X0[j] = [g.x1[s0], g.x2[s0], _rate_guess(g.t, g.x1, s0), _rate_guess(g.t, g.x2, s0)]
        seg_log[j], seg_start[j] = i, s0
    w = settings.w * np.array([1.0, 1.0, settings.tau, settings.tau])
    h = float(np.median(np.concatenate([np.diff(g.t) for g in logs])))
    n_all = sum(g.n for g in logs)
    block = min(L, max(1, n_all // MIN_BLOCKS)) if settings.block_s is None else \
        int(min(L, max(1, round(settings.block_s / h))))
    return Problem(coords, H, U, Y, W, X0, np.array(pairs, int).reshape(-1, 2), seg_log, seg_start, logs,
                   int(settings.n_sub), w, block)


# ---------------------------------------------------------------- the residual and its Jacobian (jitted)


def _static(coords: Coordinates) -> tuple:
    return (coords.names, coords.model, coords.friction, tuple(coords.fixed))


def _rebuild(static, template, scale, fixed_vals) -> Coordinates:
    names, model, friction, fixed_keys = static
    return Coordinates(names, template, scale, dict(zip(fixed_keys, fixed_vals, strict=True)), model, friction)


def _segment(static, template, scale, fixed_vals, n_sub, z, x0, h, u):
    """One segment: the simulated angles at its samples (L, 2) and its end state (4,)."""
    coords = _rebuild(static, template, scale, fixed_vals)
    p = params_of(coords, template + scale * z)
    xs = open_loop_states(p, x0, h, u, n_sub)
    return xs[:-1, :2], xs[-1]


@partial(jax.jit, static_argnames=("static", "n_sub"))
def _forward(static, template, scale, fixed_vals, n_sub, z, X0, H, U):
    f = lambda x0, h, u: _segment(static, template, scale, fixed_vals, n_sub, z, x0, h, u)  # noqa: E731
    return jax.vmap(f)(X0, H, U)


@partial(jax.jit, static_argnames=("static", "n_sub", "block"))
def _linearised(static, template, scale, fixed_vals, n_sub, z, X0, H, U, Y, W, block):
    """Residuals and the normal-equation blocks of the angle residuals, per segment; and the blocks of the
    sandwich's middle term: the scores ``J^T r`` summed over runs of ``block`` samples, multiplied out."""
    def one(x0, h, u, y, wt):
        f = lambda zz, xx: _segment(static, template, scale, fixed_vals, n_sub, zz, xx, h, u)  # noqa: E731
        (ang, end) = f(z, x0)
        (Jz, Jx), (Ez, Ex) = jax.jacfwd(f, argnums=(0, 1))(z, x0)
        r = (ang - y) * wt[:, None]  # (L, 2)
        Jz = Jz * wt[:, None, None]  # (L, 2, p)
        Jx = Jx * wt[:, None, None]
        sz = jnp.einsum("lap,la->lp", Jz, r)  # per-sample scores
        sx = jnp.einsum("lap,la->lp", Jx, r)
        n = sz.shape[0]
        pad = (-n) % block
        Sz = jnp.pad(sz, ((0, pad), (0, 0))).reshape(-1, block, sz.shape[1]).sum(1)
        Sx = jnp.pad(sx, ((0, pad), (0, 0))).reshape(-1, block, 4).sum(1)
        Jz, Jx, r = Jz.reshape(-1, z.size), Jx.reshape(-1, 4), r.reshape(-1)
        return (r @ r, Jz.T @ Jz, Jz.T @ Jx, Jx.T @ Jx, Jz.T @ r, Jx.T @ r, end, Ez, Ex,
                Sz.T @ Sz, Sz.T @ Sx, Sx.T @ Sx)

    return jax.vmap(one)(X0, H, U, Y, W)


def _args(problem: Problem):
    c = problem.coords
    dt = jnp.result_type(float)
    return (_static(c), jnp.asarray(c.template, dt), jnp.asarray(c.scale, dt),
            jnp.asarray(np.array(list(c.fixed.values()), float), dt))


def residuals(problem: Problem, z: ArrayLike, X0: ArrayLike) -> tuple:
    """``(r_y (S, L, 2) with padding 0, r_c (P, 4))`` at the dimensionless coordinates ``z`` and the segment
    starts ``X0`` (NumPy; what :func:`~ripjax.identify.fit.fit` minimises)."""
    static, t, s, f = _args(problem)
    ang, end = _forward(static, t, s, f, problem.n_sub, jnp.asarray(z), jnp.asarray(X0), jnp.asarray(problem.H),
                        jnp.asarray(problem.U))
    ry = (np.asarray(ang) - problem.Y) * problem.W[..., None]
    P = problem.pairs
    rc = (np.asarray(end)[P[:, 0]] - np.asarray(X0)[P[:, 1]]) * problem.w if len(P) else np.zeros((0, 4))
    return ry, rc


def total_cost(problem: Problem, z: ArrayLike, X0: ArrayLike) -> float:
    """``|r_y|^2 + |r_c|^2`` at ``(z, X0)``; ``inf`` where the simulation is not finite."""
    ry, rc = residuals(problem, z, X0)
    c = float(np.sum(ry**2) + np.sum(rc**2))
    return c if math.isfinite(c) else math.inf


def normal_equations(problem: Problem, z: ArrayLike, X0: ArrayLike, meat: bool = False) -> tuple:
    """``(cost, A, g)``: the cost ``|r_y|^2 + |r_c|^2`` and the Gauss-Newton normal equations ``A = J^T J``,
    ``g = J^T r`` over the unknowns ``(z, X0 flattened)``, with ``J`` from ``jax.jacfwd`` per segment (what
    :func:`~ripjax.identify.fit.fit` solves; the tests compare it with central differences of :func:`residuals`).
    With ``meat``: ``(cost, A, g, M)``, ``M`` the robust standard errors' middle term (the blocks' scores)."""
    return _normal(problem, np.asarray(z, dtype=np.float64), np.asarray(X0, dtype=np.float64), meat)


def _assemble(p, S, zz, zx, xx):
    n = p + 4 * S
    A = np.zeros((n, n))
    A[:p, :p] = zz.sum(0)
    for j in range(S):
        sl = slice(p + 4 * j, p + 4 * j + 4)
        A[:p, sl] = zx[j]
        A[sl, :p] = zx[j].T
        A[sl, sl] = xx[j]
    return A


def _normal(problem: Problem, z, X0, meat: bool = False):
    """``(cost, A, g)`` of the Gauss-Newton normal equations over ``(z, X0 flattened)`` (and with ``meat`` the
    sandwich's middle term ``M``)."""
    static, t, s, f = _args(problem)
    out = _linearised(static, t, s, f, problem.n_sub, jnp.asarray(z), jnp.asarray(X0), jnp.asarray(problem.H),
                      jnp.asarray(problem.U), jnp.asarray(problem.Y), jnp.asarray(problem.W), problem.block)
    cy, Azz, Azx, Axx, gz, gx, end, Ez, Ex, Mzz, Mzx, Mxx = (np.asarray(a) for a in out)
    p, S = z.size, X0.shape[0]
    A = _assemble(p, S, Azz, Azx, Axx)
    g = np.concatenate([gz.sum(0), gx.ravel()])
    cost = float(cy.sum())
    w = problem.w
    for j, k in problem.pairs:
        rc = w * (end[j] - X0[k])
        Jz, Jj, Jk = w[:, None] * Ez[j], w[:, None] * Ex[j], -np.diag(w)
        sj, sk = slice(p + 4 * j, p + 4 * j + 4), slice(p + 4 * k, p + 4 * k + 4)
        blocks = ((slice(0, p), Jz), (sj, Jj), (sk, Jk))
        for si, Ji in blocks:
            g[si] += Ji.T @ rc
            for sm, Jm in blocks:
                A[si, sm] += Ji.T @ Jm
        cost += float(rc @ rc)
    cost = cost if math.isfinite(cost) else math.inf
    if meat:
        return cost, A, g, _assemble(p, S, Mzz, Mzx, Mxx)
    return cost, A, g


def simulated_angles(problem: Problem, z: ArrayLike, X0: ArrayLike) -> list:
    """The simulated angles of the fitted segments, per log (N, 2)."""
    static, t, s, f = _args(problem)
    ang, _ = _forward(static, t, s, f, problem.n_sub, jnp.asarray(z), jnp.asarray(X0), jnp.asarray(problem.H),
                      jnp.asarray(problem.U))
    ang = np.asarray(ang)
    out = [np.zeros((g.n, 2)) for g in problem.logs]
    for j in range(ang.shape[0]):
        n = int(problem.W[j].sum())
        i, s0 = problem.seg_log[j], problem.seg_start[j]
        out[i][s0 : s0 + n] = ang[j, :n]
    return out
