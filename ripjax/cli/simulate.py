"""``ripjax simulate``: trajectories (CSV) and a Fig. 12/14-style response plot."""

from __future__ import annotations

from typing import TYPE_CHECKING

from .controllers import gains, note_limits, pole_sets
from .options import (
    STATE_HELP,
    add_poles,
    add_rig,
    add_run_options,
    check_steps,
    load_params,
    load_rig_option,
    parse_state,
    rig_record,
    rig_u_max,
)
from .output import OutputFolder, check_out_folder, progress_bar, record, save_figure, write_csv

if TYPE_CHECKING:
    import argparse
    from collections.abc import Iterable
    from pathlib import Path

    from numpy.typing import ArrayLike

    from ..rig import RigProfile
    from ..trajectory import Trajectory


NAME = "simulate"
HELP = "simulate closed loops and plot their responses (cf. Figs. 12, 14)"
EPILOG = """examples:
  ripjax simulate --poles C2 --x0 0,0.5,0,0 --out runs/c2
  ripjax simulate --poles C1 --poles C2 --x0 0,0.3,0,0 --x0 0,0.6,0,0 --u-max 10 --out runs/fig14
  ripjax simulate --poles C2 --x0 0,0.3,0,0 --rig default --t-final 2 --out runs/c2_rig
writes trajectory_<controller>.csv (t, x1..x4, u and the status held/fell/blew_up of every row; one file
per controller and start), response.png (arm angle, pendulum angle and voltage against time, as in
Figs. 12 and 14), run.json and params.toml; with --log also log_<controller>.csv, the run in the log format of
ripjax identify (t,u,x1,x2, docs/identify.md).
With --rig: the sampled rig loop on the nominal plant (--params); u_V is the held input, the CSVs gain
theta1_rad, theta2_rad (encoder readings), v1_rad_per_s, v2_rad_per_s (rate estimates) and u_command_V
(the law's output) on the sample rows, the verdicts are the rig's, and rig_response.png shows measured
against true angles, estimated against true rates and the held voltage, with zooms on the start."""

RIG_COLUMNS = ["theta1_rad", "theta2_rad", "v1_rad_per_s", "v2_rad_per_s", "u_command_V"]
"""Added with --rig: the controller's variables on the sample rows (t = k Ts), empty on the others."""

COLUMNS = ["t_s", "x1_rad", "x2_rad", "x3_rad_per_s", "x4_rad_per_s", "u_V", "status"]
STATUS = ("held", "fell", "blew_up")
"""The ``status`` column: the verdict codes of :data:`ripjax.closed_loop.VERDICTS` as CSV words."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_poles(p)
    p.add_argument("--x0", action="append", metavar="X1,X2,X3,X4",
                   help=f"initial state ({STATE_HELP}); repeat for several starts (default: 0,0.3,0,0)")
    add_rig(p, "simulates the nominal plant (--params) on the rig and adds rig_response.png")
    p.add_argument("--log", action="store_true",
                   help="also write each run as a log for ripjax identify (log_<controller>.csv: t,u,x1,x2; "
                        "with --rig the encoder readings and the held voltage at the rig's samples)")
    add_run_options(p)


def write_run_log(path: Path, t: ArrayLike, u: ArrayLike, x1: ArrayLike, x2: ArrayLike,
                  comments: Iterable[str]) -> None:
    """``--log``: one run in the log format of :mod:`ripjax.identify.logs`, up to its first non-finite row."""
    import numpy as np

    from ..identify.logs import Log, write_log

    cols = [np.asarray(a, dtype=np.float64) for a in (t, u, x1, x2)]
    ok = np.all(np.isfinite(np.stack(cols)), axis=0)
    n = int(np.argmin(ok)) if not ok.all() else ok.size
    write_log(path, Log(*(c[:n] for c in cols), name=str(path)), comments)


def log_name(trajectory_name: str) -> str:
    """``trajectory_c2.csv`` -> ``log_c2.csv``."""
    return "log_" + trajectory_name.removeprefix("trajectory_")


def outcome(traj: Trajectory, k: int | None = None) -> dict:
    """Verdict, event time and MP of run ``k`` of a :class:`ripjax.Trajectory` (as the library says)."""
    import math

    import numpy as np

    from ..closed_loop import VERDICTS

    pick = (lambda a: np.asarray(a)) if k is None else (lambda a: np.asarray(a)[k])
    code, ev = int(pick(traj.verdict)), float(pick(traj.event_time))
    return {"verdict": VERDICTS[code], "code": code, "event_time_s": None if math.isnan(ev) else ev,
            "MP_rad": float(pick(traj.mp))}


def verdict_text(o: dict) -> str:
    """``held`` / ``fell at t = 1.23 s`` / ``blew up at t = 0.001 s``."""
    return o["verdict"] if o["event_time_s"] is None else f"{o['verdict']} at t = {o['event_time_s']:.3g} s"


def run(args: argparse.Namespace) -> int:
    import numpy as np

    starts = [parse_state(s, args.float32) for s in (args.x0 or ["0,0.3,0,0"])]  # before JAX's import
    params = load_params(args)
    controllers = pole_sets(args.poles or ["C1", "C2"], args)
    check_steps(args)
    rig = load_rig_option(args)
    check_out_folder(args.out, args.force)
    note_limits(controllers, args.u_max if rig is None else rig_u_max(rig))
    K = gains(controllers, params)
    if rig is not None:
        return _run_rig(args, params, controllers, starts, K, rig)

    from ..metrics import HELD, settled_mask, settling_seconds
    from ..trajectory import simulate
    from ..viz.plots import Run, plot_responses

    settings = {"x0": starts, "u_max": args.u_max, "t_final": args.t_final, "dt": args.dt}
    trajs, files, results = {}, [], {}
    with OutputFolder(args.out, args.force) as out:
        with progress_bar(args, len(controllers), "simulate", unit="controller") as bar:
            for c in controllers:
                tr = simulate(K[c.label], np.asarray(starts), params=params, t_final=args.t_final, dt=args.dt,
                              u_max=args.u_max)
                digits = 8 if np.asarray(tr.x).dtype == np.float32 else 12  # what the precision carries
                t = np.asarray(tr.t, dtype=np.float64)
                runs = []
                for k, x0 in enumerate(starts):
                    x, u = np.asarray(tr.x[k], dtype=np.float64), np.asarray(tr.u[k], dtype=np.float64)
                    o = outcome(tr, k)
                    runs.append(Run(x, u, o["event_time_s"]))  # the fall of the run's verdict
                    status = np.where(t >= (np.inf if o["event_time_s"] is None else o["event_time_s"]),
                                      STATUS[o["code"]], STATUS[HELD])
                    name = f"trajectory_{c.slug}.csv" if len(starts) == 1 else f"trajectory_{c.slug}_x0-{k + 1}.csv"
                    write_csv(out.path(name), COLUMNS,
                              ([*(f"{v:.{digits}g}" for v in row), s]
                               for row, s in zip(np.column_stack([t, x, u]), status, strict=True)))
                    files.append(name)
                    if args.log:
                        write_run_log(out.path(log_name(name)), t, u, x[:, 0], x[:, 1],
                                      [f"ripjax simulate --log: {c.label} from x(0) = {x0}, ideal loop (the input is "
                                       "the continuous law sampled at each RK4 step)"])
                        files.append(log_name(name))
                    settle = settling_seconds(tr.settling_time[k])  # None: not held, or not settled by t_f
                    caught = bool(o["code"] == HELD and settled_mask(x[-1]))  # held and back home at t_f
                    results[name] = {"controller": c.label, "x0": x0, "MP_rad": o["MP_rad"], "verdict": o["verdict"],
                                     "caught": caught, "fell": o["code"] != HELD, "event_time_s": o["event_time_s"],
                                     **until_event(t, x, u, o["event_time_s"]), "settling_time_2pct_s": settle}
                trajs[c.label] = runs
                bar.update(1)
        titles = [f"x(0) = [{', '.join(f'{v:g}' for v in x0)}]" for x0 in starts]
        limit = "no voltage limit" if args.u_max is None else f"|u| ≤ {args.u_max:g} V"
        fig = plot_responses(t, trajs, titles, title=f"Closed-loop responses ({limit})", u_max=args.u_max)
        save_figure(fig, out.path("response.png"), args, settings)
        files.append("response.png")
        record(out, args, params, settings, controllers, K, files=files, results=results)

    _summary(args, results, files)
    return 0


def until_event(t: ArrayLike, x: ArrayLike, u: ArrayLike, event_time_s: float) -> dict:
    """Peak |u| and arm travel (max |x1|) over the run, or up to the fall (blow-up) when it fell: what
    happens after the pendulum went over is not the controller's doing, and not what a figure shows."""
    import numpy as np

    keep = slice(None) if event_time_s is None else np.asarray(t) <= event_time_s
    u_k, x1_k = np.asarray(u)[keep], np.asarray(x)[keep, 0]
    u_k, x1_k = u_k[np.isfinite(u_k)], x1_k[np.isfinite(x1_k)]
    return {"peak_abs_u_V": float(np.abs(u_k).max()) if u_k.size else None,
            "arm_travel_rad": float(np.abs(x1_k).max()) if x1_k.size else None,
            "peak_and_travel_until": "end" if event_time_s is None else "event"}


def summary_text(r: dict, t_final: float) -> str:
    """One run in words.  Held: ``MP = 0.5000 rad, peak |u| = 3.29 V, held, caught, 2 % settling time
    1.87 s``.  Fell: ``fell at t = 1.23 s; up to the fall: peak |u| = 19.40 V, arm travel 2.1 rad`` (no
    MP: after a fall it measures the whirl, not the controller).  "Caught" (held and home within the
    tolerance box at t_f) and the classic 2 % settling time are two different things, named apart."""
    text = verdict_text({"verdict": r["verdict"], "event_time_s": r["event_time_s"]})
    if r["fell"]:
        if r["verdict"] != "fell":  # blew up: the numbers before a numerical blow-up say nothing
            return text
        peak = "—" if r["peak_abs_u_V"] is None else f"{r['peak_abs_u_V']:.2f} V"
        travel = "—" if r["arm_travel_rad"] is None else f"{r['arm_travel_rad']:.2f} rad"
        return f"{text}; up to the fall: peak |u| = {peak}, arm travel {travel}"
    settle = r["settling_time_2pct_s"]
    text += ", caught" if r["caught"] else f", not caught (not home by t_f = {t_final:g} s)"
    text += (f", 2 % settling time {settle:.2f} s" if settle is not None
             else f", 2 % settling time: not reached by t_f = {t_final:g} s")
    return f"MP = {r['MP_rad']:.4f} rad, peak |u| = {r['peak_abs_u_V']:.2f} V, {text}"


def _summary(args, results, files, where="") -> None:
    if args.quiet:
        return
    for r in results.values():
        print(f"{r['controller']} from {r['x0']}{where}: {summary_text(r, args.t_final)}")
    print(f"wrote {len(files) + 2} files to {args.out}")


def rig_title(rig: RigProfile) -> str:
    """``rig: Ts = 1 ms, 2048 counts/rev, ω_c = 50 rad/s, |u| ≤ 10 V`` (and the delay when there is one)."""
    import math

    limit = "no voltage limit" if math.isinf(rig.u_max) else f"|u| ≤ {rig.u_max:g} V"
    delay = ", one-sample delay" if rig.delay else ""
    return (f"rig: Ts = {rig.Ts * 1e3:g} ms, {rig.counts_per_rev} counts/rev, ω_c = {rig.omega_c:g} rad/s, "
            f"{limit}{delay}")


def _run_rig(args, params, controllers, starts, K, rig) -> int:
    """simulate --rig: the sampled loop on the nominal plant (rig_trace), verdicts from rig_verdicts."""
    import math

    import numpy as np

    from ..closed_loop import VERDICTS
    from ..metrics import HELD, settling_seconds
    from ..rig import rig_trace, rig_verdicts
    from ..viz.plots import Run, plot_responses
    from ..viz.rig_plots import RigRun, plot_rig_response

    u_max = rig_u_max(rig)
    settings = {"x0": starts, "u_max": u_max, "t_final": args.t_final, "dt": args.dt, "loop": "rig",
                "rig": rig_record(rig)}
    n_sub = int(round(rig.Ts / args.dt))
    X = np.asarray(starts, dtype=np.float64)
    trajs, files, results, rig_runs = {}, [], {}, []
    with OutputFolder(args.out, args.force) as out:
        with progress_bar(args, len(controllers), "simulate", unit="controller") as bar:
            for c in controllers:
                tr = rig_trace(K[c.label], X, rig=rig, params=params, t_final=args.t_final, dt=args.dt)
                v = rig_verdicts(K[c.label], X, rig=rig, params=params, t_final=args.t_final, dt=args.dt)
                digits = 8 if tr.x.dtype == np.float32 else 12
                t = np.asarray(tr.t, dtype=np.float64)
                runs = []
                for k, x0 in enumerate(starts):
                    x, u = np.asarray(tr.x[k], dtype=np.float64), np.asarray(tr.u_t[k], dtype=np.float64)
                    code, ev = int(v.verdict[k]), float(v.event_time[k])
                    ev = None if math.isnan(ev) else ev
                    runs.append(Run(x, u, ev))  # the fall of rig_verdicts' verdict for this start
                    status = np.where(t >= (np.inf if ev is None else ev), STATUS[code], STATUS[HELD])
                    sample = np.full((t.size, len(RIG_COLUMNS)), np.nan)
                    rows_k = np.arange(tr.t_k.size) * n_sub
                    sample[rows_k] = np.column_stack([tr.theta[k], tr.v[k], tr.u_command[k]])
                    name = f"trajectory_{c.slug}.csv" if len(starts) == 1 else f"trajectory_{c.slug}_x0-{k + 1}.csv"
                    write_csv(out.path(name), COLUMNS + RIG_COLUMNS,
                              ([*(f"{val:.{digits}g}" for val in row), s,
                                *("" if np.isnan(val) else f"{val:.{digits}g}" for val in srow)]
                               for row, s, srow in zip(np.column_stack([t, x, u]), status, sample, strict=True)))
                    files.append(name)
                    if args.log:
                        write_run_log(out.path(log_name(name)), tr.t_k, tr.u[k], tr.theta[k][:, 0], tr.theta[k][:, 1],
                                      [f"ripjax simulate --log: {c.label} from x(0) = {x0}, {rig_title(rig)}",
                                       "x1, x2: the encoder readings at t; u: the voltage held over [t, t + Ts)"])
                        files.append(log_name(name))
                    held = code == HELD
                    settle = settling_seconds(v.settling_time[k])  # the rig's own reduction, as rig_verdicts
                    results[name] = {"controller": c.label, "x0": x0, "MP_rad": float(v.mp[k]),
                                     "verdict": VERDICTS[code], "caught": bool(v.caught[k]), "fell": not held,
                                     "event_time_s": ev, **until_event(t, x, u, ev),
                                     "settling_time_2pct_s": settle}
                    words = verdict_text({"verdict": VERDICTS[code], "event_time_s": ev})
                    if held:
                        words += ", caught" if v.caught[k] else ", not caught"
                    rig_runs.append(RigRun(f"{c.label} from x(0) = [{', '.join(f'{a:g}' for a in x0)}]: {words}",
                                           tr.t_k, tr.theta[k], tr.v[k], tr.u[k], t, x))
                trajs[c.label] = runs
                bar.update(1)
        titles = [f"x(0) = [{', '.join(f'{a:g}' for a in x0)}]" for x0 in starts]
        fig = plot_responses(t, trajs, titles, title=f"Rig responses, true state ({rig_title(rig)})", u_max=u_max)
        save_figure(fig, out.path("response.png"), args, settings)
        fig = plot_rig_response(rig_runs, rig=rig, title=f"What the controller sees and does ({rig_title(rig)})")
        save_figure(fig, out.path("rig_response.png"), args, settings)
        files += ["response.png", "rig_response.png"]
        record(out, args, params, settings, controllers, K, files=files, results=results)
    _summary(args, results, files, where=" on the rig")
    return 0
