"""``ripjax export``: the controller a rig runs, as C, Python, MATLAB or JSON (issue 21, :mod:`ripjax.export`)."""

from __future__ import annotations

import re
from typing import TYPE_CHECKING

from ..errors import InputError
from ..export.names import DEFAULT_NAME, FORMAT_NAMES, check_name
from .options import (
    CLIError,
    Given,
    OptionValueError,
    add_out,
    add_params,
    given,
    load_params,
    parse_gain,
    parse_u_max,
)
from .output import OutputFolder, check_out_folder, record

if TYPE_CHECKING:
    import argparse


NAME = "export"
HELP = "write the sampled controller of a pole set for a rig as C, Python, MATLAB or JSON"
EPILOG = """examples:
  ripjax export --poles C2 --params qube-servo-2 --rig qube-servo-2 --format c --out qube_c2
  ripjax export --poles optimized:qube_servo_2_rig_robust --params qube-servo-2 --rig qube-servo-2 \\
      --format c --format python --format matlab --format json --out qube_robust
  ripjax export --poles "-5,-4.1,-5+3j,-5-3j" --params plant.toml --format json --out c2_json
writes, per --format: c: NAME.h and NAME.c (NAME_init, NAME_step(state, theta1, theta2) and
NAME_step_counts(state, counts1, counts2) -> volts; C99, no allocation, no library call); python: NAME.py
(a Controller class, no imports); matlab: NAME.m and NAME_counts.m ([u, state] = NAME(theta1, theta2,
state)); json: NAME.json (the numbers); and run.json, params.toml. Each file's comment names the plant,
poles and rig it was designed for, and the equations (docs/export.md). The poles are placed on the
--params plant's linearisation; a pole with Re >= 0, a placement that fails, or a sampled loop that
is not stable on the rig (the linear model's spectral radius >= 1) is refused."""

def parse_formats(text: str) -> tuple:
    """``--format``: one of :data:`ripjax.export.names.FORMAT_NAMES`, or several comma-separated."""
    names = [t.strip().lower() for t in str(text).split(",")]
    bad = [t for t in names if t not in FORMAT_NAMES]
    if bad or not names:
        raise OptionValueError(f"--format must be {', '.join(FORMAT_NAMES[:-1])} or {FORMAT_NAMES[-1]} (or several, "
                               f"comma-separated), got {text!r}")
    return tuple(names)


def parse_x_ref(text: str) -> tuple:
    """``--x-ref``: four finite numbers (rad, rad, rad/s, rad/s), written as ``--gain`` is."""
    try:
        return parse_gain(text)
    except OptionValueError:
        raise OptionValueError(f"--x-ref needs four finite numbers x1,x2,x3,x4 (rad, rad, rad/s, rad/s), "
                               f"got {text!r}") from None


def parse_counts(text: str) -> tuple:
    """``--counts-at-zero``: two whole numbers (the arm's and the pendulum's count at x = 0)."""
    parts = [t for t in re.split(r"[,\s]+", str(text).strip()) if t]
    try:
        values = tuple(int(t) for t in parts)
    except ValueError:
        values = ()
    if len(values) != 2 or any(abs(v) >= 2**53 for v in values):
        raise OptionValueError(f"--counts-at-zero needs two whole numbers N1,N2 (below 2**53), got {text!r}")
    return values


def parse_name(text: str) -> str:
    """``--name``: what :func:`ripjax.export.names.check_name` accepts."""
    try:
        return check_name(text, what="--name")
    except InputError as exc:
        raise OptionValueError(str(exc)) from None


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--poles", metavar="POLES",
                   help="the pole set: C1, C2, optimized:NAME, lqr:Q=...,R=... or four poles such as "
                        "'-5,-4.1,-5+3j,-5-3j', placed on the --params plant's linearisation (required)")
    add_params(p)
    p.add_argument("--rig", metavar="FILE|PRESET|default", default="default",
                   help="the rig profile the controller samples on (Ts, counts_per_rev, omega_c, u_max, delay): a "
                        "TOML file, srv02-rotpen, qube-servo-2 or 'default' (1 ms, 2048 counts/rev, 50 rad/s, 10 V; "
                        "the default)")
    p.add_argument("--format", action="append", type=parse_formats, metavar="FMT",
                   help="c, python, matlab or json; repeat (or comma-separate) for several (required)")
    p.add_argument("--name", type=parse_name, default=DEFAULT_NAME, metavar="NAME",
                   help="base name of the files and prefix of the C functions (default: ripjax_controller)")
    p.add_argument("--x-ref", type=parse_x_ref, default=None, metavar="X1,X2,X3,X4",
                   help="the reference, u = -K (xhat - x_ref) (default: 0,0,0,0: arm at its zero, pendulum upright)")
    p.add_argument("--counts-at-zero", type=parse_counts, default=(0, 0), metavar="N1,N2",
                   help="the arm's and the pendulum's encoder count at x1 = 0 and x2 = 0 (upright); e.g. 0,1024 "
                        "for a 2048-count pendulum encoder zeroed hanging and turned up the positive way "
                        "(default: 0,0)")
    p.add_argument("--u-max", type=parse_u_max, default=None, metavar="VOLTS", action=Given,
                   help="the voltage limit the output is clipped to, or 'none' (default: the rig profile's u_max)")
    p.add_argument("--optimized", metavar="FILE", default=None,
                   help="where optimized[:NAME] looks (default: results/optimized_poles.json)")
    add_out(p, "exported controller")
    p.add_argument("--quiet", action="store_true", help="no summary (errors are still printed)")
    # no --float32: the gain is placed in float64 on a float64 linearisation, whatever the model


def _rig(args):
    """The profile of ``--rig`` (``default``, a preset, a file), with an explicit ``--u-max`` in its place."""
    import math

    from ..rig import DEFAULT_RIG, load_rig

    text = str(args.rig).strip()
    if not text:
        raise CLIError("--rig needs a TOML rig profile file, a preset or 'default', got ''")
    rig = DEFAULT_RIG if text.lower() == "default" else load_rig(text)
    if given(args, "u_max"):
        rig = rig.replace(u_max=math.inf if args.u_max is None else args.u_max)
    return rig


def run(args: argparse.Namespace) -> int:
    if args.poles is None:
        raise CLIError("--poles is required: the pole set to export, e.g. --poles C2")
    if not args.format:
        raise CLIError(f"--format is required: {', '.join(FORMAT_NAMES)} (repeat or comma-separate for several)")
    formats = list(dict.fromkeys(f for group in args.format for f in group))  # in order, once each
    params = load_params(args)
    rig = _rig(args)
    check_out_folder(args.out, args.force)

    from ..export import design_controller, export_files, spec_to_dict

    rig_name = str(args.rig).strip()
    spec = design_controller(args.poles, params, rig, x_ref=args.x_ref, counts_at_zero=args.counts_at_zero,
                             optimized_path=args.optimized, plant_source=args.params, rig_source=rig_name)
    texts = {}
    for fmt in formats:
        texts.update(export_files(spec, fmt, args.name))
    settings = {"formats": formats, "name": args.name, "rig": rig_name}
    with OutputFolder(args.out, args.force) as out:
        for fname, text in texts.items():
            out.path(fname).write_text(text, encoding="utf-8")
        record(out, args, params, settings, files=list(texts), results={"controller": spec_to_dict(spec)})
    if not args.quiet:
        limit = "no voltage limit" if spec.u_max is None else f"|u| <= {spec.u_max:g} V"
        gain = ", ".join(f"{k:.5g}" for k in spec.K)
        print(f"{spec.pole_label} on {rig_name} (Ts = {spec.Ts:g} s, {spec.counts_per_rev} counts/rev, {limit}): "
              f"K = [{gain}], sampled loop's spectral radius {spec.sampled_radius:.5f}")
        print(f"wrote {', '.join([*texts, 'run.json', 'params.toml'])} to {args.out}")
    return 0
