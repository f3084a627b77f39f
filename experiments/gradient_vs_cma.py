"""Issue 22: the hybrid search (population gradient first, CMA-ES to finish) against CMA-ES, at equal
evaluation budgets, three seeds, held-out scores against wall-clock (compilation included).

    nice -n 10 python experiments/gradient_vs_cma.py --settings ideal ideal_u_max_10 furuta_u_max_10 rig \
        --seeds 0 1 2 --n-train 256 --evaluations 121 --gradient-steps 40 --n-heldout 2048 --rig-states 32
    python experiments/gradient_vs_cma.py --report-only      # figures and table from the stored runs
    python experiments/gradient_vs_cma.py --settings ideal --cache /tmp/rj-cache ...  # a warm compilation cache
    python experiments/gradient_vs_cma.py --estimators       # the gradient-estimator study (bias/variance)
    python experiments/gradient_vs_cma.py --population-cost  # one vmapped step of P members against P

Every method of a setting gets the same training states (Sobol seed 1, ``--n-train``), the same start (C2)
and the same budget of ``--evaluations`` evaluation equivalents (one = one rollout of every training state;
a forward-mode gradient rollout counts 4, :mod:`ripjax.search.hybrid`).  CMA-ES: ``sigma0 = 0.5``,
8 candidates a generation, seed ``seed + 1``.  Hybrid: :func:`ripjax.search.hybrid.run_hybrid` (60
steps of one Adam search on 64 fresh training states a step, then CMA-ES with ``sigma = 0.15`` from its
best), its population's minibatches and CMA-ES seeded by ``seed``.  Scores: the best-by-training
iterate's caught fraction on held-out states (Sobol seed 0, ``--n-heldout``), measured after every
generation or scoring *outside* the timed seconds.  Settings: ``ideal`` (the paper's loop, no voltage
limit), ``ideal_u_max_10`` (|u| <= 10 V), ``furuta_u_max_10`` (the full model, preset srv02-rotpen,
10 V) and ``rig`` (the sampled rig, :mod:`ripjax.search.robust`'s aggregate over ``--rig-plants``
training plants (seed 100) x ``--rig-states`` states; held-out: 8 plants (seed 0) x ``--n-heldout`` / 4
states (seed 0); the gradient phase is Adam on the rig surrogate from the first quarter of the training
states, 40 steps).  The methods of one seed run one after the other, so both see the same load of the
shared machine.

Writes ``results/search/gvc_<setting>.json`` (every curve), ``results/search/gvc_<setting>.png``
(best held-out score against wall-clock, every method and seed), ``results/search/gradient_vs_cma.md``
(the table) and, with ``--estimators``, ``results/search/gradient_estimators.json``.
float32; JAX's CPU devices as the other experiments set them.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SDIR = ROOT / "results" / "search"
COMMAND = ("nice -n 10 python experiments/gradient_vs_cma.py --settings ideal ideal_u_max_10 furuta_u_max_10 rig "
           "--seeds 0 1 2 --n-train 256 --evaluations 121 --gradient-steps 40 --n-heldout 2048 --rig-states 32")


def _write(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def ideal_settings(name, n_train, seed):
    from ripjax.params import load_params
    from ripjax.search.gradient import SearchSettings

    params = {"furuta_u_max_10": load_params("srv02-rotpen")}.get(name)
    kw = {"params": params} if params is not None else {}
    return SearchSettings(init="C2", objective="caught", u_max=None if name == "ideal" else 10.0, n_train=n_train,
                          seed=seed, **kw)


class HeldOut:
    """The held-out caught fraction of a theta (cached: the best iterate changes rarely)."""

    def __init__(self, fn):
        self.fn, self.cache = fn, {}

    def __call__(self, theta):
        key = tuple(round(float(v), 9) for v in theta)
        if key not in self.cache:
            self.cache[key] = float(self.fn(theta))
        return self.cache[key]


def run_cmaes(problem, theta0, held, seed, args, t0, name):
    """CMA-ES from ``theta0`` (sigma0 0.5, 8 a generation, seed ``seed + 1``) on ``problem``'s hard score for
    ``args.evaluations``; the curve of the best candidate's training and held-out scores."""
    import numpy as np

    from ripjax.search.driver import CMASampler, ZerothState, run_zeroth_order

    state = ZerothState.start(theta0, problem.score(theta0), time.perf_counter() - t0)
    curve = [{"wall_s": state.wall_s, "evals": 1, "train": state.score, "heldout": held(theta0)}]

    def rec(st):
        e = {"wall_s": st.wall_s, "evals": st.evals, "train": st.score, "heldout": held(st.theta)}
        curve.append(e)
        return e

    state, _ = run_zeroth_order(problem, CMASampler(theta0, 0.5, 8, seed + 1), state, evaluations=args.evaluations,
                                record=rec)
    print(f"  {name} seed {seed} cmaes: {state.evals} evals, {state.wall_s:.1f} s, train {state.score:.4f}, "
          f"held-out {curve[-1]['heldout']:.4f}", flush=True)
    return {"curve": curve, "theta": np.asarray(state.theta).tolist(), "final_train": state.score}


def run_ideal(name, seed, args, method):

    from ripjax.search.gradient import IdealProblem, hard_objective, initial_theta
    from ripjax.search.problem import sobol_states

    t0 = time.perf_counter()  # the wall-clock of either method starts here: states, compilation and all
    s = ideal_settings(name, args.n_train, seed)
    V = sobol_states(args.n_heldout, s.region, seed=0)
    problem = IdealProblem(s, validate=False)
    if method == "hybrid":
        return _ideal_hybrid(name, seed, args, s, problem, V, t0)
    # CMA-ES from C2 on the hard training fraction
    held = HeldOut(lambda th: hard_objective(problem.gain(th), V, s))
    return run_cmaes(problem, initial_theta("C2", seed, s.box), held, seed, args, t0, name)


def _ideal_hybrid(name, seed, args, s, problem, V, t0):
    from ripjax.search.gradient import hard_objective
    from ripjax.search.hybrid import HybridConfig, run_hybrid
    from ripjax.search.population import PopulationConfig

    hcurve = []
    held2 = HeldOut(lambda th: hard_objective(problem.gain(th), V, s))
    config = HybridConfig(population=PopulationConfig(members=args.members, batch=64, spread=0.3 if args.members > 1
                                                      else 0.0, prune=0.25 if args.members > 1 else 0.0,
                                                      score_every=10, seed=seed),
                          gradient_steps=args.gradient_steps)

    def hrec(e):
        hcurve.append({"wall_s": e["wall_s"], "evals": e["evals"], "train": e["train_hard"], "phase": e["phase"],
                       "heldout": held2(e["theta"])})

    r = run_hybrid(s, config, evaluations=args.evaluations, final_measures=False, record=hrec, t_start=t0)
    out = {}
    out["hybrid"] = {"curve": hcurve, "theta": r["theta"], "final_train": r["train_hard"],
                     "gradient_share": r["gradient_share"], "gradient_wall_s": r["gradient_wall_s"],
                     "gradient_evals": r["gradient_evals"], "gradient_train": r["gradient_train_hard"]}
    print(f"  {name} seed {seed} hybrid: {r['evals']:.0f} evals, {r['wall_s']:.1f} s (gradient "
          f"{r['gradient_wall_s']:.1f} s), train {r['train_hard']:.4f}, held-out {hcurve[-1]['heldout']:.4f}, "
          f"gradient share {r['gradient_share']}", flush=True)
    return out["hybrid"]


def run_rig(seed, args, method):

    import ripjax
    from ripjax.rig import DEFAULT_RIG, sample_plants
    from ripjax.search.robust import RigProblem
    from ripjax.search.space import poles_to_theta
    from ripjax.states import sobol_states

    tol = DEFAULT_RIG.tolerance_map()
    plants = sample_plants(args.rig_plants, tol, seed=100)
    X = sobol_states(args.rig_states, seed=1)
    hp, hX = sample_plants(8, tol, seed=0), sobol_states(max(64, args.n_heldout // 4), seed=0)
    theta0 = poles_to_theta(ripjax.C2)
    n_grad = max(8, args.rig_states // 4)
    t0 = time.perf_counter()
    problem = RigProblem(X, plants)
    hold = RigProblem(hX, hp)
    held = HeldOut(lambda th: hold.score(th)[0])
    if method == "hybrid":
        return _rig_hybrid(seed, args, X, plants, problem, held, theta0, n_grad, t0)
    return run_cmaes(problem, theta0, held, seed, args, t0, "rig")


def _rig_hybrid(seed, args, X, plants, problem, held, theta0, n_grad, t0):
    """Adam on the rig surrogate (gradients from the first quarter of the states), then CMA-ES."""
    import jax.numpy as jnp
    import numpy as np
    import optax

    from ripjax.search.driver import CMASampler, SearchState, ZerothState, run_gradient, run_zeroth_order
    from ripjax.search.robust import DEFAULT_AGGREGATE, RigProblem

    steps, every, grad_cost = 40, 5, 4.0
    gp = RigProblem(X, plants, aggregate=DEFAULT_AGGREGATE, X_grad=X[:n_grad],
                    anneal={"tau": (0.3, 0.1), "softness": (0.5, 0.15), "sat_width": (1.0, 0.05)})
    opt = optax.adam(0.05)
    theta = jnp.asarray(theta0, jnp.result_type(float))
    gstate = SearchState(theta, opt.init(theta), 0, time.perf_counter() - t0, None, [])
    hcurve = []

    def cost(k):
        return grad_cost * k * n_grad / args.rig_states + (1 + k // every)

    def grec(step):
        if step.scored is not None:
            best = step.state.best if step.state is not None else None
            th = best["theta"] if best is not None else np.asarray(step.theta).tolist()
            hcurve.append({"wall_s": step.wall_s, "evals": cost(step.scored_step), "phase": "gradient",
                           "train": step.scored[0] if best is None else max(best["train_hard"], step.scored[0]),
                           "theta": th})
        return {}

    def gprog(step):  # after the commit: the best so far is in the state
        if step.scored is not None:
            hcurve[-1]["train"] = step.state.best["train_hard"]
            hcurve[-1]["heldout"] = held(step.state.best["theta"])
            del hcurve[-1]["theta"]

    gstate, _ = run_gradient(gp, opt, gstate, steps=steps, score_every=every, score_before=True, record=grec,
                             progress=gprog)
    best = gstate.best
    spent = cost(steps)
    st = ZerothState.start(np.asarray(best["theta"]), (best["train_hard"], {}), gstate.wall_s + 0.0)

    def rec2(z):
        e = {"wall_s": z.wall_s, "evals": spent + z.evals - 1, "train": z.score, "phase": "cmaes",
             "heldout": held(z.theta)}
        hcurve.append(e)
        return e

    st, _ = run_zeroth_order(problem, CMASampler(np.asarray(best["theta"]), 0.15, 8, seed + 1), st,
                             evaluations=int(args.evaluations - spent) + 1, record=rec2)
    start = hcurve[0]["train"]
    share = (best["train_hard"] - start) / (st.score - start) if st.score > start else None
    print(f"  rig seed {seed} hybrid: {st.wall_s:.1f} s (gradient {gstate.wall_s:.1f} s), train {st.score:.4f}, "
          f"held-out {hcurve[-1]['heldout']:.4f}, gradient share {share}", flush=True)
    return {"curve": hcurve, "theta": np.asarray(st.theta).tolist(), "final_train": st.score, "gradient_share": share,
            "gradient_wall_s": gstate.wall_s, "gradient_evals": spent, "gradient_train": best["train_hard"]}


def level_time(curve, level):
    """The first wall-clock second at which the curve's held-out score reaches ``level`` (None: never)."""
    return next((e["wall_s"] for e in curve if e["heldout"] >= level - 1e-12), None)


def summarise(name, runs):
    import numpy as np

    rows = []
    cma_final = [r["cmaes"]["curve"][-1]["heldout"] for r in runs.values()]
    level = float(np.mean(cma_final))
    for seed, r in sorted(runs.items()):
        c_end = r["cmaes"]["curve"][-1]["wall_s"]
        for m in ("cmaes", "hybrid"):
            cv = r[m]["curve"]
            at_end = max((e["heldout"] for e in cv if e["wall_s"] <= c_end), default=None)
            at_end = [e["heldout"] for e in cv if e["wall_s"] <= c_end]
            rows.append({"setting": name, "seed": seed, "method": m, "final_heldout": cv[-1]["heldout"],
                         "final_train": r[m]["final_train"], "wall_s": cv[-1]["wall_s"], "evals": cv[-1]["evals"],
                         "heldout_at_cma_end": at_end[-1] if at_end else None,
                         "time_to_cma_level": level_time(cv, level), "cma_level": level,
                         "gradient_share": r[m].get("gradient_share"),
                         "gradient_wall_s": r[m].get("gradient_wall_s")})
    return rows


def figure(name, runs, path):
    """Left: best held-out score against wall-clock; right: against evaluation equivalents (the budget)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5), dpi=120, sharey=True)
    colors = {"cmaes": "tab:blue", "hybrid": "tab:red"}
    styles = ["-", "--", ":"]
    for ax, xkey in zip(axes, ("wall_s", "evals"), strict=True):
        for i, (seed, r) in enumerate(sorted(runs.items())):
            for m in ("cmaes", "hybrid"):
                cv = r[m]["curve"]
                ax.step([e[xkey] for e in cv], [e["heldout"] for e in cv], where="post", color=colors[m],
                        ls=styles[i % 3], label=f"{'CMA-ES' if m == 'cmaes' else 'hybrid (gradient, then CMA-ES)'}"
                                                f", seed {seed}")
                g = [e for e in cv if e.get("phase") == "gradient"]
                if g:
                    ax.plot(g[-1][xkey], g[-1]["heldout"], "o", color=colors[m], ms=4)
        ax.grid(alpha=0.3)
    axes[0].set_xlabel("wall-clock [s] (compilation included; held-out scoring not counted)")
    axes[1].set_xlabel("evaluation equivalents (a gradient rollout counts 4)")
    axes[0].set_ylabel("best-by-training iterate's held-out score")
    fig.suptitle(f"{name}: held-out score of the best-by-training iterate (dot: end of the gradient phase)",
                 fontsize=10)
    lo = min(e["heldout"] for r in runs.values() for m in ("cmaes", "hybrid") for e in r[m]["curve"][1:])
    hi = max(e["heldout"] for r in runs.values() for m in ("cmaes", "hybrid") for e in r[m]["curve"])
    axes[0].set_ylim(max(0.0, lo - 0.02), hi + 0.01)
    axes[1].legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


APPENDED = "## The boundary-integral gradient estimator (issue 22)"
"""The heading of the section ``experiments/boundary_estimator.py`` documents below this script's tables."""


def table(all_rows, meta) -> str:
    lines = [f"Made by `{meta['command']}` on {meta['machine']} ({meta['n_train']} training states, "
             f"{meta['evaluations']} evaluation equivalents, held-out {meta['n_heldout']} states; float32).", "",
             "| setting | method | seed | held-out at CMA-ES's end | final held-out | final train | wall-clock [s] "
             "| time to CMA-ES's mean final level [s] | gradient share |", "|---|---|---|---|---|---|---|---|---|"]
    f = lambda v, d=4: "—" if v is None else f"{v:.{d}f}"  # noqa: E731
    for r in all_rows:
        lines.append(f"| {r['setting']} | {r['method']} | {r['seed']} | {f(r['heldout_at_cma_end'])} | "
                     f"{f(r['final_heldout'])} | {f(r['final_train'])} | {f(r['wall_s'], 1)} | "
                     f"{f(r['time_to_cma_level'], 1)} (level {r['cma_level']:.4f}) | {f(r['gradient_share'], 2)} |")
    lines += ["", "Per setting (means over the seeds; the target columns: the hybrid's held-out score at the end of "
              "CMA-ES's run against CMA-ES's, and the seeds in which it reached CMA-ES's mean final level within "
              "half of that seed's CMA-ES wall-clock):", "",
              "| setting | CMA-ES final held-out | hybrid final held-out | hybrid at CMA-ES's end "
              "| CMA-ES wall-clock [s] | hybrid wall-clock [s] (gradient phase) "
              "| hybrid reached the level in half CMA-ES's time |",
              "|---|---|---|---|---|---|---|"]
    for name in dict.fromkeys(r["setting"] for r in all_rows):
        c = [r for r in all_rows if r["setting"] == name and r["method"] == "cmaes"]
        h = [r for r in all_rows if r["setting"] == name and r["method"] == "hybrid"]
        mean = lambda rs, k: sum(r[k] for r in rs) / len(rs)  # noqa: E731
        half = sum(1 for a, b in zip(c, h, strict=True) if b["time_to_cma_level"] is not None
                   and b["time_to_cma_level"] <= 0.5 * a["wall_s"])
        gw = sum(r["gradient_wall_s"] for r in h) / len(h)
        lines.append(f"| {name} | {mean(c, 'final_heldout'):.4f} | {mean(h, 'final_heldout'):.4f} | "
                     f"{mean(h, 'heldout_at_cma_end'):.4f} | {mean(c, 'wall_s'):.1f} | {mean(h, 'wall_s'):.1f} "
                     f"({gw:.1f}) | {half} of {len(h)} |")
    return "\n".join(lines) + "\n"


def estimators(args):
    """Bias and variance of gradient estimates of the caught fraction at two designs, along five directions,
    against central differences of the hard fraction on 2^14 held-out states."""
    import dataclasses

    import jax
    import jax.numpy as jnp
    import numpy as np

    from ripjax import _checks
    from ripjax.closed_loop import make_loop
    from ripjax.linearize import linearize
    from ripjax.search.gradient import IdealProblem, gain_from_theta, hard_objective, make_value_and_grad
    from ripjax.search.problem import sobol_states
    from ripjax.search.space import poles_to_theta
    from ripjax.search.surrogate import settled_probability, soft_outcome, success_probability

    s = ideal_settings("ideal", 1024, 0)
    pr = IdealProblem(s, validate=False)
    lin = linearize(s.params)
    n = _checks.n_steps(s.t_final, s.dt)
    V = jnp.asarray(sobol_states(2**14, s.region, seed=5), jnp.float32)
    # the gradient search's stopping point and CMA-ES's result (pole space), and the segment between them
    stuck = poles_to_theta([-2.0, -47.0, -2.0 + 1.2j, -2.0 - 1.2j])
    cma = poles_to_theta([-2.506, -49.58, -1.478 + 0.679j, -1.478 - 0.679j])
    d = cma - stuck
    dirs = {"x_theta1": np.eye(4)[0], "x_theta2": np.eye(4)[1], "x_theta3": np.eye(4)[2],
            "x_theta4": np.eye(4)[3], "towards CMA-ES": d / np.linalg.norm(d)}

    def p_one(theta, x, tau, width, soft):
        K = gain_from_theta(theta, s.params, s.box, lin)
        loop = make_loop(K, params=s.params, dt=s.dt, sat_width=width, dtype=jnp.float32)
        o = soft_outcome(loop, x, n, s.surrogate)
        return (success_probability(o.soft_mp, s.surrogate.threshold, tau)
                * settled_probability(o.x_final, loop.x_ref, soft, s.settle))

    @jax.jit
    def smoothed(theta, eps, X, sigma, tau, width, soft):
        J = jax.vmap(lambda th, x: jax.jacfwd(p_one)(th, x, tau, width, soft))(theta[None] + sigma * eps, X)
        return jnp.where(jnp.isfinite(J), J, 0.0)

    F = lambda t: hard_objective(pr.gain(jnp.asarray(t, jnp.float32)), V, s)  # noqa: E731
    res = {"command": "python experiments/gradient_vs_cma.py --estimators", "machine": _machine(), "points": {}}
    h = 0.04
    for pname, t in (("stuck (-2, -47, -2±1.2j)", stuck), ("C2", poles_to_theta(__import__("ripjax").C2))):
        pt = {"fd_hard_2^14": {}, "estimates": {}}
        for dn, u in dirs.items():
            pt["fd_hard_2^14"][dn] = (F(t + h * u) - F(t - h * u)) / (2 * h)
        X = jnp.asarray(sobol_states(1024, s.region, seed=1), jnp.float32)
        for label, q, temps, sigma in (("sigmoid surrogate, clipped (library), final temperatures", 0.9,
                                        (0.1, 0.05, 0.15), 0.0),
                                       ("sigmoid surrogate, unclipped, final temperatures", None, (0.1, 0.05, 0.15),
                                        0.0),
                                       ("sigmoid surrogate, unclipped, start temperatures", None, (0.3, 1.0, 0.5), 0.0),
                                       ("theta-smoothed sharp surrogate, sigma 0.05", None, (0.05, 0.05, 0.05), 0.05),
                                       ("theta-smoothed sharp surrogate, sigma 0.1", None, (0.05, 0.05, 0.05), 0.1)):
            if sigma == 0.0:
                vg = make_value_and_grad(dataclasses.replace(s, grad_clip_quantile=q), X)
                g = np.asarray(vg(jnp.asarray(t, jnp.float32), *(jnp.float32(v) for v in temps))[0], float)
                # the variance: the same estimate from 4 disjoint quarters of the states
                parts = [np.asarray(make_value_and_grad(dataclasses.replace(s, grad_clip_quantile=q), X[i::4])(
                    jnp.asarray(t, jnp.float32), *(jnp.float32(v) for v in temps))[0], float) for i in range(4)]
                se = np.std(parts, axis=0, ddof=1) / 2.0
            else:
                eps = jnp.asarray(np.random.default_rng(3).normal(size=(1024, 4)), jnp.float32)
                J = np.asarray(smoothed(jnp.asarray(t, jnp.float32), eps, X, jnp.float32(sigma),
                                        *(jnp.float32(v) for v in temps)), float)
                g, se = J.mean(0), J.std(0, ddof=1) / math.sqrt(J.shape[0])
            pt["estimates"][label] = {dn: {"value": float(g @ u), "se": float(np.sqrt(np.sum((se * u) ** 2)))}
                                      for dn, u in dirs.items()}
            print(pname, label, {k: round(v["value"], 4) for k, v in pt["estimates"][label].items()}, flush=True)
        print(pname, "FD hard", {k: round(v, 4) for k, v in pt["fd_hard_2^14"].items()}, flush=True)
        res["points"][pname] = pt
    res["fd_step_theta"] = h
    _write(SDIR / "gradient_estimators.json", json.dumps(res, indent=1))
    print(f"wrote {SDIR / 'gradient_estimators.json'}")


def population_cost(args):
    """Direction (a): the seconds of one vmapped population step (P members x 64 states each) against P,
    interleaved rounds after compilation, on the ideal loop (1024 training states)."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from ripjax.search.gradient import IdealProblem, initial_theta
    from ripjax.search.population import member_batches, population_value_and_grad

    s = ideal_settings("ideal", 1024, 0)
    pr = IdealProblem(s, validate=False)
    vg = population_value_and_grad(s)
    th0 = initial_theta("C2", 0)
    temps = np.asarray(s.schedule(0), float)
    sizes, compile_s, times = (1, 4, 16), {}, {p: [] for p in (1, 4, 16)}

    def call(P, k):
        th = jnp.asarray(np.tile(th0, (P, 1)), pr.dtype)
        idx = jnp.asarray(member_batches(1024, 64, 0, range(P), k))
        t0 = time.perf_counter()
        jax.block_until_ready(vg(th, jnp.asarray(np.tile(temps, (P, 1)), pr.dtype), idx, pr.X))
        return time.perf_counter() - t0

    for P in sizes:
        compile_s[P] = call(P, 0)
    for k in range(1, 6):
        for P in sizes:
            times[P].append(call(P, k))
    res = {"command": "python experiments/gradient_vs_cma.py --population-cost", "machine": _machine(),
           "batch_per_member": 64, "first_call_s": compile_s,
           "step_s_median": {P: float(np.median(v)) for P, v in times.items()}, "step_s": times}
    _write(SDIR / "population_cost.json", json.dumps(res, indent=1))
    print(json.dumps(res, indent=1))


def _machine() -> str:
    return f"{platform.machine()}, {os.cpu_count()} cores shared, load {os.getloadavg()[0]:.1f} at the start"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--settings", nargs="+", default=["ideal", "ideal_u_max_10", "furuta_u_max_10", "rig"])
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    ap.add_argument("--n-train", type=int, default=512)
    ap.add_argument("--n-heldout", type=int, default=4096)
    ap.add_argument("--evaluations", type=int, default=121)
    ap.add_argument("--rig-plants", type=int, default=8)
    ap.add_argument("--rig-states", type=int, default=64)
    ap.add_argument("--gradient-steps", type=int, default=60)
    ap.add_argument("--members", type=int, default=1)
    ap.add_argument("--one", nargs=4, metavar=("SETTING", "SEED", "METHOD", "OUT"),
                    help="run one method of one seed in this process and write its JSON to OUT (internal)")
    ap.add_argument("--cache", default=None, metavar="DIR",
                    help="a persistent compilation cache for every run (warmed by one unrecorded run per method "
                         "first): a user's second run; results go to gvc_<setting>_warm.*")
    ap.add_argument("--report-only", action="store_true")
    ap.add_argument("--estimators", action="store_true")
    ap.add_argument("--population-cost", action="store_true")
    args = ap.parse_args(argv)
    import jax

    jax.config.update("jax_enable_x64", False)
    SDIR.mkdir(parents=True, exist_ok=True)
    if args.estimators:
        estimators(args)
        return 0
    if args.population_cost:
        population_cost(args)
        return 0
    if args.cache:
        jax.config.update("jax_compilation_cache_dir", str(args.cache))
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    tag = "_warm" if args.cache else ""
    if args.one:
        name, seed, method, dest = args.one
        r = run_rig(int(seed), args, method) if name == "rig" else run_ideal(name, int(seed), args, method)
        _write(Path(dest), json.dumps(r))
        return 0
    meta = {"command": COMMAND + (f" --cache {args.cache} (warm)" if args.cache else ""), "machine": _machine(),
            "n_train": args.n_train, "evaluations": args.evaluations,
            "n_heldout": args.n_heldout}
    def child(name, seed, method, dest):
        cmd = [sys.executable, __file__, "--one", name, str(seed), method, str(dest)]
        for flag in ("n_train", "n_heldout", "evaluations", "rig_plants", "rig_states", "gradient_steps", "members",
                     "cache"):
            if getattr(args, flag) is not None:
                cmd += [f"--{flag.replace('_', '-')}", str(getattr(args, flag))]
        subprocess.run(cmd, check=True)

    for name in args.settings:
        path = SDIR / f"gvc_{name}{tag}.json"
        if args.cache and not args.report_only and not path.exists():  # warm the cache: one run each, unrecorded
            for method in ("cmaes", "hybrid"):
                child(name, 99, method, SDIR / ".gvc_warmup.json")
            (SDIR / ".gvc_warmup.json").unlink()
        if not args.report_only:
            runs = json.loads(path.read_text())["runs"] if path.exists() else {}
            for seed in args.seeds:
                if str(seed) in runs:
                    continue
                print(f"== {name} seed {seed}", flush=True)
                runs[str(seed)] = {}
                # each method in a fresh process, so each pays its own compilation; alternate the order by seed
                for method in (("cmaes", "hybrid") if seed % 2 == 0 else ("hybrid", "cmaes")):
                    dest = SDIR / f".gvc_{name}_{seed}_{method}.json"
                    child(name, seed, method, dest)
                    runs[str(seed)][method] = json.loads(dest.read_text())
                    dest.unlink()
                _write(path, json.dumps({"meta": meta, "runs": runs}))
    all_rows = []
    for name in args.settings:
        path = SDIR / f"gvc_{name}{tag}.json"
        if not path.exists():
            continue
        data = json.loads(path.read_text())
        figure(name + (" (warm compilation cache)" if tag else ""), data["runs"], SDIR / f"gvc_{name}{tag}.png")
        all_rows += summarise(name, data["runs"])
        meta = data["meta"]
    report = SDIR / f"gradient_vs_cma{tag}.md"
    text = table(all_rows, meta)
    # the sections other scripts append (experiments/boundary_estimator.py's) are kept, not dropped
    kept = report.read_text().partition(APPENDED)[2] if report.exists() else ""
    _write(report, text.rstrip("\n") + "\n\n" + APPENDED + kept if kept else text)
    print((SDIR / f"gradient_vs_cma{tag}.md").read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
