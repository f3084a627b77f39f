"""What every figure shares: the controllers' colours (C1 blue, C2 black, as in the paper's captions; the
next ones from a palette without red, which is kept for failure), the axis labels, the pole labels and a
pyplot-free figure (:func:`new_figure`, no backend choice: that is left to the program that imports
ripjax) with :func:`save` to write it."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.figure import Figure

if TYPE_CHECKING:
    import os
    from typing import Any

    from numpy.typing import ArrayLike

__all__ = ["FAIL_COLOR", "controller_color", "new_figure", "save", "poles_label"]

FAIL_COLOR = "tab:red"
_COLORS = {"C1": "tab:blue", "C2": "black"}
_EXTRA = ["tab:green", "tab:purple", "tab:orange", "tab:brown", "tab:cyan", "tab:olive"]
_AXIS_LABELS = {
    "x1": r"initial arm angle $x_1(0)$ [rad]",
    "x2": r"initial pendulum angle $x_2(0)$ [rad]",
    "x3": r"initial arm rate $x_3(0)$ [rad/s]",
    "x4": r"initial pendulum rate $x_4(0)$ [rad/s]",
}


def controller_color(name: str, index: int = 0) -> str:
    """C1 blue, C2 black (also for labels such as ``"-1, -5, -1±3j (= C1)"``); others by ``index``."""
    for key, color in _COLORS.items():
        if name == key or name.endswith(f"(= {key})"):
            return color
    return _EXTRA[index % len(_EXTRA)]


def _extra_index(names) -> dict:
    """Palette index per name, counting only the names that are not C1/C2 (so the palette starts at 0)."""
    out, k = {}, 0
    for n in names:
        out[n] = k
        if controller_color(n, 0) not in _COLORS.values():
            k += 1
    return out


def _colors(names) -> dict:
    idx = _extra_index(names)
    return {n: controller_color(n, idx[n]) for n in names}


def new_figure(figsize: tuple[float, float] = (7.0, 4.2), **kw: Any) -> Figure:
    """A pyplot-free figure (constrained layout unless ``layout`` is given)."""
    kw.setdefault("layout", "constrained")
    return Figure(figsize=figsize, **kw)


def save(fig: Figure, path: str | os.PathLike[str], *, dpi: int = 130, metadata: dict | None = None) -> Path:
    """Write ``fig`` as PNG (folders created) and return the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi, metadata=metadata)
    return path


def _axis_label(axis: str) -> str:
    return _AXIS_LABELS.get(axis, axis)



def _runs(mask):
    """(start, stop) index pairs of the runs of True in the 1-D boolean ``mask``."""
    m = np.concatenate([[False], np.asarray(mask, dtype=bool), [False]])
    edges = np.flatnonzero(np.diff(m.astype(int)))
    return list(zip(edges[::2], edges[1::2], strict=True))



def poles_label(poles: ArrayLike, digits: int = 4) -> str:
    """Poles rounded to ``digits`` significant digits, conjugate pairs once: ``"-7.959, -49.94, -1.003±0.004535j"``."""
    from ..poles import format_poles

    def sig(x):
        return float(f"{x:.{digits}g}")

    p = np.asarray(poles, dtype=np.complex128).ravel()
    return format_poles([complex(sig(z.real), sig(z.imag)) for z in p], compact=True)
