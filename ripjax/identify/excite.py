"""The recommended experiment: what voltage to apply so that a log identifies the plant (issue 21).

Three parts, with the pendulum hanging at rest at the start (``x2 = pi``):

1. **chirp** of the arm, ``u = A sin(phi(t))`` with the instantaneous frequency swept logarithmically from
   ``f0`` to ``f1`` over ``T_chirp``: ``phi(t) = 2 pi f0 T_chirp (k^(t / T_chirp) - 1) / ln k``, ``k = f1 / f0``.
   The low frequencies excite the arm (``Km``, ``Be``, the arm's inertia ``c``), the sweep through the
   pendulum's hanging resonance the coupling ``a`` and the pendulum (``m g L``, ``b``, ``Bp``);
2. **pump**: ``T_pump`` seconds at the template's hanging pendulum frequency ``f_p`` (same amplitude), which
   swings the pendulum up to large angles where ``sin x2`` and the ``b s^2`` terms are far from linear;
3. **free swing**: ``u = 0`` for ``T_free``: the pendulum (and the arm with it) swings freely and decays,
   which is what separates the pendulum's friction ``Bp`` from the arm's ``Be``.

The amplitude ``A`` defaults to the voltage that moves the arm by about ``arm_rad`` at ``f0`` on the template
(``A = arm_rad w0 |Be + j w0 c| / Km``, ``w0 = 2 pi f0``), capped at half the rig's voltage limit.
``f_p = sqrt(m g L c / (b c - a^2)) / (2 pi)`` is the template's linearisation about the hanging position
(with the arm free).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..errors import InputError
from ..params import Params

__all__ = ["Excitation", "excitation", "hanging_frequency"]


class Excitation(NamedTuple):
    """What :func:`excitation` returns: the voltage sequence and how it was made."""

    t: np.ndarray
    u: np.ndarray
    amplitude: float
    f0: float
    f1: float
    f_pump: float
    parts: dict  # {"chirp": (t_start, t_end), "pump": ..., "free": ...}


def hanging_frequency(params: Params) -> float:
    """The pendulum's natural frequency (Hz) about the hanging position on the linearised plant with the arm
    free: ``sqrt(m g L c / (b c - a^2)) / (2 pi)``."""
    m, L, r = float(params.m), float(params.L), float(params.r)
    a, b, c = m * L * r, 4.0 / 3.0 * m * L**2, float(params.Je) + m * r**2
    return math.sqrt(m * float(params.g) * L * c / (b * c - a * a)) / (2 * math.pi)


def _positive(name, v) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float | np.floating) or not math.isfinite(v) or v <= 0:
        raise InputError(f"{name} must be a positive finite number, got {v!r}")
    return float(v)


def excitation(params: Params, *, Ts: float = 1e-3, t_chirp: float = 17.0, t_pump: float = 3.0,
               t_free: float = 10.0, f0: float = 0.2, f1: float = 4.0, amplitude: float | None = None,
               arm_rad: float = 1.0, u_max: float = 10.0) -> Excitation:
    """The recommended experiment for the plant ``params`` (the template), sampled every ``Ts`` s.

    Returns the samples ``t_k = k Ts`` of ``[0, t_chirp + t_pump + t_free)`` and ``u_k`` (V), see the module
    docstring.  ``amplitude=None`` chooses it from the template (at most ``u_max / 2``).

    Example:
        >>> from ripjax import load_params
        >>> from ripjax.identify import excitation
        >>> e = excitation(load_params("srv02-rotpen"))
        >>> e.t.size, round(e.amplitude, 2), round(e.f_pump, 2)
        (30000, 0.71, 1.65)
    """
    if not isinstance(params, Params):
        raise InputError(f"params must be a ripjax.Params, got {type(params).__name__}")
    Ts, f0, f1, arm_rad, u_max = (_positive(n, v) for n, v in (("Ts", Ts), ("f0", f0), ("f1", f1),
                                                                  ("arm_rad", arm_rad), ("u_max", u_max)))
    t_chirp, t_pump, t_free = (float(v) for v in (t_chirp, t_pump, t_free))
    for n, v in (("t_chirp", t_chirp), ("t_pump", t_pump), ("t_free", t_free)):
        if not math.isfinite(v) or v < 0:
            raise InputError(f"{n} must be a finite duration >= 0 s, got {v!r}")
    if t_chirp <= 0:
        raise InputError(f"t_chirp must be > 0 s, got {t_chirp!r}")
    if f1 <= f0:
        raise InputError(f"f1 must be above f0, got f0 = {f0:g} Hz, f1 = {f1:g} Hz")
    if f1 > 0.5 / Ts / 4:
        raise InputError(f"f1 = {f1:g} Hz is too close to the Nyquist frequency {0.5 / Ts:g} Hz of Ts = {Ts:g} s "
                         f"(at most a quarter of it)")
    m, r = float(params.m), float(params.r)
    c = float(params.Je) + m * r**2
    w0 = 2 * math.pi * f0
    if amplitude is None:
        amplitude = min(u_max / 2, arm_rad * w0 * math.hypot(float(params.Be), w0 * c) / abs(float(params.Km)))
    amplitude = _positive("amplitude", amplitude)
    if amplitude > u_max:
        raise InputError(f"amplitude {amplitude:g} V is above the voltage limit u_max = {u_max:g} V")
    total = t_chirp + t_pump + t_free
    n = int(round(total / Ts))
    t = np.arange(n) * Ts
    k = f1 / f0
    phase = 2 * math.pi * f0 * t_chirp * (k ** (t / t_chirp) - 1.0) / math.log(k)
    u = amplitude * np.sin(phase)
    fp = hanging_frequency(params)
    in_pump = (t >= t_chirp) & (t < t_chirp + t_pump)
    u = np.where(in_pump, amplitude * np.sin(2 * math.pi * fp * (t - t_chirp)), u)
    u = np.where(t >= t_chirp + t_pump, 0.0, u)
    parts = {"chirp": (0.0, t_chirp), "pump": (t_chirp, t_chirp + t_pump), "free": (t_chirp + t_pump, total)}
    return Excitation(t, u, float(amplitude), f0, f1, fp, parts)
