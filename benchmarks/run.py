#!/usr/bin/env python
"""Closed loops per second: ripjax against python-control, scipy's solve_ivp, a numba RK4 and a C limit.

The workload is the paper's: 5 s of the nonlinear closed loop at dt = 1 ms under the C2 gains, from
x0 = [0, d, 0, 0] with d spread uniformly over [-1, 1] rad, reduced to MP (eq. 27).  The measurements
run in subprocesses, one per configuration (a fresh JAX with float64 and the device count chosen
before it starts, its own peak-RSS high-water mark), all in ONE invocation of this script, so the
ratios are measured side by side; the headline comparisons (ripjax vs numba vs the C limit at
N = 2^15 and 2^20) even run in one process with the timed calls interleaved, so that noise from other
jobs hits all of them alike.  Times are medians of repeats after a warm-up call; compile time is
measured separately (ahead-of-time ``lower().compile()``, which also fills the cache the public call
then hits).  The tables go to stdout, the same numbers (and the raw ones) to JSON.

    python benchmarks/run.py --quick          # small sizes, a few minutes
    python benchmarks/run.py                  # the full run (N up to 2^22, t_f up to 500 s): results/benchmarks/
    python benchmarks/run.py --out results.json

The JAX workers are configured the way an entry point should configure JAX (the library never
changes JAX's configuration): ``ripjax.sharding.use_all_cpu_cores`` (one CPU device per core, XLA's
multi-output fusion) plus ``jax_enable_x64`` for the float64 rows.  The first rows compare that with
JAX's defaults (one CPU device, no extra XLA flags).  Layout: ``harness.py`` (shared helpers),
``peers/`` (one module per peer), ``multiprocess.py`` (jax.distributed), ``report.py`` (tables).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
RESULTS = HERE.parent / "results" / "benchmarks"
"""Where a run's results go (the committed ones: results.json and the full run's stdout, results_full_run.txt)."""
sys.path.insert(0, str(HERE))

from harness import HEADLINE_N, cores, spawn  # noqa: E402
from peers.solve_ivp import RK45_TIGHT  # noqa: E402

LARGE_N = 2**20


def workers() -> dict:
    import multiprocess
    from peers import control, limit, ripjax_fast, solve_ivp

    return {**control.WORKERS, **solve_ivp.WORKERS, **ripjax_fast.WORKERS, **limit.WORKERS, **multiprocess.WORKERS}


def build_plan(quick: bool, n_cores: int) -> dict:
    head, large = (2**12, 2**14) if quick else (HEADLINE_N, LARGE_N)
    budget, reps = (1.0, 3) if quick else (4.0, 5)
    ripjax = dict(
        kind="sizes", devices=n_cores, mof=True, budget_s=budget, max_repeats=reps, single_run_loop_seconds=5e5
    )
    jobs = [dict(kind="machine")]
    # JAX's defaults and partial configurations vs the entry-point configuration (float32, headline N)
    configs = [(1, False)] if quick else [(1, False), (1, True), (n_cores, False), (2 * n_cores, True)]
    for devices, mof in configs:
        jobs.append(
            {
                **ripjax,
                "group": "config",
                "dtype": "float32",
                "sizes": [head],
                "devices": devices,
                "mof": mof,
                "entry_point_config": devices > 1 or mof,
            }
        )
    for dtype in ("float32", "float64"):
        hl = dict(kind="headline", dtype=dtype, devices=n_cores, mof=True)
        jobs.append({**hl, "group": "headline", "N": head, "numba": True, "rounds": 3 if quick else 5})
        # N = 2^20: one timed call each in the full run (compiled ahead of time; minutes per call in float64)
        jobs.append(
            {
                **hl,
                "group": "headline-large",
                "N": large,
                "lean": quick,
                "rounds": 3 if quick else 1,
                "single_run_loop_seconds": 5e5,
            }
        )
        jobs.append(
            {
                **hl,
                "group": "proposed",
                "N": head,
                "rounds": 3,
                "flags": "--xla_cpu_prefer_vector_width=512",
                "lean_chunk": 8192,
            }
        )
    sweep32 = [1, 2**10, 2**14] if quick else [1, 2**5, 2**10, 2**15, 2**18, 2**20, 2**22]
    for dtype, sizes in (("float32", sweep32), ("float64", sweep32[:-1] if quick else sweep32[:-2])):
        jobs.append({**ripjax, "group": "sweep", "dtype": dtype, "sizes": sizes})
    jobs.append(
        dict(
            kind="tfinal",
            group="memory",
            dtype="float32",
            N=256 if quick else 4096,
            devices=n_cores,
            t_finals=[5.0, 50.0] if quick else [5.0, 50.0, 500.0],
            jac_t_finals=[5.0, 50.0],
        )
    )
    jobs.append(
        dict(
            kind="grad",
            group="grad",
            dtype="float32",
            devices=n_cores,
            sizes=[256] if quick else [1024, 8192],
            rounds=3 if quick else 5,
        )
    )
    jobs.append(dict(kind="distributed", group="distributed", cores=n_cores, N=2**12 if quick else head, rounds=3))
    jobs.append(dict(kind="control", group="peer", loops=2 if quick else 6))
    jobs.append(
        dict(
            kind="solve_ivp",
            group="peer",
            cases=[
                ("rk45_default", 10 if quick else 40, {}),
                ("rk45_tight", 3 if quick else 10, {"rtol": RK45_TIGHT, "atol": RK45_TIGHT}),
            ],
        )
    )
    if not quick:
        jobs.append(dict(kind="accuracy", group="accuracy", d=[0.3, 0.8]))
    return {"headline_n": head, "large_n": large, "jobs": jobs}


def machine_info() -> dict:
    cpu = platform.processor() or "unknown"
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, timeout=10).stdout
        cpu = next((ln.split(":", 1)[1].strip() for ln in out.splitlines() if ln.startswith("Model name:")), cpu)
    except (OSError, subprocess.SubprocessError):
        pass
    versions = {}
    for mod in ("jax", "jaxlib", "numpy", "scipy", "control", "numba", "ripjax"):
        try:
            versions[mod] = __import__(mod).__version__
        except Exception:  # noqa: BLE001
            versions[mod] = None
    try:
        import ripjax

        where = str(Path(ripjax.__file__).resolve().parent)
        commit = subprocess.run(
            ["git", "-C", where, "rev-parse", "--short", "HEAD"], capture_output=True, text=True, timeout=10
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", where, "status", "--porcelain", "--", "."], capture_output=True, text=True, timeout=10
        ).stdout.strip()
        rj = f"{where} (git {commit or 'n/a'}{', uncommitted changes' if dirty else ''})"
    except Exception:  # noqa: BLE001
        rj = None
    return {"cpu": cpu, "cores": cores(), "python": platform.python_version(), "versions": versions, "ripjax": rj}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="small sizes, a few minutes")
    ap.add_argument("--out", default=str(RESULTS / "results.json"),
                    help="JSON output (default results/benchmarks/results.json)")
    ap.add_argument("--devices", type=int, default=None, help="CPU devices for the JAX rows (default: core count)")
    ap.add_argument("--only", default=None, help="comma-separated job kinds to run (for development)")
    ap.add_argument("--from-json", default=None, help="print the tables of an earlier run's JSON (no measuring)")
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        cfg = json.loads(args.worker)
        print("RESULT " + json.dumps(workers()[cfg["kind"]](cfg)), flush=True)
        return 0

    import report

    if args.from_json:
        out = json.loads(Path(args.from_json).read_text())
        plan = {"headline_n": out["headline_n"], "large_n": out.get("large_n")}
        out["summary"] = report.summarize(out["raw"])
        out["targets"] = report.targets(out["summary"], out["raw"], plan)
        report.print_report(out)
        print(f"\nwall time {out['wall_s']:.0f} s (of the run that wrote {args.from_json})")
        return 0

    n_cores = args.devices or cores()
    t_start = time.perf_counter()
    load_before = [round(v, 2) for v in os.getloadavg()]
    plan = build_plan(args.quick, n_cores)
    if args.only:
        plan["jobs"] = [j for j in plan["jobs"] if j["kind"] in args.only.split(",")]
    results = []
    for job in plan["jobs"]:
        t0 = time.perf_counter()
        results.append(spawn(job))
        what = job["kind"] + (f" {job['dtype']}" if "dtype" in job else "")
        print(
            f"  done {what:22s} {job.get('group', ''):14s} in {time.perf_counter() - t0:6.1f} s; load "
            f"{os.getloadavg()[0]:.2f}",
            file=sys.stderr,
            flush=True,
        )
    summary = report.summarize(results)
    out = {
        "mode": "quick" if args.quick else "full",
        "command": " ".join([Path(sys.executable).name, *sys.argv]),
        "machine": machine_info(),
        "jax_devices_for_ripjax_rows": n_cores,
        "loadavg_before": load_before,
        "loadavg_after": [round(v, 2) for v in os.getloadavg()],
        "headline_n": plan["headline_n"],
        "large_n": plan["large_n"],
        "summary": summary,
        "machine_peak": report.find(results, "machine"),
        "grad": report.find(results, "grad"),
        "distributed": report.find(results, "distributed"),
        "accuracy": report.find(results, "accuracy"),
        "raw": results,
    }
    out["targets"] = report.targets(summary, results, plan)
    out["wall_s"] = time.perf_counter() - t_start
    report.print_report(out)
    print(f"\nwall time {out['wall_s']:.0f} s; JSON: {args.out}")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=1, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
