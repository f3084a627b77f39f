"""``ripjax excite``: the recommended identification experiment as a voltage sequence (issue 21)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

from .options import CLIError, add_params, add_rig, as_input_error, load_params, load_rig_option, positive_float
from .output import check_out_parent, make_parents, remove_empty

if TYPE_CHECKING:
    import argparse


NAME = "excite"
HELP = "write the recommended identification experiment (a voltage sequence), or a synthetic log of it"
EPILOG = """examples:
  ripjax excite --params qube-servo-2 --out runs/experiment.csv
  ripjax excite --params srv02-rotpen --rig srv02-rotpen --simulate --out runs/synthetic_log.csv
  ripjax excite --sequence runs/experiment.csv --params my_guess.toml --rig qube-servo-2 --simulate --out runs/log.csv
writes a CSV in the log format of ripjax identify (docs/identify.md): t,u and, with --simulate, the
open-loop response x1,x2 of --params to it (the input held per sample, RK4 between samples; with --rig the
rig profile's sample time, voltage limit, delay and encoder quantisation), so any plant ripjax simulates gives
a log to fit. Without --simulate the file has t,u only: apply u on your rig with the pendulum hanging at rest,
record the encoders at the same samples, and fill in x1,x2.
The experiment (ripjax.identify.excite): a chirp of the arm from --f0 to --f1 Hz over --t-chirp s, --t-pump s
at the pendulum's hanging frequency, then --t-free s at 0 V (the free swing). The amplitude moves the arm by
about 1 rad at f0 on --params unless --amplitude is given. Sample time: the rig's Ts (1 ms without --rig).
.csv.gz: written gzip'd."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_params(p)
    add_rig(p, "its Ts, u_max, delay and encoder (with --simulate)")
    p.add_argument("--simulate", action="store_true", help="also the open-loop response x1,x2 of --params")
    p.add_argument("--sequence", metavar="FILE", default=None,
                   help="with --simulate: the voltage sequence of this file (t,u, e.g. an earlier excite's) instead "
                        "of designing one on --params; its sample times must be the rig's Ts")
    p.add_argument("--t-chirp", type=positive_float, default=17.0, metavar="S", help="chirp length (default 17)")
    p.add_argument("--t-pump", type=float, default=3.0, metavar="S", help="resonant pump length (default 3)")
    p.add_argument("--t-free", type=float, default=10.0, metavar="S", help="free swing at 0 V (default 10)")
    p.add_argument("--f0", type=positive_float, default=0.2, metavar="HZ", help="chirp start (default 0.2)")
    p.add_argument("--f1", type=positive_float, default=4.0, metavar="HZ", help="chirp end (default 4)")
    p.add_argument("--amplitude", type=positive_float, default=None, metavar="V",
                   help="voltage amplitude (default: from --params, at most half the voltage limit)")
    p.add_argument("--counts-per-rev", type=int, default=None, metavar="N",
                   help="with --simulate: write the angles as encoder counts of N per revolution")
    p.add_argument("--out", required=True, metavar="FILE.csv", help="the sequence (or log) file")
    p.add_argument("--force", action="store_true", help="overwrite --out")
    p.add_argument("--quiet", action="store_true", help="no summary")


def check_out_csv(text: str, force: bool) -> Path:
    out = Path(str(text))
    if not (out.name.endswith(".csv") or out.name.endswith(".csv.gz")):
        raise CLIError(f"--out must be a .csv or .csv.gz file, got {text}")
    if out.is_dir():
        raise CLIError(f"--out {out} is a folder; give a .csv file name")
    if out.exists() and not force:
        raise CLIError(f"{out} already exists; pass --force to overwrite it")
    check_out_parent(out)
    return out


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from ..identify.excite import excitation
    from ..identify.logs import COLUMNS, read_sequence, write_log
    from ..identify.synthetic import rig_log
    from ..rig import DEFAULT_RIG

    out = check_out_csv(args.out, args.force)
    if args.counts_per_rev is not None and (not args.simulate or args.counts_per_rev < 1):
        raise CLIError("--counts-per-rev needs --simulate and a whole number >= 1")
    if args.sequence is not None and not args.simulate:
        raise CLIError("--sequence needs --simulate (it is the input of the simulated log)")
    args.dt, args.t_final = 1e-3, None
    rig = load_rig_option(args)
    params = load_params(args)
    profile = DEFAULT_RIG if rig is None else rig
    u_max = 10.0 if np.isinf(profile.u_max) else profile.u_max
    with as_input_error():
        e = excitation(params, Ts=profile.Ts, t_chirp=args.t_chirp, t_pump=args.t_pump, t_free=args.t_free,
                       f0=args.f0, f1=args.f1, amplitude=args.amplitude, u_max=u_max)
        if args.sequence is not None:
            t, u = read_sequence(args.sequence)
            e = e._replace(t=t - t[0], u=u, amplitude=float(abs(u).max()))
    plant = f"plant: {args.params or 'Table 1'} ({params.model} model); start at rest, pendulum hanging (x2 = pi)"
    if args.sequence is None:
        comments = [
            "ripjax excite: the recommended identification experiment (docs/identify.md)", plant,
            f"chirp {e.f0:g}-{e.f1:g} Hz over {e.parts['chirp'][0]:g}-{e.parts['chirp'][1]:g} s, pump at "
            f"{e.f_pump:.3g} Hz over {e.parts['pump'][0]:g}-{e.parts['pump'][1]:g} s, 0 V (free swing) "
            f"{e.parts['free'][0]:g}-{e.parts['free'][1]:g} s; amplitude {e.amplitude:.4g} V, Ts = {profile.Ts:g} s",
        ]
    else:
        comments = [f"ripjax excite --simulate: the voltage sequence of {args.sequence}", plant]
    if args.simulate:
        with as_input_error():
            log = rig_log(params, e.t, e.u, rig=profile, name=str(out))
        comments.append(f"simulated open loop: RK4 at Ts, {'rig ' + str(args.rig) if rig else 'default rig'}: "
                        f"{profile.counts_per_rev} counts/rev, u_max {profile.u_max:g} V, delay {profile.delay}")
        if args.counts_per_rev is not None:
            comments.append(f"angles in encoder counts: {args.counts_per_rev} per revolution")
    else:
        comments.append("x1,x2: fill in the encoder readings at each t (or give --simulate)")
    created = make_parents(out)
    tmp = out.with_name(f".{out.name}.tmp-{os.getpid()}")
    try:
        if args.simulate:
            write_log(tmp, log, comments, counts_per_rev=args.counts_per_rev, gz=out.name.endswith(".gz"))
        else:
            _write_sequence(tmp, out.name.endswith(".gz"), e, comments, COLUMNS)
        os.replace(tmp, out)
    except BaseException:
        if tmp.exists():
            tmp.unlink()
        remove_empty(created)
        raise
    if not args.quiet:
        what = "log (simulated)" if args.simulate else "voltage sequence"
        tail = "" if args.sequence is not None else f", pendulum frequency {e.f_pump:.3g} Hz"
        print(f"wrote the {what} to {out}: {e.t.size} samples, {e.t[-1] + profile.Ts:g} s, amplitude "
              f"{e.amplitude:.4g} V{tail}")
    return 0


def _write_sequence(path: Path, gz: bool, e, comments, columns) -> None:
    import gzip

    lines = [f"# {c}" for c in comments] + [",".join(columns[:2])]
    lines += [f"{t:.10g},{u:.10g}" for t, u in zip(e.t, e.u, strict=True)]
    data = ("\n".join(lines) + "\n").encode()
    path.write_bytes(gzip.compress(data, mtime=0) if gz else data)
