"""The rig: sampled control with encoders, filtered-derivative rate estimates and plant tolerances.

The continuous ideal loop of :mod:`ripjax.closed_loop` stays the default everywhere; this module is
selected explicitly (``rig=`` in Python).  Equations, as implemented (``k = 0, 1, ...``, ``t_k = k Ts``):

* encoders: ``theta_i,k = q round(x_i(t_k) / q)`` for ``i = 1, 2``, ``q = 2 pi / counts_per_rev``
  (in the graph a straight-through estimate ``x + stop_gradient(q round(x/q) - x)``: the value is the
  quantised angle, the derivative that of the identity);
* rates (backward-Euler filtered derivative ``omega_c s / (s + omega_c)``):
  ``v_k = (1 - a) v_{k-1} + a (theta_k - theta_{k-1}) / Ts``, ``a = omega_c Ts / (1 + omega_c Ts)``,
  from rest: ``v_{-1} = 0``, ``theta_{-1} = theta_0`` (so ``v_0 = 0``);
* control: ``u_k = clip(-K (xhat_k - x_ref), -u_max, u_max)`` with ``xhat_k = (theta_1, theta_2, v_1, v_2)_k``;
* zero-order hold: the input applied over ``[t_k, t_{k+1})`` is ``u_k`` (``delay=False``) or ``u_{k-1}``
  (``delay=True``, one sample of computation delay, ``u_{-1} = 0``); the plant is integrated over the
  sample by ``Ts / dt`` classic RK4 steps of ``ripjax.closed_loop._rk4`` on
  :func:`ripjax.model.accelerations` with that constant input, each step under the same freeze rule
  (:func:`ripjax.closed_loop.step`) and reduced by the same :class:`~ripjax.closed_loop.OutcomeReduction`
  (``peak_u`` is the applied input), so MP, held, settled and caught mean exactly what they mean for the
  ideal loop (:mod:`ripjax.metrics`);
* plant tolerance: each of ``m, r, L, Je, Be, Km, Kf`` independently uniform in ``[1 - tol, 1 + tol]``
  times Table 1 (``g`` exact), from ``numpy.random.default_rng(seed)`` (:func:`sample_plants`).

Rig profile files (TOML) hold any of the keys of :class:`RigProfile` at the top level::

    Ts = 0.001            # sample period [s]
    counts_per_rev = 2048 # encoder counts per revolution
    omega_c = 50.0        # derivative filter cut-off [rad/s]
    u_max = 10.0          # voltage limit [V]
    delay = false         # one sample of computation delay
    tolerance = 0.10      # plant parameter tolerance (fraction), or a table with per-parameter values:

    [tolerance]
    default = 0.10        # every parameter not named below
    Be = 0.5              # friction and damping need far wider ranges than +-10 %

Rig profiles ship for the presets (``load_rig("srv02-rotpen")``, ``--rig qube-servo-2``, see
:func:`rig_names`): each file gives its sources.

The package in two modules, one concept each: ``ripjax.rig.profile`` (what a rig is: the
profile, its file, its limits and the plants drawn within its tolerance) and ``ripjax.rig.loop`` (the
sampled loop: encoders, rate filter, the held input, and its verdicts, trajectories and traces).  Every
name is importable from ``ripjax.rig``.  The robust measures of a gain over drawn plants and the
sensitivity to each tolerance are measures over state sets, so they live in the search layer:
:mod:`ripjax.search.rig_measures` (also ``ripjax.rig_measures``, ``ripjax.rig_sensitivity``).
"""

from __future__ import annotations

from .loop import RigTrace, quantise, rig_constants, rig_rollout, rig_simulate, rig_trace, rig_verdicts
from .profile import (
    DEFAULT_RIG,
    RIG_LIMITS,
    RIGS_DIR,
    TOLERANT_FIELDS,
    RigProfile,
    check_rig,
    load_rig,
    rig_names,
    sample_plants,
    tolerant_fields,
)

__all__ = ["RigProfile", "DEFAULT_RIG", "load_rig", "sample_plants", "quantise", "rig_verdicts", "rig_simulate",
           "rig_rollout", "rig_constants", "rig_trace", "RigTrace",
           "TOLERANT_FIELDS", "check_rig", "RIG_LIMITS", "rig_names", "tolerant_fields", "RIGS_DIR"]
