"""``ripjax reproduce``: the paper's two experiments, tables and Figs. 11-14
(:func:`write_reproduction`), with the run's record beside them."""

from __future__ import annotations

from typing import TYPE_CHECKING

from .options import add_common, add_out, add_params, load_params
from .output import OutputFolder, check_out_folder, png_metadata, progress_bar, record, stamp_png

if TYPE_CHECKING:
    import argparse
    import os
    from collections.abc import Callable

    from ..params import Params

NAME = "reproduce"
HELP = "reproduce the paper's experiments, tables and Figs. 11-14"
EPILOG = """example:
  ripjax reproduce --out results/paper
writes the MP tables (CSV), Figs. 11-14 (PNG), the linearisation check, paper_vs_ripjax.md,
summary.json, run.json and params.toml."""

SETTINGS = {"t_final": 5.0, "dt": 1e-3, "u_max": None}
"""The paper's closed loop, as :func:`write_reproduction` runs it by default."""


def write_reproduction(out_dir: str | os.PathLike[str], *, params: Params | None = None, dt: float = 1e-3,
                       t_final: float = 5.0, progress: Callable[[str], None] | None = None) -> dict:
    """The paper's reproduction into ``out_dir``: the paper layer computes it and writes its data
    (:func:`ripjax.paper.reproduce.reproduce`), viz draws Figs. 11-14 from it
    (:func:`ripjax.viz.paper_figures.write_figures`).  ``params``: Table 1's by default.

    ``progress(message)`` is called before each of six steps.  Returns the record written as
    ``summary.json`` (see :meth:`ripjax.paper.reproduce.Reproduction.summary`).
    """
    from ..paper.reproduce import reproduce
    from ..params import PAPER_PARAMS
    from ..viz.paper_figures import write_figures

    return reproduce(out_dir, params=PAPER_PARAMS if params is None else params, dt=dt, t_final=t_final,
                     progress=progress, figures=write_figures)


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_out(p)
    add_params(p)
    add_common(p)


def claim_counts(table: str) -> dict:
    """``{"agrees": n, "disagrees": m}`` over the verdict column of ``paper_vs_ripjax.md``."""
    counts = {"agrees": 0, "disagrees": 0}
    for line in table.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) >= 2:
            for word in counts:
                if cells[-1].startswith(word):
                    counts[word] += 1
    return counts


def summary_lines(summary: dict, table: str, out: str | os.PathLike[str], n_files: int) -> list:
    """A few short lines for the terminal (the whole table stays in paper_vs_ripjax.md)."""
    lines = []
    lin = summary.get("linearization", {})
    if lin:
        lines.append(f"linearisation: {lin['printed_entries_matching']}/{lin['printed_entries_checked']} printed "
                     f"numbers match (mismatch: {', '.join(lin['mismatches']) or 'none'})")
    for number, what in ((1, "arm"), (2, "pendulum")):
        exp = summary.get(f"experiment{number}")
        if exp:
            n = len(exp["angles"])
            held = ", ".join(f"{name} held {n - len(f)}/{n}" for name, f in exp["failed_starts"].items())
            lines.append(f"experiment {number} ({what} starts): {held}")
    reach = summary.get("reach")
    if reach:
        lines.append("pendulum-axis reach (1 mrad grid): "
                     + ", ".join(f"{name} {r['x2']:.3f} rad" for name, r in reach.items()))
    c = claim_counts(table)
    lines.append(f"paper vs ripjax: {c['agrees']} claims agree, {c['disagrees']} disagree "
                 f"(see {out}/paper_vs_ripjax.md)")
    lines.append(f"wrote {n_files} files to {out}")
    return lines


def run(args: argparse.Namespace) -> int:
    import shutil
    import textwrap

    import numpy as np

    from .controllers import pole_sets

    params = load_params(args)
    check_out_folder(args.out, args.force)
    with OutputFolder(args.out, args.force) as out:
        with progress_bar(args, 6, "reproduce", unit="step", leave=True) as bar, out.library_writes() as where:
            started = []

            def progress(msg):
                if started:
                    bar.update(1)
                started.append(msg)
                bar.set_postfix_str(msg)

            summary = write_reproduction(where, params=params, progress=progress)
            bar.update(bar.total - bar.n)
        meta = png_metadata(args, SETTINGS)
        for png in sorted(where.glob("*.png")):
            stamp_png(png, meta)
        controllers = pole_sets(list(summary["gains"]), args)
        K = {name: np.asarray(k) for name, k in summary["gains"].items()}
        results = {k: summary[k] for k in ("linearization", "reach") if k in summary}
        record(out, args, params, SETTINGS, controllers, K, files=out.files(), results=results)
        n_files = len(out.files())
        table = out.path("paper_vs_ripjax.md").read_text()

    if not args.quiet:
        width = min(shutil.get_terminal_size((100, 24)).columns, 100)
        for line in summary_lines(summary, table, args.out, n_files):
            print(textwrap.fill(line, width=width, subsequent_indent="  ", break_on_hyphens=False,
                                break_long_words=False))
    return 0
