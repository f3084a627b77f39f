"""Input checks shared by the public entry points: one-line :class:`~ripjax.errors.InputError` messages,
raised before anything is traced or computed."""

from __future__ import annotations

import math
import numbers
from typing import TYPE_CHECKING, Any

import jax
import numpy as np

from .errors import InputError

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

MAX_STEPS = 10_000_000
"""Most RK4 steps one call may take (10^4 s at 1 ms): beyond it a run takes hours, and float32 time
stamps stop resolving the step."""


def is_traced(x: Any) -> bool:
    return any(isinstance(leaf, jax.core.Tracer) for leaf in jax.tree_util.tree_leaves(x))


def real_array(name: str, value: ArrayLike) -> np.ndarray | jax.Array:
    """``value`` as a real floating array; refuses complex, boolean, object and string input."""
    if is_traced(value):
        if not np.issubdtype(value.dtype, np.floating) and not np.issubdtype(value.dtype, np.integer):
            raise InputError(f"{name} must be real, got a traced array of dtype {value.dtype}")
        return value
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be an array of real numbers, got {type(value).__name__} ({exc})") from None
    if np.iscomplexobj(arr):
        raise InputError(f"{name} must be real, got complex values (poles go to ripjax.place, not here)")
    if arr.dtype == bool or not (np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.integer)):
        raise InputError(f"{name} must be an array of real numbers, got dtype {arr.dtype}")
    return value if isinstance(value, jax.Array) else arr


def check_finite(name: str, value: ArrayLike) -> None:
    """Raise if a concrete array holds NaN or inf (traced values are not checked)."""
    if is_traced(value):
        return
    arr = np.asarray(value)
    if not np.all(np.isfinite(arr)):
        bad = int(np.size(arr) - np.count_nonzero(np.isfinite(arr)))
        raise InputError(f"{name} must be finite, got {bad} NaN/inf value(s) in an array of shape {arr.shape}")


def check_last_axis(name: str, shape: tuple, n: int = 4) -> None:
    if len(shape) == 0 or shape[-1] != n:
        raise InputError(f"{name} must have shape ({n},) or (N, {n}), got shape {tuple(shape)}")


def gain(name: str, K: ArrayLike) -> np.ndarray | jax.Array:
    """A gain as shape (4,): accepts (4,), and (1, 4) or (4, 1) as python-control returns it."""
    K = real_array(name, K)
    shape = tuple(K.shape)
    if shape in ((1, 4), (4, 1)):
        K = K.reshape(4)
    elif shape != (4,):
        raise InputError(f"{name} must have shape (4,) (or (1, 4) as control.place returns it), got shape {shape}")
    check_finite(name, K)
    return K


def state_vector(name: str, x: ArrayLike) -> np.ndarray | jax.Array:
    x = real_array(name, x)
    if tuple(x.shape) != (4,):
        raise InputError(f"{name} must have shape (4,), got shape {tuple(x.shape)}")
    check_finite(name, x)
    return x


def real_scalar(name: str, value: ArrayLike) -> ArrayLike:
    """One real number (a Python number, a NumPy scalar or a 0-d array; traced values pass the dtype and
    shape checks only), returned as given."""
    if isinstance(value, bool | np.bool_):
        raise InputError(f"{name} must be a real number, got a bool ({value!r})")
    dtype = getattr(value, "dtype", None)
    if isinstance(value, complex) or (dtype is not None and np.issubdtype(dtype, np.complexfloating)):
        raise InputError(f"{name} must be a real number, got a complex value")
    value = real_array(name, value)
    if tuple(np.shape(value)) != ():
        raise InputError(f"{name} must be a real scalar, got shape {tuple(np.shape(value))}")
    return value


def states(name: str, x: ArrayLike, dtype: Any) -> jax.Array:
    """Initial states of shape (4,) or (..., 4), real and finite, converted to ``dtype``."""
    import jax.numpy as jnp

    x = real_array(name, x)
    check_last_axis(name, tuple(x.shape))
    check_finite(name, x)
    if not is_traced(x) and np.issubdtype(np.dtype(dtype), np.floating):
        big = float(np.finfo(np.dtype(dtype)).max)
        worst = float(np.max(np.abs(np.asarray(x, np.float64)))) if np.size(x) else 0.0
        if worst > big:  # would become inf in the working precision
            raise InputError(f"{name} must be within {np.dtype(dtype).name}'s range (|x| <= {big:.3g}), got a value of "
                             f"magnitude {worst:.3g}")
    return jnp.asarray(x, dtype)


def positive_float(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real | np.ndarray | np.generic | jax.Array):
        raise InputError(f"{name} must be a positive number, got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a positive number, got {value!r}") from None
    if not math.isfinite(v) or v <= 0:
        raise InputError(f"{name} must be a positive finite number, got {value!r}")
    return v


def n_steps(t_final: float, dt: float) -> int:
    """The number of fixed steps; ``t_final`` must be a whole number of ``dt`` steps (at most MAX_STEPS)."""
    t_final = positive_float("t_final", t_final)
    dt = positive_float("dt", dt)
    ratio = t_final / dt
    if ratio > MAX_STEPS:
        raise InputError(f"t_final/dt = {ratio:.3g} steps is over the limit of {MAX_STEPS:.0e}; "
                         f"shorten t_final ({t_final:g} s) or lengthen dt ({dt:g} s)")
    n = int(round(ratio))
    if n < 1 or abs(ratio - n) > 1e-6 * max(1.0, ratio):
        raise InputError(
            f"t_final must be a whole number of steps of dt, got t_final/dt = {ratio:.6g} "
            f"(t_final={t_final}, dt={dt})"
        )
    return n


def u_limit(u_max: float | None) -> float:

    """``None`` -> inf (no saturation); otherwise a positive float."""
    if u_max is None:
        return math.inf
    if is_traced(u_max):
        raise InputError("u_max must be a concrete number or None, not a traced value")
    return positive_float("u_max", u_max)
