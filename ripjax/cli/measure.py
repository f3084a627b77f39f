"""``ripjax measure``: held, caught, reaches, peak voltage, arm travel and settling of pole sets."""

from __future__ import annotations

from typing import TYPE_CHECKING

from .controllers import gains, note_limits, pole_sets
from .options import (
    CLIError,
    Given,
    add_plants,
    add_poles,
    add_rig,
    add_run_options,
    check_runs,
    check_steps,
    given,
    integer,
    json_safe,
    load_params,
    load_rig_option,
    positive_float,
    refuse_without_rig,
    rig_record,
    rig_u_max,
)
from .output import OutputFolder, check_out_folder, record, write_csv

if TYPE_CHECKING:
    import argparse

NAME = "measure"
HELP = "measure pole sets on the 4-D box: held and caught fractions, reaches, peak |u|, arm travel, settling"
EPILOG = """examples:
  ripjax measure --poles C2 --out measures/c2
  ripjax measure --poles C2 --poles optimized:caught --u-max 10 --out measures/c2_vs_caught
writes measures.json (everything, per pole set), measures.csv (one row per pole set), run.json and
params.toml.  held: MP < pi over t_f; caught: held and back home at t_f (|x1 - x1_ref| <= 0.1 rad,
|x2| <= 0.05 rad, |x3|, |x4| <= 0.5 rad/s).  A reach printed as ">= 3.142 (the searched limit)" did not
fail anywhere on the searched range.
With --rig (e.g. --rig default --plants 16): the robust measures of ripjax.rig_measures instead, per
pole set: the caught fraction on the rig, mean / worst / 10 % quantile over --plants plants drawn within
the profile's tolerance around the nominal plant (--params, --plant-seed), on the nominal plant, and on
the ideal loop (same voltage limit), over --n-validation Sobol states; measures.json and measures.csv."""

RIG_CSV_COLUMNS = ["controller", "poles", "caught_mean", "caught_worst", "caught_q10", "caught_nominal_rig",
                   "caught_ideal", "held_ideal", "plants", "plant_seed", "n_states"]

CSV_COLUMNS = ["controller", "poles", "held", "caught", "reach_x2_held_rad", "reach_x2_caught_rad",
               "reach_x1_held_rad", "reach_x1_caught_rad", "peak_u_p50_V", "peak_u_p90_V", "arm_travel_p90_rad",
               "settling_p50_s", "settling_p90_s"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_poles(p, default="C2")
    p.add_argument("--n-validation", type=integer(1), default=2**14,
                   help="validation states (scrambled Sobol, seed 0, over the default box; default 16384)")
    p.add_argument("--arm-limit", type=positive_float, default=None, metavar="RAD",
                   help="a start whose arm travels farther (max |x1| > RAD) is not caught (default: none)")
    p.add_argument("--reach-resolution", type=positive_float, default=1e-3, metavar="RAD", action=Given,
                   help="grid spacing of the axis reaches (default 0.001)")
    add_rig(p, "measures.json then holds the robust measures (ripjax.rig_measures)")
    add_plants(p, 16)
    add_run_options(p)


def _pct(d, q):
    return "" if not d else f"{d[q]:.4g}"


def run(args: argparse.Namespace) -> int:
    from ..poles import format_poles
    from ..search.problem import format_reach, measures

    params = load_params(args)
    controllers = pole_sets(args.poles or ["C2"], args)
    check_steps(args)
    refuse_without_rig(args, "plants", "plant_seed")
    rig = load_rig_option(args)
    if rig is None:
        check_runs(f"--n-validation {args.n_validation}", args.n_validation)
    else:
        check_runs(f"--plants {args.plants} x --n-validation {args.n_validation}", args.plants * args.n_validation)
    if rig is not None:
        for dest, what in (("arm_limit", "--arm-limit"), ("reach_resolution", "--reach-resolution")):
            if getattr(args, dest) is not None and (dest == "arm_limit" or given(args, dest)):
                raise CLIError(f"{what} does not apply with --rig (the robust measures are caught fractions only)")
    check_out_folder(args.out, args.force)
    note_limits(controllers, args.u_max if rig is None else rig_u_max(rig))
    K = gains(controllers, params)
    if rig is not None:
        return _run_rig(args, params, controllers, K, rig)
    from .feedback import stage

    results = {}
    for i, c in enumerate(controllers):
        with stage(args, f"measure: {c.label} ({i + 1} of {len(controllers)}): held and caught on "
                         f"{args.n_validation} states, reaches, settling{' (compiles first)' if i == 0 else ''}"):
            results[c.label] = {"poles": format_poles(c.poles), **measures(
                K[c.label], u_max=args.u_max, params=params, n_validation=args.n_validation, t_final=args.t_final,
                dt=args.dt, reach_resolution=args.reach_resolution, arm_limit=args.arm_limit)}
    settings = {"u_max": args.u_max, "t_final": args.t_final, "dt": args.dt, "n_validation": args.n_validation,
                "arm_limit": args.arm_limit, "reach_resolution": args.reach_resolution}
    import json

    with OutputFolder(args.out, args.force) as out:
        out.path("measures.json").write_text(json.dumps(results, indent=2) + "\n")
        rows = []
        for label, m in results.items():
            rows.append([label, m["poles"], f"{m['held']:.6f}", f"{m['caught']:.6f}", f"{m['reach_x2_held']:.6f}",
                         f"{m['reach_x2_caught']:.6f}", f"{m['reach_x1_held']:.6f}", f"{m['reach_x1_caught']:.6f}",
                         _pct(m["peak_u_V"], "p50"), _pct(m["peak_u_V"], "p90"), _pct(m["arm_travel_rad"], "p90"),
                         _pct(m["settling_time_s"], "p50"), _pct(m["settling_time_s"], "p90")])
        write_csv(out.path("measures.csv"), CSV_COLUMNS, rows)
        record(out, args, params, settings, controllers, K, files=["measures.json", "measures.csv"], results=results)
    if not args.quiet:
        for label, m in results.items():
            st, pu, at = m["settling_time_s"], m["peak_u_V"], m["arm_travel_rad"]
            print(f"{label}: held {m['held']:.3f}, caught {m['caught']:.3f} of {m['n_validation']} starts")
            print(f"  x2 reach: held {format_reach(m['reach_x2_held'], m['reach_limit_x2'])}, caught "
                  f"{format_reach(m['reach_x2_caught'], m['reach_limit_x2'])} rad; x1 reach: held "
                  f"{format_reach(m['reach_x1_held'], m['reach_limit_x1'])}, caught "
                  f"{format_reach(m['reach_x1_caught'], m['reach_limit_x1'])} rad")
            if st:
                print(f"  caught starts: peak |u| p50 {pu['p50']:.2f} / p90 {pu['p90']:.2f} V, arm travel p90 "
                      f"{at['p90']:.2f} rad, 2 % settling p50 {st['p50']:.2f} / p90 {st['p90']:.2f} s")
        print(f"wrote measures.json, measures.csv, run.json, params.toml to {args.out}")
    return 0


def _run_rig(args, params, controllers, K, rig) -> int:
    """measure --rig: ripjax.search.rig_measures.rig_measures per pole set."""
    import json

    from ..poles import format_poles
    from ..search.rig_measures import rig_measures
    from .feedback import stage

    results = {}
    for i, c in enumerate(controllers):
        with stage(args, f"measure --rig: {c.label} ({i + 1} of {len(controllers)}): {args.plants} plants x "
                         f"{args.n_validation} states{' (compiles first)' if i == 0 else ''}"):
            m = rig_measures(K[c.label], rig, M=args.plants, seed=args.plant_seed, n_states=args.n_validation,
                             t_final=args.t_final, dt=args.dt, params=params)
        results[c.label] = json_safe({"poles": format_poles(c.poles), **m, "rig": rig_record(rig)})
    settings = {"loop": "rig", "rig": rig_record(rig), "u_max": rig_u_max(rig), "t_final": args.t_final,
                "dt": args.dt, "n_validation": args.n_validation, "plants": args.plants, "plant_seed": args.plant_seed}
    with OutputFolder(args.out, args.force) as out:
        out.path("measures.json").write_text(json.dumps(results, indent=2) + "\n")
        rows = [[label, m["poles"], *(f"{m[k]:.6f}" for k in RIG_CSV_COLUMNS[2:8]), m["M"], m["seed"], m["n_states"]]
                for label, m in results.items()]
        write_csv(out.path("measures.csv"), RIG_CSV_COLUMNS, rows)
        record(out, args, params, settings, controllers, K, files=["measures.json", "measures.csv"], results=results)
    if not args.quiet:
        from .simulate import rig_title

        print(f"{rig_title(rig)}; {args.plants} plants within ±{100 * rig.tolerance:g} % (seed {args.plant_seed})")
        for label, m in results.items():
            print(f"{label}: caught on the rig: mean {m['caught_mean']:.3f}, worst plant {m['caught_worst']:.3f}, "
                  f"10 % quantile {m['caught_q10']:.3f}; nominal plant {m['caught_nominal_rig']:.3f}; ideal loop "
                  f"{m['caught_ideal']:.3f} (held {m['held_ideal']:.3f}) of {m['n_states']} starts")
        print(f"wrote measures.json, measures.csv, run.json, params.toml to {args.out}")
    return 0
