"""The controllers of a command: pole sets from ``--poles``, one name each, and their gains.

Every controller has one name, its *label* (``C2``, ``optimized:unsaturated``,
``-1, -5, -1±3j (= C1)``), printed in summaries and legends; CSV columns and file names use its
:func:`slug`, the same name with only file-safe characters.
"""

from __future__ import annotations

import re
import sys
from typing import TYPE_CHECKING

from .options import CLIError, as_input_error, load_params

if TYPE_CHECKING:
    import argparse
    from collections.abc import Sequence

    from ..params import Params


__all__ = ["Controller", "slug", "pole_sets", "gains", "note_limits"]


def slug(label: str) -> str:
    """The label as a file and column name: ``±`` -> ``pm``, ``=`` -> ``eq``, ``:``, commas and spaces
    -> ``_``.  ``"-1, -5, -1±3j (= C1)"`` -> ``"-1_-5_-1pm3j_eqC1"``; ``"optimized:u_max_10"`` ->
    ``"optimized_u_max_10"``; ``"C2"`` -> ``"C2"``."""
    s = label.replace("±", "pm").replace("(", "").replace(")", "")
    s = re.sub(r"\s*=\s*", "_eq", s)
    s = re.sub(r"[^A-Za-z0-9.+-]+", "_", s)
    return s.strip("_") or "controller"


class Controller:
    """A resolved ``--poles`` value: ``label``, ``slug``, ``poles`` (4,) complex, ``source`` (the
    text given) and ``u_max`` (the limit an optimised set was made for, or ``None``)."""

    __slots__ = ("label", "slug", "poles", "source", "u_max", "K")

    def __init__(self, pole_set):
        self.label, self.poles, self.source, self.u_max = (pole_set.label, pole_set.poles, pole_set.source,
                                                            pole_set.u_max)
        self.K = getattr(pole_set, "K", None)  # a --gain: used as given, not placed
        self.slug = slug(pole_set.label)


class _GainSet:
    """A ``--gain`` value as a pole set: the label shows K, ``poles`` are eig(A - B K) on the plant."""

    def __init__(self, K, params):
        import numpy as np

        from ..place import plant_matrices

        self.K = np.asarray(K, dtype=np.float64)
        A, B = plant_matrices(params)
        self.poles = np.linalg.eigvals(np.asarray(A, np.float64) - np.asarray(B, np.float64).reshape(4, 1)
                                       @ self.K.reshape(1, 4))
        self.label = "K = [" + ", ".join(f"{k:g}" for k in self.K) + "]"
        self.source, self.u_max = ",".join(repr(float(k)) for k in self.K), None


def pole_sets(texts: Sequence[str], args: argparse.Namespace) -> list:
    """``--poles`` values, then ``--gain`` values, as :class:`Controller` objects; the same controller
    twice is refused.  An ``lqr:`` spec is solved on the ``--params`` plant.  With ``--gain`` and no
    ``--poles``, the default pole sets (``texts``) are not added."""
    from ..poles import resolve_poles

    params = load_params(args) if getattr(args, "params", None) is not None else None
    gains_given = list(getattr(args, "gain", None) or [])
    if gains_given and not getattr(args, "poles", None):
        texts = []

    sets, labels, slugs = [], set(), set()
    items = [("poles", t) for t in texts] + [("gain", k) for k in gains_given]
    for kind, text in items:
        with as_input_error():
            if kind == "gain":
                from ..params import PAPER_PARAMS

                ps = Controller(_GainSet(text, params if params is not None else PAPER_PARAMS))
            else:
                ps = Controller(resolve_poles(text, optimized_path=getattr(args, "optimized", None), params=params))
        if ps.label in labels or ps.slug in slugs:
            raise CLIError(f"the pole set {ps.label} is given twice")
        labels.add(ps.label)
        slugs.add(ps.slug)
        sets.append(ps)
    return sets


def gains(controllers: Sequence[Controller], params: Params) -> dict:
    """``{label: K}`` placed on the linearisation of ``params``, both in float64 whatever the working
    precision (:func:`ripjax.place.plant_matrices`); the placement is the library's checked one (an
    uncontrollable plant or an inaccurate placement is a one-line error that says which)."""
    import numpy as np

    from ..place import place, plant_matrices

    with as_input_error():
        A, B = plant_matrices(params)
        return {ps.label: ps.K if ps.K is not None else np.asarray(place(A, B, ps.poles), dtype=np.float64)
                for ps in controllers}


def note_limits(controllers: Sequence[Controller], u_max: float | None) -> None:
    """Warn (always, also with --quiet) when an optimised set runs under another voltage limit."""
    for ps in controllers:
        if ps.u_max is not None and ps.u_max != u_max:
            limit = "no limit" if u_max is None else f"|u| <= {u_max:g} V"
            print(f"warning: {ps.label} was optimised for |u| <= {ps.u_max:g} V and runs here with {limit} "
                  f"(pass --u-max {ps.u_max:g} to match)", file=sys.stderr)
