"""What a run leaves beside its results to say how they were made: ``run.json`` and ``params.toml``
(:func:`record`), the command line and settings in a PNG's metadata (:func:`save_figure`,
:func:`stamp_png`), and the CSV writer the subcommands share."""

from __future__ import annotations

import json
import shlex
import zlib
from datetime import datetime, timezone
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import argparse
    from collections.abc import Iterable

    from matplotlib.figure import Figure

    from ..params import Params

if TYPE_CHECKING:
    from .output import OutputFolder

__all__ = ["command_line", "precision", "record", "png_metadata", "save_figure", "stamp_png", "write_csv"]


def command_line(args: argparse.Namespace) -> str:
    return shlex.join(["ripjax", *args._argv])


def precision() -> str:
    import jax

    return "float64" if jax.config.jax_enable_x64 else "float32"


def record(folder: OutputFolder, args: argparse.Namespace, params: Params, settings: dict,
           controllers: list | None = None, gains: dict | None = None, files: Iterable[str] = (),
           results: dict | None = None) -> dict:
    """``run.json`` (what was run, with what) and ``params.toml`` (loads back with --params)."""
    import jax

    from .. import __version__
    from ..params import params_to_toml
    from ..poles import format_poles

    rec = {
        "command": command_line(args),
        "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "ripjax_version": __version__,
        "jax_version": jax.__version__,
        "precision": precision(),
        "params": params.to_dict(),
        "params_file": None if getattr(args, "params", None) is None else str(args.params),
        "settings": settings,
    }
    if controllers is not None:
        rec["controllers"] = [
            {"label": c.label, "slug": c.slug, "source": c.source, "poles": format_poles(c.poles),
             "poles_re_im": [[float(p.real), float(p.imag)] for p in c.poles],
             "K": [float(k) for k in gains[c.label]], "optimised_for_u_max": c.u_max}
            for c in controllers
        ]
    if results is not None:
        rec["results"] = results
    rec["files"] = sorted({*files, "run.json", "params.toml"})
    folder.path("params.toml").write_text(params_to_toml(params, header=f"parameters of {rec['command']}"))
    folder.path("run.json").write_text(json.dumps(rec, indent=2, ensure_ascii=False) + "\n")
    return rec


def png_metadata(args: argparse.Namespace, settings: dict) -> dict:
    from .. import __version__

    return {"Software": f"ripjax {__version__}", "Source": command_line(args), "Comment": json.dumps(settings)}


def save_figure(fig: Figure, path: Path, args: argparse.Namespace, settings: dict) -> Path:
    """A PNG with the command line and settings in its metadata."""
    import matplotlib.pyplot as plt

    fig.savefig(path, dpi=130, metadata=png_metadata(args, settings))
    plt.close(fig)
    return path


_PNG = b"\x89PNG\r\n\x1a\n"


def _chunk(kind: bytes, body: bytes) -> bytes:
    return len(body).to_bytes(4, "big") + kind + body + zlib.crc32(kind + body).to_bytes(4, "big")


def _text_chunk(key: str, value: str) -> bytes:
    try:
        return _chunk(b"tEXt", key.encode("latin-1") + b"\0" + value.encode("latin-1"))
    except UnicodeEncodeError:  # international text goes into iTXt (UTF-8, uncompressed)
        return _chunk(b"iTXt", key.encode("latin-1") + b"\0\0\0\0\0" + value.encode("utf-8"))


def stamp_png(path: Path, meta: dict) -> None:
    """Put ``meta`` into the text chunks of the PNG at ``path`` (replacing the same keys), leaving the
    image data as it is.  Not a PNG: left alone."""
    data = Path(path).read_bytes()
    if not data.startswith(_PNG):
        return
    out, pos, keys, stamped = [_PNG], len(_PNG), {k.encode("latin-1") for k in meta}, False
    while pos + 8 <= len(data):
        n = int.from_bytes(data[pos : pos + 4], "big")
        kind, end = data[pos + 4 : pos + 8], pos + 12 + n
        if kind in (b"tEXt", b"iTXt", b"zTXt") and data[pos + 8 : end - 4].split(b"\0", 1)[0] in keys:
            pos = end
            continue
        if kind in (b"IDAT", b"IEND") and not stamped:  # before the image data, where readers look first
            out.extend(_text_chunk(k, v) for k, v in meta.items())
            stamped = True
        out.append(data[pos:end])
        pos = end
    Path(path).write_bytes(b"".join(out))


def write_csv(path: Path, header: list[str], rows: Iterable[list]) -> None:
    import csv

    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows(rows)
