"""``ripjax animate``: a GIF of up to three controllers side by side from one start."""

from __future__ import annotations

from typing import TYPE_CHECKING

from .controllers import gains, note_limits, pole_sets
from .options import (
    STATE_HELP,
    CLIError,
    add_poles,
    add_rig,
    add_run_options,
    check_steps,
    integer,
    load_params,
    load_rig_option,
    parse_state,
    positive_float,
    rig_record,
    rig_u_max,
)
from .output import OutputFolder, check_out_folder, progress_bar, record
from .simulate import outcome, verdict_text

if TYPE_CHECKING:
    import argparse

NAME = "animate"
HELP = "animate controllers side by side from one start (GIF)"
EPILOG = """examples:
  ripjax animate --x0 0,0.7,0,0 --poles C2 --compare C1 --out anim/c1_c2
  ripjax animate --x0 0,0.7,0,0 --poles C2 --compare optimized:unsaturated --out anim/optimized
writes animation.gif: for each controller a top view (arm circle, cf. Fig. 8) and a side view of the
pendulum (cf. Fig. 10), with the pendulum angle and voltage traced below and the time on top.
With --rig: the true state of the sampled rig loop on the nominal plant (--params), the held voltage,
and the rig's verdicts."""

MAX_FRAMES = 1000


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--x0", action="append", metavar="X1,X2,X3,X4",
                   help=f"the initial state ({STATE_HELP}), one per animation; default: 0,0.7,0,0")
    add_poles(p, default="C2", repeat=False)
    p.add_argument("--compare", action="append", metavar="POLES",
                   help="pole set(s) drawn beside --poles, up to 3 in all (default: C1 when --poles is not given)")
    p.add_argument("--fps", type=positive_float, default=25.0, help="frames per simulated second (default: 25)")
    p.add_argument("--dpi", type=integer(10, 400), default=80,
                   help="resolution, 10 to 400 (default: 80, 800 x 512 pixels for two)")
    add_rig(p, "animates the rig loop's true state on the nominal plant (--params)")
    add_run_options(p, "animation")


def run(args: argparse.Namespace) -> int:
    import numpy as np

    params = load_params(args)
    texts = [args.poles or "C2"]
    if args.compare:
        texts += args.compare
    elif args.poles is None:
        texts.append("C1")
    if len(texts) > 3:
        raise CLIError(f"animate draws at most 3 controllers side by side, got {len(texts)}")
    controllers = pole_sets(texts, args)
    starts = args.x0 or ["0,0.7,0,0"]
    if len(starts) > 1:
        raise CLIError(f"animate draws one start, got {len(starts)} --x0 values; make one animation per start "
                       "(or use 'ripjax simulate' for several)")
    x0 = parse_state(starts[0], args.float32)
    check_steps(args)
    if args.t_final * args.fps > MAX_FRAMES:
        raise CLIError(f"--t-final {args.t_final:g} s at --fps {args.fps:g} is over {MAX_FRAMES} frames; "
                       "lower --t-final or --fps")
    rig = load_rig_option(args)
    u_max = args.u_max if rig is None else rig_u_max(rig)
    check_out_folder(args.out, args.force)
    note_limits(controllers, u_max)
    K = gains(controllers, params)

    from ..metrics import settled_mask
    from ..trajectory import simulate
    from ..viz.animate import frame_indices, render_animation
    from ..viz.plots import Run

    settings = {"x0": x0, "u_max": u_max, "t_final": args.t_final, "dt": args.dt, "fps": args.fps,
                "dpi": args.dpi}
    if rig is not None:
        settings.update(loop="rig", rig=rig_record(rig))
    with OutputFolder(args.out, args.force) as out:
        runs, results, t = {}, {}, None
        for c in controllers:
            if rig is None:
                tr = simulate(K[c.label], x0, params=params, t_final=args.t_final, dt=args.dt, u_max=args.u_max)
                t = np.asarray(tr.t)
                runs[c.label] = tr  # its verdict's event_time is the fall drawn
                o = outcome(tr)
                caught = bool(o["verdict"] == "held" and settled_mask(np.asarray(tr.x)[-1]))
            else:
                import math

                from ..closed_loop import VERDICTS
                from ..rig import rig_trace, rig_verdicts

                tr = rig_trace(K[c.label], x0, rig=rig, params=params, t_final=args.t_final, dt=args.dt)
                v = rig_verdicts(K[c.label], x0, rig=rig, params=params, t_final=args.t_final, dt=args.dt)
                t = np.asarray(tr.t)
                ev = float(v.event_time)
                o = {"verdict": VERDICTS[int(v.verdict)], "MP_rad": float(v.mp),
                     "event_time_s": None if math.isnan(ev) else ev}
                runs[c.label] = Run(tr.x, tr.u_t, o["event_time_s"])  # the fall of the rig's verdict
                caught = bool(v.caught)
            results[c.label] = {"MP_rad": o["MP_rad"], "verdict": o["verdict"], "fell": o["verdict"] != "held",
                                "caught": caught, "event_time_s": o["event_time_s"]}
        limit = "" if u_max is None else f", |u| ≤ {u_max:g} V"
        if rig is not None:
            limit += f", rig (Ts = {rig.Ts * 1e3:g} ms, {rig.counts_per_rev} counts/rev)"
        title = f"x(0) = [{', '.join(f'{v:g}' for v in x0)}]{limit}"
        with progress_bar(args, len(frame_indices(t, args.fps)), "animate", unit="frame") as bar:
            render_animation(t, runs, out.path("animation.gif"), params=params, fps=args.fps, u_max=u_max,
                             title=title, dpi=args.dpi, progress=lambda done, total: bar.update(done - bar.n))
        size = out.path("animation.gif").stat().st_size
        record(out, args, params, settings, controllers, K, files=["animation.gif"], results=results)

    if not args.quiet:
        print(f"wrote {out.display / 'animation.gif'} ({size / 1e6:.1f} MB); " + ", ".join(
            f"{k}: {verdict_text(v)}" + (f" (MP {v['MP_rad']:.3f} rad, {'caught' if v['caught'] else 'not caught'})"
                                         if not v["fell"] else "")
            for k, v in results.items()))
    return 0
