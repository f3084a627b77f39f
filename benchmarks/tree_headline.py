"""Loops per second of the public ``max_pendulum_angle`` on one tree: run it on two trees, interleaved, to
compare a change with what came before (issue 19: "no measured regression").

    git archive OLD | tar -x -C /tmp/old; git archive HEAD | tar -x -C /tmp/new
    for rep in 1 2; do for dt in float32 float64; do for N in 16384 10000; do for t in old new; do
        PYTHONPATH=/tmp/$t python benchmarks/tree_headline.py $dt $N; done; done; done; done

Prints one JSON line: dtype, N, loops/s (median of 3 timed calls after a warm-up; 1 s horizon, C2, starts
spread over x2 in [-1, 1]).  An entry point: it sets one CPU device per core and, for float64, x64.
"""

import json
import sys
import time

from ripjax.sharding import use_all_cpu_cores

use_all_cpu_cores()
import jax  # noqa: E402

dtype, N = sys.argv[1], int(sys.argv[2])
if dtype == "float64":
    jax.config.update("jax_enable_x64", True)
import numpy as np  # noqa: E402

import ripjax  # noqa: E402

A, B, _, _ = ripjax.linearize()
K = ripjax.place(A, B, ripjax.C2)
x0 = np.zeros((N, 4))
x0[:, 1] = np.linspace(-1, 1, N)


def run():
    return np.asarray(ripjax.max_pendulum_angle(K, x0, t_final=1.0))


run()
times = []
for _ in range(3):
    t = time.perf_counter()
    run()
    times.append(time.perf_counter() - t)
print(json.dumps({"dtype": dtype, "N": N, "loops_per_s": N / float(np.median(times))}))
