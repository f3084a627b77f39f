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


def run(args: argparse.Namespace) -> int:
    from ..viz.report import build_report, check_reproduction_dir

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
            build_report(where, reproduction_dir=args.from_dir, optimized_path=optimized, params=params, gif=args.gif,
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
