"""What a rig is: the profile (sample time, encoder, rate filter, voltage limit, delay, tolerance), its
TOML file and its limits, and the plants drawn within its tolerance (see :mod:`ripjax.rig` for the
equations)."""

from __future__ import annotations

import dataclasses
import math
import numbers
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .. import _checks
from ..errors import InputError
from ..params import FURUTA_KEYS, PAPER_PARAMS, Params, model_keys

if TYPE_CHECKING:
    import os

__all__ = ["RigProfile", "DEFAULT_RIG", "load_rig", "sample_plants", "check_rig", "RIG_LIMITS", "TOLERANT_FIELDS",
           "RIGS_DIR", "rig_names", "tolerant_fields"]

TOLERANT_FIELDS = ("m", "r", "L", "Je", "Be", "Km", "Kf")
"""The plant parameters drawn within the tolerance (``g`` is exact) under the paper's model; the full model
adds ``Bp``, ``tau_c_arm``, ``tau_c_pend`` and ``u_deadband`` (:func:`tolerant_fields`)."""

RIGS_DIR = Path(str(resources.files("ripjax") / "data" / "rigs"))
"""Where the shipped rig profiles of the presets live (``<name>.toml``)."""


def tolerant_fields(model: str = "paper") -> tuple:
    """The parameters :func:`~ripjax.rig.sample_plants` draws for ``model`` (all but ``g``)."""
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
    from ..errors import quoted

    return quoted(v)


def _show_keys(keys) -> str:
    """Unknown keys for a message: the first five, quoted and cut, and how many more."""
    from ..errors import quoted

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

    def substeps(self, dt: float) -> int:
        """``Ts / dt`` RK4 steps per sample; ``dt`` must divide ``Ts``."""
        dt = _checks.positive_float("dt", dt)
        ratio = self.Ts / dt
        n = int(round(ratio))
        if n < 1 or abs(ratio - n) > 1e-6 * max(1.0, ratio):
            raise InputError(f"rig Ts must be a whole multiple of dt, got Ts/dt = {ratio:.6g} (Ts={self.Ts}, dt={dt})")
        return n

    def replace(self, **changes: Any) -> RigProfile:
        unknown = set(changes) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise InputError(f"unknown rig key(s) {sorted(unknown)}; expected some of {_KEYS}")
        return dataclasses.replace(self, **changes)

    def tolerance_of(self, name: str) -> float:
        """The tolerance of parameter ``name``: its own, else the default ``tolerance``."""
        return dict(self.tolerances).get(name, self.tolerance)

    def tolerance_map(self) -> dict:
        """``{"default": tolerance, name: tolerance, ...}`` (what :func:`~ripjax.rig.sample_plants` takes)."""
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


def load_rig(path: str | os.PathLike[str]) -> RigProfile:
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


def sample_plants(M: int, tolerance: float | dict = DEFAULT_RIG.tolerance, seed: int = 0,
                  nominal: Params = PAPER_PARAMS) -> Params:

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
