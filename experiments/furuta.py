"""The full rigid-body (Furuta) model against the paper's (issue #20): measure, re-optimise, compare.

    python experiments/furuta.py [--quick] [--stage all|search|table|figure|agree]

Stages (each writes whole files under ``results/furuta/``, temporary file then rename):

* ``search``: CMA-ES (``ripjax.search.baselines.run_baseline`` and ``ripjax.search.robust.run_robust_cmaes``),
  budgets in evaluations, on the full model: caught at Table 1 (no limit; 10 V), from ``optimized:rig_robust``
  (of the shipped sets the one that catches most on the full model); rig-robust at Table 1 (default rig), from
  ``optimized:rig_robust``; and on each preset
  (``srv02-rotpen``, ``qube-servo-2``) with its own rig profile, from C2.  K is always placed on the nominal
  plant's linearisation.  The results become the ``furuta_caught``, ``furuta_caught_u_max_10``,
  ``furuta_rig_robust``, ``srv02_rotpen_rig_robust`` and ``qube_servo_2_rig_robust`` entries of
  ``results/optimized_poles.json`` (``python scripts/package_data.py`` copies it into the package).
* ``table``: C1, C2 and every shipped ``optimized:`` set (the new ones included) under both models: held and
  caught of the ideal loop (no limit; 10 V) on held-out Sobol states (seed 0) of the default box, and the
  caught mean / worst plant on the default rig (held-out plants, seed 0).  ``furuta_table.md`` / ``.json``.
* ``figure``: where in the (x2, x4) plane (x1 = x3 = 0) the two models' caught verdicts for C2 differ
  (``c2_disagreement.png``).
* ``kf``: C1 and C2 if Table 1's Kf is back-EMF damping on the arm rate instead of a spring on the angle (the
  poles placed on that model's linearisation): reaches on the two axes and the box's held / caught fractions
  (``kf_back_emf.json``, docs/reproduction.md).
* ``presets``: C2 and each preset's robust set on the preset's own rig (``presets.json``).
* ``response``: trajectories of ``furuta_caught`` and ``furuta_caught_u_max_10`` (``responses.png``).
* ``pointmass``: the point-mass variant against the uniform rod (``point_mass.json``).
* ``agree``: float64 verdicts of the full model at Table 1 against the independent NumPy implementation
  (``ripjax.search.verify.numpy_rk4_outcomes``: generic Euler-Lagrange form, ``numpy.linalg.solve``) on random
  starts of the default box, for C2 and ``furuta_caught`` (target >= 99.5 %).  ``agreement.json``.

float32 except ``agree`` (float64); all CPU cores.  ``--quick``: small sizes, for a smoke run.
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

import jax  # noqa: E402
import numpy as np  # noqa: E402

import ripjax  # noqa: E402
from ripjax.params import PAPER_PARAMS, load_params  # noqa: E402
from ripjax.rig import DEFAULT_RIG, load_rig, sample_plants  # noqa: E402
from ripjax.search.rig_measures import rig_measures  # noqa: E402
from ripjax.search.space import poles_to_theta, theta_to_poles  # noqa: E402
from ripjax.states import sobol_states  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "results" / "furuta"
FULL = PAPER_PARAMS.replace(model="furuta")
SIZES = {  # full / quick
    "n_train": (1024, 128), "evaluations": (161, 9), "rig_evaluations": (97, 9), "plants": (48, 4),
    "rig_states": (96, 32), "n_validation": (4096, 256), "table_states": (4096, 256), "table_plants": (16, 4),
    "table_rig_states": (1024, 128), "grid": (101, 21), "agree_states": (4096, 128),
}
PRESETS = {"srv02_rotpen_rig_robust": "srv02-rotpen", "qube_servo_2_rig_robust": "qube-servo-2"}


def _write(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def _poles(entry):
    return np.array([complex(*z) for z in entry["poles"]])


def _K(poles, params=PAPER_PARAMS):
    A, B, _, _ = ripjax.linearize(params)
    return np.asarray(ripjax.place(A, B, poles), float)


def _shipped() -> dict:
    return json.loads((ROOT / "results" / "optimized_poles.json").read_text())


def _size(args, key):
    override = getattr(args, key, None)
    return override if override is not None else SIZES[key][1 if args.quick else 0]


def _machine() -> str:
    cpu = platform.processor() or platform.machine()
    return f"{platform.node()}, {os.cpu_count()} CPUs, {cpu}, jax {jax.__version__}"


# ------------------------------------------------------------------------------------------------
def stage_search(args) -> dict:
    from ripjax.poles import format_poles
    from ripjax.search.baselines import run_baseline
    from ripjax.search.gradient import SearchSettings
    from ripjax.search.robust import run_robust_cmaes

    shipped, found = _shipped(), {}
    # both start from optimized:rig_robust, the shipped set that catches most on the full model (furuta_table.md)
    for name, u_max, init in (("furuta_caught", None, "rig_robust"), ("furuta_caught_u_max_10", 10.0, "rig_robust")):
        if args.only and name not in args.only:
            continue
        t0 = time.perf_counter()
        s = SearchSettings(init=format_poles(_poles(shipped[init])), objective="caught", u_max=u_max, params=FULL,
                           n_train=_size(args, "n_train"), n_validation=_size(args, "n_validation"))
        r = run_baseline("cmaes", s, evaluations=_size(args, "evaluations"), popsize=8)
        r.update(entry_name=name, init_entry=f"optimized:{init}", wall_total_s=time.perf_counter() - t0)
        found[name] = r
        print(f"{name}: validation caught {r['measures']['caught']:.3f} ({r['wall_total_s']:.0f} s)", flush=True)
    jobs = [("furuta_rig_robust", FULL, DEFAULT_RIG, poles_to_theta(_poles(shipped["rig_robust"])),
             "optimized:rig_robust")]
    for name, preset in PRESETS.items():
        jobs.append((name, load_params(preset), load_rig(preset), poles_to_theta(ripjax.C2), "C2"))
    for name, nominal, rig, theta0, init in jobs:
        if args.only and name not in args.only:
            continue
        t0 = time.perf_counter()
        X = sobol_states(_size(args, "rig_states"), seed=1)
        plants = sample_plants(_size(args, "plants"), rig.tolerance_map(), seed=100, nominal=nominal)
        r = run_robust_cmaes(np.asarray(theta0, float), X, plants, None, rig,
                             evaluations=_size(args, "rig_evaluations"),
                             popsize=8, nominal=nominal)
        K = np.asarray(r["K"])
        r["measures"] = rig_measures(K, rig, M=_size(args, "table_plants"), seed=0,
                                     n_states=_size(args, "n_validation"), params=nominal)
        r.update(entry_name=name, init_entry=init, params=nominal.to_dict(), rig=rig.to_dict(),
                 wall_total_s=time.perf_counter() - t0)
        found[name] = r
        m = r["measures"]
        print(f"{name}: held-out mean {m['caught_mean']:.3f}, worst {m['caught_worst']:.3f} "
              f"({r['wall_total_s']:.0f} s)", flush=True)
    prev = json.loads((OUT / "search.json").read_text()) if args.only and (OUT / "search.json").exists() else {}
    runs = {k: v for k, v in prev.items() if k not in ("command", "machine")}
    for name in found:  # each run keeps the command that made it
        found[name]["command"] = _command(args)
    _write(OUT / "search.json", json.dumps({**runs, **found, "command": _command(args), "machine": _machine()},
                                           indent=1))
    if not args.quick:
        _ship(found, args)
    return found


def stage_ship(args) -> None:
    """The optimized: entries from ``search.json`` (what ``search`` does at its end, for a search that ran)."""
    found = json.loads((OUT / "search.json").read_text())
    _ship({k: v for k, v in found.items() if isinstance(v, dict) and "theta" in v}, args)


def _ship(found: dict, args) -> None:
    entries = {}
    for name, r in found.items():
        e = {"poles": [[float(z.real), float(z.imag)] for z in theta_to_poles(r["theta"])],
             "K": [float(v) for v in r["K"]], "objective": "caught", "method": r.get("method", "cmaes"),
             "init": r["init_entry"], "command": r.get("command", _command(args)), "machine": _machine(),
             "training": {"evaluations": _size(args, "rig_evaluations" if "rig" in r else "evaluations"),
                          "n_train": _size(args, "rig_states" if "rig" in r else "n_train"),
                          "plants": _size(args, "plants") if "rig" in r else None}}
        if "rig" in r:
            e.update(u_max=r["rig"]["u_max"], rig=r["rig"], params=r["params"], robust_measures=r["measures"],
                     objective="caught on the rig: 0.5 mean + 0.5 mean of the worst quarter of the training plants")
        else:
            e.update(u_max=10.0 if name.endswith("u_max_10") else None, params=FULL.to_dict(),
                     **{k: r["measures"][k] for k in
                     ("held", "caught", "peak_u_V", "arm_travel_rad", "settling_time_s", "n_validation")})
        entries[name] = e
    f = ROOT / "results" / "optimized_poles.json"  # python scripts/package_data.py copies it into the package
    data = json.loads(f.read_text())
    data.update(entries)
    _write(f, json.dumps(data))


# ------------------------------------------------------------------------------------------------
def _designs() -> dict:
    d = {"C1 (paper)": np.asarray(ripjax.C1), "C2 (paper)": np.asarray(ripjax.C2)}
    for name, e in _shipped().items():
        d[f"optimized:{name}"] = _poles(e)
    return d


def stage_table(args) -> dict:
    from ripjax.metrics import verdicts
    from ripjax.search.problem import DEFAULT_REGION, sobol_states

    X = sobol_states(_size(args, "table_states"), DEFAULT_REGION, seed=0)
    rows = {}
    for label, poles in _designs().items():
        row = {}
        for model, p in (("paper", PAPER_PARAMS), ("furuta", FULL)):
            K = _K(poles, p)  # the same K: both models have the same linearisation at Table 1
            for lim, u in (("none", None), ("10V", 10.0)):
                v = verdicts(K, X, params=p, u_max=u)
                row[f"{model}_held_{lim}"] = float(v.held.mean())
                row[f"{model}_caught_{lim}"] = float(v.caught.mean())
            m = rig_measures(K, DEFAULT_RIG, M=_size(args, "table_plants"), seed=0,
                             n_states=_size(args, "table_rig_states"), params=p)
            row[f"{model}_rig_mean"], row[f"{model}_rig_worst"] = m["caught_mean"], m["caught_worst"]
        rows[label] = row
        print(label, {k: round(v, 3) for k, v in row.items()}, flush=True)
    head = ("| design | model | held, none | caught, none | held, 10 V | caught, 10 V | rig mean | rig worst |\n"
            "|---|---|---|---|---|---|---|---|\n")
    lines = []
    for label, r in rows.items():
        for model in ("paper", "furuta"):
            cells = [r[f"{model}_{k}"] for k in ("held_none", "caught_none", "held_10V", "caught_10V", "rig_mean",
                                                 "rig_worst")]
            lines.append(f"| {label if model == 'paper' else ''} | {model} | " + " | ".join(f"{c:.3f}" for c in cells)
                         + " |")
    note = (f"<!-- {_command(args)}; {len(X)} Sobol states (seed 0) of the default box, rig: "
            f"{_size(args, 'table_plants')} held-out plants (seed 0) x {_size(args, 'table_rig_states')} states; "
            f"{_machine()} -->\n")
    _write(OUT / "furuta_table.md", note + head + "\n".join(lines) + "\n")
    _write(OUT / "furuta_table.json", json.dumps({"rows": rows, "command": _command(args), "machine": _machine(),
                                                  "n_states": len(X)}, indent=1))
    return rows


# ------------------------------------------------------------------------------------------------
def stage_figure(args) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    from ripjax.metrics import verdicts

    n = _size(args, "grid")
    x2, x4 = np.linspace(-np.pi / 2, np.pi / 2, n), np.linspace(-10, 10, n)
    G2, G4 = np.meshgrid(x2, x4)
    X = np.stack([0 * G2, G2, 0 * G2, G4], axis=-1).reshape(-1, 4)
    K = _K(ripjax.C2)
    c = {m: verdicts(K, X, params=p).caught.reshape(n, n) for m, p in (("paper", PAPER_PARAMS), ("furuta", FULL))}
    code = np.where(c["paper"] & c["furuta"], 3, np.where(c["paper"], 2, np.where(c["furuta"], 1, 0)))
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    cmap = ListedColormap(["#eeeeee", "#1b9e77", "#d95f02", "#7570b3"])
    ax.pcolormesh(x2, x4, code, cmap=cmap, vmin=-0.5, vmax=3.5, shading="nearest")
    for k, lab in enumerate(["neither catches", "only the full model", "only the paper's model", "both catch"]):
        ax.plot([], [], "s", color=cmap(k), label=f"{lab} ({(code == k).mean():.1%})")
    for deg, ls in ((10, ":"), (20, "--")):  # where Quanser's balance controllers switch on
        for sgn in (-1, 1):
            ax.axvline(sgn * np.deg2rad(deg), color="k", ls=ls, lw=0.9,
                       label=f"Quanser balance engage |x2| = {deg} deg" if sgn > 0 else None)
    ax.set_xlabel("x2(0), pendulum angle [rad]")
    ax.set_ylabel("x4(0), pendulum rate [rad/s]")
    ax.set_title("C2, caught from (0, x2, 0, x4): paper's eqs. (4)-(8) vs the full model")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2, fontsize=8, frameon=False)
    tmp = OUT / "c2_disagreement.tmp.png"
    OUT.mkdir(parents=True, exist_ok=True)
    fig.savefig(tmp, dpi=110, bbox_inches="tight")
    os.replace(tmp, OUT / "c2_disagreement.png")
    _write(OUT / "c2_disagreement.json", json.dumps({
        "grid": n, "differ": float((c["paper"] != c["furuta"]).mean()), "caught_paper": float(c["paper"].mean()),
        "caught_furuta": float(c["furuta"].mean()), "command": _command(args), "machine": _machine()}, indent=1))


# ------------------------------------------------------------------------------------------------
def stage_agree(args) -> dict:
    from ripjax.metrics import verdicts
    from ripjax.search.verify import numpy_rk4_outcomes

    out = {}
    with jax.enable_x64(True):
        rng = np.random.default_rng(7)
        X = rng.uniform([-np.pi, -np.pi / 2, -5, -10], [np.pi, np.pi / 2, 5, 10], size=(_size(args, "agree_states"), 4))
        sets = {"C2": np.asarray(ripjax.C2)}
        shipped = _shipped()
        sets["optimized:" + ("furuta_caught" if "furuta_caught" in shipped else "caught")] = _poles(
            shipped.get("furuta_caught", shipped["caught"]))
        for name, poles in sets.items():
            K = _K(poles, FULL)
            t0 = time.perf_counter()
            v = verdicts(K, X, params=FULL)
            ref = numpy_rk4_outcomes(K, X, FULL)
            out[name] = {"n": len(X), "held_agree": float((v.held == ref["held"]).mean()),
                         "caught_agree": float((v.caught == ref["caught"]).mean()),
                         "caught": float(v.caught.mean()), "wall_s": time.perf_counter() - t0}
            print(name, out[name], flush=True)
    _write(OUT / "agreement.json", json.dumps({**out, "precision": "float64", "reference": "numpy RK4, dt 1 ms, "
                                               "generic Euler-Lagrange form, exact sign", "command": _command(args),
                                               "machine": _machine()}, indent=1))
    return out


def stage_kf(args) -> dict:
    """C1 and C2 on the paper's model as printed (Kf a spring on x1) and with Kf read as back-EMF damping on the
    rate (``Be + Kf`` on x3, no spring), the poles placed on each model's own linearisation."""
    from ripjax.metrics import verdicts
    from ripjax.search.problem import DEFAULT_REGION, sobol_states

    plants = {"Kf spring on x1 (as printed)": PAPER_PARAMS,
              "Kf back-EMF on x3 (Be + Kf, no spring)": PAPER_PARAMS.replace(Be=PAPER_PARAMS.Be + PAPER_PARAMS.Kf,
                                                                            Kf=0.0)}
    d = np.linspace(-1.5, 1.5, 3001 if not args.quick else 301)
    X = sobol_states(_size(args, "table_states"), DEFAULT_REGION, seed=0)
    out = {}
    for label, p in plants.items():
        A, B, _, _ = ripjax.linearize(p)
        row = {"open_loop_poles": [[float(z.real), float(z.imag)] for z in np.linalg.eigvals(np.asarray(A))]}
        for name, poles in (("C1", ripjax.C1), ("C2", ripjax.C2)):
            K = _K(poles, p)
            mp2 = np.asarray(ripjax.max_pendulum_angle(K, np.stack([0 * d, d, 0 * d, 0 * d], 1), params=p))
            mp1 = np.asarray(ripjax.max_pendulum_angle(K, np.stack([d * 2, 0 * d, 0 * d, 0 * d], 1), params=p))
            v = verdicts(K, X, params=p)
            v10 = verdicts(K, X, params=p, u_max=10.0)
            row[name] = {"K": K.tolist(), "reach_x2_held": _reach(d, mp2 < np.pi),
                         "held_box_10V": float(v10.held.mean()), "caught_box_10V": float(v10.caught.mean()),
                         "peak_u_V_p50": float(np.median(v.peak_u)), "peak_u_V_p90": float(np.quantile(v.peak_u, 0.9)),
                         "reach_x1_held_up_to_3rad": float(_reach(2 * d, mp1 < np.pi)),
                         "held_box": float(v.held.mean()), "caught_box": float(v.caught.mean())}
        out[label] = row
        print(label, json.dumps(row)[:400], flush=True)
    _write(OUT / "kf_back_emf.json", json.dumps({**out, "grid": len(d), "n_states": len(X), "command": _command(args),
                                                 "machine": _machine()}, indent=1))
    return out


def stage_pointmass(args) -> dict:
    """What the point-mass variant (m L^2 in the lean inertia and the couplings) changes against the uniform rod:
    held / caught of the ideal loop (no limit; 10 V) for C2 and the shipped sets, and how many verdicts differ."""
    from ripjax.metrics import verdicts
    from ripjax.search.problem import DEFAULT_REGION, sobol_states

    X = sobol_states(_size(args, "table_states"), DEFAULT_REGION, seed=0)
    point = PAPER_PARAMS.replace(model="furuta_point_mass")
    names = ["C2 (paper)", "optimized:caught", "optimized:rig_robust", "optimized:furuta_caught",
             "optimized:furuta_caught_u_max_10"]
    designs = _designs()
    out = {}
    for label in [n for n in names if n in designs]:
        K = _K(designs[label], FULL)
        row = {}
        for lim, u in (("none", None), ("10V", 10.0)):
            rod, pm = verdicts(K, X, params=FULL, u_max=u), verdicts(K, X, params=point, u_max=u)
            row[lim] = {"caught_rod": float(rod.caught.mean()), "caught_point_mass": float(pm.caught.mean()),
                        "verdicts_differ": float((rod.caught != pm.caught).mean())}
        out[label] = row
        print(label, row, flush=True)
    _write(OUT / "point_mass.json", json.dumps({**out, "n_states": len(X), "command": _command(args),
                                                "machine": _machine()}, indent=1))
    return out


def stage_response(args) -> dict:
    """Trajectories of the new sets on the full model from a few starts (arm travel, voltage): ``responses.png``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    shipped = _shipped()
    starts = [[0.0, 0.35, 0.0, 0.0], [0.0, 0.7, 0.0, 0.0], [1.0, -0.3, 2.0, 3.0], [-2.0, 0.2, -3.0, -6.0]]
    fig, axes = plt.subplots(3, 2, figsize=(10, 7.5), sharex=True)
    out = {}
    for col, (name, u) in enumerate((("furuta_caught", None), ("furuta_caught_u_max_10", 10.0))):
        K = _K(_poles(shipped[name]), FULL)
        tr = ripjax.simulate(K, np.array(starts), params=FULL, u_max=u)
        x, uu = np.asarray(tr.x), np.asarray(tr.u)
        out[name] = [{"x0": s0, "max_abs_x1": float(np.abs(x[i, :, 0]).max()), "max_abs_u": float(np.abs(uu[i]).max()),
                      "x_final": x[i, -1].tolist(), "verdict": int(np.asarray(tr.verdict)[i])}
                     for i, s0 in enumerate(starts)]
        for i, s0 in enumerate(starts):
            for row, (y, lab) in enumerate(((x[i, :, 0], "x1 arm [rad]"), (x[i, :, 1], "x2 pendulum [rad]"),
                                            (uu[i], "u [V]"))):
                axes[row, col].plot(tr.t, y, lw=1, label=str(s0) if row == 0 else None)
                axes[row, col].set_ylabel(lab)
        axes[0, col].set_title(f"optimized:{name}, full model" + (" (10 V)" if u else " (no limit)"), fontsize=10)
        axes[0, col].legend(fontsize=7)
        axes[2, col].set_xlabel("t [s]")
    fig.tight_layout()
    tmp = OUT / "responses.tmp.png"
    fig.savefig(tmp, dpi=90)
    os.replace(tmp, OUT / "responses.png")
    _write(OUT / "responses.json", json.dumps({**out, "command": _command(args), "machine": _machine()}, indent=1))
    print(json.dumps(out)[:1500])
    return out


def stage_presets(args) -> dict:
    """C2 and each preset's robust set on that preset's rig (held-out plants, seed 0): ``presets.json``."""
    shipped, out = _shipped(), {}
    for name, preset in PRESETS.items():
        nominal, rig = load_params(preset), load_rig(preset)
        for label, poles in (("C2", ripjax.C2), (f"optimized:{name}", _poles(shipped[name]))):
            m = rig_measures(_K(poles, nominal), rig, M=_size(args, "table_plants"), seed=0,
                             n_states=_size(args, "table_rig_states"), params=nominal)
            out[f"{preset}: {label}"] = {k: m[k] for k in ("caught_mean", "caught_worst", "caught_nominal_rig",
                                                           "caught_ideal", "held_ideal", "M", "n_states")}
            print(preset, label, out[f"{preset}: {label}"], flush=True)
    _write(OUT / "presets.json", json.dumps({**out, "command": _command(args), "machine": _machine()}, indent=1))
    return out


def _reach(d, ok):
    """The largest |d| such that every start of the grid with a smaller |d| is ok (from 0 outwards)."""
    order = np.argsort(np.abs(d))
    bad = np.abs(d[order])[~ok[order]]
    return float(bad.min()) if bad.size else float(np.abs(d).max())


def _command(args) -> str:
    extra = "".join(f" --{k.replace('_', '-')} {getattr(args, k)}" for k in ("plants", "rig_states", "rig_evaluations")
                    if getattr(args, k, None) is not None)
    only = f" --only {' '.join(args.only)}" if args.only else ""
    return "python experiments/furuta.py" + (" --quick" if args.quick else "") + f" --stage {args.stage}" + extra + only


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small sizes (a smoke run); writes no optimized: entries")
    ap.add_argument("--stage", default="all", choices=["all", "search", "ship", "table", "figure", "agree", "kf",
                                                       "pointmass", "response", "presets"])
    ap.add_argument("--only", nargs="+", default=None, help="search: only these entries (the others are kept)")
    ap.add_argument("--plants", type=int, default=None, help="rig searches: training plants (default 48)")
    ap.add_argument("--rig-states", type=int, default=None, help="rig searches: training states (default 96)")
    ap.add_argument("--rig-evaluations", type=int, default=None, help="rig searches: CMA-ES evaluations (default 97)")
    args = ap.parse_args(argv)
    for stage in ("search", "ship", "table", "figure", "agree", "kf", "pointmass", "response", "presets"):
        if stage == "ship" and args.stage != "ship":  # the search ships its own entries
            continue
        if args.stage in (stage, "all"):
            t0 = time.perf_counter()
            globals()[f"stage_{stage}"](args)
            print(f"stage {stage}: {time.perf_counter() - t0:.0f} s", flush=True)


if __name__ == "__main__":
    main()
