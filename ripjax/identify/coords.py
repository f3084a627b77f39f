"""What the logs can determine: the identifiable combinations the fit works in (issue 21, notation of issue 20).

Both models see the rigid body only through four products (docs/furuta.md)::

    a = m L r,   b = 4/3 m L^2,   c = Je + m r^2,   m g L

and the motor and friction through ``Km``, ``Be``, ``Kf``, ``Bp``, ``tau_c_arm``, ``tau_c_pend`` (and the
dead-band ``u_deadband``, in volts).  Two facts follow:

* **m, r, L, Je are not separately identifiable: only a, c, m g L are fitted for them.**  The equations of
  motion (the arm row and the pendulum row of issue 20) are unchanged when every torque-like constant
  ``(a, b, c, m g L, Km, Be, Kf, Bp, tau_c_arm, tau_c_pend)`` is multiplied by the same factor ``lambda``
  (both rows scale by ``lambda``): angles and volts fix the ratios, not the scale.  The fit therefore keeps
  **m at the template's value** (it sets the scale: weigh the pendulum) and **g** (known); then ``a``, ``c``,
  ``m g L`` determine ``L = m g L / (m g)``, ``r = a / (m L)``, ``Je = c - m r^2`` and ``b = 4/3 m L^2 =
  4 (m g L)^2 / (3 m g^2)`` (a derived combination, not a free one: the model's uniform rod ties it to m g L).
  An error in the template's ``m`` scales every fitted torque constant by the same factor and leaves the
  simulated angles, the linearisation's poles and every gain placed on them exactly as they are.
* ``Km``, ``Be``, ``Kf``, ``Bp``, the Coulomb torques and the dead-band are combinations already and are fitted
  as they are.

The fitted coordinates are ``theta_i = t_i + s_i z_i`` (``t``: the template's value, ``s``: its magnitude or,
for a template value of 0, a scale of the right units), so the optimiser works on the dimensionless ``z``
(``z = 0`` is the template).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

import jax.numpy as jnp
import numpy as np

from ..errors import InputError, quoted
from ..params import Params, model_keys

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence

    from numpy.typing import ArrayLike

__all__ = ["RIGID", "Coordinates", "coordinates", "params_of", "raw_values", "combinations", "default_fit_keys"]

RIGID = ("m", "r", "L", "Je")
"""The raw rigid-body parameters; listing any of them in ``--fit`` fits the combinations ``a, c, mgL``."""

_RIGID_COORDS = ("a", "c", "mgL")
_FRICTION = ("tau_c_arm", "tau_c_pend", "u_deadband")


class Coordinates(NamedTuple):
    """The fit's coordinates for a template: ``names`` (the fitted combinations), ``template`` and ``scale``
    (``theta = template + scale z``), the raw ``fixed`` values (every raw key not determined by the
    coordinates, ``m`` and ``g`` included), the ``model`` and whether the Coulomb/dead-band terms are
    needed (``friction``, static)."""

    names: tuple
    template: np.ndarray
    scale: np.ndarray
    fixed: dict
    model: str
    friction: bool

    @property
    def rigid(self) -> bool:
        return "a" in self.names


def default_fit_keys(template: Params) -> tuple:
    """All of the template's model keys except ``g``."""
    return tuple(k for k in template.keys() if k != "g")


def combinations(p: Params | Mapping[str, float]) -> dict:
    """``{a, b, c, mgL, Km, Be, Kf, ...}`` of a plant (a :class:`~ripjax.Params` or a mapping of raw values)."""
    get = (lambda k: float(getattr(p, k))) if isinstance(p, Params) else (lambda k: float(p[k]))
    keys = p.keys() if isinstance(p, Params) else tuple(k for k in p if k != "model")
    m, L, r = get("m"), get("L"), get("r")
    out = {"a": m * L * r, "b": 4.0 / 3.0 * m * L * L, "c": get("Je") + m * r * r, "mgL": m * get("g") * L}
    for k in keys:
        if k not in RIGID and k != "g":
            out[k] = get(k)
    return out


def _zero_scale(name: str, combos: dict) -> float:
    """A scale in the right units for a coordinate whose template value is 0."""
    return {"Kf": 1e-2 * combos["mgL"], "Be": 1e-2 * abs(combos["Km"]), "Bp": 1e-3 * combos["mgL"],
            "tau_c_arm": 1e-2 * abs(combos["Km"]), "tau_c_pend": 1e-3 * combos["mgL"],
            "u_deadband": 0.1}[name]


def coordinates(template: Params, fit_keys: Sequence[str] | None = None) -> Coordinates:
    """The :class:`Coordinates` of ``fit_keys`` (raw parameter names; default: :func:`default_fit_keys`).

    Raises:
        InputError: an unknown key (naming the template model's keys), ``g``, or an empty list.
    """
    if not isinstance(template, Params):
        raise InputError(f"template must be a ripjax.Params, got {type(template).__name__}")
    keys = default_fit_keys(template) if fit_keys is None else tuple(fit_keys)
    allowed = default_fit_keys(template)
    for k in keys:
        if k == "g":
            raise InputError("g cannot be fitted: it is known, and angles and volts determine m g L, not g "
                             f"(fit some of {', '.join(allowed)})")
        if k not in allowed:
            raise InputError(f"unknown fit key {quoted(k, 40)} for the {template.model!r} model; expected some of "
                             f"{', '.join(allowed)}")
    if not keys:
        raise InputError(f"nothing to fit: give some of {', '.join(allowed)}")
    combos = combinations(template)
    names = []
    if any(k in RIGID for k in keys):
        names += list(_RIGID_COORDS)
    names += [k for k in allowed if k not in RIGID and k in keys]
    t = np.array([combos[n] for n in names], dtype=np.float64)
    s = np.array([abs(v) if v != 0 else _zero_scale(n, combos) for n, v in zip(names, t, strict=True)])
    raw = {k: float(getattr(template, k)) for k in template.keys()}
    determined = set(names) | (set(RIGID) - {"m"} if "a" in names else set())
    fixed = {k: v for k, v in raw.items() if k not in determined}
    friction = template.model != "paper" and (any(n in _FRICTION for n in names)
                                               or any(fixed.get(k, 0.0) != 0.0 for k in _FRICTION))
    return Coordinates(tuple(names), t, s, fixed, template.model, bool(friction))


def _raw(coords: Coordinates, theta, xp):
    """Raw values (a dict over the model's keys) from the coordinates ``theta`` (NumPy or traced)."""
    vals = dict(coords.fixed)
    th = dict(zip(coords.names, (theta[i] for i in range(len(coords.names))), strict=True))
    if coords.rigid:
        m, g = vals["m"], vals["g"]
        L = th["mgL"] / (m * g)
        r = th["a"] / (m * L)
        vals.update(L=L, r=r, Je=th["c"] - m * r * r)
    for n in coords.names:
        if n not in _RIGID_COORDS:
            vals[n] = th[n]
    return vals


def params_of(coords: Coordinates, theta: ArrayLike) -> Params:
    """The plant at the coordinates ``theta`` (traceable: jax.jacfwd goes through it); no value checks."""
    vals = _raw(coords, theta, jnp)
    leaves = [jnp.asarray(vals[k]) for k in model_keys(coords.model)]
    aux = "paper" if coords.model == "paper" else (coords.model, not coords.friction)
    return Params.tree_unflatten(aux, leaves)


def raw_values(coords: Coordinates, theta: ArrayLike) -> dict:
    """The raw parameters (floats) at concrete coordinates ``theta``, in the model's key order."""
    vals = _raw(coords, np.asarray(theta, dtype=np.float64), np)
    return {k: float(vals[k]) for k in model_keys(coords.model)}


def raw_jacobian(coords: Coordinates, theta: ArrayLike) -> tuple:
    """``(keys, d raw / d theta)``: the raw parameters' derivatives in the coordinates (central differences of
    the closed-form map, for the delta-method standard errors of r, L, Je)."""
    theta = np.asarray(theta, dtype=np.float64)
    keys = tuple(raw_values(coords, theta))
    Jr = np.zeros((len(keys), theta.size))
    for j in range(theta.size):
        h = 1e-6 * max(abs(theta[j]), coords.scale[j])
        up, dn = theta.copy(), theta.copy()
        up[j] += h
        dn[j] -= h
        ru, rd = raw_values(coords, up), raw_values(coords, dn)
        Jr[:, j] = [(ru[k] - rd[k]) / (2 * h) for k in keys]
    return keys, Jr


def finite(values: dict) -> bool:
    return all(math.isfinite(v) for v in values.values())
