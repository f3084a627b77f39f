"""What the optimiser recorded beside each pole set: the optimised sets read from a file, and the
report's "as recorded by the optimiser" table (the numbers it measured then, on its own sample)."""

from __future__ import annotations

import html
from pathlib import Path

from ._html import Html, html_table

__all__ = ["load_optimized_sets", "recorded_table"]


def load_optimized_sets(path: Path) -> dict:
    """``{label: entry}`` of a collection (``optimized:NAME``) or of one ``ripjax optimize`` result."""
    from ..poles import load_optimized, read_optimized_file

    data = read_optimized_file(path)
    if "poles" in data:
        return {"optimized": load_optimized(None, path)}
    return {f"optimized:{name}": load_optimized(name, path) for name in data}


_HELD = ["held", "measures.held", "fraction", "measures.fraction", "validation_fraction"]
_CAUGHT = ["caught", "measures.caught", "settled", "measures.settled"]
_RECORDED_COLUMNS = [
    ("objective", ["objective"]), ("method", ["method"]), ("held", _HELD), ("caught", _CAUGHT),
    ("x2 reach held / caught [rad]", (["reach_x2_held", "measures.reach_x2_held", "reach_x2", "measures.reach_x2"],
                                      ["reach_x2_caught", "measures.reach_x2_caught"])),
    ("rig: caught mean / worst plant", (["robust_measures.caught_mean"], ["robust_measures.caught_worst"])),
    ("budget", "budget"), ("validation states", ["n_validation", "measures.n_validation"]),
    ("command", ["command"]),
]
"""The columns of the "as recorded by the optimiser" table: (header, the keys to try in turn, or a pair
of such lists shown as ``a / b``) of an entry; ``a.b`` is key ``b`` of the dictionary ``a``."""


def _entry_value(entry: dict, key: str):
    v = entry
    for part in key.split("."):
        v = v.get(part) if isinstance(v, dict) else None
    return v


def _recorded_cell(entry: dict, keys) -> str:
    def fmt(v):
        if v is None:
            return None
        return f"{v:.3f}" if isinstance(v, float) else str(v)

    def first(alternatives):
        return next((fmt(v) for v in (_entry_value(entry, k) for k in alternatives) if v is not None), None)

    if keys == "budget":  # steps, evaluations, or seconds
        for k, unit in (("steps", "steps"), ("evaluations", "evaluations"), ("evals", "evaluations"),
                        ("training.budget_s", "s")):
            v = _entry_value(entry, k)
            if isinstance(v, int | float) and not isinstance(v, bool):
                return f"{v:g} {unit}"
        return "—"
    if isinstance(keys, list):
        v = first(keys)
        return "—" if v is None else v
    vals = [first(k) for k in keys]
    return "—" if all(v is None for v in vals) else " / ".join(v or "—" for v in vals)


def recorded_table(entries: dict) -> Html:
    """What the optimiser wrote beside each set, one row per set (the numbers it measured then, on its
    own sample; the tables above re-measure every set the same way)."""
    rows = []
    for name, e in entries.items():
        cells = [_recorded_cell(e, keys) for _, keys in _RECORDED_COLUMNS]
        *short, command = cells
        rows.append([Html(f"<b>{html.escape(name)}</b>"), *short, (command, "cmd")])
    return html_table(["pole set", *(h for h, _ in _RECORDED_COLUMNS)], rows, cls="recorded")
