"""``ripjax identify``: fit the plant to a rig's logs (issue 21; docs/identify.md)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from .options import CLIError, add_out, add_params, as_input_error, integer, load_params, positive_float
from .output import OutputFolder, check_out_folder, record, save_figure

if TYPE_CHECKING:
    import argparse


NAME = "identify"
HELP = "fit the plant's parameters to logs of a rig (Levenberg-Marquardt through the simulator)"
EPILOG = """examples:
  ripjax excite --params qube-servo-2 --out runs/experiment.csv
  ripjax identify examples/identify/srv02_log.csv.gz --params examples/identify/template.toml \\
      --counts-per-rev 4096 --out runs/my_srv02
  ripjax identify run1.csv run2.csv --params my_rig.toml --counts-per-rev 2048 --fit Km,Be,Bp --out runs/fit
  ripjax optimize --rig srv02-rotpen --params runs/my_srv02/params.toml --tolerance runs/my_srv02/tolerance.toml \\
      --method cmaes --evaluations 41 --out runs/robust_on_mine.json

Logs: CSV with the header t,u,x1,x2 (s, V held over the sample that starts at t, rad as the encoders read them:
x2 = 0 upright, pi hanging), '#' comment lines, times uniform or not; .gz files are read too. Several logs
(experiments) are fitted jointly. --counts-per-rev N: x1 and x2 are encoder counts.
The fit (ripjax.identify.fit): the simulated angles (input held per sample, RK4) against the measured ones,
multiple shooting over segments of --segment seconds with each segment's start estimated, Levenberg-Marquardt
on jax.jacfwd residuals. It works in the identifiable combinations a = m L r, c = Je + m r^2, m g L, Km, Be,
Kf, Bp, ... (m and g stay at the template: the logs fix every torque constant only up to one common scale).
writes params.toml (the fitted plant: --params), fit.json (estimates, standard errors, correlations, RMS
residual per log, iterations, wall-clock), fit.png (measured vs simulated angles and residuals per log),
tolerance.toml (3-sigma plant tolerances for optimize --rig ... --tolerance) and run.json. A fit that does not
converge writes nothing (exit 2)."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("logs", nargs="*", metavar="LOG", help="log files (CSV: t,u,x1,x2; .csv.gz too); one or more")
    add_params(p)
    p.add_argument("--fit", metavar="KEYS", default=None,
                   help="comma-separated raw parameters to free (default: all of the template's model keys "
                        "except g); m, r, L, Je are fitted as the combinations a, c, m g L")
    p.add_argument("--counts-per-rev", type=integer(1), default=None, metavar="N",
                   help="the logs' angles are encoder counts of N per revolution (default: radians)")
    p.add_argument("--segment", type=positive_float, default=1.0, metavar="S",
                   help="multiple-shooting segment length in s (default 1)")
    p.add_argument("--max-iter", type=integer(1, 10000), default=60, metavar="N",
                   help="at most N Levenberg-Marquardt iterations (default 60); not converged: nothing is written")
    add_out(p, "fitted plant")
    p.add_argument("--quiet", action="store_true", help="no progress or summary")
    p.add_argument("--progress", action="store_true", help="show the iterations on stderr even when it is not a "
                   "terminal")


def parse_fit_keys(text: str | None) -> list[str] | None:
    if text is None:
        return None
    keys = [k.strip() for k in str(text).split(",")]
    if not all(keys):
        raise CLIError(f"--fit must be comma-separated parameter names, got {text!r}")
    return keys


def run(args: argparse.Namespace) -> int:
    import json

    from ..identify import read_log
    from ..identify.coords import coordinates
    from ..identify.fit import FitSettings, fit, make_problem
    from ..identify.tolerance import tolerance_table, tolerance_toml
    from ..viz.identify_plots import plot_fit
    from .feedback import note

    if not args.logs:
        raise CLIError("give one or more LOG files (CSV: t,u,x1,x2; docs/identify.md)")
    keys = parse_fit_keys(args.fit)
    check_out_folder(args.out, args.force)
    template = load_params(args)
    with as_input_error():
        coordinates(template, keys)  # an unknown key before reading the logs
        logs = [read_log(path, counts_per_rev=args.counts_per_rev) for path in args.logs]
        settings = FitSettings(segment_s=args.segment, max_iter=args.max_iter)
        problem = make_problem(logs, template, keys, settings)
    note(args, f"identify: {len(problem.coords.names)} combinations ({', '.join(problem.coords.names)}) and "
               f"{problem.H.shape[0]} segment starts from {sum(g.n for g in logs)} samples of {len(logs)} log(s); "
               "the first iteration compiles")
    with as_input_error():
        result = fit(logs, template, keys, settings, problem=problem,
                     progress=lambda i, c, lam: note(args, f"  iteration {i}: cost {c:.6g} rad^2, damping {lam:.2g}"))
    table = tolerance_table(result)
    fit_record = _fit_record(result, logs, settings, template, args.counts_per_rev)
    run_settings = {"logs": [str(p) for p in args.logs], "fit": list(result.names), "segment_s": args.segment,
                    "max_iter": args.max_iter, "counts_per_rev": args.counts_per_rev}
    files = ["fit.json", "fit.png", "tolerance.toml"]
    with OutputFolder(args.out, args.force) as out:
        out.path("fit.json").write_text(json.dumps(_finite(fit_record), indent=2) + "\n")
        header = (f"plant tolerances (3 standard errors of the fit, ripjax.identify.tolerance) of {args.out}\n"
                  "use: ripjax optimize --rig PROFILE --params <this folder>/params.toml --tolerance <this file>")
        out.path("tolerance.toml").write_text(tolerance_toml(table, header=header))
        fig = plot_fit(logs, result.simulated, title=f"identify: {len(logs)} log(s), residual σ = "
                                                      f"{1e3 * result.sigma:.3g} mrad")
        save_figure(fig, out.path("fit.png"), args, run_settings)
        record(out, args, result.params, run_settings, files=files,
               results={"residual_sigma_rad": result.sigma, "iterations": result.iterations,
                        "wall_s": result.wall_s})
    if not args.quiet:
        _print_summary(result, args.out, len(files) + 2)
    return 0


def _fit_record(result, logs, settings, template, counts_per_rev) -> dict:
    """fit.json: the estimates and their standard errors (``b`` derived from ``m g L``), the correlations,
    the fitted plant, the residuals per log, the iterations and the settings."""
    import numpy as np

    b_se = None
    if "mgL" in result.names:
        i = result.names.index("mgL")
        b_se = 2 * result.combinations["b"] * float(result.se[i]) / float(result.estimate[i])
    return {
        "estimates": result.table(),
        "derived": {"b": {"estimate": result.combinations["b"], "se": b_se,
                          "how": "b = 4/3 m L^2 = 4 (m g L)^2 / (3 m g^2): the uniform rod ties it to m g L and m"}}
        if "mgL" in result.names else {},
        "correlation": {"names": list(result.names), "matrix": np.round(result.corr, 6).tolist()},
        "fixed": result.fixed,
        "clipped_to_zero": result.clipped,
        "params": result.params.to_dict(),
        "raw_se": result.raw_se,
        "combinations": result.combinations,
        "residual_sigma_rad": result.sigma,
        "rms_per_log": [{"log": str(g.name), "samples": g.n, "duration_s": g.duration, **r}
                        for g, r in zip(logs, result.rms, strict=True)],
        "iterations": result.iterations,
        "converged": result.converged,
        "wall_s": result.wall_s,
        "cost_history": result.history,
        "n_residuals": result.n_residuals,
        "n_unknowns": result.n_unknowns,
        "segments": result.segments,
        "settings": settings._asdict(),
        "method": "Levenberg-Marquardt on jax.jacfwd residuals, multiple shooting (ripjax.identify.fit)",
        "template": template.to_dict(),
        "counts_per_rev": counts_per_rev,
    }


def _print_summary(result, out, n_files: int) -> None:
    """The estimates with their standard errors, the residual and what was written (stdout)."""
    for n, v, s in zip(result.names, result.estimate, result.se, strict=True):
        rel = f" ({100 * s / abs(v):.2g} %)" if v else ""
        print(f"{n:>10} = {v:.6g} ± {s:.2g}{rel}")
    print(f"residual σ = {1e3 * result.sigma:.3g} mrad after {result.iterations} iterations "
          f"({result.wall_s:.1f} s); fixed at the template: {', '.join(result.fixed)}")
    print(f"wrote {n_files} files to {out}")


def _finite(obj):
    from .options import json_safe

    return json_safe(obj)
