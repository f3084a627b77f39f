"""``ripjax report``: one self-contained HTML page of the reproduction and the optimised poles."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import TYPE_CHECKING

from .options import CLIError, add_common, add_out, add_params, as_input_error, load_params
from .output import OutputFolder, check_out_folder, command_line, png_metadata, record, stamp_png

if TYPE_CHECKING:
    import argparse
    from collections.abc import Callable

    from ..params import Params

NAME = "report"
HELP = "one self-contained HTML report of the reproduction and the optimised poles"
EPILOG = """examples:
  ripjax report --out report                            # runs the reproduction too (about 20 s)
  ripjax report --from results/paper --out report       # reuses an existing reproduction folder
writes report.html: one self-contained page (figures embedded) with the paper-vs-ripjax table, the
linearisation check, the optimised poles against C1 and C2 (from --optimized) and the figures."""

GIF_MAGIC = (b"GIF87a", b"GIF89a")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--from", dest="from_dir", metavar="DIR",
                   help="reuse a 'ripjax reproduce' folder (default: run the reproduction into DIR/reproduction)")
    p.add_argument("--optimized", metavar="FILE", default=None,
                   help="optimisation results (default: results/optimized_poles.json, if present)")
    p.add_argument("--gif", metavar="FILE", help="an animation from 'ripjax animate' to embed (a GIF)")
    add_out(p, "report")
    add_params(p)
    add_common(p)


def check_gif(path: str | os.PathLike[str]) -> Path:
    p = Path(path)
    if not p.is_file():
        raise CLIError(f"--gif {p} not found")
    with open(p, "rb") as fh:
        head = fh.read(6)
    if head not in GIF_MAGIC:
        raise CLIError(f"--gif {p} is not a GIF image (make one with 'ripjax animate')")
    return p


def _inside(inner, outer) -> bool:
    a, b = Path(os.path.realpath(inner)), Path(os.path.realpath(outer))
    return a == b or b in a.parents


def make_report(out_dir: str | os.PathLike[str], *, reproduction_dir: str | os.PathLike[str] | None = None,
                optimized_path: str | os.PathLike[str] | None = None, params: Params | None = None,
                gif: str | os.PathLike[str] | None = None, progress: Callable[[str], None] | None = None,
                command: str = "", reach_resolution: float = 1e-3, n_box: int = 1024,
                region_points: tuple[int, int] = (49, 33)) -> Path:
    """Write ``out_dir/report.html`` and return its path: what ``ripjax report`` does.  The paper layer
    computes the reproduction (if none is given), the search layer the measures
    (:func:`ripjax.search.measures.report_measures`), viz draws the page
    (:func:`ripjax.viz.report.build_report`).

    Args:
        out_dir: folder for the report (created if missing).
        reproduction_dir: a folder from ``ripjax reproduce`` to reuse; ``None`` runs
            :func:`ripjax.cli.reproduce.write_reproduction` into ``out_dir/reproduction`` first.
        optimized_path: optimisation results (see :func:`ripjax.viz.report.optimized_source`).
        params: plant for the optimised-poles measures; by default the reproduction's own parameters.
        gif: an animation (from ``ripjax animate``) to embed, or ``None``.
        progress: called with a short message before each step.
        command: the command line to print in the footer.
        reach_resolution: grid spacing (rad) of the pendulum-axis reach of the pole sets.
        n_box: Sobol starts in the design box for the held / caught shares.
        region_points: ``(nx, ny)`` of the region maps' grid.
    """
    from ..params import Params
    from ..search.measures import report_measures
    from ..viz.recorded import load_optimized_sets
    from ..viz.report import build_report, check_reproduction_dir, optimized_source
    from .reproduce import write_reproduction

    step = progress or (lambda msg: None)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if reproduction_dir is None:
        rep = out / "reproduction"
        step("reproduction (both experiments, Figs. 11-14)")
        write_reproduction(rep, params=params, progress=step)
    else:
        rep = check_reproduction_dir(reproduction_dir)
    summary = json.loads((rep / "summary.json").read_text())
    if params is None:
        params = Params(**summary["params"])
    step("tables")
    opt_path, source = optimized_source(optimized_path)
    measured = None
    if source is not None:
        measured = report_measures(load_optimized_sets(opt_path), params, resolution=reach_resolution, n_box=n_box,
                                   region_points=region_points, t_final=summary.get("t_final", 5.0),
                                   dt=summary.get("dt", 1e-3), step=step)
    return build_report(out, reproduction_dir=rep, optimized=measured, optimized_path=optimized_path, gif=gif,
                        progress=step, command=command)


def run(args: argparse.Namespace) -> int:
    from ..viz.report import check_reproduction_dir

    params = load_params(args) if args.params is not None else None  # None: the reproduction's own
    if args.from_dir is not None:
        with as_input_error():
            check_reproduction_dir(args.from_dir)
    if args.gif is not None:
        check_gif(args.gif)
    optimized = Path(args.optimized) if args.optimized is not None else None
    if optimized is not None and not optimized.is_file():
        raise CLIError(f"--optimized {optimized} not found")
    check_out_folder(args.out, args.force)
    for option, path in (("--from", args.from_dir), ("--gif", args.gif), ("--optimized", args.optimized)):
        if path is not None and args.force and _inside(path, args.out):
            raise CLIError(f"{option} {path} lies inside --out {args.out}, which --force replaces; "
                           "give another --out")

    with OutputFolder(args.out, args.force) as out:
        from .feedback import Steps

        with Steps(args, "report") as steps, out.library_writes() as where:
            make_report(where, reproduction_dir=args.from_dir, optimized_path=optimized, params=params, gif=args.gif,
                        progress=steps.next, command=command_line(args))
        page = out.path("report.html")
        html = page.read_text()
        if str(where) in html:  # the page names the folder it was built in: name the final one
            page.write_text(html.replace(str(where), str(out.display)))
        settings = {"from": args.from_dir, "optimized": None if optimized is None else str(optimized), "gif": args.gif}
        meta = png_metadata(args, settings)
        for png in sorted(where.rglob("*.png")):  # the reproduction made here, if any
            stamp_png(png, meta)
        if params is None:
            from ..params import Params

            rep = Path(args.from_dir) if args.from_dir is not None else where / "reproduction"
            params = Params(**json.loads((rep / "summary.json").read_text())["params"])
        record(out, args, params, settings, files=["report.html"] + ([] if args.from_dir else ["reproduction"]))
        size = page.stat().st_size

    if not args.quiet:
        print(f"wrote {out.display / 'report.html'} ({size / 1e6:.1f} MB); open it in a browser")
    return 0
