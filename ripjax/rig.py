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
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from importlib import resources
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from . import _checks
from . import sharding as _sharding
from .closed_loop import FREEZE_ANGLE, HELD, HeldInput, OutcomeReduction, make_loop, scan_step
from .errors import InputError
from .metrics import DEFAULT_SETTLE, SettleTolerance, Verdicts, settled_mask, verdicts
from .model import model_constants
from .params import FURUTA_KEYS, PAPER_PARAMS, Params, model_keys
from .states import sobol_states

__all__ = ["RigProfile", "DEFAULT_RIG", "load_rig", "sample_plants", "quantise", "rig_verdicts", "rig_simulate",
           "rig_rollout", "rig_constants", "rig_measures", "rig_sensitivity", "rig_trace", "RigTrace",
           "TOLERANT_FIELDS", "check_rig", "RIG_LIMITS"]

TOLERANT_FIELDS = ("m", "r", "L", "Je", "Be", "Km", "Kf")
"""The plant parameters drawn within the tolerance (``g`` is exact) under the paper's model; the full model
adds ``Bp``, ``tau_c_arm``, ``tau_c_pend`` and ``u_deadband`` (:func:`tolerant_fields`)."""

RIGS_DIR = Path(str(resources.files("ripjax") / "data" / "rigs"))
"""Where the shipped rig profiles of the presets live (``<name>.toml``)."""


def tolerant_fields(model: str = "paper") -> tuple:
    """The parameters :func:`sample_plants` draws for ``model`` (all but ``g``)."""
    return tuple(k for k in model_keys(model) if k != "g")


def rig_names() -> list:
    """The names of the shipped rig profiles (``--rig NAME``; ``default`` is :data:`DEFAULT_RIG`)."""
    return sorted(p.stem for p in RIGS_DIR.glob("*.toml"))


def _tolerance_table(value) -> tuple:
    """``(default, ((name, tol), ...))`` from a number or a ``{"default": ..., name: tol}`` table."""
    if not isinstance(value, dict):
        tol = _number("tolerance", value)
        if not 0 <= tol < 1:
            raise InputError(f"rig tolerance must be a fraction in [0, 1), got {_show(value)}")
        return tol, ()
    known = set(FURUTA_KEYS) - {"g"}
    unknown = [k for k in value if k != "default" and k not in known]
    if unknown:
        raise InputError(f"rig tolerance: unknown parameter(s) {_show_keys(unknown)}; expected default "
                         f"or some of {', '.join(sorted(known, key=FURUTA_KEYS.index))}")
    pairs = []
    for k, v in value.items():
        tol = _number(f"tolerance.{k}", v)
        if not 0 <= tol < 1:
            raise InputError(f"rig tolerance.{k} must be a fraction in [0, 1), got {_show(v)}")
        pairs.append((k, tol))
    default = dict(pairs).pop("default", DEFAULT_TOLERANCE)
    return default, tuple(sorted((k, t) for k, t in pairs if k != "default"))


DEFAULT_TOLERANCE = 0.10


RIG_LIMITS = {
    "Ts": (1e-6, 1.0),
    "counts_per_rev": (1, 2**40),
    "omega_c": (1e-3, 1e6),
    "u_max": (1e-3, 1e4),
    "tolerance": (0.0, 1.0),
}
"""What a rig can be (:func:`check_rig`): ``Ts`` in [1 us, 1 s]; ``counts_per_rev`` a whole number in
[1, 2**40] (2**40 is far beyond any encoder, and keeps the resolution ``2 pi / counts_per_rev`` a normal
float32 number); ``omega_c`` in [1e-3, 1e6] rad/s; ``u_max`` in [1 mV, 10 kV] or ``inf`` (no limit);
``tolerance`` in [0, 1)."""


def _show(v) -> str:
    """``v`` for a message, never longer than a line (a 5000-digit integer included)."""
    if isinstance(v, int) and not isinstance(v, bool) and abs(v) >= 10**30:
        return f"an integer of {len(str(abs(v))) if abs(v) < 10**4000 else 'over 4000'} digits"
    from .errors import quoted

    return quoted(v)


def _show_keys(keys) -> str:
    """Unknown keys for a message: the first five, quoted and cut, and how many more."""
    from .errors import quoted

    keys = list(keys)
    more = f" and {len(keys) - 5} more" if len(keys) > 5 else ""
    return ", ".join(quoted(k, 40) for k in keys[:5]) + more


def _number(name, v) -> float:
    if isinstance(v, bool) or not isinstance(v, numbers.Real | np.generic) or np.iscomplexobj(v):
        raise InputError(f"rig {name} must be a number, got {_show(v)}")
    try:
        v = float(v)
    except (OverflowError, ValueError):
        return math.inf  # an integer beyond float range: out of every range below
    if math.isnan(v):
        raise InputError(f"rig {name} must be a number, got nan")
    return v



def _check_ranged(out: dict, key: str, what: str, unit: str) -> None:
    """``out[key]`` as a positive finite number inside ``RIG_LIMITS[key]``, or one line naming both."""
    v = _number(key, out[key])
    lo, hi = RIG_LIMITS[key]
    if not (math.isfinite(v) and v > 0):
        raise InputError(f"rig {key} must be a positive finite {what} in {unit}, got {_show(out[key])}")
    if not lo <= v <= hi:
        raise InputError(f"rig {key} must be a {what} in [{lo:g}, {hi:g}] {unit}, got {_show(out[key])}")
    out[key] = v

def check_rig(values: dict) -> dict:
    """The one rig-profile validator (:class:`RigProfile`, :func:`load_rig` and so the CLI's ``--rig`` all pass
    through it; the designer has no rig): ``values`` (any of the keys of :class:`RigProfile`) checked against
    :data:`RIG_LIMITS` and returned as plain Python numbers; a one-line :class:`InputError` otherwise."""
    out = dict(values)
    unknown = [k for k in out if k not in _KEYS and k != "tolerances"]
    if unknown:
        raise InputError(f"unknown rig key(s) {_show_keys(unknown)}; expected some of {', '.join(_KEYS)}")
    lim = RIG_LIMITS
    if "Ts" in out:
        _check_ranged(out, "Ts", "sample period", "s")
    if "counts_per_rev" in out:
        c = out["counts_per_rev"]
        lo, hi = lim["counts_per_rev"]
        if isinstance(c, bool) or not isinstance(c, numbers.Real | np.generic) or np.iscomplexobj(c):
            raise InputError(f"rig counts_per_rev must be a whole number >= 1, got {_show(c)}")
        if isinstance(c, numbers.Integral):
            c = int(c)
        else:
            f = float(c)
            if not math.isfinite(f) or f != math.floor(f):
                raise InputError(f"rig counts_per_rev must be a whole number >= 1, got {_show(c)}")
            c = int(f)
        if c < lo:
            raise InputError(f"rig counts_per_rev must be a whole number >= 1, got {_show(out['counts_per_rev'])}")
        if c > hi:
            raise InputError(f"rig counts_per_rev must be at most 2**40 = {hi} counts per revolution, got "
                             f"{_show(out['counts_per_rev'])}")
        out["counts_per_rev"] = c
    if "omega_c" in out:
        _check_ranged(out, "omega_c", "cut-off", "rad/s")
    if "u_max" in out:
        u = _number("u_max", out["u_max"])
        lo, hi = lim["u_max"]
        if u <= 0:
            raise InputError(f"rig u_max must be a positive voltage limit in V (inf: none), got {_show(out['u_max'])}")
        if u != math.inf and not lo <= u <= hi:
            raise InputError(f"rig u_max must be a voltage limit in [{lo:g}, {hi:g}] V (inf: none), got "
                             f"{_show(out['u_max'])}")
        out["u_max"] = u
    if "delay" in out:
        if not isinstance(out["delay"], bool | np.bool_):
            raise InputError(f"rig delay must be true or false, got {_show(out['delay'])}")
        out["delay"] = bool(out["delay"])
    if "tolerance" in out:  # one fraction, or a {"default": ..., name: ...} table (split into the two fields)
        default, per = _tolerance_table(out["tolerance"])
        out["tolerance"] = default
        if per:
            out["tolerances"] = tuple(sorted({**dict(out.get("tolerances") or ()), **dict(per)}.items()))
    if out.get("tolerances"):
        try:
            table = dict(out["tolerances"])
        except (TypeError, ValueError):
            raise InputError(f"rig tolerances must be (name, fraction) pairs, got {_show(out['tolerances'])}") from None
        out["tolerances"] = _tolerance_table({k: v for k, v in table.items() if k != "default"})[1]
    return out


@dataclasses.dataclass(frozen=True)
class RigProfile:
    """The rig: sample period ``Ts`` (s), encoder ``counts_per_rev``, derivative filter cut-off ``omega_c``
    (rad/s), voltage limit ``u_max`` (V), one-sample computation ``delay``, plant ``tolerance`` (fraction)."""

    Ts: float = 1e-3
    counts_per_rev: int = 2048
    omega_c: float = 50.0
    u_max: float = 10.0
    delay: bool = False
    tolerance: float = 0.10
    tolerances: tuple = ()
    """Per-parameter tolerances ``((name, fraction), ...)`` over the scalar ``tolerance`` (which is the
    default); a ``{"default": ..., name: ...}`` mapping given as ``tolerance`` is split into the two."""

    def __post_init__(self):
        for name, v in check_rig(dataclasses.asdict(self)).items():
            object.__setattr__(self, name, v)

    @property
    def q(self) -> float:
        """Encoder resolution, rad."""
        return 2 * math.pi / self.counts_per_rev

    @property
    def a(self) -> float:
        """Filter coefficient ``omega_c Ts / (1 + omega_c Ts)``."""
        wT = self.omega_c * self.Ts
        return wT / (1.0 + wT)

    def substeps(self, dt) -> int:
        """``Ts / dt`` RK4 steps per sample; ``dt`` must divide ``Ts``."""
        dt = _checks.positive_float("dt", dt)
        ratio = self.Ts / dt
        n = int(round(ratio))
        if n < 1 or abs(ratio - n) > 1e-6 * max(1.0, ratio):
            raise InputError(f"rig Ts must be a whole multiple of dt, got Ts/dt = {ratio:.6g} (Ts={self.Ts}, dt={dt})")
        return n

    def replace(self, **changes) -> RigProfile:
        unknown = set(changes) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise InputError(f"unknown rig key(s) {sorted(unknown)}; expected some of {_KEYS}")
        return dataclasses.replace(self, **changes)

    def tolerance_of(self, name: str) -> float:
        """The tolerance of parameter ``name``: its own, else the default ``tolerance``."""
        return dict(self.tolerances).get(name, self.tolerance)

    def tolerance_map(self) -> dict:
        """``{"default": tolerance, name: tolerance, ...}`` (what :func:`sample_plants` takes)."""
        return {"default": self.tolerance, **dict(self.tolerances)}

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d.pop("tolerances")
        if self.tolerances:  # the profile file's [tolerance] table
            d["tolerance"] = self.tolerance_map()
        return d


_KEYS = [f.name for f in dataclasses.fields(RigProfile) if f.name != "tolerances"]
DEFAULT_RIG = RigProfile()
"""The rig of issue #12: 1 ms sampling, 2048 counts/rev, 50 rad/s filter, 10 V, no delay, 10 % tolerance."""

try:  # Python >= 3.11
    import tomllib as _toml
except ModuleNotFoundError:  # pragma: no cover
    import tomli as _toml


MAX_RIG_FILE_BYTES = 1 << 20
"""The largest rig profile file read (1 MiB)."""


def load_rig(path) -> RigProfile:
    """A :class:`RigProfile` from a TOML file (any of its keys; the rest default), or a shipped profile by name
    (:func:`rig_names`); one-line InputError."""
    p = Path(path)
    if not p.exists() and not p.suffix and len(p.parts) == 1:
        if p.name not in rig_names():
            raise InputError(f"unknown rig profile {str(path)!r}; known: default, {', '.join(rig_names())} (or the "
                             f"path of a TOML file)")
        p = RIGS_DIR / f"{p.name}.toml"
    if not p.is_file():
        raise InputError(f"rig profile {p} not found or not a file")
    try:
        with open(p, "rb") as fh:
            raw = fh.read(MAX_RIG_FILE_BYTES + 1)
        data = None if len(raw) > MAX_RIG_FILE_BYTES else _toml.loads(raw.decode("utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read rig profile {p}: {exc}") from None
    except _toml.TOMLDecodeError as exc:
        raise InputError(f"rig profile {p} is not valid TOML: {str(exc).splitlines()[0][:200]}") from None
    except (ValueError, RecursionError) as exc:  # e.g. an integer of more than 4300 digits
        raise InputError(f"rig profile {p} cannot be read: {str(exc).splitlines()[0][:200]}") from None
    if data is None:
        raise InputError(f"rig profile {p} is larger than {MAX_RIG_FILE_BYTES // 1024} KiB; a profile is a few lines")
    unknown = [k for k in data if k not in _KEYS]
    if unknown:
        raise InputError(f"rig profile {p}: unknown key(s) {_show_keys(unknown)}; expected some of "
                         f"{', '.join(_KEYS)}")
    try:
        return RigProfile(**data)
    except InputError as exc:
        raise InputError(f"rig profile {p}: {exc}") from None


def sample_plants(M: int, tolerance=DEFAULT_RIG.tolerance, seed: int = 0, nominal: Params = PAPER_PARAMS) -> Params:
    """``M`` plants, each parameter of ``nominal``'s model but ``g`` independently uniform in
    ``nominal * [1 - tol, 1 + tol]``: a batched :class:`Params` (same model) whose leaves have shape (M,)
    (float64 NumPy), reproducible by ``seed``.  ``tolerance``: one fraction for all, or a mapping
    ``{"default": tol, name: tol, ...}`` (:meth:`RigProfile.tolerance_map`).  Under the paper's model the
    draws are those of before per-parameter tolerances (one (M, 7) uniform array)."""
    if isinstance(M, bool) or not isinstance(M, numbers.Integral) or M < 1:
        raise InputError(f"the number of plants M must be a whole number >= 1, got {M!r}")
    if isinstance(tolerance, RigProfile):
        tolerance = tolerance.tolerance_map()
    default, per = _tolerance_table(tolerance)
    per = dict(per)
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral):
        raise InputError(f"seed must be a whole number, got {seed!r}")
    if not isinstance(nominal, Params):
        raise InputError(f"nominal must be a ripjax.Params, got {type(nominal).__name__}")
    fields = tolerant_fields(nominal.model)
    not_in_model = [k for k in per if k not in fields]
    if not_in_model:
        raise InputError(f"plant tolerance for {', '.join(map(repr, not_in_model))}: not a parameter of the "
                         f"{nominal.model!r} model (its parameters: {', '.join(fields)})")
    tols = np.array([per.get(k, default) for k in fields])
    rng = np.random.default_rng(int(seed))
    factors = rng.uniform(1.0 - tols, 1.0 + tols, size=(int(M), len(fields)))
    nom = {k: float(getattr(nominal, k)) for k in nominal.keys()}
    values = {k: np.full(int(M), nom[k]) for k in nom}
    for j, k in enumerate(fields):
        values[k] = nom[k] * factors[:, j]
    for i in range(int(M)):  # each plant valid on its own (Params checks one plant of scalars)
        Params(**{k: float(v[i]) for k, v in values.items()}, model=nominal.model)
    return Params.tree_unflatten(nominal.model, [values[k] for k in nominal.keys()])


def quantise(x, q):
    """``q round(x / q)`` in value, the identity in derivative (straight-through estimate)."""
    return x + jax.lax.stop_gradient(q * jnp.round(x / q) - x)


def rig_rollout(loop, rig, x0, n_samples: int, n_sub: int, delay: bool, store: bool = False,
                freeze_angle=FREEZE_ANGLE, reduction=None, trace: bool = False):
    """One run of the sampled loop from ``x0`` (4,) for ``n_samples`` samples of ``n_sub`` RK4 steps.

    The rig is the closed loop of :mod:`ripjax.closed_loop` with a controller stage in front of the plant:
    at every sample the encoders quantise the angles (:func:`quantise`), a first-order filter estimates
    the rates, and the loop's own control law (:meth:`~ripjax.closed_loop.ClosedLoop.control`, with its
    clip or smooth corners) gives the voltage, held over the sample
    (:class:`~ripjax.closed_loop.HeldInput`) while the same
    RK4 :func:`~ripjax.closed_loop.scan_step` integrates the plant.

    ``loop``: a :class:`~ripjax.closed_loop.ClosedLoop` (K, plant, x_ref, u_max, dt; its saturation mode is
    the hard clip or none); ``rig``: ``(Ts, q, a)`` arrays.  Returns an :class:`~ripjax.closed_loop.Outcome`
    (and with ``store`` the states after every RK4 step, (n_samples * n_sub, 4)).  ``reduction``: another
    :class:`~ripjax.closed_loop.Reduction` that does not read the input (e.g. the search's soft MP), with
    ``end_chunk`` after every sample, instead of the outcome.  ``loop.saturation == "smooth"`` uses the
    softplus corners of :func:`~ripjax.closed_loop.smooth_clip` (for gradients).  ``trace`` (with
    ``store``): also the controller's variables at every sample ``k``, a tuple of (n_samples,) arrays
    ``(theta_1, theta_2, v_1, v_2, u_k, u_applied)`` (the encoder readings, the rate estimates, the law's
    output and the input held over ``[t_k, t_{k+1})``: ``u_k``, or ``u_{k-1}`` with the delay).
    """
    Ts, q, a = rig
    consts = model_constants(loop.params)
    dt = loop.dt

    def law(th1, th2, v1, v2):  # the one control law, on the measured state (encoders, filtered rates)
        return loop.control((th1, th2, v1, v2))

    x = (x0[0], x0[1], x0[2], x0[3])
    th1_0, th2_0 = quantise(x0[0], q), quantise(x0[1], q)
    zero = jnp.zeros_like(x0[0])
    u0 = zero if delay else law(th1_0, th2_0, zero, zero)
    reduction0 = OutcomeReduction(HeldInput(u0, dt)) if reduction is None else reduction
    ctrl = (th1_0, th2_0, zero, zero, zero)  # theta_{k-1} (x2), v_{k-1} (x2), u_{k-1}
    init = (x, jnp.abs(x0[1]) >= freeze_angle, jnp.asarray(0, jnp.int32), reduction0.init(x0), ctrl)

    def sample(carry, _):
        x, frozen, k, red, (p1, p2, w1, w2, u_prev) = carry
        th1, th2 = quantise(x[0], q), quantise(x[1], q)
        v1 = (1.0 - a) * w1 + a * (th1 - p1) / Ts
        v2 = (1.0 - a) * w2 + a * (th2 - p2) / Ts
        u_k = law(th1, th2, v1, v2)
        held = HeldInput(u_prev if delay else u_k, dt)
        red_k = OutcomeReduction(held) if reduction is None else reduction

        sub = scan_step(held, red_k, consts, freeze_angle, store)
        c = (x, frozen, k, red)
        if n_sub == 1:
            c, xs = sub(c, None)
            xs = None if xs is None else xs[None]
        else:
            c, xs = jax.lax.scan(sub, c, None, length=n_sub)
        x, frozen, k, red = c
        if trace and store:
            xs = (xs, (th1, th2, v1, v2, u_k, held.u))
        return (x, frozen, k, red_k.end_chunk(red), (th1, th2, v1, v2, u_k)), xs

    carry, xs = jax.lax.scan(sample, init, None, length=n_samples)
    xf, _, _, red, _ = carry
    out = reduction0.finish(red, jnp.stack(xf))
    if store and trace:
        xs, ctrl = xs
        return out, xs.reshape(n_samples * n_sub, 4), ctrl
    if store:
        return out, xs.reshape(n_samples * n_sub, 4)
    return out


def _is_batched(params: Params) -> bool:
    return np.ndim(params.m) == 1


@jax.jit(static_argnames=("n_samples", "n_sub", "delay", "batched"))
def _rig_batch(loop, rig, x0, plants, n_samples, n_sub, delay, batched):
    """Outcomes of the rows of ``x0`` (n, 4): per plant of ``plants`` (leaves (M,)) when ``batched``,
    giving leading axes (n, M); under ``loop.params`` otherwise, (n,)."""
    def one_state(x):
        if not batched:
            return rig_rollout(loop, rig, x, n_samples, n_sub, delay)
        return jax.vmap(lambda p: rig_rollout(dataclasses.replace(loop, params=p), rig, x, n_samples, n_sub,
                                               delay))(plants)
    return jax.vmap(one_state)(x0)


def rig_constants(rig: RigProfile, dtype):
    """``(Ts, q, a)`` of ``rig`` as arrays of ``dtype``: the controller stage's numbers that
    :func:`rig_rollout` takes (sample time, encoder step, rate-filter coefficient)."""
    return (jnp.asarray(rig.Ts, dtype), jnp.asarray(rig.q, dtype), jnp.asarray(rig.a, dtype))


def _prepare(K, x0, rig, params, t_final, dt, x_ref):
    if not isinstance(rig, RigProfile):
        raise InputError(f"rig must be a ripjax.rig.RigProfile, got {type(rig).__name__}")
    if not isinstance(params, Params):
        raise InputError(f"params must be a ripjax.Params (one plant or a batch from sample_plants), "
                         f"got {type(params).__name__}")
    n_sub = rig.substeps(dt)
    n_steps = _checks.n_steps(t_final, dt)
    if n_steps % n_sub:
        raise InputError(f"t_final must be a whole number of rig samples Ts, got t_final/Ts = "
                         f"{float(t_final) / rig.Ts:.6g} (t_final={t_final}, Ts={rig.Ts})")
    batched = _is_batched(params)
    nominal = PAPER_PARAMS if batched else params
    u_max = None if math.isinf(rig.u_max) else rig.u_max
    loop = make_loop(K, params=nominal, dt=dt, u_max=u_max, x_ref=x_ref)
    dtype = loop.K.dtype
    plants = jax.tree_util.tree_map(lambda v: jnp.asarray(v, dtype), params) if batched else None
    x0 = _checks.states("x0", x0, dtype)
    return loop, plants, x0, n_steps, n_sub, batched


def rig_verdicts(K, x0, *, rig: RigProfile = DEFAULT_RIG, params: Params = PAPER_PARAMS, t_final=5.0, dt=1e-3,
                 x_ref=None, settle: SettleTolerance = DEFAULT_SETTLE, arm_limit=None) -> Verdicts:
    """:func:`ripjax.metrics.verdicts` of the sampled rig loop (see the module docstring).

    ``params``: one plant (Table 1 by default), or a batch from :func:`sample_plants` (leaves of shape
    (M,)): then every field of the result has the leading axes ``(M,) + x0.shape[:-1]``.  ``dt`` must
    divide ``rig.Ts`` and ``t_final`` must be a whole number of samples.  The voltage limit is ``rig.u_max``.
    """
    if not isinstance(settle, SettleTolerance):
        raise InputError(f"settle must be a ripjax.metrics.SettleTolerance, got {type(settle).__name__}")
    if arm_limit is not None:
        arm_limit = _checks.positive_float("arm_limit", arm_limit)
    loop, plants, x0, n, n_sub, batched = _prepare(K, x0, rig, params, t_final, dt, x_ref)
    rc = rig_constants(rig, loop.K.dtype)
    kernel = lambda xs: _rig_batch(loop, rc, xs, plants, n_samples=n // n_sub, n_sub=n_sub,  # noqa: E731
                                   delay=rig.delay, batched=batched)
    flat = x0.reshape(-1, 4)
    out = kernel(flat) if _checks.is_traced(flat) else _sharding.map_sharded(kernel, flat)
    mp, verdict, ev, peak_u, arm, last_out, xf = (np.asarray(a) for a in out)
    if batched:  # (n, M, ...) -> (M, n, ...)
        mp, verdict, ev, peak_u, arm, last_out, xf = (np.swapaxes(a, 0, 1) for a in
                                                       (mp, verdict, ev, peak_u, arm, last_out, xf))
    held = verdict == HELD
    settled = settled_mask(xf, x_ref=np.asarray(loop.x_ref), tol=settle) & held
    caught = settled if arm_limit is None else settled & (arm <= arm_limit)
    ev_t = np.where(ev >= 0, ev * float(dt), np.nan)
    settle_t = np.where(held & (last_out < n), (last_out + 1) * float(dt), np.nan)
    lead = ((mp.shape[0],) if batched else ()) + x0.shape[:-1]
    shape = lambda a: a.reshape(lead + a.shape[(2 if batched else 1):])  # noqa: E731
    return Verdicts(*(shape(a) for a in (mp, verdict, ev_t, held, settled, caught, peak_u, arm, settle_t, xf)))


@jax.jit(static_argnames=("n_samples", "n_sub", "delay"))
def _rig_traj(loop, rig, x0, n_samples, n_sub, delay):
    return jax.vmap(lambda x: rig_rollout(loop, rig, x, n_samples, n_sub, delay, store=True,
                                           freeze_angle=jnp.inf))(x0)


def rig_simulate(K, x0, *, rig: RigProfile = DEFAULT_RIG, params: Params = PAPER_PARAMS, t_final=5.0, dt=1e-3,
                 x_ref=None):
    """The rig trajectory of one plant: ``(t (T,), x (N, T, 4))`` with ``T = t_final/dt + 1`` (every RK4
    step; integrated on after a fall, as :func:`ripjax.simulate`)."""
    if _is_batched(params):
        raise InputError("rig_simulate takes one plant; loop over the plants of sample_plants")
    loop, _, x0, n, n_sub, _ = _prepare(K, x0, rig, params, t_final, dt, x_ref)
    batch = x0.reshape(-1, 4)
    _, xs = _rig_traj(loop, rig_constants(rig, loop.K.dtype), batch, n_samples=n // n_sub, n_sub=n_sub,
                      delay=rig.delay)
    xs = jnp.concatenate([batch[:, None], xs], axis=1)
    t = jnp.arange(n + 1, dtype=batch.dtype) * loop.dt
    return t, xs.reshape(x0.shape[:-1] + xs.shape[1:])


class RigTrace(NamedTuple):
    """What :func:`rig_trace` returns; ``...`` stands for the leading shape of ``x0`` without its last
    axis (``(N,)`` for ``N`` starts, ``()`` for one).

    Attributes:
        t_k: (S,) sample times ``k Ts``, ``k = 0 .. S-1``, ``S = t_final / Ts``.
        theta: (..., S, 2) encoder readings of the arm and pendulum angles at ``t_k``, ``q round(x/q)``.
        v: (..., S, 2) the filtered-derivative rate estimates at ``t_k``.
        u_command: (..., S) the law's output at ``t_k``, ``clip(-K (xhat_k - x_ref), +-u_max)``.
        u: (..., S) the input held over ``[t_k, t_{k+1})``: ``u_command``, or with ``rig.delay`` the
            previous sample's (``0`` over the first sample).
        t: (T,) the RK4 step times, ``T = t_final / dt + 1``.
        x: (..., T, 4) the true state at every step (integrated on after a fall, as :func:`rig_simulate`).
        u_t: (..., T) the input the plant sees from ``t`` on (``u`` repeated over the ``Ts/dt`` steps of
            each sample; the last row repeats the last step's).
    """

    t_k: np.ndarray
    theta: np.ndarray
    v: np.ndarray
    u_command: np.ndarray
    u: np.ndarray
    t: np.ndarray
    x: np.ndarray
    u_t: np.ndarray


@jax.jit(static_argnames=("n_samples", "n_sub", "delay"))
def _rig_trace_batch(loop, rig, x0, n_samples, n_sub, delay):
    return jax.vmap(lambda x: rig_rollout(loop, rig, x, n_samples, n_sub, delay, store=True,
                                           freeze_angle=jnp.inf, trace=True))(x0)


def rig_trace(K, x0, *, rig: RigProfile = DEFAULT_RIG, params: Params = PAPER_PARAMS, t_final=5.0, dt=1e-3,
              x_ref=None) -> RigTrace:
    """The rig loop of one plant with what its controller saw and did at every sample: a :class:`RigTrace`
    (NumPy arrays).  Its ``x`` and ``t`` are those of :func:`rig_simulate`; the per-sample ``theta``,
    ``v``, ``u_command`` and ``u`` follow the equations of the module docstring."""
    if _is_batched(params):
        raise InputError("rig_trace takes one plant; loop over the plants of sample_plants")
    loop, _, x0, n, n_sub, _ = _prepare(K, x0, rig, params, t_final, dt, x_ref)
    batch = x0.reshape(-1, 4)
    S = n // n_sub
    _, xs, (th1, th2, v1, v2, u_cmd, u_app) = _rig_trace_batch(loop, rig_constants(rig, loop.K.dtype), batch,
                                                               n_samples=S, n_sub=n_sub, delay=rig.delay)
    lead = x0.shape[:-1]
    xs = np.concatenate([np.asarray(batch)[:, None], np.asarray(xs)], axis=1)
    u = np.asarray(u_app)
    u_t = np.concatenate([np.repeat(u, n_sub, axis=1), u[:, -1:]], axis=1)
    return RigTrace(
        t_k=np.arange(S) * float(rig.Ts),
        theta=np.stack([np.asarray(th1), np.asarray(th2)], axis=-1).reshape(lead + (S, 2)),
        v=np.stack([np.asarray(v1), np.asarray(v2)], axis=-1).reshape(lead + (S, 2)),
        u_command=np.asarray(u_cmd).reshape(lead + (S,)),
        u=u.reshape(lead + (S,)),
        t=np.arange(n + 1) * float(dt),
        x=xs.reshape(lead + xs.shape[1:]),
        u_t=u_t.reshape(lead + u_t.shape[1:]),
    )


def rig_measures(K, rig: RigProfile = DEFAULT_RIG, *, M: int = 16, seed: int = 0, n_states: int = 4096, x0=None,
                 t_final=5.0, dt=1e-3, settle: SettleTolerance = DEFAULT_SETTLE, params: Params = PAPER_PARAMS) -> dict:
    """Robust measures of ``K`` (designed on the nominal plant): the caught fraction on the rig over ``M``
    plants drawn within ``rig.tolerance`` (``seed``): mean, worst plant, 10 % quantile over plants; the
    nominal plant on the rig; and the ideal continuous loop (nominal plant, ``u_max`` of the rig) for
    reference.  States: ``x0``, or ``n_states`` Sobol states (seed 0) of the search's validation box.
    ``params``: the nominal plant (one :class:`~ripjax.params.Params`, Table 1 by default): the plants are
    drawn around it, and the nominal-plant and ideal-loop measures run on it."""
    if not isinstance(params, Params) or _is_batched(params):
        raise InputError("rig_measures: params must be one nominal plant (a ripjax.Params of scalars), got "
                         f"{type(params).__name__}{' (a batch)' if isinstance(params, Params) else ''}")
    X = sobol_states(n_states) if x0 is None else np.asarray(x0, dtype=np.float64)
    plants = sample_plants(M, rig.tolerance_map(), seed, nominal=params)
    per_plant = rig_verdicts(K, X, rig=rig, params=plants, t_final=t_final, dt=dt, settle=settle).caught
    frac = per_plant.reshape(M, -1).mean(axis=1)
    nominal = rig_verdicts(K, X, rig=rig, params=params, t_final=t_final, dt=dt, settle=settle).caught.mean()
    ideal = verdicts(K, X, params=params, t_final=t_final, dt=dt,
                     u_max=None if math.isinf(rig.u_max) else rig.u_max, settle=settle)
    return {
        "caught_mean": float(frac.mean()),
        "caught_worst": float(frac.min()),
        "caught_q10": float(np.quantile(frac, 0.10)),
        "caught_nominal_rig": float(nominal),
        "caught_ideal": float(ideal.caught.mean()),
        "held_ideal": float(ideal.held.mean()),
        "caught_per_plant": frac.tolist(),
        "M": int(M), "seed": int(seed), "n_states": int(len(X)), "t_final": float(t_final), "dt": float(dt),
        "rig": rig.to_dict(),
    }


def rig_sensitivity(K, rig: RigProfile = DEFAULT_RIG, *, n_states: int = 4096, x0=None, t_final=5.0, dt=1e-3,
                    params: Params = PAPER_PARAMS, settle: SettleTolerance = DEFAULT_SETTLE) -> dict:
    """Which tolerance matters: the caught fraction on the rig with one parameter at a time at either end
    of its tolerance (``(1 - tol)`` and ``(1 + tol)`` times nominal, every other parameter nominal).

    Returns ``{"nominal": caught on the nominal plant, "fields": {name: {"low": ..., "high": ...,
    "drop": nominal - min(low, high)}}, "ranking": names by drop, largest first, ...}``.  All
    ``2 * len(TOLERANT_FIELDS) + 1`` plants run in one batched call."""
    X = sobol_states(n_states) if x0 is None else np.asarray(x0, dtype=np.float64)
    if not isinstance(params, Params):
        raise InputError(f"params must be a ripjax.Params (the nominal plant), got {type(params).__name__}")
    tol = rig.tolerance
    fields_ = tolerant_fields(params.model)
    nom = {k: float(getattr(params, k)) for k in params.keys()}
    rows = [dict(nom)]
    for k in fields_:
        for f in (1.0 - rig.tolerance_of(k), 1.0 + rig.tolerance_of(k)):
            rows.append({**nom, k: nom[k] * f})
    for r in rows:
        Params(**r, model=params.model)  # each plant valid on its own
    plants = Params.tree_unflatten(params.model, [np.array([r[k] for r in rows]) for k in params.keys()])
    caught = rig_verdicts(K, X, rig=rig, params=plants, t_final=t_final, dt=dt, settle=settle).caught
    frac = caught.reshape(len(rows), -1).mean(axis=1)
    nominal = float(frac[0])
    fields = {}
    for j, k in enumerate(fields_):
        lo, hi = float(frac[1 + 2 * j]), float(frac[2 + 2 * j])
        fields[k] = {"low": lo, "high": hi, "drop": nominal - min(lo, hi)}
    ranking = sorted(fields, key=lambda k: -fields[k]["drop"])
    return {"nominal": nominal, "fields": fields, "ranking": ranking, "tolerance": tol, "n_states": int(len(X)),
            "t_final": float(t_final), "dt": float(dt), "rig": rig.to_dict()}
