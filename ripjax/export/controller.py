"""The controller a rig runs, as numbers: :class:`ControllerSpec` and :func:`design_controller` (issue 21).

The exported controller is the sampled law of :mod:`ripjax.rig`, sample by sample (``k = 0, 1, ...``,
``t_k = k Ts``), from what the rig's encoders count:

* angles from counts: ``theta_i,k = q (c_i,k - z_i)`` for the arm (``i = 1``) and the pendulum (``i = 2``),
  ``q = 2 pi / counts_per_rev`` rad per count, ``z_i`` the count at ``x_i = 0`` (``counts_at_zero``; the
  pendulum's ``x_2 = 0`` is upright).  With ``z = (0, 0)`` this is ripjax's encoder ``q round(x / q)``;
* rates, the backward-Euler filtered derivative ``omega_c s / (s + omega_c)``:
  ``v_i,k = (1 - a) v_i,k-1 + a (theta_i,k - theta_i,k-1) / Ts`` with ``a = omega_c Ts / (1 + omega_c Ts)``,
  from rest at the first sample (``theta_i,-1 = theta_i,0``, ``v_i,-1 = 0``, so ``v_i,0 = 0``);
* the voltage ``u_k = clip(-K (xhat_k - x_ref), -u_max, u_max)`` with ``xhat_k = (theta_1, theta_2, v_1, v_2)_k``
  (no clip where ``u_max`` is ``None``), to be applied from ``t_k`` to ``t_{k+1}``.

``delay`` records whether the rig profile modelled one sample of computation delay (``u_k`` reaching the
motor at ``t_{k+1}``): that delay is the rig's, not the controller's, so the exported step returns ``u_k``
either way, and the profile says which rig the design was checked on.

:func:`design_controller` places the poles on the plant's linearisation (:func:`ripjax.place.place`) and
refuses a design that would not stabilise the rig: a requested pole with ``Re >= 0``, or a sampled loop
whose linear model (the plant's linearisation under a zero-order hold over ``Ts``, the rate filter, the
optional delay; the encoders' rounding and the clip left out) has a spectral radius ``>= 1``
(:func:`sampled_loop_matrix`).
"""

from __future__ import annotations

import math
import numbers
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from ..errors import InputError, quoted
from ..params import PAPER_PARAMS, Params
from ..rig import DEFAULT_RIG, RigProfile

if TYPE_CHECKING:
    import os
    from collections.abc import Sequence

    from numpy.typing import ArrayLike

__all__ = ["ControllerSpec", "design_controller", "controller_spec", "sampled_loop_matrix", "spectral_radius",
           "describe_plant", "describe_rig", "header_lines"]


class ControllerSpec(NamedTuple):
    """Everything the exported controller computes with, and what it was designed for.

    Attributes:
        K: (4,) the gain, ``u = -K (xhat - x_ref)`` (python-control's sign convention).
        Ts: the sample period [s].
        counts_per_rev: encoder counts per revolution (both encoders); ``q = 2 pi / counts_per_rev``.
        omega_c: the rate filter's cut-off [rad/s]; its coefficient is :attr:`a`.
        u_max: the voltage limit [V], or ``None`` for no clip.
        x_ref: (4,) the reference ``(x1, x2, x3, x4)`` [rad, rad, rad/s, rad/s] (zero: arm at its zero,
            pendulum upright, at rest).
        counts_at_zero: (2,) whole numbers: the arm's and the pendulum's count at ``x1 = 0`` and ``x2 = 0``.
        delay: whether the rig profile modelled one sample of computation delay (see the module docstring).
        poles: (4,) the requested closed-loop poles (of the continuous linearisation).
        sampled_radius: the spectral radius of the sampled linear loop (:func:`sampled_loop_matrix`), < 1.
        plant: one line: the plant the gain was placed on (source, model, values).
        pole_label: the pole set as given (``C2``, ``optimized:NAME``, ``-5, -4.1, -5±3j``).
        rig_label: one line: the rig profile (source and values).
        version: the ripjax version that made it.
    """

    K: tuple
    Ts: float
    counts_per_rev: int
    omega_c: float
    u_max: float | None
    x_ref: tuple
    counts_at_zero: tuple
    delay: bool
    poles: tuple
    sampled_radius: float
    plant: str
    pole_label: str
    rig_label: str
    version: str

    def rig(self) -> RigProfile:
        """The :class:`~ripjax.rig.RigProfile` this controller samples on (its tolerance left at the default)."""
        return RigProfile(Ts=self.Ts, counts_per_rev=self.counts_per_rev, omega_c=self.omega_c,
                          u_max=math.inf if self.u_max is None else self.u_max, delay=self.delay)

    @property
    def q(self) -> float:
        """Encoder resolution ``2 pi / counts_per_rev`` [rad per count] (:attr:`RigProfile.q`)."""
        return self.rig().q

    @property
    def a(self) -> float:
        """Rate-filter coefficient ``omega_c Ts / (1 + omega_c Ts)`` (:attr:`RigProfile.a`)."""
        return self.rig().a


def _fmt(v: float) -> str:
    return f"{v:.6g}"


def describe_plant(params: Params, source: str | None = None) -> str:
    """One line: ``qube-servo-2 (model "furuta"): m = 0.024, r = 0.085, ...`` (Table 1 when no source)."""
    where = source if source is not None else "Table 1 of the paper"
    values = ", ".join(f"{k} = {_fmt(float(getattr(params, k)))}" for k in params.keys())
    return f'{where} (model "{params.model}"): {values}'


def describe_rig(rig: RigProfile, source: str | None = None) -> str:
    """One line: ``default: Ts = 0.001 s, 2048 counts/rev, omega_c = 50 rad/s, |u| <= 10 V, no delay``."""
    limit = "no voltage limit" if math.isinf(rig.u_max) else f"|u| <= {_fmt(rig.u_max)} V"
    delay = "one-sample delay" if rig.delay else "no delay"
    return (f"{source or 'default'}: Ts = {_fmt(rig.Ts)} s, {rig.counts_per_rev} counts/rev, "
            f"omega_c = {_fmt(rig.omega_c)} rad/s, {limit}, {delay}")


def _reals(name: str, value, shapes: tuple) -> tuple:
    """``value`` as a tuple of finite floats of one of ``shapes`` (flattened), or one line."""
    try:
        arr = np.asarray(value)
        ok = arr.shape in shapes and arr.dtype != bool and not np.iscomplexobj(arr)
        arr = arr.astype(np.float64) if ok else arr
    except (TypeError, ValueError, OverflowError):
        ok = False
    if not ok or not np.all(np.isfinite(arr)):
        raise InputError(f"{name} must be {shapes[0][0]} finite real numbers, got {quoted(value)}")
    return tuple(float(v) for v in arr.ravel())


def _counts(name: str, value) -> tuple:
    """``value`` as two whole numbers below 2**53 in magnitude (exact as doubles), or one line."""
    arr = np.asarray(value) if isinstance(value, list | tuple | np.ndarray) else np.asarray(None)
    if arr.shape != (2,) or not np.issubdtype(arr.dtype, np.integer):
        raise InputError(f"{name} must be 2 whole numbers (the arm's and the pendulum's count), got {quoted(value)}")
    out = tuple(int(v) for v in value)
    if any(abs(v) >= 2**53 for v in out):
        raise InputError(f"{name} must be below 2**53 in magnitude (exact as a double), got {quoted(value)}")
    return out


def sampled_loop_matrix(A: ArrayLike, B: ArrayLike, K: ArrayLike, rig: RigProfile) -> np.ndarray:
    """The sampled loop's linear model ``z_{k+1} = M z_k`` (encoders' rounding and the clip left out).

    ``z_k = (x_k, theta_{k-1}, v_{k-1})`` (8,), and with ``rig.delay`` also ``u_{k-1}`` (9,), where the plant
    ``dx/dt = A x + B u`` is held at ``u`` over each sample (``A_d = e^{A Ts}``, ``B_d = int_0^Ts e^{A s} ds B``,
    one matrix exponential of ``[[A, B], [0, 0]] Ts``), ``theta_k = C x_k`` (the two angles),
    ``v_k = (1 - a) v_{k-1} + (a / Ts) (theta_k - theta_{k-1})``, ``u_k = -K_p theta_k - K_d v_k`` and
    ``x_{k+1} = A_d x_k + B_d u_k`` (``u_{k-1}`` with the delay).  The loop is stable where
    :func:`spectral_radius` of ``M`` is below 1."""
    from scipy.linalg import expm

    A = np.asarray(A, np.float64).reshape(4, 4)
    B = np.asarray(B, np.float64).reshape(4, 1)
    K = np.asarray(K, np.float64).reshape(4)
    Ts, a = float(rig.Ts), float(rig.a)
    aug = np.zeros((5, 5))
    aug[:4, :4], aug[:4, 4:] = A, B
    E = expm(aug * Ts)
    Ad, Bd = E[:4, :4], E[:4, 4]
    C = np.eye(4)[:2]
    Kp, Kd = K[:2], K[2:]
    n = 9 if rig.delay else 8
    # v_k and u_k as rows over z_k = (x, theta_prev, v_prev[, u_prev])
    V = np.zeros((2, n))
    V[:, :4], V[:, 4:6], V[:, 6:8] = (a / Ts) * C, -(a / Ts) * np.eye(2), (1.0 - a) * np.eye(2)
    U = np.zeros(n)
    U[:4] = -Kp @ C
    U -= Kd @ V
    M = np.zeros((n, n))
    M[:4, :4] = Ad
    if rig.delay:
        M[:4, 8] = Bd
        M[8] = U
    else:
        M[:4] += np.outer(Bd, U)
    M[4:6, :4] = C
    M[6:8] = V
    return M


def spectral_radius(M: ArrayLike) -> float:
    """``max |eig(M)|``."""
    return float(np.abs(np.linalg.eigvals(np.asarray(M, np.float64))).max())


def controller_spec(K: ArrayLike, rig: RigProfile = DEFAULT_RIG, *, x_ref: ArrayLike | None = None,
                    counts_at_zero: tuple[int, int] = (0, 0), poles: Sequence[complex] = (),
                    sampled_radius: float = math.nan, plant: str = "", pole_label: str = "", rig_label: str = "",
                    ) -> ControllerSpec:
    """A :class:`ControllerSpec` from a gain ``K`` and a rig profile, checked (no design check: see
    :func:`design_controller`)."""
    from .. import __version__

    if not isinstance(rig, RigProfile):
        raise InputError(f"rig must be a ripjax.rig.RigProfile, got {type(rig).__name__}")
    K = _reals("K", K, ((4,), (1, 4), (4, 1)))
    x_ref = (0.0, 0.0, 0.0, 0.0) if x_ref is None else _reals("x_ref", x_ref, ((4,),))
    z = _counts("counts_at_zero", counts_at_zero)
    p = tuple(complex(v) for v in np.asarray(poles, dtype=np.complex128).ravel())
    return ControllerSpec(K=K, Ts=float(rig.Ts), counts_per_rev=int(rig.counts_per_rev), omega_c=float(rig.omega_c),
                          u_max=None if math.isinf(rig.u_max) else float(rig.u_max), x_ref=x_ref, counts_at_zero=z,
                          delay=bool(rig.delay), poles=p, sampled_radius=float(sampled_radius),
                          plant=plant or describe_plant(PAPER_PARAMS), pole_label=pole_label,
                          rig_label=rig_label or describe_rig(rig), version=str(__version__))


def design_controller(poles: ArrayLike | str, params: Params = PAPER_PARAMS, rig: RigProfile = DEFAULT_RIG, *,
                      x_ref: ArrayLike | None = None, counts_at_zero: tuple[int, int] = (0, 0),
                      optimized_path: str | os.PathLike[str] | None = None, plant_source: str | None = None,
                      rig_source: str | None = None) -> ControllerSpec:
    """The controller of ``poles`` on the plant ``params`` for the rig ``rig``, as a :class:`ControllerSpec`.

    ``poles``: a pole string (``"C2"``, ``"optimized:caught"``, ``"-5,-4.1,-5+3j,-5-3j"``, see
    :func:`ripjax.poles.resolve_poles`) or four complex numbers; placed on the linearisation of ``params``
    (either model) by :func:`ripjax.place.place`.  ``plant_source`` and ``rig_source`` name the parameter
    file and rig profile in the header (default: Table 1, ``default``).

    Raises:
        InputError: a pole set that does not parse, a pole with ``Re >= 0``, a placement that fails
            (:class:`~ripjax.errors.PlacementError`), a sampled loop that the linear model says is
            unstable (spectral radius ``>= 1`` of :func:`sampled_loop_matrix`), a bad ``x_ref`` or
            ``counts_at_zero``.

    Example:
        >>> from ripjax.export import design_controller
        >>> spec = design_controller("C2")
        >>> spec.Ts, spec.counts_per_rev, spec.u_max, spec.sampled_radius < 1
        (0.001, 2048, 10.0, True)
    """
    import warnings

    from ..place import place, plant_matrices
    from ..poles import format_poles, resolve_poles

    if not isinstance(params, Params) or np.ndim(params.m) != 0:
        raise InputError(f"params must be one plant (a ripjax.Params of scalars), got {type(params).__name__}")
    if not isinstance(rig, RigProfile):
        raise InputError(f"rig must be a ripjax.rig.RigProfile, got {type(rig).__name__}")
    if isinstance(poles, str):
        ps = resolve_poles(poles, optimized_path=optimized_path, params=params)
        p, label = ps.poles, ps.label
    else:
        from ..place import check_pole_set

        if isinstance(poles, numbers.Number):
            raise InputError(f"poles must be 4 numbers or a pole string such as 'C2', got {quoted(poles)}")
        p = check_pole_set(poles, 4)
        label = format_poles(p, compact=True)
    compact = format_poles(p, compact=True)
    label = label if label.startswith(compact) else f"{label} ({compact})"
    unstable = [z for z in p if z.real >= 0]
    if unstable:
        raise InputError(f"the poles {label} do not stabilise the plant: {format_poles(unstable, compact=True)} "
                         "has Re >= 0; every closed-loop pole needs Re < 0")
    A, B = plant_matrices(params)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # Re >= 0 is refused above
        K = np.asarray(place(A, B, p), dtype=np.float64)
    radius = spectral_radius(sampled_loop_matrix(A, B, K, rig))
    if not radius < 1.0:
        raise InputError(f"the poles {label} give a sampled loop that is not stable on this rig (Ts = {rig.Ts:g} s, "
                         f"omega_c = {rig.omega_c:g} rad/s{', one-sample delay' if rig.delay else ''}): spectral "
                         f"radius {radius:.4g} >= 1 of its linear model; choose slower poles or sample faster")
    return controller_spec(K, rig, x_ref=x_ref, counts_at_zero=counts_at_zero, poles=p, sampled_radius=radius,
                           plant=describe_plant(params, plant_source), pole_label=label,
                           rig_label=describe_rig(rig, rig_source))


def header_lines(spec: ControllerSpec, name: str, width: int = 96) -> list:
    """The comment header every exported file starts with: what it is, the plant, poles and rig it was
    designed for, and the equations (lines of at most ``width`` characters, without comment marks)."""
    import textwrap

    limit = "no clip" if spec.u_max is None else f"clip to +-u_max = {spec.u_max!r} V"
    items = [
        f"{name}: the sampled balance controller exported by ripjax {spec.version} (ripjax export).",
        f"plant: {spec.plant}",
        f"poles: {spec.pole_label} (placed on the plant's linearisation)",
        f"rig: {spec.rig_label}",
        f"K = [{', '.join(repr(k) for k in spec.K)}]; the sampled loop's linear model has spectral radius "
        f"{spec.sampled_radius:.6f} (< 1: stable).",
        "",
        "Each sample k (every Ts seconds), from the encoder counts c1 (arm), c2 (pendulum):",
        f"  theta_i = q (c_i - z_i), q = 2 pi / {spec.counts_per_rev} rad/count, z = ({spec.counts_at_zero[0]}, "
        f"{spec.counts_at_zero[1]}) (the counts at x1 = 0 and at x2 = 0, pendulum upright);",
        "  v_i = (1 - a) v_i[k-1] + a (theta_i - theta_i[k-1]) / Ts, a = omega_c Ts / (1 + omega_c Ts) "
        "(v_i = 0 at the first sample after init);",
        f"  u = -(K1 (theta_1 - r1) + K2 (theta_2 - r2) + K3 (v_1 - r3) + K4 (v_2 - r4)), {limit}, "
        f"x_ref = r = ({', '.join(repr(v) for v in spec.x_ref)});",
        "  apply u [V] from this sample to the next. Angles in rad, x2 = 0 upright; see ripjax's docs/export.md.",
    ]
    out = []
    for item in items:
        item = item.replace("±", "+-").encode("ascii", "backslashreplace").decode("ascii")
        indent = "    " if item.startswith("  ") else "  "
        out += textwrap.wrap(item, width, subsequent_indent=indent, break_on_hyphens=False) or [""]
    return out
