"""The recovery study of issue 21: does `ripjax identify` recover the plant from synthetic rig logs?

Setting (the issue's targets): synthetic logs from the rig model (ripjax.identify.synthetic.rig_log), the full
model, 1 kHz, 2048 counts/rev (the default rig's encoder), quantised angles, the recommended experiment of
`ripjax excite` on the preset (a 17 s chirp 0.2-4 Hz + 3 s at the pendulum's frequency = 20 s of excitation with
the pendulum hanging, then 10 s of free swing at 0 V); per preset, plants whose m, r, L, Je, Be, Km, Bp are each
drawn uniform within +-20 % of the preset (Kf, the Coulomb torques and the dead-band stay 0).  The template of
each fit is the preset with the true m (the one number the logs cannot give: the pendulum is weighed; see
ripjax.identify.coords), and the fit frees every model key but g (the default of `ripjax identify`).

Stages (all by default):
  recovery  every plant: errors of a, b, c, m g L, Km, Be, Bp; |error| <= 3 sigma coverage over every estimate
  timing    `ripjax identify` on one 30 s log in a fresh process (the 60 s target)
  compare   the gradient fit against CMA-ES on the same residual and start, CMA-ES given 10x the fit's wall-clock
  paper     the same recovery on the paper's model (10 plants within +-20 % of Table 1, Kf included)
  robust    the end-to-end check: a robust design (ripjax optimize --rig, CMA-ES, a small evaluation budget) on the
            identified plant and one on the true plant, both measured on the true plant's rig

    python experiments/identify_recovery.py --plants 20          # writes results/identify/
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)  # an entry point: the fit runs in float64 (as the CLI does)

import numpy as np  # noqa: E402

from ripjax import load_params  # noqa: E402
from ripjax.identify import excitation, fit, make_problem, write_log  # noqa: E402
from ripjax.identify.cmaes import fit_cmaes  # noqa: E402
from ripjax.identify.fit import DEFAULT_SETTINGS  # noqa: E402
from ripjax.identify.synthetic import rig_log  # noqa: E402
from ripjax.params import params_to_toml  # noqa: E402
from ripjax.rig import DEFAULT_RIG  # noqa: E402

PRESETS = ("srv02-rotpen", "qube-servo-2")
DRAWN = ("m", "r", "L", "Je", "Be", "Km", "Bp")
SPREAD = 0.20
COMBOS = ("a", "b", "c", "mgL", "Km", "Be", "Bp")
DOMINANT = ("a", "b", "c", "mgL", "Km")
RIG = DEFAULT_RIG  # 1 ms, 2048 counts/rev, 10 V
ROOT = Path(__file__).resolve().parent.parent


def draw_plants(preset: str, n: int, seed: int) -> list:
    nominal = load_params(preset)
    rng = np.random.default_rng(seed)
    return [nominal.replace(**{k: float(getattr(nominal, k)) * rng.uniform(1 - SPREAD, 1 + SPREAD) for k in DRAWN})
            for _ in range(n)]


def experiment_log(true, preset: str, name: str):
    e = excitation(load_params(preset), Ts=RIG.Ts, t_chirp=17.0, t_pump=3.0, t_free=10.0)
    return rig_log(true, e.t, e.u, rig=RIG, name=name)


def template_of(true, preset: str):
    return load_params(preset).replace(m=true.m)  # the pendulum weighed


def errors(result, true) -> dict:
    from ripjax.identify import combinations

    truth = combinations(true)
    est = dict(zip(result.names, result.estimate, strict=True))
    se = dict(zip(result.names, result.se, strict=True))
    se_gn = dict(zip(result.names, result.se_gn, strict=True))
    i = result.names.index("mgL")
    est["b"] = result.combinations["b"]
    se["b"] = 2 * est["b"] * float(result.se[i]) / float(result.estimate[i])
    se_gn["b"] = 2 * est["b"] * float(result.se_gn[i]) / float(result.estimate[i])
    rows = {}
    for k in est:
        t = truth.get(k, 0.0)
        rows[k] = {"true": t, "estimate": float(est[k]), "se": float(se[k]),
                   "rel_error": (float(est[k]) - t) / t if t else None,
                   "z": (float(est[k]) - t) / float(se[k]) if se[k] > 0 else None,
                   "z_gn": (float(est[k]) - t) / float(se_gn[k]) if se_gn[k] > 0 else None}
    return rows


def stage_recovery(n: int, out: Path) -> dict:
    per = {}
    for pi, preset in enumerate(PRESETS):
        rows = []
        for i, true in enumerate(draw_plants(preset, n, seed=100 + pi)):
            log = experiment_log(true, preset, f"{preset} plant {i}")
            t0 = time.perf_counter()
            r = fit(log, template_of(true, preset))
            wall = time.perf_counter() - t0
            rows.append({"plant": i, "true": true.to_dict(), "fit": errors(r, true), "iterations": r.iterations,
                         "wall_s": wall, "sigma_rad": r.sigma})
            worst = max(abs(rows[-1]["fit"][k]["rel_error"]) for k in DOMINANT)
            print(f"{preset} plant {i}: {r.iterations} iterations, {wall:.1f} s, worst dominant error "
                  f"{100 * worst:.3f} %", flush=True)
        per[preset] = rows
    (out / "recovery.json").write_text(json.dumps(per, indent=1) + "\n")
    return per


def summarise(per: dict) -> dict:
    s = {}
    for preset, rows in per.items():
        keys = rows[0]["fit"].keys()
        zs = [rows_i["fit"][k]["z"] for rows_i in rows for k in keys if rows_i["fit"][k]["z"] is not None]
        s[preset] = {
            "plants": len(rows),
            "max_abs_rel_error": {k: max(abs(r["fit"][k]["rel_error"]) for r in rows) for k in COMBOS},
            "coverage_3sigma": float(np.mean(np.abs(zs) <= 3)),
            "coverage_3sigma_gauss_newton": float(np.mean(np.abs([r["fit"][k]["z_gn"] for r in rows for k in keys
                                                                  if r["fit"][k]["z_gn"] is not None]) <= 3)),
            "estimates": len(zs),
            "wall_s_median": float(np.median([r["wall_s"] for r in rows[1:] or rows])),
            "iterations_max": max(r["iterations"] for r in rows),
        }
    return s


def table_md(summary: dict, extra: dict) -> str:
    lines = ["| preset | plants | " + " | ".join(f"max \\|err\\| {k}" for k in COMBOS)
             + " | 3σ coverage | median fit time |",
             "|---" * (len(COMBOS) + 4) + "|"]
    for preset, s in summary.items():
        errs = " | ".join(f"{100 * s['max_abs_rel_error'][k]:.3f} %" for k in COMBOS)
        lines.append(f"| {preset} | {s['plants']} | {errs} | {100 * s['coverage_3sigma']:.1f} % of {s['estimates']} | "
                     f"{s['wall_s_median']:.1f} s |")
    lines.append("")
    lines.append("Targets: dominant combinations (a, b, c, m g L, Km) within 1 %, damping (Be, Bp) within 10 %, on "
                 "every plant; |error| <= 3σ for >= 95 % of the estimates (every fitted coordinate, the Coulomb "
                 "torques, dead-band and Kf, whose true value is 0, included; b derived).")
    for k, v in extra.items():
        lines.append(f"- {k}: {v}")
    return "\n".join(lines) + "\n"


def figure(per: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    fig = Figure(figsize=(12, 4.4), layout="constrained")
    ax1, ax2 = fig.subplots(1, 2, width_ratios=[2, 1])
    for j, (preset, rows) in enumerate(per.items()):
        for i, k in enumerate(COMBOS):
            e = [100 * abs(r["fit"][k]["rel_error"]) for r in rows]
            ax1.scatter(np.full(len(e), i + 0.15 * (2 * j - 1)), e, s=12, alpha=0.7,
                        color=f"C{j}", label=preset if i == 0 else None)
        zs = [r["fit"][k]["z"] for r in rows for k in r["fit"] if r["fit"][k]["z"] is not None]
        ax2.hist(np.clip(zs, -6, 6), bins=np.linspace(-6, 6, 49), alpha=0.55, color=f"C{j}", label=preset)
    ax1.set_xticks(range(len(COMBOS)), [k if k != "mgL" else "m g L" for k in COMBOS])
    ax1.set_yscale("log")
    ax1.axhline(1, color="k", ls="--", lw=0.8)
    ax1.axhline(10, color="k", ls=":", lw=0.8)
    ax1.text(-0.4, 1.15, "1 % (a, b, c, m g L, Km)", ha="left", fontsize=8)
    ax1.text(-0.4, 11.5, "10 % (Be, Bp)", ha="left", fontsize=8)
    ax1.set_ylabel("|estimate − true| / true [%]")
    ax1.set_title("error of each identifiable combination, every plant (±20 % around each preset)", fontsize=10)
    ax1.legend(fontsize=8, loc="lower right")
    ax2.axvline(-3, color="k", ls="--", lw=0.8)
    ax2.axvline(3, color="k", ls="--", lw=0.8)
    ax2.set_xlabel("(estimate − true) / standard error (clipped at ±6)")
    ax2.set_title("standard errors against the errors", fontsize=10)
    ax2.legend(fontsize=8)
    fig.savefig(path, dpi=130)


def stage_paper(n: int) -> dict:
    """The same recovery on the paper's model at Table 1 (its seven keys but g drawn within +-20 %, Kf included)."""
    from ripjax import PAPER_PARAMS

    rng = np.random.default_rng(300)
    rows = []
    for i in range(n):
        true = PAPER_PARAMS.replace(**{k: float(getattr(PAPER_PARAMS, k)) * rng.uniform(1 - SPREAD, 1 + SPREAD)
                                       for k in ("m", "r", "L", "Je", "Be", "Km", "Kf")})
        e = excitation(PAPER_PARAMS, Ts=RIG.Ts, t_chirp=17.0, t_pump=3.0, t_free=10.0)
        r = fit(rig_log(true, e.t, e.u, rig=RIG, name=f"paper plant {i}"), PAPER_PARAMS.replace(m=true.m))
        rows.append({"plant": i, "true": true.to_dict(), "fit": errors(r, true), "iterations": r.iterations,
                     "wall_s": r.wall_s})
        print(f"paper plant {i}: {r.iterations} iterations", flush=True)
    zs = [v["z"] for r in rows for v in r["fit"].values()]
    keys = rows[0]["fit"].keys()
    return {"plants": n, "max_abs_rel_error": {k: max(abs(r["fit"][k]["rel_error"]) for r in rows) for k in keys},
            "coverage_3sigma": float(np.mean(np.abs(zs) <= 3)), "estimates": len(zs), "rows": rows}


def stage_timing(out: Path) -> dict:
    """`ripjax identify` on one 30 s log in a fresh process: wall-clock including the start-up and compilation."""
    preset = PRESETS[0]
    true = draw_plants(preset, 1, seed=100)[0]
    with tempfile.TemporaryDirectory() as d:
        write_log(Path(d) / "log.csv", experiment_log(true, preset, "timing"), ["the recovery study's timing log"])
        (Path(d) / "template.toml").write_text(params_to_toml(template_of(true, preset)))
        cmd = [sys.executable, "-m", "ripjax.cli", "identify", str(Path(d) / "log.csv"), "--params",
               str(Path(d) / "template.toml"), "--out", str(Path(d) / "fit"), "--quiet"]
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, env={**os.environ, "RIPJAX_CACHE_DIR": str(Path(d) / "cache")})
        wall = time.perf_counter() - t0
        rec = json.loads((Path(d) / "fit" / "fit.json").read_text())
    res = {"command": "ripjax identify log.csv --params template.toml --out fit (30 s at 1 kHz, empty compilation "
                      "cache)", "wall_s": wall, "fit_wall_s": rec["wall_s"], "iterations": rec["iterations"]}
    print(f"timing: {wall:.1f} s for the whole command ({rec['wall_s']:.1f} s in the fit)", flush=True)
    return res


def stage_compare(out: Path, factor: float = 10.0) -> dict:
    from ripjax.viz.identify_plots import plot_fit_comparison

    preset = PRESETS[0]
    true = draw_plants(preset, 1, seed=100)[0]
    log = experiment_log(true, preset, "compare")
    template = template_of(true, preset)
    fit(log, template)  # compiles
    problem = make_problem([log], template, None, DEFAULT_SETTINGS)
    n = problem.n_residuals
    times, costs = [0.0], []
    t0 = time.perf_counter()

    def progress(i, cost, lam):
        times.append(time.perf_counter() - t0)
        costs.append(cost)

    r = fit(log, template, progress=progress, problem=problem)
    wall_lm = time.perf_counter() - t0
    from ripjax.identify import residuals

    ry, rc = residuals(problem, np.zeros(len(r.names)), problem.X0)
    start = float(np.sum(ry**2) + np.sum(rc**2))
    lm_curve = (times, [math.sqrt(c / n) for c in [start, *costs]])
    c = fit_cmaes(problem, budget_s=factor * wall_lm, seed=0)
    cm_curve = (c["seconds"], [math.sqrt(v / n) for v in c["best_cost"]])
    fig = plot_fit_comparison(
        {f"Levenberg-Marquardt (jax.jacfwd), {r.iterations} iterations": lm_curve,
         f"CMA-ES, {c['evaluations']} evaluations ({factor:g}x the wall-clock)": cm_curve},
        title=f"{preset}, one 30 s log: {len(r.names)} combinations + {4 * problem.H.shape[0]} segment starts, same "
              "residual and start")
    fig.savefig(out / "comparison.png", dpi=130)
    res = {"lm": {"wall_s": wall_lm, "final_rms_rad": lm_curve[1][-1], "iterations": r.iterations},
           "cmaes": {"wall_s": c["wall_s"], "final_rms_rad": cm_curve[1][-1], "evaluations": c["evaluations"]},
           "start_rms_rad": lm_curve[1][0], "unknowns": problem.n_unknowns}
    print(f"compare: LM {lm_curve[1][-1]:.3g} rad in {wall_lm:.1f} s; CMA-ES {cm_curve[1][-1]:.3g} rad in "
          f"{c['wall_s']:.1f} s ({c['evaluations']} evaluations)", flush=True)
    return res


def stage_robust(out: Path, evaluations: int, plants: int, n_train: int) -> dict:
    """A robust design on the identified plant and one on the true plant (same tolerance, budget and seeds), both
    measured on the true plant's rig (the srv02-rotpen profile)."""
    from ripjax.cli import main
    from ripjax.rig import load_rig, rig_verdicts
    from ripjax.search import sobol_states

    preset = PRESETS[0]
    true = draw_plants(preset, 1, seed=100)[0]
    rig = load_rig(preset)
    res = {"preset": preset, "evaluations": evaluations, "plants": plants, "n_train": n_train}
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        log = rig_log(true, *excitation(load_params(preset), Ts=rig.Ts)[:2], rig=rig, name="robust")
        write_log(d / "log.csv", log)
        (d / "template.toml").write_text(params_to_toml(template_of(true, preset)))
        (d / "true.toml").write_text(params_to_toml(true))
        assert main(["identify", str(d / "log.csv"), "--params", str(d / "template.toml"), "--out", str(d / "fit"),
                     "--quiet"]) == 0
        common = ["--rig", preset, "--tolerance", str(d / "fit" / "tolerance.toml"), "--method", "cmaes",
                  "--evaluations", str(evaluations), "--plants", str(plants), "--n-train", str(n_train),
                  "--validation-plants", "4", "--n-validation", "256", "--quiet"]
        designs = (("identified", d / "fit" / "params.toml"), ("true", d / "true.toml"),
                   ("preset", d / "template.toml"))  # the preset (with the weighed m): what a user had before
        for who, params in designs:
            assert main(["optimize", "--params", str(params), *common, "--out", str(d / f"{who}.json")]) == 0
            res[who] = json.loads((d / f"{who}.json").read_text())
        X = np.asarray(sobol_states(4096, seed=7))
        for who, _ in designs:
            K = np.asarray(res[who]["K"])
            res[who] = {"poles": res[who]["poles"], "K": K.tolist(),
                        "caught_true_rig": float(rig_verdicts(K, X, rig=rig, params=true).caught.mean())}
        res["tolerance"] = (d / "fit" / "tolerance.toml").read_text()
    res["difference"] = res["identified"]["caught_true_rig"] - res["true"]["caught_true_rig"]
    res["difference_preset"] = res["preset"]["caught_true_rig"] - res["true"]["caught_true_rig"]
    print(f"robust: identified-plant design {res['identified']['caught_true_rig']:.3f}, true-plant design "
          f"{res['true']['caught_true_rig']:.3f}, preset design {res['preset']['caught_true_rig']:.3f} on the true "
          "plant's rig", flush=True)
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--plants", type=int, default=20)
    ap.add_argument("--stage", choices=("all", "recovery", "paper", "timing", "compare", "robust"), default="all")
    ap.add_argument("--evaluations", type=int, default=17)
    ap.add_argument("--robust-plants", type=int, default=8)
    ap.add_argument("--n-train", type=int, default=64)
    ap.add_argument("--out", default=str(ROOT / "results" / "identify"))
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    summary_path = out / "summary.json"
    summary = json.loads(summary_path.read_text()) if summary_path.exists() else {}
    summary["machine"] = f"{platform.node()} ({os.cpu_count()} cores), {platform.processor() or platform.machine()}"
    t0 = time.perf_counter()
    commands = summary.setdefault("commands", {})
    this = "python experiments/identify_recovery.py " + " ".join(argv or sys.argv[1:])

    def save(stage):
        commands[stage] = this
        summary_path.write_text(json.dumps(summary, indent=1) + "\n")

    if args.stage in ("all", "recovery"):
        per = stage_recovery(args.plants, out)
        summary["recovery"] = summarise(per)
        figure(per, out / "recovery.png")
        save("recovery")
    elif (out / "recovery.json").exists():  # a later stage alone: the table is remade from the saved plants
        per = json.loads((out / "recovery.json").read_text())
        summary["recovery"] = summarise(per)
        figure(per, out / "recovery.png")
    if args.stage in ("all", "paper"):
        summary["paper_model"] = stage_paper(min(args.plants, 10))
        save("paper")
    if args.stage in ("all", "timing"):
        summary["timing"] = stage_timing(out)
        save("timing")
    if args.stage in ("all", "compare"):
        summary["compare"] = stage_compare(out)
        save("compare")
    if args.stage in ("all", "robust"):
        summary["robust"] = stage_robust(out, args.evaluations, args.robust_plants, args.n_train)
        save("robust")
    summary_path.write_text(json.dumps(summary, indent=1) + "\n")
    if "recovery" in summary:
        extra = {}
        if "paper_model" in summary:
            pm = summary["paper_model"]
            worst = ", ".join(f"{k} {100 * v:.3f} %" for k, v in pm["max_abs_rel_error"].items())
            extra[f"the paper's model, {pm['plants']} plants within ±20 % of Table 1"] = (
                f"max |error| {worst}; 3σ coverage {100 * pm['coverage_3sigma']:.1f} % of {pm['estimates']}")
        if "timing" in summary:
            wall = summary["timing"]["wall_s"]
            extra["ripjax identify on one 30 s log (fresh process, empty cache)"] = f"{wall:.1f} s (target < 60 s)"
        if "compare" in summary:
            c = summary["compare"]
            extra["gradient vs CMA-ES (10x wall-clock)"] = (f"LM {c['lm']['final_rms_rad']:.3g} rad RMS in "
                                                            f"{c['lm']['wall_s']:.1f} s; CMA-ES "
                                                            f"{c['cmaes']['final_rms_rad']:.3g} rad in "
                                                            f"{c['cmaes']['wall_s']:.1f} s")
        if "robust" in summary:
            r = summary["robust"]
            extra["end to end (caught on the true plant's rig)"] = (
                f"design on the identified plant {r['identified']['caught_true_rig']:.3f}, on the true plant "
                f"{r['true']['caught_true_rig']:.3f} (difference {r['difference']:+.3f}; target within 0.03); on the "
                f"unidentified preset {r['preset']['caught_true_rig']:.3f}")
        (out / "recovery_table.md").write_text(table_md(summary["recovery"], extra))
    print(f"done in {time.perf_counter() - t0:.0f} s; wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
