"""One self-contained HTML report: the reproduction, the linearisation check, the optimised poles.

:func:`build_report` writes ``report.html`` (figures embedded as base64 PNG, styles inline, no
external resources), rendered with :class:`string.Template` from the files under
``ripjax/viz/templates/`` and from data only:

* a reproduction folder written by ``ripjax reproduce`` (``ripjax.cli.reproduce.write_reproduction``):
  ``summary.json`` (its claim records and linearisation records) and Figs. 11-14;
* optimised pole sets: ``results/optimized_poles.json`` if present, else the sets shipped with ripjax
  (``ripjax/data/optimized_poles.json``), or a file given explicitly (:func:`optimized_source`), and
  their measures beside C1 and C2 without and with a 10 V limit, computed by the search layer and passed
  in (:func:`ripjax.search.measures.report_measures`; the page draws them): held and caught shares of a
  Sobol sample of the design box, reaches for both criteria, peak voltage, arm travel and settling from
  a pendulum start of 0.3 rad; region maps (caught / held / fell) and MP against the pendulum start as
  figures;
* optionally an animation GIF from ``ripjax animate``.

This module computes nothing (issue 19): ``ripjax.cli.report.make_report`` (what ``ripjax report``
runs) makes the reproduction if asked, measures the sets and calls :func:`build_report`.
"""

from __future__ import annotations

import html
import json
from datetime import datetime, timezone
from pathlib import Path
from typing import TYPE_CHECKING

from ..params import PARAM_UNITS
from ..poles import packaged_optimized_path
from ..search.measures import LIMITS, REGION_PLANE, SWEEP_ANGLES, limit_key, region_plane_axes
from ._html import Html, html_figure, html_table, page_template, png_bytes
from .mp_plots import plot_mp_panels
from .recorded import recorded_table

if TYPE_CHECKING:
    import os
    from collections.abc import Callable

    from ..search.measures import ReportMeasures

__all__ = ["build_report", "check_reproduction_dir", "optimized_source", "limit_text", "recorded_table",
           "plot_mp_panels", "packaged_optimized_path", "REPRODUCTION_FILES"]
"""The report's own names and, for the callers that import them from here, those of its parts:
``recorded.py``, ``mp_plots.py``.  What it shows of each pole set is computed by
:mod:`ripjax.search.measures` (``report_measures``, ``LIMITS``, ``SWEEP_ANGLES``, ``REGION_PLANE``)."""

REPRODUCTION_FILES = ("summary.json", "paper_vs_ripjax.md", "linearization_check.csv")
"""The files a reproduction folder must hold for the report."""


def check_reproduction_dir(path: str | os.PathLike[str]) -> Path:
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
# the optimised pole sets' section


def limit_text(u_max: float | None) -> str:
    """A voltage limit in words for the page: ``"no voltage limit"`` or ``"|u| ≤ 10 V"``."""
    return "no voltage limit" if u_max is None else f"|u| ≤ {float(u_max):g} V"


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
            Html(f"<b>{html.escape(name)}</b>"),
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
        out.append(f"<h3>Measured with {html.escape(limit_text(u_max))}</h3>")
        table = html_table(_MEASURE_HEAD, _measure_rows(measures, limit_key(u_max)), group=_MEASURE_GROUP)
        out.append(f"<div class='scroll'>{table}</div>")
    return "".join(out)


def _pole_sets_table(sets: dict, measures: dict) -> Html:
    from .style import poles_label

    rows = []
    for name, e in sets.items():
        rows.append([Html(f"<b>{html.escape(name)}</b>"), (poles_label(e["poles"]), "poles"),
                     limit_text(e.get("u_max")) if name not in ("C1", "C2") else "— (the paper's)",
                     (", ".join(f"{k:.3f}" for k in measures[name]["K"]), "gain")])
    return html_table(["pole set", "closed-loop poles", "optimised for", "gain K (u = −K x)"], rows)


def _optimized_figures(sets: dict, measures: dict, limits) -> tuple:
    from .regions import plot_region_maps

    ax_x, ax_y = REGION_PLANE[:2]
    regions, sweeps = [], []
    for u_max in limits:
        key = limit_key(u_max)
        any_r = next(iter(measures.values()))["by_limit"][key]["regions"]
        xs, ys = region_plane_axes(any_r.shape[1], any_r.shape[0])
        panels = {n: (m["by_limit"][key]["regions"], sets[n]["poles"]) for n, m in measures.items()}
        # two panels a row at the page's width (about 1000 px): the text at its drawn size, not shrunk
        fig = plot_region_maps(xs, ys, panels, ax_x, ax_y, ncols=min(2, len(panels)),
                               title=f"Outcome over the ({ax_x}(0), {ax_y}(0)) plane, arm at rest, "
                                     f"{limit_text(u_max)}")
        regions.append(html_figure(png_bytes(fig), f"Caught / held / fell over the initial pendulum angle and rate, "
                                                   f"{limit_text(u_max)}: C1, C2 and the optimised pole sets"))
        fig = plot_mp_panels(SWEEP_ANGLES, {n: m["by_limit"][key]["sweep"] for n, m in measures.items()},
                             {n: m["by_limit"][key]["sweep_caught"] for n, m in measures.items()},
                             title=f"MP vs initial pendulum angle x2(0), {limit_text(u_max)}")
        sweeps.append(html_figure(png_bytes(fig), f"MP (eq. 27) against the initial pendulum angle, "
                                                  f"{limit_text(u_max)}: one panel per pole set (C2 in grey behind "
                                                  "each), shaded by outcome"))
    return "".join(regions), "".join(sweeps)


def optimized_source(optimized_path: str | os.PathLike[str] | None = None) -> tuple[Path, str | None]:
    """``(file, sentence)``: the file of optimised sets the page shows and the page's sentence on where they
    come from; ``sentence`` is ``None`` when there are none (then ``file`` is the one the page names).

    ``None`` looks for ``results/optimized_poles.json`` and falls back to the sets shipped with ripjax;
    an explicit file is used only if it exists."""
    from ..poles import DEFAULT_OPTIMIZED_PATH

    explicit = optimized_path is not None
    opt_path = Path(DEFAULT_OPTIMIZED_PATH if optimized_path is None else optimized_path)
    packaged = packaged_optimized_path()
    if opt_path.is_file():
        return opt_path, f"From <code>{html.escape(str(opt_path))}</code>."
    if not explicit and packaged is not None:
        return packaged, (f"<code>{html.escape(str(opt_path))}</code> does not exist here, so these are the "
                          "optimised sets shipped with ripjax (<code>ripjax/data/optimized_poles.json</code>).")
    return opt_path, None


def _optimized_section(optimized_path, measured: ReportMeasures | None, step) -> str:
    from ..states import DEFAULT_REGION

    opt_path, source = optimized_source(optimized_path)
    if source is None:
        return page_template("no_optimized.html").substitute(
            where=html.escape(str(opt_path)),
            packaged="" if optimized_path is not None else " and this installation ships no optimised sets")
    if measured is None:
        raise ValueError(f"the optimised sets of {opt_path} need their measures: pass "
                         "optimized=ripjax.search.measures.report_measures(...)")
    sets, entries, measures = measured.sets, measured.entries, measured.measures
    recorded = recorded_table(entries) if entries else ""
    step("region maps and MP figures")
    region_figs, sweep_figs = _optimized_figures(sets, measures, LIMITS)
    box = ", ".join(f"{a} ∈ [{lo:.3g}, {hi:.3g}]" for a, lo, hi in
                    zip(("x1", "x2", "x3", "x4"), DEFAULT_REGION.lower, DEFAULT_REGION.upper, strict=True))
    ax_x, ax_y, xr, yr = REGION_PLANE
    region_points = measured.region_points
    return page_template("optimized.html").substitute(
        source=source, t_final=f"{measured.t_final:g}", dt=f"{measured.dt:g}",
        pole_sets_table=_pole_sets_table(sets, measures),
        recorded=("<h3>As recorded by the optimiser</h3><p class='legend'>What the optimiser measured on its own "
                  "sample when it made each set (the tables below measure every set again, the same way).</p>"
                  f"<div class='scroll'>{recorded}</div>") if recorded else "",
        measure_tables=_measure_tables(measures, LIMITS), n_box=measured.n_box, box=html.escape(box),
        resolution=f"{measured.resolution:g}", x1_max="3.14",
        region_note=html.escape(f"Each panel: a {region_points[0]} × {region_points[1]} grid of starts over "
                                f"{ax_x}(0) ∈ [{xr[0]:.3g}, {xr[1]:.3g}] rad and "
                                f"{ax_y}(0) ∈ [{yr[0]:.3g}, {yr[1]:.3g}] "
                                "rad/s with x1(0) = x3(0) = 0; green: caught, orange: held but not caught "
                                "(not home at t_f), grey: fell."),
        region_figures=region_figs, sweep_figures=sweep_figs)


# ----------------------------------------------------------------------------------------------
# the reproduction's sections


def _params_table(params: dict) -> Html:
    rows = [[(k, "poles"), (f"{v:g}", "num"), PARAM_UNITS[k]] for k, v in params.items()]
    return html_table(["key", "value", "unit"], rows)


def _matrix(M) -> Html:
    rows = "".join("<tr>" + "".join(f"<td class='num'>{(v if abs(v) >= 5e-5 else 0.0):.4f}</td>" for v in row)
                   + "</tr>" for row in M)
    return Html(f"<table>{rows}</table>")


def _verdict_cell(agrees):
    if agrees is None:
        return ("—", "na")
    return ("agrees", "ok") if agrees else ("disagrees", "bad")


def _claims_table(claims: list) -> Html:
    rows = [[c["claim"], c["paper_value"], c["ripjax_value"], _verdict_cell(c["agrees"]), c["note"]] for c in claims]
    return html_table(["claim", "paper", "ripjax measures", "verdict", "note"], rows, cls="wide")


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
            "linearization_table": html_table(["entry", "paper", "ripjax", "match", "note"], rows)}


def build_report(out_dir: str | os.PathLike[str], *, reproduction_dir: str | os.PathLike[str],
                 optimized: ReportMeasures | None = None, optimized_path: str | os.PathLike[str] | None = None,
                 gif: str | os.PathLike[str] | None = None, progress: Callable[[str], None] | None = None,
                 command: str = "") -> Path:
    """Write ``out_dir/report.html`` from what is given and return its path (it computes nothing; for the
    whole command, reproduction and measures included, see ``ripjax.cli.report.make_report``).

    Args:
        out_dir: folder for the report (created if missing).
        reproduction_dir: a folder from ``ripjax reproduce`` (:func:`check_reproduction_dir`).
        optimized: the measures of C1, C2 and the sets of ``optimized_path``
            (:func:`ripjax.search.measures.report_measures`); needed when :func:`optimized_source` finds sets.
        optimized_path: optimisation results; ``None`` looks for ``results/optimized_poles.json`` and
            falls back to the sets shipped with ripjax.  A missing explicit file gives a section that
            says how to make one.
        gif: an animation (from ``ripjax animate``) to embed, or ``None``.
        progress: called with a short message before each step.
        command: the command line to print in the footer.
    """
    from .._version import version
    from .paper_figures import FIGURE_FILES

    step = progress or (lambda msg: None)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rep = check_reproduction_dir(reproduction_dir)
    summary = json.loads((rep / "summary.json").read_text())
    figs = [html_figure((rep / name).read_bytes(), caption) for name, caption in FIGURE_FILES.items()
            if (rep / name).is_file()]
    t_final, dt = summary.get("t_final", 5.0), summary.get("dt", 1e-3)
    optimized_html = _optimized_section(optimized_path, optimized, step)
    animation = ""
    if gif is not None:
        caption = f"{Path(gif).name}: controllers side by side"
        animation = "<h2>Animation</h2>" + html_figure(Path(gif).read_bytes(), caption, "image/gif")
    software = (f"ripjax {summary.get('ripjax_version', version())}, JAX {summary.get('jax_version', '?')}, "
                f"{summary.get('precision', '?')}, RK4 dt = {dt:g} s, t_f = {t_final:g} s, "
                f"on {summary.get('machine', '?')}")
    page = page_template("report.html").substitute(
        created=datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        software=html.escape(software), reproduction_dir=html.escape(str(rep)),
        params_table=_params_table(summary["params"]),
        claims_summary=html.escape(_claims_summary(summary["claims"])), claims_table=_claims_table(summary["claims"]),
        figures="".join(figs) or "<p>No figures in the reproduction folder.</p>",
        optimized=optimized_html, animation=animation,
        command=html.escape(command or "ripjax.viz.report.build_report"),
        **_linearization_parts(summary["linearization"]),
    )
    path = out / "report.html"
    path.write_text(page, encoding="utf-8")
    return path
