"""Tables and figures of the pole search's results (used by ``experiments/optimize_poles.py``).

* :func:`write_table`: the comparison table of docs/search.md (held and caught shares, reaches);
* :func:`make_figures`: region maps (caught / held / fell), pole maps with the design box, training
  curves with the reported iterate, a time response; the maps' categories and the response's runs
  are computed by :func:`ripjax.search.measures.search_figure_measures` and passed in (viz draws).

``summary`` is ``{setting: runs}``, ``runs`` ``{"C1" | "C2" | "random" | "cmaes" | "gradient": record}``
as the search writes them; any setting name works (``unsaturated``, ``u_max_10``, ``caught``,
``caught_u_max_10``, ...): :func:`setting_title` turns it into words.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..search.measures import RESPONSE_LABELS, SEARCH_PLANES
from ..search.space import DEFAULT_BOX
from .regions import plot_region_maps
from .responses import plot_responses
from .style import new_figure, poles_label, save

if TYPE_CHECKING:
    import os
    from collections.abc import Iterable

    from matplotlib.figure import Figure

__all__ = ["write_table", "make_figures", "setting_title", "pole_figure", "training_figure", "PLANES"]


_ORDER = ("C1", "C2", "mp_optimal", "random", "cmaes", "gradient")
_LABEL = {"C1": "C1 (paper)", "C2": "C2 (paper)", "mp_optimal": "MP-optimal (previous round)",
          "random": "random search", "cmaes": "CMA-ES", "gradient": "gradient (Adam)"}
_MARKS = {"C1": ("o", "tab:blue", 13), "C2": ("s", "black", 11), "mp_optimal": ("D", "tab:red", 8),
          "random": ("v", "tab:gray", 9),
          "cmaes": ("^", "tab:orange", 8), "gradient": ("*", "tab:purple", 11)}

PLANES = list(SEARCH_PLANES)
"""The planes of the region maps: (horizontal state, vertical state, its range, its range)
(:data:`ripjax.search.measures.SEARCH_PLANES`)."""


def setting_title(name: str, u_max: float | None = None) -> str:
    """Words for a setting name: ``u_max_10`` -> ``"|u| ≤ 10 V"``, ``caught`` -> ``"objective: caught,
    no voltage limit"``; the voltage limit comes from ``u_max`` (or the name)."""
    m = re.search(r"u_max_([0-9.]+)", name)
    if u_max is None and m:
        u_max = float(m.group(1))
    limit = "no voltage limit" if u_max is None else f"|u| ≤ {float(u_max):g} V"
    rest = re.sub(r"_?u_max_[0-9.]+|_?unsaturated", "", name).strip("_")
    return f"objective: {rest.replace('_', ' ')}, {limit}" if rest else limit


def _caught_share(m: dict):
    for key in ("caught", "settled"):
        if key in m:
            return m[key]
    return None


def _cell(text: str) -> str:
    """Text for a Markdown table cell: a ``|`` (as in ``|u| ≤ 10 V``) would end the cell, so it is escaped."""
    return str(text).replace("|", "\\|")


def write_table(summary: dict, path: str | os.PathLike[str]) -> str:
    """The comparison table (Markdown) of every setting and method; written to ``path`` and returned.

    Per pole set: held and caught fractions of the validation set, the x2 and x1 reaches for both
    criteria (``≥`` when the reach is the searched limit), and over the caught starts the 90th
    percentile of peak |u| and arm travel and the median / 90th percentile of the 2 % settling time.
    """
    lines = ["| setting | method | poles | held | caught | x2 reach held / caught [rad] | x1 reach held / caught "
             "[rad] | peak \\|u\\| p90 [V] | arm travel p90 [rad] | settling p50 / p90 [s] | wall-clock [s] |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]

    def num(v, fmt="{:.3f}"):
        return "—" if v is None else fmt.format(v)

    def reach(m, axis, crit):
        v = m.get(f"reach_{axis}_{crit}", m.get(f"reach_{axis}") if crit == "held" else None)
        lim = m.get(f"reach_limit_{axis}")
        if v is None:
            return "—"
        return f"≥ {v:.2f}" if lim is not None and v >= lim - 1e-9 else f"{v:.3f}"

    def pct(m, key, q, fmt="{:.2f}"):
        d = m.get(key)
        return "—" if not d else fmt.format(d[q])

    for name, runs in summary.items():
        for key in _ORDER:
            r = runs.get(key)
            if r is None:
                continue
            m = r["measures"]
            held = m.get("held", m.get("fraction"))
            lines.append(
                f"| {_cell(setting_title(name, r.get('u_max')))} | {_cell(_LABEL[key])} | "
                f"{_cell(poles_label(_complex(r['poles'])))} | "
                f"{num(held)} | {num(_caught_share(m))} | {reach(m, 'x2', 'held')} / {reach(m, 'x2', 'caught')} | "
                f"{reach(m, 'x1', 'held')} / {reach(m, 'x1', 'caught')} | {pct(m, 'peak_u_V', 'p90', '{:.1f}')} | "
                f"{pct(m, 'arm_travel_rad', 'p90')} | {pct(m, 'settling_time_s', 'p50')} / "
                f"{pct(m, 'settling_time_s', 'p90')} | {num(r.get('wall_s'), '{:.0f}')} |")
    text = "\n".join(lines) + "\n"
    Path(path).write_text(text)
    return text


def _complex(pairs) -> np.ndarray:
    return np.array([complex(re_, im) for re_, im in pairs])


def _u_max(runs: dict):
    return runs["gradient"]["u_max"]


def make_figures(summary: dict, measures: dict, out_dir: str | os.PathLike[str],
                 which: Iterable[str] = ("regions", "poles", "training", "response")) -> list:
    """Write the figures of every setting into ``out_dir``; returns the paths written.

    ``measures``: :func:`ripjax.search.measures.search_figure_measures` of ``summary`` (the region maps'
    categories and the response's runs, ``{setting: {"regions": ..., "response": ...}}``), needed for
    the ``"regions"`` and ``"response"`` figures; a setting whose response is ``None`` gets none.
    """
    out_dir = Path(out_dir)
    written = []
    for name, runs in summary.items():
        if "regions" in which:
            written += _region_figures(runs, name, out_dir, measures[name]["regions"])
        if "poles" in which:
            written.append(save(pole_figure(runs, name), out_dir / f"poles_{name}.png"))
        if "training" in which:
            written.append(save(training_figure(runs, name), out_dir / f"training_{name}.png"))
        if "response" in which and measures[name]["response"] is not None:
            written.append(_response_figure(runs, name, out_dir, measures[name]["response"]))
    return written


def _region_figures(runs, name, out_dir, regions: dict) -> list:
    u_max = _u_max(runs)
    written = []
    for (ax_x, ax_y), (xs, ys, cats) in regions.items():
        panels = {_LABEL[key]: (cats[key], _complex(runs[key]["poles"])) for key in cats}
        fig = plot_region_maps(xs, ys, panels, ax_x, ax_y,
                               title=f"Outcome over the ({ax_x}(0), {ax_y}(0)) plane, other states 0 "
                                     f"({setting_title(name, u_max)})")
        written.append(save(fig, out_dir / f"region_{ax_x}_{ax_y}_{name}.png"))
    return written


_RE_TICKS = [-50, -20, -10, -5, -2, -1, 0]


def _multiplicities(p: np.ndarray, tol: float = 0.1):
    """``[(pole, count)]``: poles that coincide on the plot (within ``tol`` relative: a double pole or a
    pair ``a +/- 0.05j`` near the real axis) counted once."""
    out = []
    for z in p:
        for k, (w, n) in enumerate(out):
            if abs(z - w) <= tol * max(1.0, abs(w)):
                out[k] = (w, n + 1)
                break
        else:
            out.append((z, 1))
    return out


def pole_figure(runs: dict, name: str) -> Figure:
    """The closed-loop poles of every method of one setting, with the design box (returns the figure)."""
    from matplotlib.patches import Rectangle
    from matplotlib.ticker import FixedLocator, NullFormatter

    fig = new_figure((8.4, 5.4))
    ax = fig.add_subplot()
    b = DEFAULT_BOX
    ax.add_patch(Rectangle((b.re_min, -b.im_max), b.re_max - b.re_min, 2 * b.im_max, facecolor="tab:green",
                           alpha=0.08, edgecolor="tab:green", lw=1.0,
                           label=f"design box: Re p ∈ [{b.re_min:g}, {b.re_max:g}], |Im p| ≤ {b.im_max:g}"))
    for k, (key, (mk, col, ms)) in enumerate(_MARKS.items()):
        if key not in runs:
            continue
        filled = key == "gradient"
        groups = _multiplicities(_complex(runs[key]["poles"]))
        ax.plot([z.real for z, _ in groups], [z.imag for z, _ in groups], mk, color=col, ms=ms,
                mfc=col if filled else "none", mew=1.4, ls="none",
                label=f"{_LABEL[key]}: " + ", ".join(
                    f"{k} {runs[key]['measures'][k]:.2f}" for k in ("held", "caught") if k in runs[key]["measures"]))
        for z, n in groups:
            if n > 1:
                ax.annotate(f"×{n}", (z.real, z.imag), xytext=(7, 4 + 9 * k), textcoords="offset points", color=col,
                            fontsize=8, fontweight="bold")
    ax.set_xscale("symlog", linthresh=1.0, linscale=0.6)
    ax.set_yscale("symlog", linthresh=1.0, linscale=0.6)
    ax.set_xlim(-75, 0.6)
    lim = 1.4 * b.im_max
    ax.set_ylim(-lim, lim)
    ax.xaxis.set_major_locator(FixedLocator(_RE_TICKS))
    ax.set_xticks(_RE_TICKS, [f"{t:g}" for t in _RE_TICKS])
    yt = [-b.im_max, -10, -3, -1, 0, 1, 3, 10, b.im_max]
    ax.set_yticks(yt, [f"{t:g}" for t in yt])
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.yaxis.set_minor_formatter(NullFormatter())
    ax.axvline(0, color="k", lw=0.6)
    ax.axhline(0, color="0.6", lw=0.5)
    ax.set_xlabel("Re p [1/s] (symmetric log scale: linear within ±1)")
    ax.set_ylabel("Im p [rad/s] (symmetric log scale)")
    ax.set_title(f"Closed-loop poles, {setting_title(name, _u_max(runs))}\n"
                 "legend: validation shares held (MP < π) and caught (also settled at $t_f$); ×n: multiplicity n",
                 fontsize=9)
    ax.grid(True, alpha=0.3)
    fig.legend(loc="outside right center", fontsize=8, frameon=False)
    return fig


def training_figure(runs: dict, name: str) -> Figure:
    """The validation share of the search's objective (held, or caught) against its wall-clock, the reported
    iterate starred (the figure)."""
    fig = new_figure((8.6, 4.6))
    ax = fig.add_subplot()
    objective = runs.get("gradient", {}).get("objective", "held")
    key_m = "caught" if objective == "caught" else "fraction"
    for key, col in (("gradient", "tab:purple"), ("cmaes", "tab:orange"), ("random", "tab:gray")):
        if key not in runs:
            continue
        r = runs[key]
        hist = [h for h in r["history"] if h.get("validation") is not None]
        xs_, ys_ = [h["wall_s"] for h in hist], [h["validation"] for h in hist]
        ax.step(xs_, ys_, where="post", color=col, label=_LABEL[key], marker=".", ms=4)
        reported = r["measures"][key_m]
        if "best_step" in r:  # the gradient search reports its best validated step, not its last
            at = next((h for h in hist if h.get("step") == r["best_step"]), hist[-1])
            where = f"step {r['best_step']} of {r.get('steps', '?')}"
        else:
            at = hist[-1]
            where = "best found"
        ax.plot([at["wall_s"]], [reported], "*", color=col, ms=14, mec="black", mew=0.6, zorder=5,
                label=f"{_LABEL[key]}: reported {reported:.3f} ({where})")
    for key, ls in (("C1", ":"), ("C2", "--")):
        ax.axhline(runs[key]["measures"][key_m], color="k", ls=ls, lw=0.9,
                   label=f"{_LABEL[key]}: {runs[key]['measures'][key_m]:.3f}")
    ax.set_xlabel("wall-clock of the search [s] (validation evaluations excluded)")
    ax.set_ylabel("validation share caught (held and settled at $t_f$)" if objective == "caught"
                  else "validation share held (MP < π)")
    ax.set_title(f"Search progress, {setting_title(name, _u_max(runs))}")
    ax.grid(True, alpha=0.3)
    fig.legend(loc="outside right center", fontsize=8, frameon=False)
    return fig


def _response_figure(runs, name, out_dir, response: tuple):
    """The response of :func:`ripjax.search.measures.search_response` (``(x0, {label: Trajectory})``)."""
    u_max = _u_max(runs)
    start, trajectories = response
    trajs = {label: [trajectories[label]] for label in RESPONSE_LABELS.values()}
    t = np.asarray(trajectories[RESPONSE_LABELS["gradient"]].t)
    title = f"C2 falls, the optimised poles hold ({setting_title(name, u_max)})"
    start_text = f"x(0) = [{', '.join(f'{v:g}' for v in start)}]"
    return save(plot_responses(t, trajs, [start_text], title=title, u_max=u_max), out_dir / f"response_{name}.png")
