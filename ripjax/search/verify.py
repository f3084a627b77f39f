"""An independent check of ripjax's verdicts: the Fig. 3 s-function in plain numpy, integrated by DOP853.

* :func:`numpy_dynamics` / :func:`reference_run`: the model transcribed separately (nothing is shared with
  the JAX model: ``inv(D)`` is ``numpy.linalg.solve``, no closed form) and scipy's DOP853 at tight
  tolerances, so the tests and the search's verification compare two implementations and two integrators;
* :func:`verify_boundary`: re-simulate the states nearest a controller's region boundary with the
  reference and compare the pass/fail verdicts with ripjax's RK4.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import jax.numpy as jnp
import numpy as np
from scipy.integrate import solve_ivp

from ..errors import InputError
from ..metrics import DEFAULT_SETTLE, FAIL_ANGLE, SettleTolerance, verdicts
from ..params import PAPER_PARAMS
from .problem import DEFAULT_REGION, sobol_states

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from ..params import Params
    from ..states import RegionBox

__all__ = ["numpy_dynamics", "numpy_furuta_dynamics", "numpy_rk4_outcomes", "reference_run", "boundary_states",
           "reference_verdict", "verify_boundary"]


def numpy_furuta_dynamics(x: ArrayLike, u: ArrayLike, p: Params, exact_sign: bool = True) -> np.ndarray:
    """``f(x, u)`` of the full model (docs/furuta.md), written separately from :mod:`ripjax.furuta`: the generic
    Euler-Lagrange form ``M(q) q'' + x4 M'(q) q' - [0, q'^T M'(q) q' / 2] + dV/dq = Q`` with ``M' = dM/dx2``,
    solved by ``numpy.linalg.solve``; the Coulomb torques use the exact sign (``exact_sign``) or the
    smooth sign of the JAX model.  Vectorised over leading axes of ``x`` (..., 4) and ``u`` (...)."""
    x = np.asarray(x, float)
    u = np.asarray(u, float)
    q2, w1, w2 = x[..., 1], x[..., 2], x[..., 3]
    s, co = np.sin(q2), np.cos(q2)
    rod = 4.0 / 3.0 * p.m * p.L**2  # the pendulum about its joint
    lean = p.m * p.L**2 if p.model == "furuta_point_mass" else rod  # in the arm's inertia when it leans
    a = p.m * p.L * p.r
    M = np.empty(x.shape[:-1] + (2, 2))
    M[..., 0, 0] = p.Je + p.m * p.r**2 + lean * s**2
    M[..., 0, 1] = M[..., 1, 0] = -a * co
    M[..., 1, 1] = rod
    dM = np.zeros_like(M)  # dM/dx2
    dM[..., 0, 0] = 2.0 * lean * s * co
    dM[..., 0, 1] = dM[..., 1, 0] = a * s
    qd = np.stack([w1, w2], axis=-1)
    Mdot_qd = w2[..., None] * np.einsum("...ij,...j->...i", dM, qd)
    dT = np.zeros_like(qd)
    dT[..., 1] = 0.5 * np.einsum("...i,...ij,...j->...", qd, dM, qd)
    dV = np.zeros_like(qd)
    dV[..., 1] = -p.m * p.g * p.L * s  # V = m g L cos x2
    sgn = np.sign if exact_sign else (lambda v: v / np.sqrt(v * v + 1e-4))
    d = p.u_deadband
    tau = p.Km * np.where(np.abs(u) >= d, u - d * np.sign(u), 0.0)
    Q = np.stack([tau - p.Be * w1 - p.tau_c_arm * sgn(w1) - p.Kf * x[..., 0],
                  -p.Bp * w2 - p.tau_c_pend * sgn(w2)], axis=-1)
    acc = np.linalg.solve(M, (Q - Mdot_qd + dT - dV)[..., None])[..., 0]
    return np.concatenate([x[..., 2:4], acc], axis=-1)


def numpy_dynamics(x: ArrayLike, u: ArrayLike, p: Params = PAPER_PARAMS) -> np.ndarray:
    """``f(x, u)`` of eqs. (4)-(8), as the Fig. 3 s-function computes it (the full model:
    :func:`numpy_furuta_dynamics`)."""
    if p.model != "paper":
        return numpy_furuta_dynamics(x, u, p)
    G = np.array([0.0, p.Km])
    D = np.array([[-p.m * p.L * p.r * np.cos(x[1]), 4 / 3 * p.m * p.L**2],
                  [p.Je + p.m * p.r**2, -p.m * p.L * p.r * np.cos(x[1])]])
    H = np.array([-p.m * p.g * p.L * np.sin(x[1]),
                  p.m * p.L * p.r * np.sin(x[1]) * x[3] ** 2 + p.Be * x[2] + p.Kf * x[0]])
    return np.concatenate([x[2:4], np.linalg.solve(D, G * u - H)])


RUNAWAY = 1e4
"""A reference run stops once a state component passes this (rad or rad/s): it diverges, and DOP853 at tight
tolerances would otherwise spend minutes following it to ripjax's blow-up bound of 1e6."""


def reference_run(K: ArrayLike, x0: ArrayLike, t_final: float = 5.0, u_max: float | None = None, n_eval: int = 5001,
                  p: Params = PAPER_PARAMS, rtol: float = 1e-12) -> tuple[np.ndarray, np.ndarray]:
    """DOP853 at ``rtol = atol`` of the closed loop ``u = -K x``; returns ``(t, x)`` on ``n_eval`` points.

    The integration stops once the pendulum passes ``|x2| = pi`` (it fell): what follows is a spinning
    arm that costs DOP853 minutes at this tolerance and changes no verdict; the state at that event is
    appended, so ``max |x2| >= pi`` tells the fall.  A run that diverges (a component past :data:`RUNAWAY`)
    stops there too, with a last row of ``inf`` (not held).
    """
    K = np.asarray(K, dtype=np.float64)

    def rhs(t, x):
        u = -K @ x
        if u_max is not None:
            u = np.clip(u, -u_max, u_max)
        return numpy_dynamics(x, u, p)

    def fell(t, x):
        return abs(x[1]) - (math.pi + 1e-6)

    def ran_away(t, x):  # rates beyond RUNAWAY: the loop diverges (ripjax freezes it as blown up at 1e6)
        return float(np.max(np.abs(x))) - RUNAWAY

    fell.terminal = ran_away.terminal = True
    t_eval = np.linspace(0.0, t_final, n_eval)
    sol = solve_ivp(rhs, (0.0, t_final), np.asarray(x0, float), method="DOP853", rtol=rtol, atol=rtol,
                    t_eval=t_eval, events=(fell, ran_away))
    if sol.status == 1 and len(sol.t_events[1]):  # diverged: marked by an infinite pendulum angle
        return np.append(sol.t, sol.t_events[1]), np.vstack([sol.y.T, np.full(4, np.inf)])
    if sol.status == 1:
        return np.append(sol.t, sol.t_events[0]), np.vstack([sol.y.T, sol.y_events[0]])
    if not sol.success:
        raise RuntimeError(f"DOP853 failed: {sol.message}")
    return sol.t, sol.y.T


def _ok(K, X, u_max, criterion, t_final, params=PAPER_PARAMS):
    v = verdicts(jnp.asarray(K), X, u_max=u_max, t_final=t_final, params=params)
    return (v.held if criterion == "held" else v.caught), v


def boundary_states(K: ArrayLike, u_max: float | None, n: int, *, pool: int = 4096,
                    region: RegionBox = DEFAULT_REGION, seed: int = 2, criterion: str = "held",
                    t_final: float = 5.0, params: Params = PAPER_PARAMS) -> tuple[np.ndarray, np.ndarray]:
    """``n`` states of a Sobol pool (seed 2) closest to a start of the other verdict (scaled to the box),
    for ``criterion`` "held" or "caught".  Returns ``(states, ok)`` with ripjax's verdicts."""
    from scipy.spatial import cKDTree

    X = sobol_states(pool, region, seed=seed)
    ok, _ = _ok(K, X, u_max, criterion, t_final, params)
    if ok.all() or (~ok).all():
        return X[:n], ok[:n]
    scale = np.asarray(region.upper) - np.asarray(region.lower)
    Z = X / scale
    d_to_fail, _ = cKDTree(Z[~ok]).query(Z[ok])
    d_to_ok, _ = cKDTree(Z[ok]).query(Z[~ok])
    dist = np.empty(len(X))
    dist[ok], dist[~ok] = d_to_fail, d_to_ok
    idx = np.argsort(dist)[:n]
    return X[idx], ok[idx]


def reference_verdict(K: ArrayLike, x0: ArrayLike, u_max: float | None = None, t_final: float = 5.0,
                      rtol: float = 1e-10, settle: SettleTolerance = DEFAULT_SETTLE,
                      params: Params = PAPER_PARAMS) -> dict:
    """Held and caught by the independent numpy model and scipy's DOP853, with the definitions of
    :mod:`ripjax.metrics` applied to the reference trajectory: ``{"held", "caught", "mp", "x_final"}``."""
    _, x = reference_run(K, x0, t_final=t_final, u_max=u_max, n_eval=501, rtol=rtol, p=params)
    mp = float(np.abs(x[:, 1]).max())
    held = mp < FAIL_ANGLE
    xf = x[-1]
    settled = bool(np.all(np.abs(xf) <= settle.as_array()))
    return {"held": bool(held), "caught": bool(held and settled), "mp": mp, "x_final": xf.tolist()}


def verify_boundary(K: ArrayLike, u_max: float | None, n: int = 40, *, criterion: str = "held",
                    t_final: float = 5.0, params: Params = PAPER_PARAMS) -> dict:
    """ripjax's verdicts (in JAX's current precision) of the ``n`` states nearest the held (or caught)
    boundary against the DOP853 reference at 1e-10."""
    if criterion not in ("held", "caught"):
        raise InputError(f"criterion must be 'held' or 'caught', got {criterion!r}")
    X, ok = boundary_states(K, u_max, n, criterion=criterion, t_final=t_final, params=params)
    cases = []
    for x0, mine in zip(X, ok, strict=True):
        ref = reference_verdict(K, x0, u_max, t_final=t_final, params=params)
        cases.append({"x0": x0.tolist(), "ripjax": bool(mine), "reference": ref[criterion], "ref_mp": ref["mp"]})
    agree = sum(c["ripjax"] == c["reference"] for c in cases)
    return {"criterion": criterion, "n": len(cases), "agree": agree, criterion: sum(c["reference"] for c in cases),
            "precision": "float64" if jnp.asarray(1.0).dtype == jnp.float64 else "float32", "cases": cases}


def numpy_rk4_outcomes(K: ArrayLike, X: ArrayLike, p: Params = PAPER_PARAMS, u_max: float | None = None,
                       t_final: float = 5.0, dt: float = 1e-3,
                       exact_sign: bool = True, settle: SettleTolerance = DEFAULT_SETTLE) -> dict:
    """Held and caught of the starts ``X`` (N, 4) by an independent NumPy closed loop: classic RK4 at ``dt`` on
    :func:`numpy_dynamics` (the full model: :func:`numpy_furuta_dynamics` with the exact sign when
    ``exact_sign``), ``u = -K x`` clipped at ``u_max``, every start integrated to the end (float64).  A run
    is held while ``max |x2| < pi`` and caught when also within ``settle`` at ``t_final``; a run that
    blows up (non-finite) is not held.  Returns ``{"held", "caught", "mp", "x_final"}`` arrays."""
    K = np.asarray(K, float)
    x = np.array(X, float).reshape(-1, 4)
    if p.model != "paper":
        f = lambda y: numpy_furuta_dynamics(y, _u(K, y, u_max), p, exact_sign)  # noqa: E731
    else:
        f = lambda y: np.stack([numpy_dynamics(r, float(_u(K, r, u_max)), p) for r in y])  # noqa: E731
    mp = np.abs(x[:, 1]).copy()
    n = int(round(t_final / dt))
    with np.errstate(all="ignore"):
        for _ in range(n):
            k1 = f(x)
            k2 = f(x + 0.5 * dt * k1)
            k3 = f(x + 0.5 * dt * k2)
            k4 = f(x + dt * k3)
            x = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
            mp = np.maximum(mp, np.where(np.isfinite(x[:, 1]), np.abs(x[:, 1]), np.inf))
    held = mp < FAIL_ANGLE
    caught = held & np.all(np.abs(x) <= settle.as_array(), axis=1)
    return {"held": held, "caught": caught, "mp": mp, "x_final": x}


def _u(K, x, u_max):
    u = -(np.asarray(x) @ K)
    return u if u_max is None else np.clip(u, -u_max, u_max)
