"""Synthetic logs: what a rig would record under a voltage sequence (issue 21).

:func:`rig_log` runs the plant open loop through the sequence the way a rig applies it and reads the encoders
the way a rig does (:mod:`ripjax.rig`'s profile): the voltage clipped to ``+-u_max`` and held over each sample
(one sample late with ``delay``), the plant integrated by RK4 (``Ts / dt`` steps per sample,
:mod:`ripjax.identify.openloop`), the angles at the sample times quantised to the encoder's ``q = 2 pi /
counts_per_rev`` (:func:`ripjax.rig.quantise`).  The log records the commanded voltage, as a rig's logger does.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..errors import InputError
from ..params import Params
from ..rig import DEFAULT_RIG, RigProfile, quantise
from .logs import Log, log_from_arrays
from .openloop import simulate_open_loop

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from .excite import Excitation

__all__ = ["rig_log", "synthetic_log", "HANGING"]

HANGING = (0.0, np.pi, 0.0, 0.0)
"""At rest with the pendulum hanging: where the recommended experiment starts."""


def rig_log(params: Params, t: ArrayLike, u: ArrayLike, *, rig: RigProfile = DEFAULT_RIG, x0: ArrayLike = HANGING,
            dt: float | None = None, name: str = "synthetic") -> Log:
    """The log a rig with profile ``rig`` records when commanded the voltages ``u`` at the samples ``t`` (uniform,
    spaced ``rig.Ts``), starting from ``x0``; ``dt`` (default ``rig.Ts``) the RK4 step, dividing ``Ts``."""
    if not isinstance(rig, RigProfile):
        raise InputError(f"rig must be a ripjax.rig.RigProfile, got {type(rig).__name__}")
    t = np.asarray(t, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)
    if t.size >= 2 and not np.allclose(np.diff(t), rig.Ts, rtol=1e-6, atol=1e-12):
        raise InputError(f"the samples t must be spaced by the rig's Ts = {rig.Ts:g} s")
    n_sub = rig.substeps(rig.Ts if dt is None else dt)
    applied = np.clip(u, -rig.u_max, rig.u_max)
    if rig.delay:
        applied = np.concatenate([[0.0], applied[:-1]])
    x = simulate_open_loop(params, t, applied, x0, n_sub=n_sub)
    q = rig.q
    th = np.asarray(quantise(x[:, :2], q))
    return log_from_arrays(t, u, th[:, 0], th[:, 1], name=name)


def synthetic_log(params: Params, excitation: Excitation, *, rig: RigProfile = DEFAULT_RIG, x0: ArrayLike = HANGING,
                  name: str = "synthetic") -> Log:
    """:func:`rig_log` of an :class:`~ripjax.identify.excite.Excitation` (its ``t`` and ``u``)."""
    return rig_log(params, excitation.t, excitation.u, rig=rig, x0=x0, name=name)
