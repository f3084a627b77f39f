"""The plant's open-loop response to a voltage sequence: the forward model of the fit (issue 21).

A log gives samples ``t_0 < t_1 < ... < t_{N-1}`` and the voltage ``u_k`` commanded over ``[t_k,
t_{k+1})``.  The state is integrated sample by sample with the input held (zero-order hold)::

    x(t_{k+1}) = RK4^n(x(t_k); u_k, h_k / n),     h_k = t_{k+1} - t_k,

``n`` classic RK4 steps of :func:`ripjax.closed_loop.step` (the one RK4 step of the closed loop, with its
blow-up rule and no freeze angle: the pendulum may turn over) on :func:`ripjax.model.accelerations` of either
model (``params.model``: the paper's eqs. 4-8 or the full Furuta model).  Non-uniform sample times are
just different ``h_k``.  Pure and differentiable in the parameters and the initial state (``jax.jacfwd``
of the fit goes through it).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp
import numpy as np

from ..closed_loop import HeldInput, step
from ..errors import InputError
from ..model import model_constants
from ..params import Params

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

__all__ = ["open_loop_states", "simulate_open_loop"]


def open_loop_states(params: Params, x0: ArrayLike, h: ArrayLike, u: ArrayLike, n_sub: int = 1) -> jax.Array:
    """States at the sample times: ``(len(h) + 1, 4)``, row 0 is ``x0``; ``h`` (S,) the sample lengths,
    ``u`` (S,) the held inputs.  Traceable (a ``lax.scan``; ``h = 0`` leaves the state as it is, which
    is how padded samples are skipped)."""
    consts = model_constants(params)
    frozen = jnp.asarray(False)

    def sample(x, hu):
        hk, uk = hu
        loop = HeldInput(uk, hk / n_sub)
        for _ in range(n_sub):
            x, _ = step(loop, x, frozen, consts, jnp.inf)
        return x, jnp.stack(x)

    x = tuple(x0[i] for i in range(4))
    _, xs = jax.lax.scan(sample, x, (h, u))
    return jnp.concatenate([jnp.stack(x)[None], xs], axis=0)


@jax.jit(static_argnames=("n_sub",))
def _states(params, x0, h, u, n_sub):
    return open_loop_states(params, x0, h, u, n_sub)


def simulate_open_loop(params: Params, t: ArrayLike, u: ArrayLike, x0: ArrayLike, n_sub: int = 1) -> np.ndarray:
    """The open-loop response to the voltages ``u`` (N,) held over the samples of ``t`` (N,): the states at
    ``t``, (N, 4), from ``x0`` at ``t[0]``, with ``n_sub`` RK4 steps per sample (the last ``u`` is unused).

    Example:
        >>> import numpy as np
        >>> from ripjax import load_params
        >>> from ripjax.identify import simulate_open_loop
        >>> t = np.arange(0, 1.0, 1e-3)
        >>> x = simulate_open_loop(load_params("qube-servo-2"), t, 0.0 * t, [0.0, np.pi, 0.0, 0.0])
        >>> x.shape, bool(abs(x[-1, 1] - np.pi) < 1e-9)  # at rest hanging, it stays
        ((1000, 4), True)
    """
    if not isinstance(params, Params):
        raise InputError(f"params must be a ripjax.Params, got {type(params).__name__}")
    t = np.asarray(t, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)
    if t.ndim != 1 or u.shape != t.shape or t.size < 2:
        raise InputError(f"t and u must be 1-D of the same length >= 2, got shapes {t.shape} and {u.shape}")
    if np.any(np.diff(t) <= 0) or not np.all(np.isfinite(t)) or not np.all(np.isfinite(u)):
        raise InputError("t must be finite and strictly increasing and u finite")
    x0 = np.asarray(x0, dtype=np.float64)
    if x0.shape != (4,) or not np.all(np.isfinite(x0)):
        raise InputError(f"x0 must be 4 finite numbers, got {x0.tolist()}")
    if isinstance(n_sub, bool) or not isinstance(n_sub, int) or n_sub < 1:
        raise InputError(f"n_sub must be a whole number >= 1, got {n_sub!r}")
    dtype = jnp.result_type(float)
    p = jax.tree_util.tree_map(lambda v: jnp.asarray(v, dtype), params)
    xs = _states(p, jnp.asarray(x0, dtype), jnp.asarray(np.diff(t), dtype), jnp.asarray(u[:-1], dtype), n_sub)
    return np.asarray(xs)
