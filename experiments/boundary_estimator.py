"""Issue 22: the boundary-integral gradient estimator (:mod:`ripjax.search.boundary`) next to the sigmoid
surrogate and theta-smoothing, and a small search with it.

    nice -n 19 python experiments/boundary_estimator.py --study     # bias / variance at the stuck point and C2
    nice -n 19 python experiments/boundary_estimator.py --search    # Adam on theta with the estimator, from C2
    nice -n 19 python experiments/boundary_estimator.py --driver --seed S --steps 40  # the same through run_gradient
    nice -n 19 python experiments/boundary_estimator.py --bracket-check  # 10 against 20 halvings, 16 against 64 points
    nice -n 19 python experiments/boundary_estimator.py --line-seeds  # the stuck point on three more line sets
    nice -n 19 python experiments/boundary_estimator.py --report    # tables and figure from the study's JSON

``--study``: at the two designs of ``experiments/gradient_vs_cma.py --estimators`` (the stuck point
(-2, -47, -2 +/- 1.2j) and C2), along the same five unit directions (the four theta axes and the direction
towards CMA-ES's optimum), on the ideal loop (caught, no limit, t_f = 5 s, float32): the boundary estimate on
``--lines`` lines (seed 1) of ``--grid`` points and ``--bisect`` halvings, its standard error over lines
(per-line projections), its rollouts; central differences of the hard caught fraction on 2^14 held-out
Sobol states (seed 5, the other study's set; standard errors over the states) at h = 0.04 and 0.01; and
central differences of the exact lengths inside on the *same* lines (common random numbers: what the
estimator estimates, without its sampling noise) at h = 1e-3 along every direction, and at h = 0.01 and
0.04 towards CMA-ES (does the slope depend on the scale?).  The other estimators' numbers are read from
``results/search/gradient_estimators.json`` (same points, directions and held-out differences).
Writes ``results/search/boundary_estimator.json``; ``--report`` turns it into ``boundary_estimator.md`` (the
tables) and ``boundary_estimator.png``.

``--search``: Adam (lr ``--lr``) on theta with the boundary gradient, fresh lines every step (Sobol
seed 1000 seed + 100 + step; 64 lines of 8 points, 12 halvings by default), from C2, ``--steps`` steps;
every ``--score-every`` steps the caught fraction on 2^14 held-out Sobol states (seed 0; its first 2048
are the held-out set of ``results/search/gradient_vs_cma.md``, reported apart); the cost in rollouts and
in evaluation equivalents of 256 training states (that table's unit: CMA-ES and the hybrid got 121; the
last iterate within ``--mark-evaluations`` is scored too).  Writes
``results/search/boundary_search_seed<seed>.json``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SDIR = ROOT / "results" / "search"
STUCK = [-2.0, -47.0, -2.0 + 1.2j, -2.0 - 1.2j]
CMA = [-2.506, -49.58, -1.478 + 0.679j, -1.478 - 0.679j]


def _machine() -> str:
    return f"{platform.machine()}, {os.cpu_count()} cores shared, load {os.getloadavg()[0]:.1f} at the start"


def _write(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def _directions(np, poles_to_theta):
    d = poles_to_theta(CMA) - poles_to_theta(STUCK)
    dirs = {f"x_theta{i + 1}": np.eye(4)[i] for i in range(4)}
    dirs["towards CMA-ES"] = d / np.linalg.norm(d)
    return dirs


def study(args):
    import jax.numpy as jnp
    import numpy as np

    import ripjax
    from ripjax.metrics import verdicts
    from ripjax.search.boundary import boundary_estimate, line_lengths, make_lines
    from ripjax.search.ideal import gain_from_theta
    from ripjax.search.problem import sobol_states
    from ripjax.search.settings import SearchSettings
    from ripjax.search.space import poles_to_theta

    s = SearchSettings()
    dirs = _directions(np, poles_to_theta)
    V = sobol_states(2**14, s.region, seed=5)

    def caught(t):  # per held-out state, so the difference quotient has a standard error
        return verdicts(gain_from_theta(jnp.asarray(t, jnp.float32)), V, t_final=s.t_final, dt=s.dt).caught
    old = json.loads((SDIR / "gradient_estimators.json").read_text())["points"]
    res = {"command": f"nice -n 19 python experiments/boundary_estimator.py --study --lines {args.lines} --grid "
                      f"{args.grid} --bisect {args.bisect}", "machine": _machine(), "precision": "float32",
           "settings": "ideal loop, caught, no limit, t_f 5 s", "lines": args.lines, "grid": args.grid,
           "bisect": args.bisect, "line_seed": 1, "points": {}}
    for pname, poles, old_name in (("stuck", STUCK, "stuck (-2, -47, -2\u00b11.2j)"), ("C2", ripjax.C2, "C2")):
        t = poles_to_theta(poles)
        t0 = time.perf_counter()
        e = boundary_estimate(t, s, n_lines=args.lines, m_grid=args.grid, n_bisect=args.bisect, seed=1)
        est_s = time.perf_counter() - t0
        pt = {"boundary": {}, "boundary_value": e.value, "grid_fraction": e.grid_fraction,
              "n_crossings": e.n_crossings, "n_dropped": e.n_dropped, "n_discontinuous": e.n_discontinuous,
              "active_terms": np.bincount(e.crossings["active"], minlength=3).tolist(), "rollouts": e.rollouts,
              "wall_s_first_call": est_s, "grad": e.grad.tolist(), "se": e.se.tolist()}
        for dn, u in dirs.items():
            p = e.line_grads @ u
            pt["boundary"][dn] = {"value": float(p.mean()), "se": float(p.std(ddof=1) / np.sqrt(p.size))}
        print(pname, "boundary", {k: (round(v["value"], 4), round(v["se"], 4)) for k, v in pt["boundary"].items()},
              "crossings", e.n_crossings, "dropped", e.n_dropped, "discontinuous", e.n_discontinuous,
              "rollouts", e.rollouts, f"{est_s:.1f} s", flush=True)
        lines = make_lines(args.lines, 1)
        h_l = 1e-3
        pt["fd_same_lines"] = {"h": h_l, "values": {}, "towards CMA-ES at larger h": {}}

        def same_lines(h, u, t=t, lines=lines):
            lp = line_lengths(t + h * u, s, lines, m_grid=args.grid, n_bisect=args.bisect)
            lm = line_lengths(t - h * u, s, lines, m_grid=args.grid, n_bisect=args.bisect)
            d = (lp[0] - lm[0]) / (2 * h)
            return {"value": float(d.mean()), "se": float(d.std(ddof=1) / np.sqrt(d.size)),
                    "crossings_plus_minus": [int(lp[1].size), int(lm[1].size)]}

        for dn, u in dirs.items():
            pt["fd_same_lines"]["values"][dn] = same_lines(h_l, u)
        for h in (0.01, 0.04):
            pt["fd_same_lines"]["towards CMA-ES at larger h"][str(h)] = same_lines(h, dirs["towards CMA-ES"])
        print(pname, "fd same lines", {k: round(v["value"], 4) for k, v in pt["fd_same_lines"]["values"].items()},
              pt["fd_same_lines"]["towards CMA-ES at larger h"], flush=True)
        pt["fd_hard_2^14"] = {}
        for h in args.fd_h:
            vals = {}
            for dn, u in dirs.items():
                d = (caught(t + h * u).astype(float) - caught(t - h * u)) / (2 * h)
                vals[dn] = {"value": float(d.mean()), "se": float(d.std(ddof=1) / np.sqrt(d.size))}
            pt["fd_hard_2^14"][str(h)] = vals
            print(pname, f"fd hard 2^14 h={h}", {k: (round(v["value"], 4), round(v["se"], 4)) for k, v in vals.items()},
                  flush=True)
        if old_name in old:  # the other study's differences, same set and step (h = 0.04): the same numbers?
            pt["fd_hard_2^14_gradient_estimators_json"] = old[old_name]["fd_hard_2^14"]
        pt["other_estimators"] = old.get(old_name, {}).get("estimates", {})
        res["points"][pname] = pt
    _write(SDIR / "boundary_estimator.json", json.dumps(res, indent=1))
    print(f"wrote {SDIR / 'boundary_estimator.json'}")


def bracket_check(args):
    """The same crossings after 10 and after 20 halvings at the stuck point (64 lines, seed 1): how far ``g``
    is from linear across the bracket, and how much the ratio ``dt/dtheta`` moves; and 128 lines with 16
    against 64 grid points (crossing pairs missed inside one interval?)."""
    import numpy as np

    from ripjax.search.boundary import boundary_estimate
    from ripjax.search.settings import SearchSettings
    from ripjax.search.space import poles_to_theta

    s, t = SearchSettings(), poles_to_theta(STUCK)
    out = {"command": "nice -n 19 python experiments/boundary_estimator.py --bracket-check", "machine": _machine(),
           "precision": "float32", "point": "stuck", "lines": 64, "grid": 16}
    est = {nb: boundary_estimate(t, s, n_lines=64, m_grid=16, n_bisect=nb, seed=1) for nb in (10, 20)}
    a, b = est[10].crossings, est[20].crossings
    assert np.array_equal(a["line"], b["line"])
    rel = np.linalg.norm(a["dt_dtheta"] - b["dt_dtheta"], axis=1) / np.linalg.norm(b["dt_dtheta"], axis=1)
    for nb, e in est.items():
        c = e.crossings
        w = (1 / 15) / 2**nb
        out[f"bisect_{nb}"] = {"bracket": w, "n_crossings": e.n_crossings, "n_discontinuous": e.n_discontinuous,
                               "sign_of_g_t_against_s": int(np.sum(np.sign(c["g_t"]) != c["s"])),
                               "median_jump_over_g_t_times_bracket":
                                   float(np.median(c["jump"] / (np.abs(c["g_t"]) * w))),
                               "median_abs_g_t": float(np.median(np.abs(c["g_t"]))), "grad": e.grad.tolist(),
                               "active_terms": np.bincount(c["active"], minlength=3).tolist()}
    # missed crossing pairs: the same 128 lines with 16 and with 64 grid points
    grids = {m: boundary_estimate(t, s, n_lines=128, m_grid=m, n_bisect=20, seed=1) for m in (16, 64)}
    out["grid_16_against_64_on_128_lines"] = {str(m): {"n_crossings": e.n_crossings, "grad": e.grad.tolist(),
                                                       "value": e.value} for m, e in grids.items()}
    ok = np.isfinite(rel)
    out["dt_dtheta_relative_change_10_to_20"] = {"median": float(np.median(rel[ok])),
                                                 "p90": float(np.quantile(rel[ok], 0.9)), "max": float(rel[ok].max()),
                                                 "not_finite_at_10": int(np.sum(~ok))}
    _write(SDIR / "boundary_bracket_check.json", json.dumps(out, indent=1))
    print(json.dumps(out, indent=1))


def line_seeds(args):
    """The boundary estimate at the stuck point on other line sets (seeds 2, 3, 4; ``--lines`` lines each):
    is the gap to the held-out central differences the lines' sampling or a bias?"""
    import numpy as np

    from ripjax.search.boundary import boundary_estimate
    from ripjax.search.settings import SearchSettings
    from ripjax.search.space import poles_to_theta

    s, t = SearchSettings(), poles_to_theta(STUCK)
    dirs = _directions(np, poles_to_theta)
    out = {"command": f"nice -n 19 python experiments/boundary_estimator.py --line-seeds --lines {args.lines}",
           "machine": _machine(), "precision": "float32", "point": "stuck", "lines": args.lines, "seeds": {}}
    for seed in (2, 3, 4):
        e = boundary_estimate(t, s, n_lines=args.lines, m_grid=args.grid, n_bisect=args.bisect, seed=seed)
        out["seeds"][seed] = {dn: {"value": float((e.line_grads @ u).mean()),
                                   "se": float((e.line_grads @ u).std(ddof=1) / np.sqrt(args.lines))}
                              for dn, u in dirs.items()}
        out["seeds"][seed]["n_crossings"] = e.n_crossings
        print(seed, out["seeds"][seed], flush=True)
    _write(SDIR / "boundary_line_seeds.json", json.dumps(out, indent=1))


def search(args):
    import jax.numpy as jnp
    import numpy as np

    import ripjax
    from ripjax.metrics import verdicts
    from ripjax.search.boundary import boundary_estimate
    from ripjax.search.ideal import gain_from_theta
    from ripjax.search.problem import sobol_states
    from ripjax.search.settings import SearchSettings
    from ripjax.search.space import poles_to_theta, theta_to_poles

    s = SearchSettings()
    H = sobol_states(2**14, s.region, seed=0)  # its first 2048 are gradient_vs_cma.md's held-out set

    def score(t):
        c = verdicts(gain_from_theta(jnp.asarray(t, jnp.float32)), H, t_final=s.t_final, dt=s.dt).caught
        return float(c.mean()), float(c[:2048].mean())

    theta = np.asarray(poles_to_theta(ripjax.C2), float)
    m, v = np.zeros(4), np.zeros(4)
    b1, b2, eps = 0.9, 0.999, 1e-8
    rollouts, hist, steps, marked = 0, [], [], False
    t0 = time.perf_counter()
    timed = 0.0

    def record(k):
        sc, sc2048 = score(theta)
        hist.append({"step": k, "heldout_caught_2^14": sc, "heldout_caught_2048": sc2048, "rollouts": rollouts,
                     "evaluation_equivalents_256": rollouts / 256, "theta": theta.tolist(),
                     "poles": [str(p) for p in np.asarray(theta_to_poles(jnp.asarray(theta)))],
                     "search_wall_s": timed})
        print(f"step {k}: held-out {sc:.4f} (2048: {sc2048:.4f}), {rollouts} rollouts ({rollouts / 256:.1f} "
              f"eval-eq of 256), search {timed:.0f} s, total {time.perf_counter() - t0:.0f} s", flush=True)

    record(0)
    for k in range(args.steps):
        t1 = time.perf_counter()
        e = boundary_estimate(theta, s, n_lines=args.lines, m_grid=args.grid, n_bisect=args.bisect,
                              seed=1000 * args.seed + 100 + k)
        rollouts += e.rollouts
        g = e.grad  # ascent on the caught fraction
        m = b1 * m + (1 - b1) * g
        v = b2 * v + (1 - b2) * g * g
        theta = theta + args.lr * (m / (1 - b1 ** (k + 1))) / (np.sqrt(v / (1 - b2 ** (k + 1))) + eps)
        timed += time.perf_counter() - t1
        steps.append({"step": k, "value": e.value, "grad": e.grad.tolist(), "se": e.se.tolist(),
                      "crossings": e.n_crossings, "rollouts": e.rollouts})
        print(f"  step {k}: lines' caught {e.value:.4f}, {e.n_crossings} crossings, grad {np.round(g, 3)}", flush=True)
        at_budget = not marked and rollouts + e.rollouts > args.mark_evaluations * 256
        if (k + 1) % args.score_every == 0 or k + 1 == args.steps or at_budget:
            record(k + 1)
            if at_budget:  # the last iterate within the marked budget
                hist[-1]["last_within_evaluations"] = args.mark_evaluations
                marked = True
    res = {"command": f"nice -n 19 python experiments/boundary_estimator.py --search --seed {args.seed} --steps "
                      f"{args.steps} --lr {args.lr} --lines {args.lines} --grid {args.grid} --bisect {args.bisect} "
                      f"--score-every {args.score_every} --mark-evaluations {args.mark_evaluations}",
           "machine": _machine(), "precision": "float32", "start": "C2", "optimizer": "Adam (b1 0.9, b2 0.999)",
           "lines": f"fresh every step (Sobol seed {1000 * args.seed} + 100 + step)", "seed": args.seed,
           "heldout": "2^14 Sobol states, seed 0 (its first 2048: gradient_vs_cma.md's held-out set)",
           "history": hist, "steps": steps}
    out = SDIR / f"boundary_search_seed{args.seed}.json"
    _write(out, json.dumps(res, indent=1))
    print(f"wrote {out}")


OTHER = (("sigmoid surrogate, clipped (library), final temperatures", "sigmoid surrogate, clipped (library), final T",
          "sigmoid, clipped, final T"),
         ("sigmoid surrogate, unclipped, final temperatures", "sigmoid surrogate, unclipped, final T",
          "sigmoid, unclipped, final T"),
         ("sigmoid surrogate, unclipped, start temperatures", "sigmoid surrogate, unclipped, start T",
          "sigmoid, unclipped, start T"),
         ("theta-smoothed sharp surrogate, sigma 0.05", "theta-smoothed, sigma 0.05", "theta-smoothed, sigma 0.05"),
         ("theta-smoothed sharp surrogate, sigma 0.1", "theta-smoothed, sigma 0.1", "theta-smoothed, sigma 0.1"))
DIRS = ("towards CMA-ES", "x_theta1", "x_theta2", "x_theta3", "x_theta4")


def report(args):
    """The tables (``results/search/boundary_estimator.md``) and the figure (``boundary_estimator.png``) from
    ``boundary_estimator.json``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    res = json.loads((SDIR / "boundary_estimator.json").read_text())
    md = [f"Made by `{res['command']}` on {res['machine']} ({res['precision']}; {res['settings']}); the other "
          "estimators' rows from `results/search/gradient_estimators.json` (same points, directions and "
          "held-out set). Derivatives of the caught fraction per unit theta along each unit direction, "
          "value ± standard error; cost in rollouts (a forward-mode rollout with k tangents counts k).", ""]
    fig, axes = plt.subplots(1, 2, figsize=(12.5, 4.8))
    for ax, (pname, pt) in zip(axes, res["points"].items(), strict=True):
        rows = []
        for h, vals in pt["fd_hard_2^14"].items():
            rows.append((f"central differences, hard fraction, 2^14 held-out, h = {h}",
                         {d: (vals[d]["value"], vals[d]["se"]) for d in DIRS}, f"{2 * 2**14} per direction",
                         f"FD, 2^14 held-out, h = {h}"))
        fl = pt["fd_same_lines"]
        rows.append((f"central differences of the exact lengths on the same {res['lines']} lines, h = {fl['h']:g}",
                     {d: (fl["values"][d]["value"], None) for d in DIRS}, "—", f"FD, same lines, h = {fl['h']:g}"))
        for h, v in fl["towards CMA-ES at larger h"].items():
            rows.append((f"the same, h = {h} (towards CMA-ES only)",
                         {d: ((v["value"], v["se"]) if d == "towards CMA-ES" else (math.nan, None)) for d in DIRS},
                         "—", f"FD, same lines, h = {h}"))
        rows.append((f"**boundary integral**, {res['lines']} lines x {res['grid']} points, {res['bisect']} halvings",
                     {d: (pt["boundary"][d]["value"], pt["boundary"][d]["se"]) for d in DIRS},
                     f"{pt['rollouts']} ({pt['n_crossings']} crossings)", f"boundary integral, {res['lines']} lines"))
        extra = SDIR / "boundary_line_seeds.json"
        if pname == "stuck" and extra.exists():  # the pooled estimate of 4 line sets (the study's and 3 more)
            sets = [pt["boundary"]] + list(json.loads(extra.read_text())["seeds"].values())
            n = len(sets)
            rows.append((f"**boundary integral, {n} line sets pooled** ({n} x {res['lines']} lines: the study's and "
                         "`--line-seeds`)",
                         {d: (sum(x[d]["value"] for x in sets) / n,
                              math.sqrt(sum(x[d]["se"] ** 2 for x in sets)) / n) for d in DIRS},
                         f"{n * pt['rollouts']}", f"boundary integral, {n} x {res['lines']} lines"))
        for key, label, short in OTHER:
            if key in pt["other_estimators"]:
                e = pt["other_estimators"][key]
                rows.append((label + ", 1024 states", {d: (e[d]["value"], e[d]["se"]) for d in DIRS}, "4096", short))
        md += [f"**{pname}** (boundary value estimate F = {pt['boundary_value']:.4f}, grid fraction "
               f"{pt['grid_fraction']:.4f}; crossings by term held/settled/arm: {pt['active_terms']}, "
               f"{pt['n_discontinuous']} with a discontinuous-looking bracket, {pt['n_dropped']} dropped)", "",
               "| estimator | " + " | ".join(DIRS) + " | cost [rollouts] |", "|---|" + "---|" * (len(DIRS) + 1)]
        for label, vals, cost, _ in rows:
            cells = ["" if math.isnan(v) else f"{v:+.4f}" + (f" ± {se:.4f}" if se is not None else "")
                     for v, se in vals.values()]
            md.append(f"| {label} | " + " | ".join(cells) + f" | {cost} |")
        md.append("")
        # the figure: the direction towards CMA-ES and theta2, every estimator
        for j, d in enumerate(("towards CMA-ES", "x_theta2")):
            y = [r[1][d][0] for r in rows]
            err = [r[1][d][1] or 0.0 for r in rows]
            ax.errorbar(y, [i + 0.18 * (j - 0.5) for i in range(len(rows))], xerr=err, fmt="o" if j == 0 else "s",
                        capsize=3, label=f"along {d}")
        ax.set_yticks(range(len(rows)))
        ax.set_yticklabels([r[3] for r in rows], fontsize=8)
        ax.axvline(0.0, color="0.6", lw=0.8)
        ax.set_xlabel("derivative of the caught fraction per unit theta")
        ax.set_title(f"at {pname}", fontsize=10)
        ax.invert_yaxis()
    axes[1].legend(fontsize=8, loc="lower left")
    fig.suptitle("Gradient estimates of the hard caught fraction (ideal loop, 5 s), ± 1 standard error", fontsize=10)
    fig.tight_layout()
    fig.savefig(SDIR / "boundary_estimator.png", dpi=110)
    runs = sorted(SDIR.glob("boundary_search_seed*.json"))
    if runs:
        rs = [json.loads(r.read_text()) for r in runs]
        md += ["**Adam with the boundary gradient, from C2** (ideal loop, caught, no limit; "
               f"`{rs[0]['command']}` per seed; {rs[0]['lines']}; held-out: {rs[0]['heldout']}; the last iterate, "
               "no best-iterate selection; evaluation equivalents of 256 rollouts, the unit of the table above, in "
               "which CMA-ES and the hybrid got 121)", "",
               "| seed | held-out 2^14 (2048) at the last step within 121 eval-eq | eval-eq used | step | "
               "held-out 2^14 (2048) at the end | eval-eq | best held-out 2^14 seen (step) | search seconds to "
               "121 eval-eq |", "|---|---|---|---|---|---|---|---|"]
        for r in rs:
            h = r["history"]
            mark = next(x for x in h if "last_within_evaluations" in x)
            best = max(h, key=lambda x: x["heldout_caught_2^14"])
            md.append(f"| {r['seed']} | {mark['heldout_caught_2^14']:.4f} ({mark['heldout_caught_2048']:.4f}) | "
                      f"{mark['evaluation_equivalents_256']:.1f} | {mark['step']} | {h[-1]['heldout_caught_2^14']:.4f} "
                      f"({h[-1]['heldout_caught_2048']:.4f}) | {h[-1]['evaluation_equivalents_256']:.1f} | "
                      f"{best['heldout_caught_2^14']:.4f} ({best['step']}) | {mark['search_wall_s']:.0f} |")
        mean = lambda k, pick: sum(pick(r["history"])[k] for r in rs) / len(rs)  # noqa: E731
        at = lambda h: next(x for x in h if "last_within_evaluations" in x)  # noqa: E731
        md += ["", f"Means over the {len(rs)} seeds, on the 2048 held-out states of the table above: "
               f"{mean('heldout_caught_2048', at):.4f} within 121 evaluation equivalents, "
               f"{mean('heldout_caught_2048', lambda h: h[-1]):.4f} at the end.", ""]
    druns = sorted(SDIR.glob("boundary_driver_seed*.json"))
    if druns:
        rs = [json.loads(r.read_text()) for r in druns]
        md += ["**The same through the library's driver** (`run_gradient`, optax Adam lr 0.05, "
               "`BoundaryProblem`; the kept iterate is the best by the hard fraction of 256 training states, Sobol "
               "seed 1, scored every step and counted: 256 rollouts a step more; "
               "`" + rs[0]["command"].replace(f"--seed {rs[0]['seed']} --steps {rs[0]['history'][-1]['step']}",
                                               "--seed S --steps N") + "`; N = "
               + ", ".join(f"{r['history'][-1]['step']} (seed {r['seed']})" for r in rs) + ")", "",
               "| seed | kept iterate within 121 eval-eq: held-out 2^14 (2048) | its training score | eval-eq, steps | "
               "kept iterate at the end: held-out 2^14 (2048) | eval-eq, steps |", "|---|---|---|---|---|---|"]
        for r in rs:
            a, b = r["best_within_evaluations"], r["best_end"]
            ha, hb = a["heldout_caught_2^14_and_2048"], b["heldout_caught_2^14_and_2048"]
            md.append(f"| {r['seed']} | {ha[0]:.4f} ({ha[1]:.4f}) | {a['train_caught']:.4f} | "
                      f"{a['evaluation_equivalents_256']:.1f}, {a['after_step']} | {hb[0]:.4f} ({hb[1]:.4f}) | "
                      f"{b['evaluation_equivalents_256']:.1f}, {b['after_step']} |")
        m = sum(r["best_within_evaluations"]["heldout_caught_2^14_and_2048"][1] for r in rs) / len(rs)
        md += ["", f"Mean over the {len(rs)} seeds on the 2048 held-out states, within 121 evaluation equivalents: "
               f"{m:.4f}.", ""]
    text = "\n".join(md)
    _write(SDIR / "boundary_estimator.md", text + "\n")
    print(text)


def search_driver(args):
    """The search through the library's driver (:func:`ripjax.search.driver.run_gradient`, optax Adam) with
    :class:`ripjax.search.boundary.BoundaryProblem`: the kept iterate is the best by the hard fraction of
    256 training states (Sobol seed 1, the training set of gradient_vs_cma.md's CMA-ES), scored every step
    (256 more rollouts a step, counted)."""
    import dataclasses

    import jax.numpy as jnp
    import numpy as np
    import optax

    import ripjax
    from ripjax.metrics import verdicts
    from ripjax.search.boundary import BoundaryProblem
    from ripjax.search.driver import SearchState, run_gradient
    from ripjax.search.ideal import gain_from_theta
    from ripjax.search.problem import sobol_states
    from ripjax.search.settings import SearchSettings
    from ripjax.search.space import poles_to_theta

    s = dataclasses.replace(SearchSettings(), n_train=256, train_seed=1)
    H = sobol_states(2**14, s.region, seed=0)

    def heldout(t):
        c = verdicts(gain_from_theta(jnp.asarray(t, jnp.float32)), H, t_final=s.t_final, dt=s.dt).caught
        return float(c.mean()), float(c[:2048].mean())

    pr = BoundaryProblem(s, n_lines=args.lines, m_grid=args.grid, n_bisect=args.bisect, seed=1000 * args.seed + 100)
    opt = optax.adam(args.lr)
    theta0 = jnp.asarray(poles_to_theta(ripjax.C2), jnp.float32)
    state = SearchState(theta0, opt.init(theta0), 0, 0.0, None, [])

    def record(step):
        return {"step": step.step, "train_caught": step.scored[0], "lines_value": float(step.value),
                "rollouts": pr.rollouts, "evaluation_equivalents_256": pr.rollouts / 256, "wall_s": step.wall_s,
                "best": dict(step.state.best) if step.state is not None else None}

    hist = []
    state, why = run_gradient(pr, opt, state, steps=args.steps, score_every=1, record=record,
                              progress=lambda st: (hist.append(record(st)), print(
                                  f"step {st.step}: train {st.scored[0]:.4f}, best {st.state.best['train_hard']:.4f} "
                                  f"(step {st.state.best['step']}), {pr.rollouts / 256:.1f} eval-eq", flush=True)))
    within = [h for h in hist if h["rollouts"] <= args.mark_evaluations * 256]
    res = {"command": f"nice -n 19 python experiments/boundary_estimator.py --driver --seed {args.seed} --steps "
                      f"{args.steps} --lr {args.lr} --lines {args.lines} --grid {args.grid} --bisect {args.bisect} "
                      f"--mark-evaluations {args.mark_evaluations}",
           "machine": _machine(), "precision": "float32", "start": "C2", "stopped_by": why, "seed": args.seed,
           "training": "256 Sobol states, seed 1 (scores every iterate; picks the kept one)",
           "heldout": "2^14 Sobol states, seed 0 (its first 2048: gradient_vs_cma.md's held-out set)",
           "history": hist}
    for name, h in (("within_evaluations", within[-1]), ("end", hist[-1])):
        b = h["best"]
        res[f"best_{name}"] = {"evaluation_equivalents_256": h["evaluation_equivalents_256"], "after_step": h["step"],
                               "best_step": b["step"], "train_caught": b["train_hard"],
                               "heldout_caught_2^14_and_2048": heldout(b["theta"]), "theta": b["theta"]}
        print(name, res[f"best_{name}"], flush=True)
    res["last_iterate_heldout_2^14_and_2048"] = heldout(np.asarray(state.theta))
    out = SDIR / f"boundary_driver_seed{args.seed}.json"
    _write(out, json.dumps(res, indent=1))
    print(f"wrote {out}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--study", action="store_true")
    ap.add_argument("--search", action="store_true")
    ap.add_argument("--driver", action="store_true", help="the search through run_gradient, best iterate kept")
    ap.add_argument("--bracket-check", action="store_true")
    ap.add_argument("--line-seeds", action="store_true", help="the stuck point's estimate on line seeds 2, 3, 4")
    ap.add_argument("--report", action="store_true", help="tables and figure from boundary_estimator.json")
    ap.add_argument("--lines", type=int, default=None, help="default: 512 (--study), 64 (--search)")
    ap.add_argument("--grid", type=int, default=None, help="default: 16 (--study), 8 (--search)")
    ap.add_argument("--bisect", type=int, default=None, help="default: 20 (--study), 12 (--search)")
    ap.add_argument("--fd-h", type=float, nargs="+", default=[0.04, 0.01])
    ap.add_argument("--steps", type=int, default=15)
    ap.add_argument("--lr", type=float, default=0.05)
    ap.add_argument("--score-every", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0, help="--search: the lines' seeds are 1000 seed + 100 + step")
    ap.add_argument("--mark-evaluations", type=int, default=121,
                    help="--search: also score the last iterate within this many evaluation equivalents of 256")
    args = ap.parse_args(argv)
    import jax

    jax.config.update("jax_enable_x64", False)
    SDIR.mkdir(parents=True, exist_ok=True)
    if args.bracket_check:
        bracket_check(args)
    if args.report:
        report(args)
    for flag, run, defaults in (("study", study, (512, 16, 20)), ("line_seeds", line_seeds, (512, 16, 20)),
                                ("search", search, (64, 8, 12)), ("driver", search_driver, (64, 8, 12))):
        if getattr(args, flag):
            run(argparse.Namespace(**{**vars(args), **{k: getattr(args, k) if getattr(args, k) is not None else d
                                                      for k, d in zip(("lines", "grid", "bisect"), defaults,
                                                                      strict=True)}}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
