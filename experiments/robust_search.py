"""Robust pole search on the rig (issue #12): the gradient search (straight-through quantiser) against
CMA-ES, both from C2, on a plant-robust objective over training plants; then C2,
the caught optima of the ideal loop and both results on held-out plants and held-out states.

    python experiments/robust_search.py [--steps 231 --evaluations 585 | --budget S] [--plants 48] [--states 128]
        [--grad-states 32]

The shipped results (results/rig/) come from the default budgets, 231 Adam steps and 585 CMA-ES
evaluations (the counts the earlier 300 s runs reached on the 2-core machine): deterministic, so the same
on any machine (issue 23); ``--budget S`` alone gives each method S seconds instead.
    python experiments/robust_search.py --measures-only      # the reference designs alone
    python experiments/robust_search.py --report-only        # table, figure, entries from robust_search.json

Training: ``sample_plants(P, 0.10, seed=100)`` x Sobol states (seed 1) of the validation box; objective
``ripjax.search.robust.DEFAULT_AGGREGATE`` (half the mean over plants, half the mean of the worst quarter
of plants) of the caught fraction.  The gradient uses the first ``--grad-states`` of the training states
for its gradients and scores its iterates on all of them every 5 steps (inside its budget).  The design
kept as ``rig_robust`` is the one with the better *training* score (no held-out data is used to choose).
Evaluation (``ripjax.search.rig_measures.rig_measures``): 16 plants (seed 0, a disjoint draw) x 4096 Sobol
states (seed 0).
Writes, each file whole (temporary file, then rename): ``results/rig/{measures,robust_search,sensitivity}.json``,
``results/rig/robust_table.md``, ``results/rig/robust_comparison.png`` and the ``rig_robust`` entry of
``results/optimized_poles.json`` (``python scripts/package_data.py`` copies it into the package).
float32, all CPU cores (this entry point sets JAX's device count and precision).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

from ripjax.sharding import use_all_cpu_cores

use_all_cpu_cores()

import numpy as np  # noqa: E402

import ripjax  # noqa: E402
from ripjax.rig import DEFAULT_RIG, rig_simulate, sample_plants  # noqa: E402
from ripjax.search.rig_measures import rig_measures, rig_sensitivity  # noqa: E402
from ripjax.search.robust import DEFAULT_AGGREGATE, run_robust_cmaes, run_robust_gradient  # noqa: E402
from ripjax.search.space import poles_to_theta, theta_to_poles  # noqa: E402
from ripjax.states import sobol_states  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
HELD_OUT = {"M": 16, "seed": 0, "n_states": 4096}


def _write(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def _references():
    A, B, _, _ = ripjax.linearize()
    out = {"C2": np.asarray(ripjax.place(A, B, ripjax.C2)).reshape(4)}
    d = json.loads((ROOT / "results" / "optimized_poles.json").read_text())
    for name in ("caught_u_max_10", "caught"):
        out[f"optimized:{name}"] = np.asarray(d[name]["K"], float)
    return out


def _measures(K):
    t = time.perf_counter()
    m = rig_measures(K, DEFAULT_RIG, **HELD_OUT)
    m["wall_s"] = time.perf_counter() - t
    m["K"] = np.asarray(K).reshape(4).tolist()
    return m


_COLS = ("caught_ideal", "caught_nominal_rig", "caught_mean", "caught_worst", "caught_q10")


def _brief(m):
    return {k: round(m[k], 4) for k in _COLS}


def _table(rows: dict) -> str:
    lines = ["| design | poles | ideal loop (10 V) | rig, nominal plant | rig plants: mean | worst | 10 % quantile |",
             "|---|---|---|---|---|---|---|"]
    for name, (poles, m) in rows.items():
        p = ", ".join(f"{z.real:.2f}{z.imag:+.2f}i" if abs(z.imag) > 1e-9 else f"{z.real:.2f}" for z in poles)
        lines.append(f"| {name} | {p} | " + " | ".join(f"{m[k]:.3f}" for k in _COLS) + " |")
    return "\n".join(lines) + "\n"


def _worst_plant_response(K, m, x0):
    """x1(t) from ``x0`` on the design's worst held-out plant."""
    plants = sample_plants(HELD_OUT["M"], DEFAULT_RIG.tolerance, HELD_OUT["seed"])
    i = int(np.argmin(m["caught_per_plant"]))
    p = ripjax.Params(**{k: float(np.asarray(getattr(plants, k))[i]) for k in plants.keys()}, model=plants.model)
    t, x = rig_simulate(K, np.asarray(x0)[None], params=p, t_final=5.0)
    return np.asarray(t), np.asarray(x)[0, :, 0], i


def _budget_text(training: dict, key: str) -> str:
    """``300 s`` (a wall-clock run) or ``60 steps`` / ``97 evaluations`` (a count)."""
    count = training.get("steps" if key == "gradient" else "evaluations")
    if count is not None:
        return f"{count} {'steps' if key == 'gradient' else 'evaluations'}"
    return f"{training['budget_s']:g} s"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--budget", type=float, default=None,
                    help="wall-clock seconds per method: alone, the budget; with --steps/--evaluations, a cap on top")
    ap.add_argument("--steps", type=int, default=None,
                    help="the gradient's budget in Adam steps (deterministic; default 231, as shipped)")
    ap.add_argument("--evaluations", type=int, default=None,
                    help="CMA-ES's budget in scored candidates (deterministic; default 585, as shipped)")
    ap.add_argument("--plants", type=int, default=48, help="training plants (seed 100; default 48)")
    ap.add_argument("--states", type=int, default=128, help="training states (Sobol seed 1; default 128)")
    ap.add_argument("--grad-states", type=int, default=32, help="of those, the gradient's (default 32)")
    ap.add_argument("--lr", type=float, default=0.05)
    ap.add_argument("--out", default=str(ROOT / "results" / "rig"))
    ap.add_argument("--measures-only", action="store_true")
    ap.add_argument("--report-only", action="store_true",
                    help="remake the sensitivity, table, figure and results entries from robust_search.json")
    a = ap.parse_args(argv)
    if a.budget is None and a.steps is None and a.evaluations is None:
        a.steps, a.evaluations = 231, 585  # the shipped results' budgets (deterministic)
    if (a.steps is None) != (a.evaluations is None) and a.budget is None:
        ap.error("give both --steps and --evaluations (or --budget)")
    out = Path(a.out)
    if a.report_only:
        _report(out)
        return
    refs = _references()
    measures = {}
    for name, K in refs.items():
        measures[name] = _measures(K)
        print(name, _brief(measures[name]), flush=True)
    measures["command"] = "python experiments/robust_search.py (rig_measures: M=16, seed 0, 4096 states)"
    _write(out / "measures.json", json.dumps(measures, indent=1))
    if a.measures_only:
        return

    X = sobol_states(a.states, seed=1)
    plants = sample_plants(a.plants, DEFAULT_RIG.tolerance, seed=100)
    theta0 = poles_to_theta(ripjax.C2)
    grad = run_robust_gradient(theta0, X, plants, a.budget, steps=a.steps, lr=a.lr, X_grad=X[: a.grad_states],
                               progress=True)
    grad["measures"] = _measures(grad["K"])
    print("gradient", grad["steps"], "steps, train", round(grad["best_train_hard"], 4), _brief(grad["measures"]),
          flush=True)
    cmaes = run_robust_cmaes(theta0, X, plants, a.budget, evaluations=a.evaluations, progress=True)
    cmaes["measures"] = _measures(cmaes["K"])
    print("cma-es", cmaes["evals"], "evals, train", round(cmaes["best_train_hard"], 4), _brief(cmaes["measures"]),
          flush=True)
    budget = "".join(f" --{k} {v:g}" for k, v in (("budget", a.budget), ("steps", a.steps),
                                                   ("evaluations", a.evaluations)) if v is not None)
    command = (f"python experiments/robust_search.py{budget} --plants {a.plants} --states {a.states} "
               f"--grad-states {a.grad_states} --lr {a.lr:g}")
    machine = f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.1f}"
    training = {"plants": a.plants, "plant_seed": 100, "states": len(X), "state_seed": 1,
                "grad_states": a.grad_states, "budget_s": a.budget, "steps": a.steps, "evaluations": a.evaluations,
                "start": "C2",
                "aggregate": DEFAULT_AGGREGATE.to_dict(), "rig": DEFAULT_RIG.to_dict()}
    pick = "gradient" if grad["best_train_hard"] >= cmaes["best_train_hard"] else "cmaes"
    _write(out / "robust_search.json", json.dumps(
        {"gradient": grad, "cmaes": cmaes, "reference_measures": measures, "training": training, "chosen": pick,
         "held_out": HELD_OUT, "command": command, "machine": machine}, indent=1))
    _report(out)


def _report(out: Path):
    """Sensitivity, table, figure and the results entries from ``robust_search.json``."""
    run = json.loads((out / "robust_search.json").read_text())
    grad, cmaes, measures, pick = run["gradient"], run["cmaes"], run["reference_measures"], run["chosen"]
    command, machine, training = run["command"], run["machine"], run["training"]
    refs = _references()
    chosen = {"gradient": grad, "cmaes": cmaes}[pick]

    # Which tolerance matters, for C2, the ideal optimum and the robust one.
    K_robust = np.asarray(chosen["K"])
    sens = {name: rig_sensitivity(K, DEFAULT_RIG, n_states=1024)
            for name, K in (("C2", refs["C2"]), ("optimized:caught_u_max_10", refs["optimized:caught_u_max_10"]),
                            ("rig_robust", K_robust))}
    sens["command"] = command + " (rig_sensitivity, 1024 states)"
    _write(out / "sensitivity.json", json.dumps(sens, indent=1))

    # The table, the figure and the results entries.
    rows = {"C2 (paper)": (np.asarray(ripjax.C2), measures["C2"])}
    d = json.loads((ROOT / "results" / "optimized_poles.json").read_text())
    for name in ("caught_u_max_10", "caught"):
        rows[f"ideal optimum `optimized:{name}`"] = (np.array([complex(*z) for z in d[name]["poles"]]),
                                                    measures[f"optimized:{name}"])
    rows[f"robust gradient ({grad['steps']} steps)"] = (theta_to_poles(grad["theta"]), grad["measures"])
    rows[f"robust CMA-ES ({cmaes['evals']} evaluations)"] = (theta_to_poles(cmaes["theta"]), cmaes["measures"])
    table = _table(rows)
    _write(out / "robust_table.md", f"<!-- {command}; {machine} -->\n" + table)
    print(table)

    from ripjax.viz.plots import save
    from ripjax.viz.robust_figures import robust_figure

    ideal, label = "ideal optimum\n(caught, 10 V)", {"gradient": "robust gradient", "cmaes": "robust CMA-ES"}
    designs = {"C2": measures["C2"], ideal: measures["optimized:caught_u_max_10"],
               label["gradient"]: grad["measures"], label["cmaes"]: cmaes["measures"]}
    hist = {label["gradient"]: [(h["wall_s"], h["train_hard"]) for h in grad["history"] if "train_hard" in h],
            label["cmaes"]: [(h["wall_s"], h["train_hard"]) for h in cmaes["history"]]}
    x0 = [1.0, 0.6, 0.0, 0.0]
    responses = {}
    for name, K, m in ((ideal, refs["optimized:caught_u_max_10"], measures["optimized:caught_u_max_10"]),
                       (label[pick] + " (rig_robust)", K_robust, chosen["measures"])):
        t, x1, i = _worst_plant_response(K, m, x0)
        responses[name] = (t, x1, f"plant {i}, x(0) = {x0}")
    fig = robust_figure(designs, hist, responses)
    tmp = out / "robust_comparison.tmp.png"
    save(fig, tmp, dpi=110)
    os.replace(tmp, out / "robust_comparison.png")

    def entry(r, note):
        return {
            "poles": [[float(z.real), float(z.imag)] for z in theta_to_poles(r["theta"])],
            "K": [float(v) for v in r["K"]], "u_max": DEFAULT_RIG.u_max,
            "objective": "caught on the rig: 0.5 mean + 0.5 mean of the worst quarter of the training plants",
            "rig": DEFAULT_RIG.to_dict(), "robust_measures": r["measures"],
            "method": f"{r['method']}, {_budget_text(training, 'gradient' if r is grad else 'cmaes')} from C2; {note}",
            "training": training, "command": command, "machine": machine,
        }

    entries = {"rig_robust": entry(chosen, "the better training score of the two robust searches")}
    if pick != "gradient":
        entries["rig_robust_gradient"] = entry(grad, "the gradient search's result (not the better training score)")
    f = ROOT / "results" / "optimized_poles.json"  # python scripts/package_data.py copies it into the package
    data = json.loads(f.read_text())
    data.update(entries)
    _write(f, json.dumps(data))


if __name__ == "__main__":
    main()
