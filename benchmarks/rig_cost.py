"""Cost of the rig loop against the ideal loop: loops/s of ripjax.rig.rig_verdicts and ripjax.metrics.verdicts
at the same N (float32, all CPU cores, t_f = 5 s, dt = Ts = 1 ms, u_max = 10 V, nominal plant, gain C2).

    python benchmarks/rig_cost.py [--n 4096] [--repeats 7] [--out results/rig/cost.json]

Prints (and writes) both times and their ratio ``rig_over_ideal_time`` (issue #12: at most 2).
"""

from __future__ import annotations

import argparse
import json
import platform

import jax

import ripjax
from ripjax.sharding import use_all_cpu_cores

use_all_cpu_cores()

import numpy as np  # noqa: E402
from harness import best_interleaved  # noqa: E402

from ripjax.metrics import verdicts  # noqa: E402
from ripjax.rig import DEFAULT_RIG, rig_verdicts  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=4096)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    A, B, _, _ = ripjax.linearize()
    K = np.asarray(ripjax.place(A, B, ripjax.C2))
    rng = np.random.default_rng(0)
    X = rng.uniform([-np.pi, -np.pi / 2, -5, -10], [np.pi, np.pi / 2, 5, 10], size=(a.n, 4)).astype(np.float32)
    ideal, rig = best_interleaved([lambda: verdicts(K, X, u_max=DEFAULT_RIG.u_max),
                                    lambda: rig_verdicts(K, X, rig=DEFAULT_RIG)], a.repeats)
    res = {
        "N": a.n, "t_final": 5.0, "dt": 1e-3, "Ts": DEFAULT_RIG.Ts, "dtype": str(np.asarray(jax.numpy.ones(1)).dtype),
        "devices": len(jax.devices()), "machine": platform.processor() or platform.machine(),
        "ideal_s": ideal, "rig_s": rig, "ideal_loops_per_s": a.n / ideal, "rig_loops_per_s": a.n / rig,
        "rig_over_ideal_time": rig / ideal, "repeats": a.repeats, "command": "python benchmarks/rig_cost.py",
    }
    print(json.dumps(res, indent=1))
    print(f"rig / ideal loop time: {rig / ideal:.2f}x (target <= 2x)")
    if a.out:
        import os

        tmp = f"{a.out}.tmp"
        with open(tmp, "w") as f:
            json.dump(res, f, indent=1)
        os.replace(tmp, a.out)


if __name__ == "__main__":
    main()
