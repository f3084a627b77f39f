"""Optimise the poles to *catch* the pendulum from more of the box; compare with C1, C2 and zeroth-order search.

    python experiments/optimize_poles.py [--out results] [--steps 120] [--lr 0.05] [--evaluations 305] [--quick]

For each setting (``caught``: the paper's loop; ``caught_u_max_10``: |u| <= 10 V), objective "caught"
(held and settled at t_f = 5 s, :mod:`ripjax.metrics`):
1. the gradient search (ripjax.search.gradient, init C2, Adam, forward mode), wall-clock T;
2. CMA-ES and random search over the same theta space, box, training states and hard objective, each
   for T seconds;
3. the measures of every pole set (held and caught fractions on 2^14 Sobol states, reaches for both
   criteria, peak voltage, arm travel and settling time of the caught starts), including the
   MP-optimal sets of the previous round (``unsaturated``, ``u_max_10``), re-measured here;
4. an independent check of the gradient winner: the states nearest its caught/not-caught boundary
   re-simulated with scipy's DOP853 (rtol = atol = 1e-10) on the numpy reference model, verdicts compared;
5. (issue 22) the hybrid search (:mod:`ripjax.search.hybrid`: 60 minibatch Adam steps, then CMA-ES from
   the best) from C2 on the same training states, for ``--evaluations`` evaluation equivalents (default
   305, the count CMA-ES got in step 2's wall-clock), its DOP853 check and a response figure
   (``response_hybrid_<setting>.png``).  The shipped ``caught`` / ``caught_u_max_10`` entries are the
   hybrid's (the gradient does most of its improvement: ``gradient_share``).
Writes ``results/optimized_poles.json`` (``python scripts/package_data.py`` copies it into the package),
``results/search/*.json`` (full histories), the table ``results/search/table.md`` and the figures in
``results/search/``.  Each finished piece is kept on disk and skipped when the script is run again, so
an interrupted run loses nothing finished.

Precision: float32 (chosen here, explicitly) for the searches and the measures, as a GPU user would
run them; ``--float64`` for double precision.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import jax

PREVIOUS = Path(__file__).resolve().parents[1] / "results" / "search"
"""Where the previous round's MP-optimal runs are stored (``unsaturated_gradient.json``, ``u_max_10_gradient.json``)."""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="results")
    ap.add_argument("--steps", type=int, default=120)
    ap.add_argument("--lr", type=float, default=0.05)
    ap.add_argument("--n-train", type=int, default=1024)
    ap.add_argument("--n-verify", type=int, default=40)
    ap.add_argument("--settings", nargs="+", default=["caught", "caught_u_max_10"])
    ap.add_argument("--evaluations", type=int, default=305, help="the hybrid's budget (evaluation equivalents)")
    ap.add_argument("--figures", action="store_true", help="re-make the comparison figures (default: when missing)")
    ap.add_argument("--quick", action="store_true", help="tiny sizes, to check the pipeline")
    ap.add_argument("--float64", action="store_true")
    args = ap.parse_args(argv)
    jax.config.update("jax_enable_x64", bool(args.float64))

    import numpy as np

    from ripjax.sharding import use_all_cpu_cores

    use_all_cpu_cores()  # this script is an entry point: one JAX CPU device per core

    import ripjax
    from ripjax.paper.experiments import paper_gains
    from ripjax.search.baselines import run_baseline
    from ripjax.search.checkpoint import write_json_atomic
    from ripjax.search.gradient import SearchSettings, checkpoint_path, run_search
    from ripjax.search.hybrid import run_hybrid
    from ripjax.search.measures import search_figure_measures
    from ripjax.search.problem import measures
    from ripjax.search.verify import verify_boundary
    from ripjax.viz.search_figures import make_figures, write_table

    out = Path(args.out)
    sdir = out / "search"
    sdir.mkdir(parents=True, exist_ok=True)
    u_of = {"caught": None, "caught_u_max_10": 10.0}
    steps, n_train, n_val = args.steps, args.n_train, 2**14
    if args.quick:
        steps, n_train, n_val = 4, 64, 256

    def cached(path, make, *a, **kw):
        path = Path(path)
        if path.exists():
            return json.loads(path.read_text())
        t0 = time.time()
        data = make(*a, **kw)
        data["elapsed_s"] = time.time() - t0
        write_json_atomic(path, data)
        return data

    gains = paper_gains()

    def paper_entry(cname, u_max, n_val):
        return {"method": f"paper {cname}", "K": np.asarray(gains[cname], float).tolist(),
                "poles": [[p.real, p.imag] for p in getattr(ripjax, cname)], "u_max": u_max,
                "measures": measures(gains[cname], u_max=u_max, n_validation=n_val)}

    summary = {}
    for name in args.settings:
        u_max = u_of[name]
        s = SearchSettings(init="C2", objective="caught", u_max=u_max, steps=steps, lr=args.lr, n_train=n_train,
                           n_validation=n_val, eval_every=5)
        print(f"== {name}: gradient search ({steps} steps)", flush=True)
        gpath = sdir / f"{name}_gradient.json"
        if not gpath.exists():
            run_search(s, gpath, resume=checkpoint_path(gpath).exists(), progress=True)
            checkpoint_path(gpath).unlink(missing_ok=True)
        grad = json.loads(gpath.read_text())
        budget = grad["wall_s"]
        runs = {"gradient": grad}
        for method in ("cmaes", "random"):
            print(f"== {name}: {method} for {budget:.0f} s", flush=True)
            runs[method] = cached(sdir / f"{name}_{method}.json", run_baseline, method, s, budget, progress=True)
        for cname in ("C1", "C2"):
            runs[cname] = cached(sdir / f"{name}_{cname}.json", paper_entry, cname, u_max, n_val)
        print(f"== {name}: DOP853 check of the gradient winner", flush=True)
        n_verify = 4 if args.quick else args.n_verify
        runs["verification"] = cached(sdir / f"{name}_verification.json", verify_boundary, grad["K"], u_max,
                                      n=n_verify, criterion="caught")
        # the MP-optimal set of the previous round for the same voltage limit, re-measured
        old = {None: "unsaturated", 10.0: "u_max_10"}[u_max]
        old_run = json.loads((PREVIOUS / f"{old}_gradient.json").read_text())
        def remeasure(run, u_max):
            return {"method": "MP-optimal (previous round)", "K": run["K"], "poles": run["poles"], "u_max": u_max,
                    "measures": measures(np.asarray(run["K"]), u_max=u_max, n_validation=n_val)}

        runs["mp_optimal"] = cached(sdir / f"{name}_mp_optimal.json", remeasure, old_run, u_max)
        evaluations = 40 if args.quick else args.evaluations
        print(f"== {name}: hybrid search ({evaluations} evaluation equivalents)", flush=True)
        runs["hybrid"] = cached(sdir / f"{name}_hybrid.json", run_hybrid, s, evaluations=evaluations, progress=True)
        runs["hybrid_verification"] = cached(sdir / f"{name}_hybrid_verification.json", verify_boundary,
                                             runs["hybrid"]["K"], u_max, n=n_verify, criterion="caught")
        response_figure(runs, u_max, sdir / f"response_hybrid_{name}.png")
        summary[name] = runs

    result = {}
    for name, runs in summary.items():
        g = runs["hybrid"]
        result[name] = {"poles": g["poles"], "K": g["K"], "u_max": g["u_max"], "objective": "caught",
                        **g["measures"], "evaluations": g["evaluations"], "evals": g["evals"],
                        "gradient_steps": g["gradient_steps"], "gradient_evals": g["gradient_evals"],
                        "gradient_share": g["gradient_share"], "wall_s": g["wall_s"], "method": g["method"],
                        "verification": {k: v for k, v in runs["hybrid_verification"].items() if k != "cases"},
                        "command": f"python experiments/optimize_poles.py --evaluations {args.evaluations}"}
        old = {None: "unsaturated", 10.0: "u_max_10"}[g["u_max"]]
        m = runs["mp_optimal"]
        result[old] = {"poles": m["poles"], "K": m["K"], "u_max": m["u_max"], "objective": "held", **m["measures"],
                       "method": "gradient (Adam, forward mode), objective held (MP < pi), previous round",
                       "command": "python experiments/optimize_poles.py (previous round: results/search/"
                                  f"{old}_gradient.json)"}
    if set(summary) == set(u_of) and not args.quick:
        # the other experiments' entries (rig_robust, the full model's, ...) are kept: only these are replaced
        path = out / "optimized_poles.json"
        kept = json.loads(path.read_text()) if path.exists() else {}
        write_json_atomic(path, {**kept, **result})
        print(f"wrote {out / 'optimized_poles.json'}; python scripts/package_data.py copies it into the package")
    table = write_table(summary, sdir / "table.md") + "".join(hybrid_row(name, runs) for name, runs in summary.items())
    (sdir / "table.md").write_text(table)
    print(table)
    if args.figures or not all((sdir / f"training_{name}.png").exists() for name in summary):
        make_figures(summary, search_figure_measures(summary), sdir)  # the search layer computes, viz draws
        print(f"figures in {sdir}")
    return 0


def hybrid_row(name, runs) -> str:
    """The hybrid's line of ``table.md`` (the columns of ``ripjax.viz.search_figures.write_table``)."""
    from ripjax.poles import format_poles
    from ripjax.viz.search_figures import setting_title

    r = runs["hybrid"]
    m = r["measures"]

    def reach(axis, crit):
        v, lim = m[f"reach_{axis}_{crit}"], m[f"reach_limit_{axis}"]
        return f"≥ {v:.2f}" if v >= lim - 1e-9 else f"{v:.3f}"

    poles = format_poles([complex(a, b) for a, b in r["poles"]], compact=True)
    cells = [setting_title(name, r["u_max"]), f"hybrid (gradient {r['gradient_steps']} steps, then CMA-ES; "
             f"{r['evals']:.0f} evaluations)", poles, f"{m['held']:.3f}", f"{m['caught']:.3f}",
             f"{reach('x2', 'held')} / {reach('x2', 'caught')}", f"{reach('x1', 'held')} / {reach('x1', 'caught')}",
             f"{m['peak_u_V']['p90']:.1f}", f"{m['arm_travel_rad']['p90']:.2f}",
             f"{m['settling_time_s']['p50']:.2f} / {m['settling_time_s']['p90']:.2f}", f"{r['wall_s']:.0f}"]
    return "| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |\n"


def response_figure(runs, u_max, path) -> None:
    """x2(t), x1(t) and u(t) of C2 and the hybrid's design from three starts on the x2 axis (one beyond C2's
    reach); a fallen run is drawn up to its fall (|x2| = pi) only."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from ripjax.trajectory import simulate

    starts = [0.4, 0.8, 1.1]
    fig, axes = plt.subplots(3, 1, figsize=(7.5, 7.0), dpi=120, sharex=True)
    for key, color in (("C2", "tab:gray"), ("hybrid", "tab:red")):
        K = np.asarray(runs[key]["K"], float)
        for d, ls in zip(starts, ("-", "--", ":"), strict=True):
            tr = simulate(K, [0.0, d, 0.0, 0.0], u_max=u_max)
            t, x, u = (np.asarray(v) for v in (tr.t, tr.x, tr.u))
            fell = float(np.asarray(tr.event_time))
            keep = t <= fell if np.isfinite(fell) else np.ones_like(t, bool)
            label = f"{key}, x2(0) = {d}" + (f" (fell at {fell:.2f} s)" if np.isfinite(fell) else "")
            axes[0].plot(t[keep], x[keep, 1], color=color, ls=ls, label=label)
            axes[1].plot(t[keep], x[keep, 0], color=color, ls=ls)
            axes[2].plot(t[keep], u[keep], color=color, ls=ls)
    for ax, name in zip(axes, ("x2 (pendulum) [rad]", "x1 (arm) [rad]", "u [V]"), strict=True):
        ax.set_ylabel(name)
        ax.grid(alpha=0.3)
    axes[2].set_xlabel("t [s]")
    limit = "no voltage limit" if u_max is None else f"|u| <= {u_max:g} V"
    axes[0].set_title(f"C2 and the hybrid's design ({limit}), starts on the x2 axis; fallen runs end at the fall",
                      fontsize=9)
    axes[0].legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
