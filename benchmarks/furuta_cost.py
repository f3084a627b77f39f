"""Cost of the full (Furuta) model against the paper's: loops/s of ripjax.metrics.verdicts on both, side by
side in one process, the calls interleaved (float32 unless --float64, all CPU cores, t_f = 5 s, dt = 1 ms,
gain C2, u_max = 10 V, Table 1: the paper's model, the full model (its Coulomb and dead-band terms at 0, so left
out of the step) and the full model with Coulomb torques and a dead-band).

    python benchmarks/furuta_cost.py [--n 4096] [--repeats 7] [--float64] [--out results/furuta/cost.json]

Prints (and writes) both times and ``furuta_over_paper_time`` (issue #20: at most 1.25).
"""

from __future__ import annotations

import argparse
import json
import platform

import jax

from ripjax.sharding import use_all_cpu_cores

use_all_cpu_cores()

import numpy as np  # noqa: E402
from harness import best_interleaved  # noqa: E402

import ripjax  # noqa: E402
from ripjax.metrics import verdicts  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=4096)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--float64", action="store_true")
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    if args.float64:
        jax.config.update("jax_enable_x64", True)
    rng = np.random.default_rng(0)
    X = rng.uniform([-np.pi, -np.pi / 2, -5, -10], [np.pi, np.pi / 2, 5, 10], size=(args.n, 4))
    A, B, _, _ = ripjax.linearize()
    K = np.asarray(ripjax.place(A, B, ripjax.C2))
    full = ripjax.PAPER_PARAMS.replace(model="furuta")
    plants = {"paper": ripjax.PAPER_PARAMS, "furuta": full,
              "furuta_friction": full.replace(tau_c_arm=0.01, tau_c_pend=0.001, u_deadband=0.1)}
    fns = [lambda p=p: verdicts(K, X, params=p, u_max=10.0) for p in plants.values()]
    t_paper, t_full, t_fric = best_interleaved(fns, args.repeats)
    out = {"n": args.n, "repeats": args.repeats, "precision": "float64" if args.float64 else "float32",
           "paper_s": t_paper, "furuta_s": t_full, "paper_loops_per_s": args.n / t_paper,
           "furuta_loops_per_s": args.n / t_full, "furuta_over_paper_time": t_full / t_paper,
           "furuta_with_coulomb_and_deadband_s": t_fric,
           "furuta_with_coulomb_and_deadband_over_paper_time": t_fric / t_paper,
           "devices": jax.device_count(), "machine": f"{platform.node()} {platform.processor() or platform.machine()}",
           "command": "python benchmarks/furuta_cost.py" + (" --float64" if args.float64 else "")}
    print(json.dumps(out, indent=1))
    if args.out:
        from pathlib import Path

        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
