"""Physical parameters of the rotary inverted pendulum (Table 1 of the paper).

The symbols follow the paper's eqs. (4)-(8) and the Fig. 3 s-function, which is what the model
actually computes:

========  ==========================================================  ===========
field     meaning (as used by eqs. 6-8 and Fig. 3)                    unit
========  ==========================================================  ===========
``m``     pendulum mass                                               kg
``r``     arm length (pivot to pendulum joint)                        m
``L``     half the length of the pendulum (joint to centre of mass)   m
``g``     gravitational acceleration                                  m/s^2
``Je``    arm-side inertia; Table 1 lists it as ``J`` ("inertia       kg m^2
          pendulum") but eq. (6) and Fig. 3 add it to ``m r^2`` in
          the arm row of ``D``, so it is the inertia about the motor
          axis
``Be``    viscous coefficient: multiplies the arm *velocity* ``x3``   N m s/rad
          in eq. (7) and Fig. 3 (Table 1: "viscous friction")
``Kf``    multiplies the arm *angle* ``x1`` in eq. (7) and Fig. 3     N m/rad
          (Table 1: "motor friction constant"): it acts as a
          torsional spring towards ``x1 = 0``
``Km``    motor torque per volt, ``G = [0, Km]^T`` in eq. (8)         N m/V
========  ==========================================================  ===========

:class:`Params` is an immutable JAX PyTree, so ``jax.grad``/``jax.vmap`` over parameters work with
no extra code.  Concrete (non-traced) values are validated on construction.

Parameter files (TOML).

A parameter file holds exactly the eight keys of :class:`ripjax.Params`, in SI units, as plain
numbers at the top level (the paper's Table 1 ships as ``ripjax/data/paper_params.toml``, see
:data:`PAPER_PARAMS_FILE`)::

    m = 0.125      # pendulum mass [kg]
    r = 0.215      # arm length [m]
    L = 0.1675     # half the pendulum length [m]
    g = 9.81       # gravitational acceleration [m/s^2]
    Je = 0.0023    # arm-side inertia [kg m^2]
    Be = 0.004     # viscous friction on the arm rate [N m s/rad]
    Km = 0.1513    # motor torque per volt [N m/V]
    Kf = 0.0805    # torsional spring on the arm angle [N m/rad]

The full rigid-body model (docs/furuta.md) is selected by a ``model = "furuta"`` line (or
``"furuta_point_mass"``); it takes the same eight keys and optionally ``Bp`` (pendulum viscous friction,
N m s/rad), ``tau_c_arm``/``tau_c_pend`` (Coulomb torques, N m) and ``u_deadband`` (V), all 0 by default and
refused under the paper's model.  :func:`load_params` also takes a preset's name (:func:`preset_names`:
``"srv02-rotpen"``, ``"qube-servo-2"``).  The model is a *static* field of :class:`Params` (the PyTree's
auxiliary data): ``jit`` specialises on it, and the paper's model keeps Table 1's eight leaves.

:func:`load_params` checks the file (readable TOML, no missing or unknown keys, numbers only) and
:class:`ripjax.Params` checks the physics (finite, positive masses and lengths, ...); every problem is
one :class:`~ripjax.errors.InputError` line (a ``ValueError``) that names the file.

Checks on construction.

Every concrete field must be one real number: a Python ``int``/``float``, a NumPy real scalar or a
0-d real NumPy/JAX array.  Strings (also ``"0.125"``), ``bool``, ``None``, complex numbers and arrays of
any other shape are refused with an :class:`~ripjax.errors.InputError` that names the field.  Values
must be finite and inside the model's working range :data:`PARAM_BOUND` (``|v| <= 1e6``, and ``m, r, L,
g, Je >= 1e-6``): the model multiplies up to four fields (``(m L r)^2``, ``m L^2 (Je + m r^2)``), which
overflows or underflows float32 beyond it.  Traced values (inside ``jit``/``vmap``/``grad``) are not
checked: only concrete values can be.  :func:`params_to_toml` writes a file that loads back to
the same values, so results can carry the parameters they were made with.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING

import jax
import numpy as np

from .errors import InputError
from .presets import PRESETS_DIR, params_file, preset_names

if TYPE_CHECKING:
    import os
    from collections.abc import Mapping

__all__ = ["Params", "PAPER_PARAMS", "PARAM_UNITS", "PARAM_BOUND", "PAPER_PARAMS_FILE", "load_params", "MODELS",
           "PAPER_KEYS", "FURUTA_KEYS", "model_keys", "preset_names", "PRESETS_DIR",
           "params_from_mapping", "params_to_toml"]

PARAM_UNITS = {
    "m": "kg",
    "r": "m",
    "L": "m",
    "g": "m/s^2",
    "Je": "kg m^2",
    "Be": "N m s/rad",
    "Km": "N m/V",
    "Kf": "N m/rad",
    "Bp": "N m s/rad",
    "tau_c_arm": "N m",
    "tau_c_pend": "N m",
    "u_deadband": "V",
}

MODELS = ("paper", "furuta", "furuta_point_mass")
"""The plant models: ``"paper"`` (eqs. 4-8, the default), ``"furuta"`` (the full rigid-body model of
docs/furuta.md, uniform rod) and ``"furuta_point_mass"`` (the same with the point-mass ``m L^2`` in the
arm's ``sin^2`` inertia and the couplings, as Quanser's workbook and gym-brt write it)."""

PAPER_KEYS = ("m", "r", "L", "g", "Je", "Be", "Km", "Kf")
"""The parameters of the paper's model (Table 1)."""

FURUTA_KEYS = PAPER_KEYS + ("Bp", "tau_c_arm", "tau_c_pend", "u_deadband")
"""The parameters of the full model: Table 1's eight plus pendulum viscous friction ``Bp``, the Coulomb
torques of the arm and the pendulum and the motor's voltage dead-band (all default 0)."""

_EXTRA = FURUTA_KEYS[len(PAPER_KEYS):]
_POSITIVE = ("m", "r", "L", "g", "Je")
_NON_NEGATIVE = ("Be", "Kf", "Bp", "tau_c_arm", "tau_c_pend", "u_deadband")


def _all_zero(*values) -> bool:
    """Whether every value is concretely 0 (a scalar or an array of zeros; never for a tracer)."""
    for v in values:
        if isinstance(v, jax.core.Tracer):
            return False
        try:
            if np.any(np.asarray(v) != 0):
                return False
        except (TypeError, ValueError):
            return False
    return True


def model_keys(model: str) -> tuple:
    """The parameter keys of ``model`` (one of :data:`MODELS`)."""
    _check_model(model)
    return PAPER_KEYS if model == "paper" else FURUTA_KEYS


def _check_model(model) -> None:
    if not isinstance(model, str) or model not in MODELS:
        raise InputError(f"unknown model {model!r}; expected one of {', '.join(map(repr, MODELS))}")


PARAM_BOUND = (1e-6, 1e6)
"""The model's working range: every field is at most ``1e6`` in magnitude and ``m, r, L, g, Je`` are at
least ``1e-6`` (products of four fields stay inside float32's range; SI units, so this spans a
microgram to a thousand tonnes)."""


def _short(text: str, n: int = 40) -> str:
    return text if len(text) <= n else text[: n - 3] + "..."


def _describe(value) -> str:
    if value is None:
        return "None"
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 13000:
        return "an integer of over 3900 digits"  # repr() of one beyond 4300 digits raises
    if isinstance(value, str | bytes):
        hint = " (convert it with float() first)" if _is_number_text(value) else ""
        return f"the string {_short(repr(value))}{hint}"
    if isinstance(value, bool | np.bool_):
        return f"a bool ({value!r})"
    shape = getattr(value, "shape", None)
    if shape is not None and tuple(shape) != ():
        return f"an array of shape {tuple(shape)}"
    dtype = getattr(value, "dtype", None)
    if dtype is not None:
        return f"{_short(repr(value))} of dtype {dtype}"
    return f"{_short(repr(value))} ({type(value).__name__})"


def _is_number_text(text) -> bool:
    try:
        float(text)
    except (TypeError, ValueError):
        return False
    return True


def _field_value(name: str, value) -> float | None:
    """The concrete value as a float after the type checks, or None when it is traced."""
    if isinstance(value, jax.core.Tracer):
        return None
    what = f"Params.{name} ({PARAM_UNITS[name]})"
    dtype = getattr(value, "dtype", None)
    if isinstance(value, bool | np.bool_) or value is None or isinstance(value, str | bytes):
        ok = False
    elif dtype is not None:  # NumPy scalars, NumPy and JAX arrays
        ok = tuple(np.shape(value)) == () and (np.issubdtype(dtype, np.floating) or np.issubdtype(dtype, np.integer))
    else:
        ok = isinstance(value, numbers.Real)
    if not ok:
        batch = " (for a batch of plants, vmap over a function that builds Params)" if np.ndim(value) else ""
        raise InputError(f"{what} must be one real number, got {_describe(value)}{batch}")
    try:
        return float(value)
    except (TypeError, ValueError, OverflowError):
        raise InputError(f"{what} must be a finite real number, got {_describe(value)}") from None


def _check_field(name: str, value) -> None:
    v = _field_value(name, value)
    if v is None:
        return
    what = f"Params.{name} ({PARAM_UNITS[name]})"
    lo, hi = PARAM_BOUND
    if not math.isfinite(v):
        raise InputError(f"{what} must be finite, got {v!r}")
    if name in _POSITIVE and v <= 0:
        raise InputError(f"{what} must be > 0, got {v!r}")
    if name in _NON_NEGATIVE and v < 0:
        raise InputError(f"{what} must be >= 0, got {v!r}")
    if name == "Km" and v == 0:
        raise InputError("Params.Km (N m/V) must be non-zero: with Km = 0 the motor has no authority")
    if abs(v) > hi:
        raise InputError(f"{what} must be at most {hi:g} in magnitude (beyond it the model's products "
                         f"overflow), got {v!r}")
    if name in _POSITIVE and v < lo:
        raise InputError(f"{what} must be at least {lo:g} (below it the model's products underflow), got {v!r}")


@jax.tree_util.register_pytree_node_class
@dataclasses.dataclass(frozen=True)
class Params:
    """Parameters of the rotary inverted pendulum model (see the module docstring for units).

    Example:
        >>> from ripjax import Params, PAPER_PARAMS
        >>> heavier = PAPER_PARAMS.replace(m=0.2)
        >>> heavier.m
        0.2
    """

    m: float
    r: float
    L: float
    g: float
    Je: float
    Be: float
    Km: float
    Kf: float
    Bp: float = 0.0
    tau_c_arm: float = 0.0
    tau_c_pend: float = 0.0
    u_deadband: float = 0.0
    model: str = dataclasses.field(default="paper", metadata=dict(static=True))
    """The plant model (static: the PyTree's auxiliary data, so jit specialises on it), see :data:`MODELS`."""

    def __post_init__(self):
        _check_model(self.model)
        for name in FURUTA_KEYS:
            _check_field(name, getattr(self, name))
        if self.model == "paper":
            for name in _EXTRA:
                v = getattr(self, name)
                if not isinstance(v, jax.core.Tracer) and np.ndim(v) == 0 and float(v) != 0.0:
                    raise InputError(f"Params.{name} is a parameter of the full model (model='furuta'); the paper's "
                                     f"model has none, got {name}={float(v)!r} with model='paper'")

    def replace(self, **changes: float | str) -> Params:
        """A copy with some fields changed (validated like the constructor)."""
        unknown = set(changes) - set(PARAM_UNITS) - {"model"}
        if unknown:
            raise InputError(f"unknown parameter(s) {sorted(unknown)}; expected some of {list(PARAM_UNITS)}")
        return dataclasses.replace(self, **changes)

    def has_coulomb_or_deadband(self) -> bool:
        """Whether the full model must compute its Coulomb and dead-band terms: ``False`` when ``tau_c_arm``,
        ``tau_c_pend`` and ``u_deadband`` are all known to be 0 (concrete zeros, or zeros when the plant entered
        a JAX transformation, which the PyTree's static data remembers).  The step then leaves them out, so the
        full model at Table 1 costs what its rigid-body terms cost; their derivatives read 0 there: to
        differentiate with respect to a Coulomb torque or the dead-band, give it a non-zero value."""
        known = getattr(self, "_frictionless", None)
        if known is not None:
            return not known
        return not _all_zero(self.tau_c_arm, self.tau_c_pend, self.u_deadband)

    def keys(self) -> tuple:
        """The parameter names of this plant's model (:data:`PAPER_KEYS` or :data:`FURUTA_KEYS`)."""
        return model_keys(self.model)

    def to_dict(self) -> dict:
        """Plain ``{name: float}`` of the model's keys (for JSON/TOML records); the full model adds
        ``"model": "furuta"`` (so ``Params(**p.to_dict()) == p`` for either model)."""
        d = {k: float(getattr(self, k)) for k in self.keys()}
        if self.model != "paper":
            d["model"] = self.model
        return d

    # PyTree protocol: the model is static (auxiliary data) and its keys are the leaves (the paper's model:
    # Table 1's eight, as before the full model existed); unflattening must not validate (leaves may be
    # tracers or sentinels).
    def tree_flatten(self) -> tuple[tuple, str]:
        leaves = tuple(getattr(self, k) for k in self.keys())
        if self.model == "paper":
            return leaves, "paper"
        return leaves, (self.model, not self.has_coulomb_or_deadband())

    @classmethod
    def tree_unflatten(cls, aux: str, children: tuple) -> Params:
        model, frictionless = (aux, None) if aux is None or isinstance(aux, str) else aux
        model = "paper" if model is None else model
        obj = object.__new__(cls)
        for k in _EXTRA:
            object.__setattr__(obj, k, 0.0)
        for k, child in zip(model_keys(model), children, strict=True):
            object.__setattr__(obj, k, child)
        object.__setattr__(obj, "model", model)
        if frictionless is not None:
            object.__setattr__(obj, "_frictionless", frictionless)
        return obj


PAPER_PARAMS = Params(
    m=0.125,
    r=0.215,
    L=0.1675,
    g=9.81,
    Je=0.0023,
    Be=0.004,
    Km=0.1513,
    Kf=0.0805,
)
"""Table 1 of the paper."""

try:  # Python >= 3.11
    import tomllib as _toml
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as _toml


PAPER_PARAMS_FILE = Path(str(resources.files("ripjax") / "data" / "paper_params.toml"))
"""The shipped copy of Table 1 (a file inside the installed package)."""

_MEANING = {
    "m": "pendulum mass",
    "r": "arm length, motor axis to pendulum joint",
    "L": "half the pendulum length, joint to centre of mass",
    "g": "gravitational acceleration",
    "Je": "arm-side inertia about the motor axis (Table 1's J)",
    "Be": "viscous friction on the arm rate x3",
    "Km": "motor torque per volt",
    "Kf": "torsional spring on the arm angle x1 (Table 1's motor friction constant)",
    "Bp": "viscous friction on the pendulum rate x4",
    "tau_c_arm": "Coulomb friction torque on the arm",
    "tau_c_pend": "Coulomb friction torque on the pendulum",
    "u_deadband": "motor voltage dead-band, |u| below it gives no torque",
}


def params_from_mapping(data: Mapping[str, object], source: str = "parameters") -> Params:
    """:class:`Params` from a mapping of keys to numbers; ``source`` names it in errors.

    An optional ``model`` key (a string of :data:`MODELS`, default ``"paper"``) chooses the model. The paper's
    model takes exactly Table 1's eight keys; the full model takes those eight and optionally ``Bp``,
    ``tau_c_arm``, ``tau_c_pend`` and ``u_deadband`` (default 0).
    """
    if not isinstance(data, dict):
        raise InputError(f"{source}: expected a table of parameters, got {type(data).__name__}")
    model = data.get("model", "paper")
    if not isinstance(model, str) or model not in MODELS:
        raise InputError(f"{source}: unknown model {model!r}; expected one of {', '.join(map(repr, MODELS))}")
    keys = model_keys(model)
    wrong_model = [k for k in data if k in _EXTRA and k not in keys]
    if wrong_model:
        raise InputError(f"{source}: key(s) {', '.join(map(repr, wrong_model))} belong to the full model; the "
                         f"paper's model has none (add model = \"furuta\" to use them)")
    unknown = [k for k in data if k not in keys and k != "model"]
    if unknown:
        raise InputError(f"{source}: unknown key(s) {', '.join(map(repr, unknown))}; "
                         f"expected exactly {', '.join(PAPER_KEYS)}"
                         + (f" and optionally {', '.join(_EXTRA)}" if model != "paper" else ""))
    missing = [k for k in PAPER_KEYS if k not in data]
    if missing:
        raise InputError(f"{source}: missing key(s) {', '.join(missing)} "
                         f"({', '.join(f'{k} [{PARAM_UNITS[k]}]' for k in missing)})")
    values = {}
    for k in keys:
        if k not in data:
            continue
        v = data[k]
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise InputError(f"{source}: {k} ({PARAM_UNITS[k]}) must be a number, got {v!r}")
        try:
            values[k] = float(v)
        except OverflowError:  # an integer beyond float range: Params names the field
            values[k] = v
    try:
        return Params(**values, model=model)
    except InputError as exc:
        raise InputError(f"{source}: {exc}") from None


MAX_PARAMS_FILE_BYTES = 1 << 20
"""The largest parameter file read (1 MiB)."""


def load_params(path: str | os.PathLike[str]) -> Params:
    """Read a plant from a TOML parameter file (see the module docstring for the layout), or a shipped preset
    by name (:func:`preset_names`: ``"srv02-rotpen"``, ``"qube-servo-2"``).

    Raises:
        InputError: (a ``ValueError``) one line naming the file: not found, not TOML (with the line), a missing or
            unknown key, a non-numeric value, or a non-physical value (from :class:`Params`); an unknown preset
            name (listing the known ones).

    Example:
        >>> from ripjax import load_params, PAPER_PARAMS
        >>> from ripjax.params import PAPER_PARAMS_FILE
        >>> load_params(PAPER_PARAMS_FILE) == PAPER_PARAMS
        True
    """
    p = params_file(path)
    try:
        with open(p, "rb") as fh:  # bounded: a parameter file is a few lines
            raw = fh.read(MAX_PARAMS_FILE_BYTES + 1)
        text = None if len(raw) > MAX_PARAMS_FILE_BYTES else raw.decode("utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read parameter file {p}: {exc}") from None
    if text is None:
        raise InputError(f"parameter file {p} is larger than {MAX_PARAMS_FILE_BYTES // 1024} KiB; a parameter file "
                         "is a few lines")
    try:
        data = _toml.loads(text)
    except _toml.TOMLDecodeError as exc:
        raise InputError(f"parameter file {p} is not valid TOML: {str(exc).splitlines()[0][:200]}") from None
    except (ValueError, RecursionError) as exc:  # e.g. an integer of more than 4300 digits
        raise InputError(f"parameter file {p} cannot be read: {str(exc).splitlines()[0][:200]}") from None
    return params_from_mapping(data, str(p))


def params_to_toml(params: Params, header: str = "") -> str:
    """TOML text that :func:`load_params` reads back to ``params`` exactly (values written by ``repr``)."""
    lines = [f"# {h}" for h in header.splitlines()] if header else []
    lines.append("# Units are SI; see ripjax/data/paper_params.toml for the meaning of each key.")
    if params.model != "paper":
        lines.append(f'model = "{params.model}"')
    for k, v in params.to_dict().items():
        if k == "model":
            continue
        value = repr(float(v)) if math.isfinite(v) else str(v)
        lines.append(f"{k} = {value:<22} # {_MEANING[k]} [{PARAM_UNITS[k]}]")
    return "\n".join(lines) + "\n"
