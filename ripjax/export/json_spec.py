"""The controller as JSON numbers (issue 21): ``NAME.json``, and back (:func:`spec_from_json`).

The object holds every field of :class:`~ripjax.export.controller.ControllerSpec` (poles as ``[re, im]``
pairs, ``u_max`` ``null`` for no limit) and, for a reader that does not derive them, ``q`` (rad per
count) and ``a`` (the rate filter's coefficient).  Floats are written as Python's ``repr`` (shortest
round trip), so :func:`spec_from_json` gives back the same spec, bit for bit.
"""

from __future__ import annotations

import json
import math

from ..errors import InputError
from .controller import ControllerSpec, controller_spec

__all__ = ["FORMAT", "spec_to_dict", "spec_to_json", "spec_from_json", "json_file"]

FORMAT = "ripjax-controller/1"
"""The ``format`` key of the file (changes if a field's meaning does)."""


def spec_to_dict(spec: ControllerSpec) -> dict:
    """The spec as plain JSON types."""
    d = spec._asdict()
    d["K"], d["x_ref"], d["counts_at_zero"] = list(spec.K), list(spec.x_ref), list(spec.counts_at_zero)
    d["poles"] = [[p.real, p.imag] for p in spec.poles]
    return {"format": FORMAT, **d, "q": spec.q, "a": spec.a}


def spec_to_json(spec: ControllerSpec) -> str:
    """:func:`spec_to_dict` as indented JSON text."""
    return json.dumps(spec_to_dict(spec), indent=2, allow_nan=False) + "\n"


def spec_from_json(text: str) -> ControllerSpec:
    """The :class:`ControllerSpec` of a file written by :func:`spec_to_json` (checked: one-line InputError)."""
    try:
        d = json.loads(text)
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as exc:
        raise InputError(f"not a ripjax controller file: {str(exc).splitlines()[0]}") from None
    if not isinstance(d, dict) or d.get("format") != FORMAT:
        raise InputError(f"not a ripjax controller file: expected \"format\": \"{FORMAT}\"")
    missing = [f for f in ControllerSpec._fields if f not in d]
    if missing:
        raise InputError(f"ripjax controller file: missing key(s) {', '.join(missing)}")
    from ..rig import RigProfile

    try:
        rig = RigProfile(Ts=d["Ts"], counts_per_rev=d["counts_per_rev"], omega_c=d["omega_c"],
                         u_max=math.inf if d["u_max"] is None else d["u_max"], delay=d["delay"])
        poles = [complex(re, im) for re, im in d["poles"]]
    except (TypeError, ValueError) as exc:
        raise InputError(f"ripjax controller file: {str(exc).splitlines()[0]}") from None
    spec = controller_spec(d["K"], rig, x_ref=d["x_ref"], counts_at_zero=d["counts_at_zero"], poles=poles,
                           sampled_radius=float(d["sampled_radius"]), plant=str(d["plant"]),
                           pole_label=str(d["pole_label"]), rig_label=str(d["rig_label"]))
    spec = spec._replace(version=str(d["version"]))
    for key in ("q", "a"):
        if key in d and d[key] != getattr(spec, key):
            raise InputError(f"ripjax controller file: {key} = {d[key]!r} does not follow from the other numbers "
                             f"({getattr(spec, key)!r})")
    return spec


def json_file(spec: ControllerSpec, name: str) -> dict:
    """``{"NAME.json": text}``."""
    return {f"{name}.json": spec_to_json(spec)}
