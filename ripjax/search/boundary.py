"""The boundary-integral gradient of the hard caught fraction (issue 22, "better gradients of the hard
objective").

The caught fraction of the region box ``B = [lower, upper]`` under the poles ``theta`` is

    F(theta) = vol{x0 in B : caught(x0; theta)} / vol(B) = E_{u ~ U[0,1]^4} [ c(x0(u); theta) ],
    x0(u) = lower + u * (upper - lower),

with ``c`` the hard indicator of :func:`ripjax.metrics.verdicts` (held, settled at t_f within
:class:`~ripjax.metrics.SettleTolerance`, and within the arm limit if the settings give one).  ``F`` is
piecewise constant on any finite set of states, so its sampled form has no useful derivative; its
derivative lives on the boundary of the caught set.

**Lines.**  Slice the box by lines parallel to a coordinate axis ``a``: ``u(t) = base`` with ``u_a = t``,
``t in [0, 1]``.  For *any* fixed axis, Fubini gives ``F = E_base[ ell(base; theta) ]`` with
``ell = |{t in [0, 1] : c(x0(u(t)); theta)}|`` the length of the line inside the caught set; so
``F = E_lines[ell]`` for lines whose axes cycle through the four and whose other three coordinates are
uniform (here a scrambled Sobol set, :func:`make_lines`).

**Margin.**  Along a line, ``c`` switches where a continuous margin ``g(x0; theta)`` changes sign:

    g = max( MP / pi - 1,  max_i |x_i(t_f) - ref_i| / tol_i - 1,  [arm_travel / arm_limit - 1] ),

``c = 1`` iff ``g < 0`` (``MP < pi`` is *held*; the settle band uses ``<=``, equal only on a null set).
The held term makes ``g`` continuous through "fell -> caught" switches: at a held/fell crossing the run
just touches ``|x2| = pi`` and the state at t_f is continuous in ``x0`` there (the integrator freezes a
run only at ``2 pi``), so the settle term stays negative while the held term crosses zero.  Both MP and
the arm travel are running maxima over the RK4 steps: piecewise smooth in ``(x0, theta)``, derivative
that of the argmax step.

**Derivative.**  ``ell = sum over caught segments [t_in, t_out]`` of ``t_out - t_in``.  A crossing
``t_k`` moves with ``theta`` by the implicit-function theorem on ``g(x0(u(t_k)); theta) = 0``:

    dt_k/dtheta = - (dg/dtheta) / (dg/dt),     dg/dt = (upper_a - lower_a) dg/dx0_a,

and ``d ell / dtheta = sum_k s_k dt_k/dtheta`` with ``s_k = +1`` where the caught side is on the left
of ``t_k`` (a segment ends there), ``-1`` where it is on the right.  So

    dF/dtheta = E_lines[ sum_k s_k dt_k/dtheta ]   ( = - E_lines[ sum_k g_theta / |g_t| ] when g is
                                                    continuous: the boundary integral
                                                    - integral over dC of g_theta / |grad g| dS ).

Both partials come from one forward-mode ``jax.jacfwd`` of the rollout at the crossing state (4 tangents
for ``theta``, 1 along the line).  The sign ``s_k`` is taken from the *indicator* (the bisection's
bracket), ``g`` only for the derivative.  Measured at the search's horizon (5 s, float32, the stuck design
of ``experiments/boundary_estimator.py --bracket-check``, ``results/search/boundary_bracket_check.json``):
every crossing there is a settle-term crossing with ``|g_t|`` of order 1e5 per unit ``t``, and ``g`` is far
from linear over a bracket of 6.5e-5 (10 halvings of a 1/15 interval: the run lingers near the separatrix,
then settles or does not): 23 of 33 brackets look discontinuous and 14 have ``sign(g_t) != s_k``.  After 20
halvings (6e-8) ``g`` is continuous across every bracket but one (median jump 1.5 ``|g_t|`` times the
bracket), and the *ratio* ``g_theta / g_t`` moved from the 10-halving one by a median 0.2 % (at most 3 %):
both partials are dominated by the same unstable mode.  So a crossing is
dropped only where the ratio is not finite (a float32 tangent overflow); ``drop_discontinuous=True`` also
drops the crossings whose bracket shows a discontinuous ``g`` (``|g_hi - g_lo| > jump_factor |g_t|
(hi - lo) + 1e-3``, or ``sign(g_t) != s_k``); both counts are reported.

**Crossings.**  A grid of ``m_grid`` points per line (``t_j = j / (m_grid - 1)``, the ends included: one
batched hard rollout of ``n_lines * m_grid`` states), then ``n_bisect`` bisection steps in each grid
interval whose end points differ (one batched rollout of all such intervals per step).  Two crossings
inside one interval are missed (a bias of order the probability of a caught or uncaught sliver thinner
than ``1 / (m_grid - 1)``).  The value estimate is the mean of the refined lengths ``ell``.

**Variance.**  Lines are independent (standard errors: over lines); a crossing at a grazing angle
(``g_t`` small) contributes ``~ 1 / |g_t|``, the heavy tail of every boundary estimator; it is not
clipped here.

Cost, in rollouts: ``n_lines * m_grid + n_bisect * C + 5 C`` for ``C`` crossings (the ``jacfwd`` carries
5 tangents; counted as 5 rollouts).  Every kernel is jitted; the crossings are padded to a power of two
(at least 8) so a search recompiles only when their number doubles.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .. import _checks
from ..closed_loop import FAIL_ANGLE, FREEZE_ANGLE, make_loop, rollout
from ..errors import InputError
from ..linearize import linearize
from ..states import RegionBox, sobol_states
from .ideal import gain_from_theta, hard_objective
from .settings import SearchSettings

__all__ = ["Lines", "make_lines", "line_states", "margin_kernels", "BoundaryGradient", "BoundaryEstimate",
           "boundary_estimate", "boundary_gradient", "line_lengths", "MarginReduction", "MARGIN_TERMS",
           "BoundaryProblem"]

_UNIT = RegionBox(lower=(0.0, 0.0, 0.0, 0.0), upper=(1.0, 1.0, 1.0, 1.0))


class Lines(NamedTuple):
    """Axis-parallel lines through the unit box: line ``i`` runs along ``axis[i]`` through ``base[i]``
    (its ``axis[i]``-th coordinate ignored)."""

    axis: np.ndarray
    """(L,) int, 0..3"""
    base: np.ndarray
    """(L, 4) in [0, 1]"""


def _whole(name, v, lo):
    if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < lo:
        raise InputError(f"{name} must be a whole number >= {lo}, got {v!r}")
    return int(v)


def make_lines(n_lines: int, seed: int = 0) -> Lines:
    """``n_lines`` lines: axes cycling 0, 1, 2, 3, ..., base points the first ``n_lines`` of a scrambled
    Sobol set of the unit box (seed ``seed``; :func:`ripjax.search.problem.sobol_states`)."""
    n = _whole("n_lines", n_lines, 1)
    seed = _whole("seed", seed, 0)
    return Lines(np.arange(n) % 4, sobol_states(n, _UNIT, seed=seed))


def line_states(lines: Lines, t, region: RegionBox):
    """The states ``x0 = lower + u (upper - lower)`` at the positions ``t`` (L, M) (or (L,)) of the lines:
    shape ``t.shape + (4,)`` (jnp, differentiable in ``t``)."""
    lo, hi = jnp.asarray(region.lower), jnp.asarray(region.upper)
    t = jnp.asarray(t)
    axis, base = jnp.asarray(lines.axis), jnp.asarray(lines.base, t.dtype)
    extra = t.ndim - 1
    onehot = (jnp.arange(4) == axis[:, None]).reshape((axis.shape[0],) + (1,) * extra + (4,))
    u = jnp.where(onehot, t[..., None], base.reshape((base.shape[0],) + (1,) * extra + (4,)))
    return (lo + u * (hi - lo)).astype(t.dtype)


@dataclasses.dataclass(frozen=True)
class MarginReduction:
    """The two running maxima the margin needs, reduced on the fly along :func:`ripjax.closed_loop.rollout`:
    MP (``max |x2|``, raised to ``2 pi`` by a blow-up, as ``ripjax.closed_loop.MPReduction``) and the
    arm travel ``max |x1|`` (a frozen or blown-up run keeps its state, so both equal
    :class:`~ripjax.closed_loop.OutcomeReduction`'s); ``finish`` -> ``(mp, arm_travel, x_final)``."""

    def init(self, x0):
        return jnp.abs(x0[1]), jnp.abs(x0[0])

    def update(self, c, k, x, event):
        mp = jnp.maximum(c[0], jnp.abs(x[1]))
        return jnp.where(event.blew_up, jnp.maximum(mp, FREEZE_ANGLE), mp), jnp.maximum(c[1], jnp.abs(x[0]))

    def end_chunk(self, c):
        return c

    def finish(self, c, x_final):
        return c[0], c[1], x_final


MARGIN_TERMS = ("held", "settled", "arm")
"""The terms of ``g`` in order (:func:`margin_kernels`' ``active`` indexes them)."""


class MarginKernels(NamedTuple):
    """The jitted kernels of one :class:`SearchSettings` (see :func:`margin_kernels`)."""

    grid: object
    bisect: object
    derivative: object


def margin_kernels(s: SearchSettings, dtype) -> MarginKernels:
    """Jitted kernels on the ideal loop of ``s`` (hard clip at ``s.u_max``):

    * ``grid(theta, x0 (N, 4)) -> (g, caught)`` (N,) each;
    * ``bisect(theta, axis, base, lo, hi, g_lo, g_hi, caught_lo, n_bisect) -> (lo, hi, g_lo, g_hi)``: ``n_bisect``
      (static) halvings of the brackets ``[lo, hi]`` of the lines ``(axis, base)`` on the indicator;
    * ``derivative(theta, axis, base, t) -> (g, g_theta (C, 4), g_t (C,), active (C,))``: one ``jacfwd`` with
      5 tangents at the positions ``t``, and the index of the term of ``g`` that is its max
      (:data:`MARGIN_TERMS`).
    """
    # cached on what the loop depends on (not on the search's budget, states or schedule)
    return _kernels(dataclasses.replace(SearchSettings(), t_final=s.t_final, dt=s.dt, u_max=s.u_max, box=s.box,
                                        region=s.region, params=s.params, settle=s.settle, arm_limit=s.arm_limit),
                    jnp.dtype(dtype))


@functools.lru_cache(maxsize=16)
def _kernels(s: SearchSettings, dtype) -> MarginKernels:
    lin = linearize(s.params)
    n_steps = _checks.n_steps(s.t_final, s.dt)
    tol = jnp.asarray(s.settle.as_array(), dtype)
    lo_b, hi_b = jnp.asarray(s.region.lower, dtype), jnp.asarray(s.region.upper, dtype)
    arm_limit = s.arm_limit

    def margin(theta, x0):
        K = gain_from_theta(theta, s.params, s.box, lin)
        loop = make_loop(K, params=s.params, dt=s.dt, u_max=s.u_max, dtype=dtype)
        mp, arm, xf = rollout(loop, x0, n_steps, MarginReduction())
        dev = jnp.abs(xf - jnp.zeros(4, dtype).at[0].set(loop.x_ref[0]))
        terms = [mp / FAIL_ANGLE - 1.0, jnp.max(dev / tol) - 1.0]
        caught = (mp < FAIL_ANGLE) & jnp.all(dev <= tol)
        if arm_limit is not None:
            terms.append(arm / arm_limit - 1.0)
            caught = caught & (arm <= arm_limit)
        terms = jnp.stack(terms)
        return jnp.max(terms), (caught, jnp.argmax(terms))

    batch = jax.vmap(margin, in_axes=(None, 0))

    def at(axis, base, t):  # the state at position t of one line
        u = jnp.where(jnp.arange(4) == axis, t, base)
        return lo_b + u * (hi_b - lo_b)

    @jax.jit
    def grid(theta, x0):
        g, (caught, _) = batch(theta, x0)
        return g, caught

    @functools.partial(jax.jit, static_argnames=("n_bisect",))
    def bisect(theta, axis, base, lo, hi, g_lo, g_hi, caught_lo, n_bisect):
        def body(_, c):
            lo, hi, g_lo, g_hi = c
            mid = 0.5 * (lo + hi)
            g, (cm, _) = batch(theta, jax.vmap(at)(axis, base, mid))
            same = cm == caught_lo
            return (jnp.where(same, mid, lo), jnp.where(same, hi, mid), jnp.where(same, g, g_lo),
                    jnp.where(same, g_hi, g))

        return jax.lax.fori_loop(0, n_bisect, body, (lo, hi, g_lo, g_hi))

    @jax.jit
    def derivative(theta, axis, base, t):
        def one(a, b, tt):
            def g5(z):
                g, (_, active) = margin(z[:4], at(a, b, z[4]))
                return g, (g, active)

            J, (g, active) = jax.jacfwd(g5, has_aux=True)(jnp.concatenate([theta, tt[None]]))
            return g, J, active

        g, J, active = jax.vmap(one)(axis, base, t)
        return g, J[:, :4], J[:, 4], active

    return MarginKernels(grid, bisect, derivative)


class BoundaryGradient(NamedTuple):
    """What :func:`boundary_gradient` returns."""

    grad: np.ndarray
    """(4,): the estimate of dF/dtheta"""
    se: np.ndarray
    """(4,): its standard error (over lines)"""
    value: float
    """the estimate of F: the mean refined length inside"""
    n_crossings: int


class BoundaryEstimate(NamedTuple):
    """Everything :func:`boundary_estimate` measured (per line and per crossing, for studies and tests)."""

    grad: np.ndarray
    se: np.ndarray
    value: float
    n_crossings: int
    n_dropped: int
    """crossings whose contribution was set to 0 (module docstring)"""
    n_discontinuous: int
    """crossings whose final bracket shows ``g`` discontinuous or ``g_t`` against ``s_k`` (a diagnostic)"""
    rollouts: int
    """rollouts spent (the jacfwd counted as 5)"""
    grid_fraction: float
    """plain Monte Carlo caught fraction of the grid points"""
    lengths: np.ndarray
    """(L,) refined length inside per line"""
    line_grads: np.ndarray
    """(L, 4) per-line derivative of the length"""
    crossings: dict
    """per crossing: ``line``, ``t``, ``s`` (+1: caught on the left), ``dt_dtheta`` (C, 4), ``g_t``, ``jump``,
    ``dropped``, ``discontinuous``, ``active`` (the term of ``g`` at its max, :data:`MARGIN_TERMS`)"""


def _check(theta, settings, n_lines, m_grid, n_bisect, seed):
    if not isinstance(settings, SearchSettings):
        raise InputError(f"settings must be a ripjax.search.settings.SearchSettings, got {type(settings).__name__}")
    th = np.asarray(_checks.real_array("theta", theta), dtype=np.float64)
    if th.shape != (4,):
        raise InputError(f"theta must have shape (4,), got shape {th.shape}")
    _checks.check_finite("theta", th)
    n_lines = _whole("n_lines", n_lines, 1)
    m_grid = _whole("m_grid", m_grid, 2)
    n_bisect = _whole("n_bisect", n_bisect, 1)
    if n_bisect > 60:
        raise InputError(f"n_bisect must be at most 60 (the bracket is then below any float's resolution), "
                         f"got {n_bisect}")
    return th, n_lines, m_grid, n_bisect, _whole("seed", seed, 0)


def _bucket(n):
    return max(8, 1 << max(0, int(n) - 1).bit_length())


def _crossings(kern, theta, lines, g, caught, m_grid, n_bisect, dtype):
    """The intervals where the grid's indicator changes, bisected: ``(line, lo, hi, g_lo, g_hi, caught_lo)``
    as NumPy arrays of the real crossings (the batch is padded to a power of two)."""
    li, j = np.nonzero(caught[:, 1:] != caught[:, :-1])
    C = li.size
    if C == 0:
        return li, *(np.zeros(0) for _ in range(4)), np.zeros(0, bool)
    pad = _bucket(C)
    li_p, j_p = np.resize(li, pad), np.resize(j, pad)
    step = 1.0 / (m_grid - 1)
    lo, hi = j_p * step, (j_p + 1) * step
    c_lo = caught[li_p, j_p]
    out = kern.bisect(theta, jnp.asarray(lines.axis[li_p]), jnp.asarray(lines.base[li_p], dtype),
                      *(jnp.asarray(a, dtype) for a in (lo, hi, g[li_p, j_p], g[li_p, j_p + 1])), jnp.asarray(c_lo),
                      n_bisect=n_bisect)
    lo, hi, g_lo, g_hi = (np.asarray(a, np.float64)[:C] for a in out)
    return li, lo, hi, g_lo, g_hi, c_lo[:C]


def line_lengths(theta, settings: SearchSettings, lines: Lines, *, m_grid: int, n_bisect: int):
    """``(lengths (L,), crossings t, grid caught (L, M))``: the length of each line inside the caught set
    under ``theta``, from the grid and ``n_bisect`` bisection steps (no derivatives; the hard fraction of
    the lines, for finite differences on the same lines)."""
    kern, dtype, th = _prepare(settings, theta)
    g, caught = _grid(kern, th, lines, settings, m_grid, dtype)
    li, lo, hi, _, _, c_lo = _crossings(kern, th, lines, g, caught, m_grid, n_bisect, dtype)
    t = 0.5 * (lo + hi)
    return _lengths(caught, m_grid, li, t, c_lo), t, caught


def _prepare(settings, theta):
    dtype = jnp.result_type(float)
    return margin_kernels(settings, dtype), dtype, jnp.asarray(theta, dtype)


def _grid(kern, th, lines, settings, m_grid, dtype):
    t = jnp.broadcast_to(jnp.linspace(0.0, 1.0, m_grid, dtype=dtype), (len(lines.axis), m_grid))
    x0 = line_states(lines, t, settings.region).reshape(-1, 4)
    g, caught = kern.grid(th, x0)
    return (np.asarray(g, np.float64).reshape(len(lines.axis), m_grid),
            np.asarray(caught).reshape(len(lines.axis), m_grid))


def _lengths(caught, m_grid, li, t, c_lo):
    """Refined length per line: whole grid intervals caught at both ends, plus the caught side of every
    bisected crossing."""
    step = 1.0 / (m_grid - 1)
    both = caught[:, 1:] & caught[:, :-1]
    length = both.sum(axis=1) * step
    j = np.floor(np.clip(t / step, 0, m_grid - 2)).astype(int)
    part = np.where(c_lo, t - j * step, (j + 1) * step - t)
    np.add.at(length, li, part)
    return length


def boundary_estimate(theta, settings: SearchSettings, *, n_lines: int = 256, m_grid: int = 16, n_bisect: int = 20,
                      seed: int = 0, jump_factor: float = 10.0, drop_discontinuous: bool = False) -> BoundaryEstimate:
    """The boundary-integral estimate of ``dF/dtheta`` and ``F`` on ``n_lines`` lines (module docstring),
    with every per-line and per-crossing figure.  A crossing counts as discontinuous when
    ``|g_hi - g_lo| > jump_factor |g_t| (hi - lo) + 1e-3`` or ``sign(g_t) != s_k``; it is dropped when its
    ``dt/dtheta`` is not finite, or (``drop_discontinuous``) when it is discontinuous."""
    th, n_lines, m_grid, n_bisect, seed = _check(theta, settings, n_lines, m_grid, n_bisect, seed)
    jump_factor = _checks.positive_float("jump_factor", jump_factor)
    kern, dtype, th = _prepare(settings, th)
    lines = make_lines(n_lines, seed)
    g, caught = _grid(kern, th, lines, settings, m_grid, dtype)
    li, lo, hi, g_lo, g_hi, c_lo = _crossings(kern, th, lines, g, caught, m_grid, n_bisect, dtype)
    C = li.size
    t = 0.5 * (lo + hi)
    lengths = _lengths(caught, m_grid, li, t, c_lo)
    line_grads = np.zeros((n_lines, 4))
    s = np.where(c_lo, 1.0, -1.0)
    dt_dth = np.zeros((C, 4))
    g_t = np.zeros(C)
    dropped = discontinuous = np.zeros(C, bool)
    active = np.zeros(C, int)
    if C:
        pad = _bucket(C)
        idx = np.resize(np.arange(C), pad)
        _, g_th, gt, act = kern.derivative(th, jnp.asarray(lines.axis[li[idx]]),
                                           jnp.asarray(lines.base[li[idx]], dtype), jnp.asarray(t[idx], dtype))
        g_th, g_t = np.asarray(g_th, np.float64)[:C], np.asarray(gt, np.float64)[:C]
        active = np.asarray(act)[:C]
        jump = np.abs(g_hi - g_lo)
        with np.errstate(divide="ignore", invalid="ignore"):
            dt_dth = -g_th / g_t[:, None]
        discontinuous = (jump > jump_factor * np.abs(g_t) * (hi - lo) + 1e-3) | (np.sign(g_t) != s)
        dropped = ~np.all(np.isfinite(dt_dth), axis=1) | (discontinuous if drop_discontinuous else False)
        contrib = np.where(dropped[:, None], 0.0, s[:, None] * dt_dth)
        np.add.at(line_grads, li, contrib)
    else:
        jump = np.zeros(0)
    grad = line_grads.mean(axis=0)
    se = line_grads.std(axis=0, ddof=1) / math.sqrt(n_lines) if n_lines > 1 else np.full(4, np.nan)
    rollouts = n_lines * m_grid + (_bucket(C) * (n_bisect + 5) if C else 0)
    return BoundaryEstimate(grad, se, float(lengths.mean()), int(C), int(dropped.sum()), int(discontinuous.sum()),
                            int(rollouts),
                            float(caught.mean()), lengths, line_grads,
                            {"line": li, "t": t, "s": s, "dt_dtheta": dt_dth, "g_t": g_t, "jump": jump,
                             "dropped": dropped, "discontinuous": discontinuous, "active": active})


def boundary_gradient(theta, settings: SearchSettings, *, n_lines: int = 256, m_grid: int = 16,
                      n_bisect: int = 20, seed: int = 0) -> BoundaryGradient:
    """``(grad (4,), se (4,), value, n_crossings)``: the boundary-integral estimate of the gradient of the
    hard fraction caught (:func:`boundary_estimate` without the diagnostics).

    Example:
        >>> from ripjax.search.boundary import boundary_gradient
        >>> from ripjax.search.settings import SearchSettings
        >>> boundary_gradient([0.0] * 4, SearchSettings(), n_lines=0, m_grid=8, n_bisect=4)
        Traceback (most recent call last):
        ...
        ripjax.errors.InputError: n_lines must be a whole number >= 1, got 0
    """
    e = boundary_estimate(theta, settings, n_lines=n_lines, m_grid=m_grid, n_bisect=n_bisect, seed=seed)
    return BoundaryGradient(e.grad, e.se, e.value, e.n_crossings)


class BoundaryProblem:
    """The boundary gradient as a :class:`~ripjax.search.driver.GradientProblem` for
    :func:`~ripjax.search.driver.run_gradient`: step ``k``'s gradient is :func:`boundary_estimate` on fresh
    lines (seed ``seed + k``; the "temperature" of step ``k`` is ``k``), its value the lines' caught
    fraction; ``score`` is the hard fraction of the settings' training states (``n_train``, Sobol seed
    ``train_seed``), which picks the kept iterate.  ``rollouts`` counts every rollout spent (the estimates'
    and the scores')."""

    def __init__(self, settings: SearchSettings, *, n_lines: int = 64, m_grid: int = 8, n_bisect: int = 12,
                 seed: int = 0):
        _check(np.zeros(4), settings, n_lines, m_grid, n_bisect, seed)
        self.settings, self.n_lines, self.m_grid, self.n_bisect, self.seed = settings, n_lines, m_grid, n_bisect, seed
        self.dtype = jnp.result_type(float)
        self.X = sobol_states(settings.n_train, settings.region, seed=settings.train_seed)
        self.lin = linearize(settings.params)
        self.rollouts = 0

    def temperatures(self, k: int, fraction=None):
        return k

    def value_and_grad(self, theta, k):
        e = boundary_estimate(np.asarray(theta, np.float64), self.settings, n_lines=self.n_lines, m_grid=self.m_grid,
                              n_bisect=self.n_bisect, seed=self.seed + int(k))
        self.rollouts += e.rollouts
        return jnp.asarray(e.grad, self.dtype), e.value

    def score(self, theta):
        s = self.settings
        self.rollouts += len(self.X)
        K = gain_from_theta(jnp.asarray(theta, self.dtype), s.params, s.box, self.lin)
        return hard_objective(K, self.X, s), {}
