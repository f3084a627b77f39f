"""One self-contained HTML report: the reproduction, the linearisation check, the optimised poles.

:func:`build_report` writes ``report.html`` (figures embedded as base64 PNG, styles inline, no
external resources), rendered with :class:`string.Template` from the files under
``ripjax/viz/templates/`` and from data only:

* a reproduction folder written by ``ripjax reproduce`` (:func:`ripjax.viz.paper_figures.write_reproduction`):
  ``summary.json`` (its claim records and linearisation records) and Figs. 11-14, reused or made on
  the spot;
* optimised pole sets: ``results/optimized_poles.json`` if present, else the sets shipped with ripjax
  (``ripjax/data/optimized_poles.json``), or a file given explicitly.  Every set is measured beside C1
  and C2 without and with a 10 V limit (:func:`controller_measures`): held and caught shares of a
  Sobol sample of the design box, reaches for both criteria, peak voltage, arm travel and settling
  from a pendulum start of 0.3 rad; region maps (caught / held / fell) and MP against the pendulum
  start as figures;
* optionally an animation GIF from ``ripjax animate``.
"""

from __future__ import annotations

import base64
import html
import io
import json
import math
from datetime import datetime, timezone
from importlib import resources
from pathlib import Path
from string import Template

import numpy as np

from ..params import PARAM_UNITS, Params
from ..poles import packaged_optimized_path

__all__ = ["build_report", "check_reproduction_dir", "controller_measures", "region_categories", "recorded_table",
           "plot_mp_panels", "packaged_optimized_path", "REPRODUCTION_FILES", "LIMITS", "SWEEP_ANGLES", "REGION_PLANE"]

REPRODUCTION_FILES = ("summary.json", "paper_vs_ripjax.md", "linearization_check.csv")
"""The files a reproduction folder must hold for the report."""

LIMITS = (None, 10.0)
"""The voltage limits every pole set is measured under: none (the paper's model) and 10 V."""

SWEEP_ANGLES = np.linspace(-1.5, 1.5, 301)
"""Initial pendulum angles (rad) of the report's MP figures."""

REGION_PLANE = ("x2", "x4", (-math.pi / 2, math.pi / 2), (-10.0, 10.0))
"""The plane of the report's region maps: pendulum angle and rate over the design box, arm at rest."""


class _Html(str):
    """Text that is already HTML (not escaped again)."""


def _esc(v) -> str:
    return v if isinstance(v, _Html) else html.escape(str(v))


def _template(name: str) -> Template:
    return Template(resources.files("ripjax.viz").joinpath("templates", name).read_text(encoding="utf-8"))


def _table(head, rows, *, cls: str = "", group=None) -> _Html:
    """An HTML table: ``head`` a list of header cells, ``rows`` lists of cells; a cell is text or a
    ``(text, css_class)`` pair.  ``group``: an optional first header row of ``(text, colspan)``; a
    group of one column spans both header rows (and has no entry in ``head``)."""

    def cell(tag, c):
        text, klass = c if isinstance(c, tuple) else (c, "")
        return f"<{tag}{f' class={klass!r}' if klass else ''}>{_esc(text)}</{tag}>"

    thead = ""
    if group:
        thead += "<tr>" + "".join(f"<th class='group' colspan='{n}'>{_esc(t)}</th>" if n > 1 else
                                  f"<th rowspan='2'>{_esc(t)}</th>" for t, n in group) + "</tr>"
    thead += "<tr>" + "".join(cell("th", h) for h in head) + "</tr>"
    body = "".join("<tr>" + "".join(cell("td", c) for c in r) + "</tr>" for r in rows)
    return _Html(f"<table{f' class={cls!r}' if cls else ''}><thead>{thead}</thead><tbody>{body}</tbody></table>")


def _img(data: bytes, mime: str = "image/png", alt: str = "") -> str:
    return f'<img alt="{html.escape(alt)}" src="data:{mime};base64,{base64.b64encode(data).decode("ascii")}">'


def _figure(data: bytes, caption: str, mime: str = "image/png") -> _Html:
    return _Html(f"<figure>{_img(data, mime, caption)}<figcaption>{html.escape(caption)}</figcaption></figure>")


def _fig_png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    return buf.getvalue()


def check_reproduction_dir(path) -> Path:
    """Raise a one-line ``ValueError`` unless ``path`` holds a reproduction (see :data:`REPRODUCTION_FILES`)."""
    p = Path(path)
    if not p.is_dir():
        raise ValueError(f"reproduction folder {p} not found (make one with 'ripjax reproduce --out {p}')")
    missing = [f for f in REPRODUCTION_FILES if not (p / f).is_file()]
    if missing:
        raise ValueError(f"{p} is not a reproduction folder: {', '.join(missing)} missing "
                         "(made by 'ripjax reproduce')")
    try:
        summary = json.loads((p / "summary.json").read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"cannot read {p / 'summary.json'}: {str(exc).splitlines()[0]}") from None
    if not isinstance(summary, dict) or "claims" not in summary or "rows" not in summary.get("linearization", {}):
        raise ValueError(f"{p / 'summary.json'} has no claim records: it was made by an older ripjax; "
                         f"run 'ripjax reproduce --out {p} --force' again")
    return p


# ----------------------------------------------------------------------------------------------
# measures


def _linearize_jit(params: Params):
    """``linearize`` compiled as one program (eager ``jacfwd`` costs seconds of op-by-op dispatch)."""
    import jax

    from ..linearize import linearize

    return tuple(np.asarray(M) for M in jax.jit(linearize)(params))


def _limit_key(u_max) -> str:
    return "none" if u_max is None else f"{float(u_max):g}"


def _limit_text(u_max) -> str:
    return "no voltage limit" if u_max is None else f"|u| ≤ {float(u_max):g} V"


def _plane_states(plane, nx: int, ny: int):
    from ..metrics import AXES

    ax_x, ax_y, xr, yr = plane
    xs, ys = np.linspace(*xr, nx), np.linspace(*yr, ny)
    gx, gy = np.meshgrid(xs, ys)
    x0 = np.zeros((gx.size, 4))
    x0[:, AXES[ax_x]], x0[:, AXES[ax_y]] = gx.ravel(), gy.ravel()
    return xs, ys, x0


def region_categories(v, ny: int, nx: int) -> np.ndarray:
    """The region-map categories (:func:`ripjax.viz.plots.outcome_categories`) of a grid of verdicts."""
    from .plots import outcome_categories

    return outcome_categories(v).reshape(ny, nx)


def controller_measures(pole_sets: dict, params: Params, *, limits=LIMITS, resolution: float = 1e-3,
                        t_final: float = 5.0, dt: float = 1e-3, n_box: int = 1024, region_points=(49, 33),
                        step=None) -> dict:
    """Measures of each pole set of ``pole_sets`` (``{name: poles}``) on ``params`` under each limit.

    Returns ``{name: {"K": [...], "by_limit": {"none" | "10": measures}}}``; per limit (one
    :func:`ripjax.metrics.verdicts` call over all starts, so held and caught come from the same runs):

    * ``held_box``, ``caught_box``: shares of ``n_box`` scrambled Sobol starts (seed 0) in
      :data:`ripjax.search.problem.DEFAULT_REGION`;
    * ``reach_x2_held``/``reach_x2_caught`` (grid ``resolution`` up to 1.5 rad) and
      ``reach_x1_held``/``reach_x1_caught`` (grid ``max(resolution, 0.01)`` up to pi), as
      :func:`ripjax.metrics.axis_reach` defines them;
    * ``mp_x1_1.0_rad``: MP from ``[1, 0, 0, 0]`` (experiment 1 at d = 1);
    * from ``[0, 0.3, 0, 0]``: ``peak_u_x2_0.3_V``, ``arm_travel_x2_0.3_rad``, ``verdict_x2_0.3``
      (``"held"``/``"fell"``/...) and ``settling_x2_0.3_s`` (2 % band; ``None``: not settled or fell);
    * ``sweep``, ``sweep_caught``: MP and caught over :data:`SWEEP_ANGLES` (pendulum starts);
    * ``regions``: (ny, nx) categories over :data:`REGION_PLANE` with ``region_points = (nx, ny)``.
    """
    from ..closed_loop import VERDICTS, simulate
    from ..metrics import axis_states, reach_from_mask, settling_time, verdicts
    from ..place import place
    from ..search.problem import DEFAULT_REGION, sobol_states

    A, B, _, _ = _linearize_jit(params)
    d2 = np.linspace(0.0, 1.5, int(np.ceil(1.5 / resolution)) + 1)
    d1 = np.linspace(0.0, math.pi, int(np.ceil(math.pi / max(resolution, 1e-2))) + 1)
    nx, ny = region_points
    _, _, plane = _plane_states(REGION_PLANE, nx, ny)
    blocks = {"box": sobol_states(n_box, DEFAULT_REGION, seed=0), "x2+": axis_states("x2", d2),
              "x2-": axis_states("x2", -d2), "x1+": axis_states("x1", d1), "x1-": axis_states("x1", -d1),
              "x1=1": axis_states("x1", [1.0]), "x2=0.3": axis_states("x2", [0.3]),
              "sweep": axis_states("x2", SWEEP_ANGLES), "plane": plane}
    cuts = dict(zip(blocks, np.cumsum([0] + [b.shape[0] for b in blocks.values()])[:-1], strict=True))
    x0 = np.concatenate(list(blocks.values()))
    kw = dict(params=params, t_final=t_final, dt=dt)

    def part(a, key):
        return a[cuts[key]:cuts[key] + blocks[key].shape[0]]

    out = {}
    for k, (name, poles) in enumerate(pole_sets.items()):
        K = np.asarray(place(A, B, np.asarray(poles, dtype=np.complex128)), dtype=np.float64)
        by_limit = {}
        for u_max in limits:
            if step is not None:
                limit = "no limit" if u_max is None else f"|u| <= {u_max:g} V"
                step(f"measures of {name} ({k + 1} of {len(pole_sets)} pole sets, {limit}): {x0.shape[0]} starts"
                     + (" (compiles first)" if k == 0 else ""))
            v = verdicts(K, x0, u_max=u_max, **kw)
            held, caught = np.asarray(v.held), np.asarray(v.caught)
            tr = simulate(K, [0.0, 0.3, 0.0, 0.0], u_max=u_max, **kw)
            k03 = cuts["x2=0.3"]
            fell03 = int(v.verdict[k03]) != 0
            by_limit[_limit_key(u_max)] = {
                "u_max": u_max,
                "held_box": float(part(held, "box").mean()),
                "caught_box": float(part(caught, "box").mean()),
                "reach_x2_held": reach_from_mask(part(held, "x2+"), part(held, "x2-"), d2),
                "reach_x2_caught": reach_from_mask(part(caught, "x2+"), part(caught, "x2-"), d2),
                "reach_x1_held": reach_from_mask(part(held, "x1+"), part(held, "x1-"), d1),
                "reach_x1_caught": reach_from_mask(part(caught, "x1+"), part(caught, "x1-"), d1),
                "mp_x1_1.0_rad": float(part(v.mp, "x1=1")[0]),
                "peak_u_x2_0.3_V": float(v.peak_u[k03]),
                "arm_travel_x2_0.3_rad": float(v.arm_travel[k03]),
                "verdict_x2_0.3": VERDICTS[int(v.verdict[k03])],
                "settling_x2_0.3_s": None if fell03 else settling_time(np.asarray(tr.t), np.asarray(tr.x)),
                "sweep": part(v.mp, "sweep"),
                "sweep_caught": part(caught, "sweep"),
                "regions": region_categories(_part_verdicts(v, cuts["plane"], plane.shape[0]), ny, nx),
            }
        out[name] = {"K": K.tolist(), "by_limit": by_limit}
    return out


def _part_verdicts(v, start: int, n: int):
    return type(v)(*(np.asarray(a)[start:start + n] for a in v))


# ----------------------------------------------------------------------------------------------
# optimised pole sets


def _load_optimized(path: Path) -> dict:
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


def recorded_table(entries: dict) -> _Html:
    """What the optimiser wrote beside each set, one row per set (the numbers it measured then, on its
    own sample; the tables above re-measure every set the same way)."""
    rows = []
    for name, e in entries.items():
        cells = [_recorded_cell(e, keys) for _, keys in _RECORDED_COLUMNS]
        *short, command = cells
        rows.append([_Html(f"<b>{html.escape(name)}</b>"), *short, (command, "cmd")])
    return _table(["pole set", *(h for h, _ in _RECORDED_COLUMNS)], rows, cls="recorded")


def _recorded(entry: dict) -> str:
    """The optimiser's own scalar numbers of an entry (its ``measures`` included), as text."""
    flat = {k: v for k, v in entry.items() if k not in ("poles", "K", "u_max", "theta")}
    if isinstance(flat.get("measures"), dict):
        flat.update({f"measures.{k}": v for k, v in flat.pop("measures").items()})
    parts = []
    for k, v in flat.items():
        if isinstance(v, bool) or not isinstance(v, (int, float, str)):
            continue
        parts.append(f"{k} = {f'{v:.4g}' if isinstance(v, float) else v}")
    return ", ".join(parts)


def _num(v, fmt="{:.3f}", *, fell=False):
    if fell:
        return ("fell", "num")
    if v is None:
        return ("not settled", "num")
    return (fmt.format(v), "num")


def _measure_rows(measures: dict, key: str) -> list:
    rows = []
    for name, m in measures.items():
        r = m["by_limit"][key]
        fell = r["verdict_x2_0.3"] != "held"
        rows.append([
            _Html(f"<b>{html.escape(name)}</b>"),
            _num(100 * r["held_box"], "{:.1f} %"), _num(100 * r["caught_box"], "{:.1f} %"),
            _num(r["reach_x2_held"]), _num(r["reach_x2_caught"]),
            _num(r["reach_x1_held"], "{:.2f}"), _num(r["reach_x1_caught"], "{:.2f}"),
            _num(r["peak_u_x2_0.3_V"], "{:.2f}", fell=fell), _num(r["arm_travel_x2_0.3_rad"], "{:.2f}", fell=fell),
            _num(r["settling_x2_0.3_s"], "{:.2f}", fell=fell), _num(r["mp_x1_1.0_rad"], "{:.4f}"),
        ])
    return rows


_MEASURE_GROUP = [("controller", 1), ("box [share of starts]", 2), ("x2 reach [rad]", 2), ("x1 reach [rad]", 2),
                  ("from x2(0) = 0.3 rad", 3), ("MP from x1(0) = 1 rad [rad]", 1)]
_MEASURE_HEAD = ["held", "caught", "held", "caught", "held", "caught", "peak |u| [V]", "arm travel [rad]",
                 "2 % settling [s]"]


def _measure_tables(measures: dict, limits) -> str:
    out = []
    for u_max in limits:
        out.append(f"<h3>Measured with {html.escape(_limit_text(u_max))}</h3>")
        table = _table(_MEASURE_HEAD, _measure_rows(measures, _limit_key(u_max)), group=_MEASURE_GROUP)
        out.append(f"<div class='scroll'>{table}</div>")
    return "".join(out)


def _pole_sets_table(sets: dict, measures: dict) -> _Html:
    from .plots import poles_label

    rows = []
    for name, e in sets.items():
        rows.append([_Html(f"<b>{html.escape(name)}</b>"), (poles_label(e["poles"]), "poles"),
                     _limit_text(e.get("u_max")) if name not in ("C1", "C2") else "— (the paper's)",
                     (", ".join(f"{k:.3f}" for k in measures[name]["K"]), "gain")])
    return _table(["pole set", "closed-loop poles", "optimised for", "gain K (u = −K x)"], rows)


def plot_mp_panels(angles, mp: dict, caught: dict, *, title: str = "", reference: str = "C2", ncols: int = 2):
    """MP against the start, one small panel per pole set, so that curves which coincide (MP = |x2(0)|
    for every held pendulum start) are still told apart: each panel shades where its set caught
    (green), held only (orange) and fell (grey), names its held and caught intervals, and shows
    ``reference`` (C2) in grey behind it."""
    from ..metrics import FAIL_ANGLE, held_interval
    from .plots import _OUTCOME_COLORS, CAUGHT, FELL, HELD_NOT_CAUGHT, new_figure

    v = np.asarray(angles, dtype=float)
    names = list(mp)
    n = len(names)
    ncols = min(ncols, n)
    nrows = -(-n // ncols)
    fig = new_figure((4.9 * ncols, 2.8 * nrows + 0.7))
    axes = np.asarray(fig.subplots(nrows, ncols, squeeze=False, sharex=True, sharey=True)).ravel()
    half = np.diff(v).min() / 2 if v.size > 1 else 0.5
    for ax, name in zip(axes, names, strict=False):
        m = np.asarray(mp[name], dtype=float)
        held = m < FAIL_ANGLE
        ok = np.asarray(caught[name], dtype=bool) & held
        for mask, key in ((ok, CAUGHT), (held & ~ok, HELD_NOT_CAUGHT), (~held, FELL)):
            for a, b in _runs(mask):
                ax.axvspan(v[a] - half, v[b - 1] + half, color=_OUTCOME_COLORS[key], alpha=0.45, lw=0)
        if reference in mp and name != reference:
            r = np.asarray(mp[reference], dtype=float)
            ax.plot(v, np.where(r < FAIL_ANGLE, r, np.nan), color="0.55", lw=1.0, ls="--")
        ax.plot(v, np.where(held, m, np.nan), color="black", lw=1.6)
        iv, ivc = held_interval(v, held), held_interval(v, ok)
        text = ("falls near 0" if iv is None else "held everywhere" if held.all() else
                f"held [{iv[0]:.2f}, {iv[1]:.2f}]")
        text += "" if ivc is None else f", caught [{ivc[0]:.2f}, {ivc[1]:.2f}]"
        ax.set_title(f"{name}\n{text}", fontsize=10)
        ax.axhline(FAIL_ANGLE, color="0.3", lw=0.8, ls=":")
        ax.set_ylim(0, 1.15 * FAIL_ANGLE)
        ax.grid(True, alpha=0.3)
        ax.tick_params(labelsize=9)
    for ax in axes[n:]:
        ax.set_visible(False)
    for ax in axes[(nrows - 1) * ncols:]:
        ax.set_xlabel("x2(0) [rad]", fontsize=9)
    for ax in axes[::ncols]:
        ax.set_ylabel("MP [rad]", fontsize=9)
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles = [Line2D([], [], color="black", lw=1.6, label="MP of the held starts"),
               Line2D([], [], color="0.55", lw=1.0, ls="--", label=f"{reference}, for comparison"),
               Line2D([], [], color="0.3", lw=0.8, ls=":", label="MP = π (fell)"),
               *(Patch(color=_OUTCOME_COLORS[k], alpha=0.45, label=t) for k, t in
                 ((CAUGHT, "caught"), (HELD_NOT_CAUGHT, "held, not caught"), (FELL, "fell")))]
    fig.legend(handles=handles, loc="outside lower center", ncol=3, fontsize=9, frameon=False)
    if title:
        fig.suptitle(title, fontsize=11)
    return fig


def _runs(mask):
    """``[(start, stop)]`` of the runs of True in ``mask``."""
    m = np.concatenate([[False], np.asarray(mask, dtype=bool), [False]])
    d = np.diff(m.astype(int))
    return list(zip(np.nonzero(d == 1)[0], np.nonzero(d == -1)[0], strict=True))


def _optimized_figures(sets: dict, measures: dict, limits) -> tuple:
    from .plots import plot_region_maps

    ax_x, ax_y, xr, yr = REGION_PLANE
    regions, sweeps = [], []
    for u_max in limits:
        key = _limit_key(u_max)
        any_r = next(iter(measures.values()))["by_limit"][key]["regions"]
        xs, ys = np.linspace(*xr, any_r.shape[1]), np.linspace(*yr, any_r.shape[0])
        panels = {n: (m["by_limit"][key]["regions"], sets[n]["poles"]) for n, m in measures.items()}
        # two panels a row at the page's width (about 1000 px): the text at its drawn size, not shrunk
        fig = plot_region_maps(xs, ys, panels, ax_x, ax_y, ncols=min(2, len(panels)),
                               title=f"Outcome over the ({ax_x}(0), {ax_y}(0)) plane, arm at rest, "
                                     f"{_limit_text(u_max)}")
        regions.append(_figure(_fig_png(fig), f"Caught / held / fell over the initial pendulum angle and rate, "
                                             f"{_limit_text(u_max)}: C1, C2 and the optimised pole sets"))
        fig = plot_mp_panels(SWEEP_ANGLES, {n: m["by_limit"][key]["sweep"] for n, m in measures.items()},
                             {n: m["by_limit"][key]["sweep_caught"] for n, m in measures.items()},
                             title=f"MP vs initial pendulum angle x2(0), {_limit_text(u_max)}")
        sweeps.append(_figure(_fig_png(fig), f"MP (eq. 27) against the initial pendulum angle, {_limit_text(u_max)}: "
                                            "one panel per pole set (C2 in grey behind each), shaded by outcome"))
    return "".join(regions), "".join(sweeps)


def _optimized_section(opt_path, explicit: bool, params: Params, *, resolution: float, n_box: int, region_points,
                       t_final: float, dt: float, step) -> str:
    from ..place import C1, C2
    from ..search.problem import DEFAULT_REGION

    packaged = packaged_optimized_path()
    source = None
    if opt_path.is_file():
        source = f"From <code>{html.escape(str(opt_path))}</code>."
    elif not explicit and packaged is not None:
        source = (f"<code>{html.escape(str(opt_path))}</code> does not exist here, so these are the optimised sets "
                  f"shipped with ripjax (<code>ripjax/data/optimized_poles.json</code>).")
        opt_path = packaged
    if source is None:
        return _template("no_optimized.html").substitute(
            where=html.escape(str(opt_path)),
            packaged="" if explicit else " and this installation ships no optimised sets")
    entries = _load_optimized(opt_path)
    sets = {"C1": {"poles": C1, "u_max": None}, "C2": {"poles": C2, "u_max": None}}
    sets.update(entries)
    measures = controller_measures({n: e["poles"] for n, e in sets.items()}, params, resolution=resolution,
                                   n_box=n_box, region_points=region_points, t_final=t_final, dt=dt, step=step)
    recorded = recorded_table(entries) if entries else ""
    step("region maps and MP figures")
    region_figs, sweep_figs = _optimized_figures(sets, measures, LIMITS)
    box = ", ".join(f"{a} ∈ [{lo:.3g}, {hi:.3g}]" for a, lo, hi in
                    zip(("x1", "x2", "x3", "x4"), DEFAULT_REGION.lower, DEFAULT_REGION.upper, strict=True))
    ax_x, ax_y, xr, yr = REGION_PLANE
    return _template("optimized.html").substitute(
        source=source, t_final=f"{t_final:g}", dt=f"{dt:g}",
        pole_sets_table=_pole_sets_table(sets, measures),
        recorded=("<h3>As recorded by the optimiser</h3><p class='legend'>What the optimiser measured on its own "
                  "sample when it made each set (the tables below measure every set again, the same way).</p>"
                  f"<div class='scroll'>{recorded}</div>") if recorded else "",
        measure_tables=_measure_tables(measures, LIMITS), n_box=n_box, box=html.escape(box),
        resolution=f"{resolution:g}", x1_max="3.14",
        region_note=html.escape(f"Each panel: a {region_points[0]} × {region_points[1]} grid of starts over "
                                f"{ax_x}(0) ∈ [{xr[0]:.3g}, {xr[1]:.3g}] rad and "
                                f"{ax_y}(0) ∈ [{yr[0]:.3g}, {yr[1]:.3g}] "
                                "rad/s with x1(0) = x3(0) = 0; green: caught, orange: held but not caught "
                                "(not home at t_f), grey: fell."),
        region_figures=region_figs, sweep_figures=sweep_figs)


# ----------------------------------------------------------------------------------------------
# the reproduction's sections


def _params_table(params: dict) -> _Html:
    rows = [[(k, "poles"), (f"{v:g}", "num"), PARAM_UNITS[k]] for k, v in params.items()]
    return _table(["key", "value", "unit"], rows)


def _matrix(M) -> _Html:
    rows = "".join("<tr>" + "".join(f"<td class='num'>{(v if abs(v) >= 5e-5 else 0.0):.4f}</td>" for v in row)
                   + "</tr>" for row in M)
    return _Html(f"<table>{rows}</table>")


def _verdict_cell(agrees):
    if agrees is None:
        return ("—", "na")
    return ("agrees", "ok") if agrees else ("disagrees", "bad")


def _claims_table(claims: list) -> _Html:
    rows = [[c["claim"], c["paper_value"], c["ripjax_value"], _verdict_cell(c["agrees"]), c["note"]] for c in claims]
    return _table(["claim", "paper", "ripjax measures", "verdict", "note"], rows, cls="wide")


def _claims_summary(claims: list) -> str:
    checked = [c for c in claims if c["agrees"] is not None]
    agree = sum(bool(c["agrees"]) for c in checked)
    return (f"{agree} of {len(checked)} checkable claims agree; {len(checked) - agree} disagree (see the notes); "
            f"{len(claims) - len(checked)} rows are measurements the paper does not make (—).")


def _printed(v) -> str:
    if isinstance(v, list):
        return f"{v[0]:.4f}{v[1]:+.4f}i"
    return f"{v:g}"


def _linearization_parts(lin: dict) -> dict:
    rows = [[r["entry"], (_printed(r["printed"]), "num"), (_printed(r["ripjax"]), "num"),
             ("✓", "ok") if r["matches"] else ("✗", "bad"), r["note"]] for r in lin["rows"]]
    poles = ", ".join(f"{re_:.4f}{im:+.4f}i" if abs(im) > 1e-9 else f"{re_:.4f}" for re_, im in lin["open_loop_poles"])
    summary = (f"{lin['printed_entries_matching']} of {lin['printed_entries_checked']} printed numbers match at the "
               f"printed precision (mismatch: {', '.join(lin['mismatches']) or 'none'}). Open-loop poles: {poles}; "
               f"rank of the controllability matrix: {lin['controllability_rank']}.")
    return {"linearization_summary": html.escape(summary), "matrix_a": _matrix(lin["A"]),
            "matrix_b": _matrix([[v] for v in lin["B"]]),
            "linearization_table": _table(["entry", "paper", "ripjax", "match", "note"], rows)}


def build_report(out_dir, *, reproduction_dir=None, optimized_path=None, params: Params | None = None, gif=None,
                 progress=None, command: str = "", reach_resolution: float = 1e-3, n_box: int = 1024,
                 region_points=(49, 33)) -> Path:
    """Write ``out_dir/report.html`` and return its path.

    Args:
        out_dir: folder for the report (created if missing).
        reproduction_dir: a folder from ``ripjax reproduce`` to reuse; ``None`` runs
            :func:`ripjax.viz.paper_figures.write_reproduction` into ``out_dir/reproduction`` first.
        optimized_path: optimisation results; ``None`` looks for ``results/optimized_poles.json`` and
            falls back to the sets shipped with ripjax.  A missing explicit file gives a section that
            says how to make one.
        params: plant for the optimised-poles measures; by default the reproduction's own parameters.
        gif: an animation (from ``ripjax animate``) to embed, or ``None``.
        progress: called with a short message before each step.
        command: the command line to print in the footer.
        reach_resolution: grid spacing (rad) of the pendulum-axis reach of the pole sets.
        n_box: Sobol starts in the design box for the held / caught shares.
        region_points: ``(nx, ny)`` of the region maps' grid.
    """
    from .._version import version
    from ..poles import DEFAULT_OPTIMIZED_PATH
    from .paper_figures import FIGURE_FILES, write_reproduction

    step = progress or (lambda msg: None)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if reproduction_dir is None:
        rep = out / "reproduction"
        step("reproduction (both experiments, Figs. 11-14)")
        write_reproduction(rep, **({} if params is None else {"params": params}), progress=step)
    else:
        rep = check_reproduction_dir(reproduction_dir)
    summary = json.loads((rep / "summary.json").read_text())
    if params is None:
        params = Params(**summary["params"])
    explicit = optimized_path is not None
    opt_path = Path(DEFAULT_OPTIMIZED_PATH if optimized_path is None else optimized_path)

    step("tables")
    figs = [_figure((rep / name).read_bytes(), caption) for name, caption in FIGURE_FILES.items()
            if (rep / name).is_file()]
    t_final, dt = summary.get("t_final", 5.0), summary.get("dt", 1e-3)
    optimized = _optimized_section(opt_path, explicit, params, resolution=reach_resolution, n_box=n_box,
                                   region_points=region_points, t_final=t_final, dt=dt, step=step)
    animation = ""
    if gif is not None:
        caption = f"{Path(gif).name}: controllers side by side"
        animation = "<h2>Animation</h2>" + _figure(Path(gif).read_bytes(), caption, "image/gif")
    software = (f"ripjax {summary.get('ripjax_version', version())}, JAX {summary.get('jax_version', '?')}, "
                f"{summary.get('precision', '?')}, RK4 dt = {dt:g} s, t_f = {t_final:g} s, "
                f"on {summary.get('machine', '?')}")
    page = _template("report.html").substitute(
        created=datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        software=html.escape(software), reproduction_dir=html.escape(str(rep)),
        params_table=_params_table(summary["params"]),
        claims_summary=html.escape(_claims_summary(summary["claims"])), claims_table=_claims_table(summary["claims"]),
        figures="".join(figs) or "<p>No figures in the reproduction folder.</p>",
        optimized=optimized, animation=animation,
        command=html.escape(command or "ripjax.viz.report.build_report"),
        **_linearization_parts(summary["linearization"]),
    )
    path = out / "report.html"
    path.write_text(page, encoding="utf-8")
    return path
