"""A plant tolerance for the robust search from the fit's standard errors (issue 21).

The robust search (``ripjax optimize --rig``, :func:`ripjax.rig.sample_plants`) draws each raw parameter
independently uniform in ``nominal * [1 - tol_k, 1 + tol_k]``.  From the fit::

    tol_k = min(max(n_sigma * se_k / |estimate_k|, floor), cap)

with ``n_sigma = 3`` (the box holds the 3-sigma interval of each parameter), the standard errors of the raw
values the fitted combinations determine (``r, L, Je`` by the delta method from ``a, c, m g L``; ``Km, Be, ...``
directly), ``floor = 0.005`` and ``cap = 0.9``.  Parameters the fit kept at the template get 0: ``g`` is known,
and ``m`` is the scale that leaves the dynamics unchanged when every torque constant scales with it (drawing it
alone would move the plant off what the logs determine).  A raw value of 0 (a fitted Coulomb torque clipped
to 0, no arm spring) has no relative tolerance: it stays 0 in every drawn plant (``tol`` is relative).
Correlations between parameters are not kept (the draws are independent), so the box is a little wider
than the fit's joint confidence region.

The file (``tolerance.toml``) is a rig profile with only the ``[tolerance]`` table, so it works as
``ripjax optimize --rig PROFILE --params DIR/params.toml --tolerance DIR/tolerance.toml`` (the profile's
sampling, encoder and voltage limit, these tolerances) and also as ``--rig DIR/tolerance.toml`` alone (the
default rig's sampling with these tolerances).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from ..errors import InputError

if TYPE_CHECKING:
    import os

    from .fit import FitResult

__all__ = ["tolerance_table", "tolerance_toml", "load_tolerance", "N_SIGMA"]

N_SIGMA = 3.0
"""How many standard errors the tolerance box spans on each side."""


def tolerance_table(result: FitResult, n_sigma: float = N_SIGMA, floor: float = 0.005, cap: float = 0.9) -> dict:
    """``{"default": 0.0, name: tol, ...}`` from a :class:`~ripjax.identify.fit.FitResult` (the module
    docstring's rule); the keys are the fitted plant's parameters except ``g``."""
    p = result.params
    table = {"default": 0.0}
    for k in p.keys():
        if k == "g":
            continue
        v = float(getattr(p, k))
        se = result.raw_se.get(k)
        if se is None or v == 0.0:
            table[k] = 0.0
            continue
        table[k] = float(min(max(n_sigma * se / abs(v), floor), cap))
    return table


def tolerance_toml(table: dict, header: str = "") -> str:
    """The ``tolerance.toml`` text of a table (``#`` header lines first)."""
    lines = [f"# {h}" for h in header.splitlines()] if header else []
    lines += ["[tolerance]"]
    for k, v in table.items():
        lines.append(f"{k} = {float(v)!r}")
    return "\n".join(lines) + "\n"


def load_tolerance(path: str | os.PathLike[str]) -> dict:
    """The ``[tolerance]`` table of a file (a ``tolerance.toml`` or any rig profile) as ``{"default": ..., name:
    ...}``; every other key of the file is ignored.  One-line InputError (the rig profile's checks)."""
    from ..rig import load_rig

    rig = load_rig(path)
    table = rig.tolerance_map()
    if not all(math.isfinite(v) for v in table.values()):  # pragma: no cover - load_rig refuses these
        raise InputError(f"tolerance file {path}: non-finite tolerance")
    return table
