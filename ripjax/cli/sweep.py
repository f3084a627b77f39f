"""``ripjax sweep``: MP (eq. 27) over a line or a grid of initial states."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

from .controllers import gains, note_limits, pole_sets
from .options import (
    FLOAT32_MAX,
    STATE_HELP,
    CLIError,
    add_poles,
    add_rig,
    add_run_options,
    check_steps,
    integer,
    load_params,
    load_rig_option,
    rig_record,
    rig_u_max,
)
from .output import OutputFolder, check_out_folder, progress_bar, record, save_figure, write_csv

if TYPE_CHECKING:
    import argparse

if TYPE_CHECKING:  # numpy is imported where it is used: the parser answers before any of it loads
    import numpy as np

NAME = "sweep"
HELP = "MP (eq. 27) over a line or a grid of initial states"
EPILOG = """examples:
  ripjax sweep --poles C1 --poles C2 --axis x2 --range -1 1 --points 201 --out sweeps/pendulum
  ripjax sweep --poles "-1,-5,-1+3j,-1-3j" --axis x2 --range -1 1 --points 201 --u-max 10 --out sweeps/p1
  ripjax sweep --poles C2 --axis x1 x2 --range -3 3 -1.5 1.5 --points 101 81 --out sweeps/region
writes sweep.csv (MP of every start), sweep.png (1-D: MP against the start with the MP = pi line;
2-D: MP as colour with the MP = pi contour), run.json and params.toml.
The other state components start at 0.  MP >= pi means the pendulum fell.
With --rig (e.g. --rig default): the same grid and columns, the verdicts of the sampled rig loop on the
nominal plant (ripjax.rig.rig_verdicts)."""

AXES = ("x1", "x2", "x3", "x4")
UNITS = {"x1": "rad", "x2": "rad", "x3": "rad/s", "x4": "rad/s"}
AXIS_NAMES = {"x1": "arm angle", "x2": "pendulum angle", "x3": "arm rate", "x4": "pendulum rate"}
MAX_STARTS = 4_000_000


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_poles(p)
    p.add_argument("--axis", nargs="+", default=["x2"], metavar="AXIS",
                   help=f"one or two state axes to vary ({STATE_HELP}); default: x2")
    p.add_argument("--range", nargs="+", type=float, metavar="LO HI", help="LO HI for each axis (default: -1 1 each)")
    p.add_argument("--points", nargs="+", type=integer(2), metavar="N",
                   help="grid points per axis, at least 2 (default: 201 for one axis, 61 61 for two)")
    add_rig(p, "the verdicts are those of the rig loop on the nominal plant (--params)")
    add_run_options(p)


def grid(args: argparse.Namespace) -> list:
    """``[(axis, lo, hi, points), ...]`` from --axis, --range and --points."""
    axes = list(args.axis)
    if len(axes) not in (1, 2):
        raise CLIError(f"--axis takes one or two state axes ({', '.join(AXES)}), got {len(axes)}")
    bad = [a for a in axes if a not in AXES]
    if bad:
        raise CLIError(f"unknown axis {bad[0]!r}; choose from {', '.join(AXES)} ({STATE_HELP})")
    if len(axes) == 2 and axes[0] == axes[1]:
        raise CLIError(f"--axis needs two different axes, got {axes[0]} twice")
    rng = list(args.range) if args.range is not None else ([-1.0, 1.0] * len(axes))
    if len(rng) != 2 * len(axes):
        raise CLIError(f"--range needs {2 * len(axes)} numbers (LO HI per axis) for {len(axes)} axis(es), "
                       f"got {len(rng)}")
    pts = list(args.points) if args.points is not None else ([201] if len(axes) == 1 else [61, 61])
    if len(pts) == 1 and len(axes) == 2:
        pts = pts * 2
    if len(pts) != len(axes):
        raise CLIError(f"--points needs 1 or {len(axes)} counts for {len(axes)} axis(es), got {len(pts)}")
    out = []
    for k, a in enumerate(axes):
        lo, hi = rng[2 * k], rng[2 * k + 1]
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise CLIError(f"--range for {a} must be finite, got {lo:g} {hi:g}")
        if getattr(args, "float32", False) and max(abs(lo), abs(hi)) > FLOAT32_MAX:
            raise CLIError(f"--range for {a} ({lo:g} {hi:g}) is beyond float32's range (|x| <= {FLOAT32_MAX:.3g}) "
                           "under --float32")
        if not lo < hi:
            raise CLIError(f"--range for {a} is empty or reversed: LO = {lo:g} must be below HI = {hi:g}")
        out.append((a, lo, hi, pts[k]))
    total = math.prod(g[3] for g in out)
    if total > MAX_STARTS:
        raise CLIError(f"--points gives {total} starts; at most {MAX_STARTS} per sweep")
    return out



class _Outcomes(NamedTuple):
    """Per controller (rows) and start (columns): MP, fell, caught, the fall time, blew up, the status word."""

    mp: np.ndarray
    fell: np.ndarray
    caught: np.ndarray
    event: np.ndarray
    blew: np.ndarray
    status: np.ndarray


def run(args: argparse.Namespace) -> int:
    grids = grid(args)  # checked before JAX is imported: a mistake here is one line at once

    params = load_params(args)
    controllers = pole_sets(args.poles or ["C1", "C2"], args)
    check_steps(args)
    rig = load_rig_option(args)
    check_out_folder(args.out, args.force)
    u_max = args.u_max if rig is None else rig_u_max(rig)
    note_limits(controllers, u_max)
    K = gains(controllers, params)
    values, names, x0 = _starts(grids)
    limit, settings = _settings(args, grids, names, u_max, rig)

    with OutputFolder(args.out, args.force) as out:
        # MP, held and caught (held and back home at t_f) from one batched verdicts call per controller
        results_v = []
        with progress_bar(args, x0.shape[0] * len(controllers), "sweep") as bar:
            for c in controllers:
                results_v.append(_verdicts(args, rig, params, K[c.label], x0))
                bar.update(x0.shape[0])
        o = _outcomes(results_v)
        _write_table(out.path("sweep.csv"), x0, names, controllers, o)
        if len(grids) == 1:
            fig, results = _line_figure(args, values[0], names[0], controllers, o, limit)
        else:
            fig, results = _plane_figure(args, values, names, controllers, o, limit)
        for i, c in enumerate(controllers):  # "not held" is a fall or a numerical blow-up: say which
            results[c.label].update(fell_starts=int((o.fell[i] & ~o.blew[i]).sum()),
                                    blew_up_starts=int(o.blew[i].sum()))
        save_figure(fig, out.path("sweep.png"), args, settings)
        record(out, args, params, settings, controllers, K, files=["sweep.csv", "sweep.png"], results=results)

    if not args.quiet:
        _print_summary(controllers, results, rig, names[0])
        print(f"wrote sweep.csv, sweep.png, run.json, params.toml to {args.out}")
    return 0


def _starts(grids: list):
    """``(values per axis, axis names, x0 (N, 4))``: a line of starts, or a plane (``meshgrid``, (ny, nx) order)."""
    import numpy as np

    from ..metrics import axis_states
    from ..states import plane_states

    values = [np.linspace(lo, hi, n) for _, lo, hi, n in grids]
    names = [g[0] for g in grids]
    if len(grids) == 1:
        x0 = axis_states(names[0], values[0])
    else:
        x0 = plane_states(names[0], names[1], values[0], values[1])  # (ny, nx) order
    return values, names, x0


def _settings(args, grids: list, names: list, u_max, rig) -> tuple:
    """``(the limit as words for the titles, the settings recorded in run.json and the PNG)``."""
    limit = "no voltage limit" if u_max is None else f"|u| ≤ {u_max:g} V"
    settings = {"axes": names, "range": [[g[1], g[2]] for g in grids], "points": [g[3] for g in grids],
                "u_max": u_max, "t_final": args.t_final, "dt": args.dt, "other_states": 0.0}
    if rig is not None:
        from .simulate import rig_title

        limit = rig_title(rig)
        settings.update(loop="rig", rig=rig_record(rig))
    return limit, settings


def _verdicts(args, rig, params, Kc, x0):
    """The verdicts of the gain ``Kc`` from every start: the ideal loop, or the rig loop on the nominal plant."""
    if rig is None:
        from ..metrics import verdicts

        return verdicts(Kc, x0, params=params, t_final=args.t_final, dt=args.dt, u_max=args.u_max)
    from ..rig import rig_verdicts

    return rig_verdicts(Kc, x0, rig=rig, params=params, t_final=args.t_final, dt=args.dt)


def _outcomes(results_v: list) -> _Outcomes:
    import numpy as np

    from ..closed_loop import BLEW_UP, VERDICTS
    from ..metrics import FAIL_ANGLE

    mp = np.stack([v.mp for v in results_v]).astype(np.float64)
    code = np.stack([np.asarray(v.verdict, dtype=int) for v in results_v])
    return _Outcomes(
        mp=mp, fell=mp >= FAIL_ANGLE, caught=np.stack([v.caught for v in results_v]),
        event=np.stack([np.asarray(v.event_time, dtype=np.float64) for v in results_v]),
        blew=code == BLEW_UP,  # not held, but not a fall either: a step was not finite (see the status column)
        status=np.asarray([w.replace(" ", "_") for w in VERDICTS], dtype=object)[code])


def _write_table(path, x0, names: list, controllers: list, o: _Outcomes) -> None:
    """sweep.csv: the start, then per controller MP, fell, caught, the fall time and the status."""
    import numpy as np

    header = [f"{a}_{UNITS[a].replace('/', '_per_')}" for a in names]
    for c in controllers:  # MP as eq. (27) over [0, t_f]; after a fall it measures the whirl: see fell_at_s
        header += [f"MP_{c.slug}_rad", f"{c.slug}_fell", f"{c.slug}_caught", f"{c.slug}_fell_at_s",
                   f"{c.slug}_status"]
    cols = [AXES.index(a) for a in names]

    def when(i, j):
        return f"{o.event[i, j]:.6g}" if o.fell[i, j] and not o.blew[i, j] and np.isfinite(o.event[i, j]) else ""

    rows = ([f"{x0[j, i]:.10g}" for i in cols]
            + [v for i in range(len(controllers))
               for v in (f"{o.mp[i, j]:.6f}", int(o.fell[i, j]), int(o.caught[i, j]), when(i, j), o.status[i, j])]
            for j in range(x0.shape[0]))
    write_csv(path, header, rows)


def _line_figure(args, vals, axis: str, controllers: list, o: _Outcomes, limit: str) -> tuple:
    """One axis: MP against the start (markers for coarse grids, lines for dense), the held intervals."""
    from ..metrics import held_interval
    from ..viz.plots import plot_mp_lines, plot_mp_sweep

    title = f"MP vs initial {AXIS_NAMES[axis]} ({limit}, $t_f$ = {args.t_final:g} s)"
    plot = plot_mp_sweep if vals.size <= 41 else plot_mp_lines  # markers for coarse grids, lines for dense
    fig = plot(vals, {c.label: o.mp[i] for i, c in enumerate(controllers)}, axis, title=title)
    results = {}
    for i, c in enumerate(controllers):
        results[c.label] = {"held_starts": int((~o.fell[i]).sum()), "caught_starts": int(o.caught[i].sum()),
                            "starts": int(vals.size), "held_interval_around_0": held_interval(vals, ~o.fell[i]),
                            "caught_interval_around_0": held_interval(vals, o.caught[i])}
    return fig, results


def _plane_figure(args, values: list, names: list, controllers: list, o: _Outcomes, limit: str) -> tuple:
    """Two axes: one region map per controller, the held and caught shares of the grid."""
    from ..viz.plots import outcome_categories, plot_region_maps

    ny, nx = values[1].size, values[0].size
    panels = {c.label: (outcome_categories(held=~o.fell[i], caught=o.caught[i]).reshape(ny, nx), c.poles)
              for i, c in enumerate(controllers)}
    fig = plot_region_maps(values[0], values[1], panels, names[0], names[1],
                           title=f"Caught / held / fell over the initial {AXIS_NAMES[names[0]]} and "
                                 f"{AXIS_NAMES[names[1]]} (other states 0, {limit}, "
                                 f"$t_f$ = {args.t_final:g} s)")
    results = {}
    for i, c in enumerate(controllers):
        results[c.label] = {"held_starts": int((~o.fell[i]).sum()), "caught_starts": int(o.caught[i].sum()),
                            "starts": int(o.mp.shape[1]), "held_fraction": float((~o.fell[i]).mean()),
                            "caught_fraction": float(o.caught[i].mean())}
    return fig, results


def _print_summary(controllers: list, results: dict, rig, axis: str) -> None:
    for c in controllers:
        r = results[c.label]
        where = "" if rig is None else " on the rig"
        line = f"{c.label}{where}: held {r['held_starts']}/{r['starts']} starts, caught {r['caught_starts']}"
        if r["blew_up_starts"]:
            line += (f" ({r['fell_starts']} fell, {r['blew_up_starts']} blew up numerically: a step was not "
                     "finite, see the status column)")
        if "held_interval_around_0" in r:
            iv, cv = r["held_interval_around_0"], r["caught_interval_around_0"]
            line += (f"; held interval around 0: [{iv[0]:.4g}, {iv[1]:.4g}] {UNITS[axis]}" if iv
                     else "; the start nearest 0 already fell")
            if cv:
                line += f", caught: [{cv[0]:.4g}, {cv[1]:.4g}]"
        else:
            line += f" ({100 * r['held_fraction']:.1f} % / {100 * r['caught_fraction']:.1f} % of the grid)"
        print(line)
