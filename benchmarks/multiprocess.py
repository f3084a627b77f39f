#!/usr/bin/env python
"""ripjax beyond one process: a sweep and the search objective's value-and-gradient over a batch sharded
across several JAX processes (``jax.distributed``, CPU collectives over gloo), on one machine or a cluster.

Every process runs the same program on the same global inputs (SPMD); ``ripjax.max_pendulum_angle``
and the sharding helpers build only the local shards and all-gather the result.  On one machine:

    python benchmarks/multiprocess.py launch --processes 2 --local-devices 1     # 2 processes x 1 device
    python benchmarks/multiprocess.py launch --processes 1 --local-devices 2     # 1 process  x 2 devices

``launch`` starts the processes on localhost (a free port for the coordinator), waits for them (with
a timeout, so nothing hangs), checks that every process got the same result and prints one JSON line.
On a cluster each host runs ``run`` itself, see docs/cluster.md:

    python benchmarks/multiprocess.py run --coordinator HOST:PORT --processes P --process-id I
    srun python benchmarks/multiprocess.py run --slurm      # jax.distributed.initialize() reads SLURM's variables

Results are written as float hex strings, so that they can be compared bit for bit.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))


def starts(n: int):
    """The sweep's starts: x2(0) over [-1, 1] and x4(0) = 3 x2(0), so that some loops fall within 1 s."""
    import numpy as np

    x0 = np.zeros((n, 4))
    x0[:, 1] = np.linspace(-1.0, 1.0, n) if n > 1 else 0.4
    x0[:, 3] = 3.0 * x0[:, 1]
    return x0


def hexes(values) -> list:
    import numpy as np

    return [float(v).hex() for v in np.asarray(values, dtype=np.float64).ravel()]


def compute(n: int, n_train: int, t_final: float, dtype: str) -> dict:
    """The sweep (MP of n starts under C2) and value-and-gradient of the search objective (n_train
    Sobol training states, sharded over all devices of all processes) at C2's theta."""
    import jax
    import jax.numpy as jnp
    import numpy as np
    from rj import SearchSettings, search_objective, sharding, sobol_states, space

    import ripjax

    A, B, _, _ = ripjax.linearize()
    K = np.asarray(ripjax.place(A, B, ripjax.C2))
    mp = ripjax.max_pendulum_angle(K, starts(n).astype(dtype), t_final=t_final)
    s = SearchSettings(t_final=t_final, n_train=n_train)
    n_dev = jax.device_count()
    if n_train % n_dev:  # a padding row (a copy of the last) would count twice in the objective's mean
        raise SystemExit(f"--n-train must be a multiple of the {n_dev} devices of all processes, got {n_train}")
    X, _ = sharding.shard_batch(np.asarray(sobol_states(n_train, s.region, seed=s.train_seed), dtype),
                                rows=n_train)  # unpadded: the mean is over exactly the n_train states
    theta = np.asarray(space.poles_to_theta(np.asarray(ripjax.C2), s.box), dtype)
    _, vg = search_objective(s)  # make_value_and_grad, with X as an argument
    grad, (value, hard) = vg(theta, *(np.asarray(v, dtype) for v in s.schedule(0)), X)
    return {
        "mp": hexes(mp),
        "value": hexes(value),
        "hard": hexes(hard),
        "grad": hexes(grad),
        "process_count": jax.process_count(),
        "device_count": jax.device_count(),
        "local_device_count": jax.local_device_count(),
        "x64": bool(jax.config.jax_enable_x64),
        "X_sharding": str(getattr(X, "sharding", None)),
        "dtype": str(jnp.asarray(mp).dtype),
    }


def time_sweep(n: int, rounds: int, dtype: str) -> dict:
    """Median wall time of ``max_pendulum_angle`` on n starts (the benchmark's workload, 5 s at 1 ms)."""
    import statistics

    import numpy as np
    from harness import gains
    from harness import starts as bench_starts

    import ripjax

    K = np.asarray(gains(), dtype)
    x0 = bench_starts(n).astype(dtype)
    call = lambda: ripjax.max_pendulum_angle(K, x0).block_until_ready()  # noqa: E731
    call()
    times = []
    for _ in range(rounds):
        t0 = time.perf_counter()
        call()
        times.append(time.perf_counter() - t0)
    return {"N": n, "run_s": statistics.median(times), "run_times_s": times}


def run(args) -> dict:
    import jax
    from rj import sharding

    jax.config.update("jax_cpu_collectives_implementation", "gloo")  # cross-process CPU collectives
    # before JAX starts: the local CPU devices, and (unless --jax-defaults) the entry point's XLA flag
    sharding.use_all_cpu_cores(args.local_devices, multi_output_fusion=not args.jax_defaults)
    if args.dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    if args.slurm:
        jax.distributed.initialize()  # coordinator, process count and id from SLURM's environment
    elif args.processes > 1:
        jax.distributed.initialize(
            coordinator_address=args.coordinator,
            num_processes=args.processes,
            process_id=args.process_id,
            initialization_timeout=int(args.timeout),
        )
    out = {"process_id": jax.process_index(), **compute(args.n, args.n_train, args.t_final, args.dtype)}
    if args.time_n:
        out["timing"] = time_sweep(args.time_n, args.rounds, args.dtype)
    return out


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def launch(
    processes: int,
    local_devices: int,
    *,
    n=64,
    n_train=64,
    t_final=1.0,
    dtype="float64",
    time_n=0,
    rounds=3,
    timeout=100.0,
    jax_defaults=False,
) -> dict:
    """Run ``processes`` processes of ``local_devices`` CPU devices each on localhost; returns their
    common result (raises if they disagree, fail, or take longer than ``timeout`` seconds).

    ``jax_defaults``: no extra XLA flags (the entry point's multi-output fusion changes which operations
    XLA fuses, hence the last bits of chaotic, fallen loops), for a bitwise comparison with a process
    that runs on JAX's defaults."""
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    env["PYTHONPATH"] = os.pathsep.join(p for p in (env.get("PYTHONPATH"), str(HERE), str(HERE.parent)) if p)
    env.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")
    port = free_port()
    common = [
        "--processes",
        str(processes),
        "--local-devices",
        str(local_devices),
        "--coordinator",
        f"127.0.0.1:{port}",
        "--n",
        str(n),
        "--n-train",
        str(n_train),
        "--t-final",
        str(t_final),
        "--dtype",
        dtype,
        "--time-n",
        str(time_n),
        "--rounds",
        str(rounds),
        "--timeout",
        str(int(timeout)),
        *(["--jax-defaults"] if jax_defaults else []),
    ]
    t0 = time.perf_counter()
    procs = [
        subprocess.Popen(
            [sys.executable, __file__, "run", "--process-id", str(i), *common],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for i in range(processes)
    ]
    outs = []
    try:
        for p in procs:
            left = max(1.0, timeout - (time.perf_counter() - t0))
            stdout, stderr = p.communicate(timeout=left)
            lines = [ln for ln in stdout.splitlines() if ln.startswith("RESULT ")]
            if p.returncode != 0 or not lines:
                raise RuntimeError(f"process failed (exit {p.returncode}):\n{stderr[-3000:]}")
            outs.append(json.loads(lines[-1][len("RESULT ") :]))
    finally:
        for p in procs:  # only the processes started here, by their own handles
            if p.poll() is None:
                p.kill()
                p.wait()
    keys = ("mp", "value", "hard", "grad")
    for o in outs[1:]:
        if any(o[k] != outs[0][k] for k in keys):
            raise AssertionError(f"processes disagree: {outs}")
    res = {k: outs[0][k] for k in (*keys, "process_count", "device_count", "x64", "dtype", "X_sharding")}
    res.update(processes=processes, local_devices=local_devices, wall_s=time.perf_counter() - t0)
    if time_n:
        run_s = max(o["timing"]["run_s"] for o in outs)  # the slowest process bounds the SPMD call
        res["timing"] = {
            "N": time_n,
            "run_s": run_s,
            "loops_per_s": time_n / run_s,
            "per_process": [o["timing"] for o in outs],
        }
    return res


def worker(cfg):
    """The benchmark's job: loops/s of the sweep (float32 unless told, the entry point's XLA flags) for
    1 process x ``cores`` devices and ``cores`` processes x 1 device, and whether their results agree."""
    runs = {}
    for processes, local in ((1, cfg["cores"]), (cfg["cores"], 1)):
        runs[f"{processes}x{local}"] = launch(
            processes,
            local,
            n=cfg.get("n", 64),
            n_train=cfg.get("n_train", 64),
            dtype=cfg.get("dtype", "float32"),
            time_n=cfg["N"],
            rounds=cfg["rounds"],
            timeout=cfg.get("timeout", 600.0),
        )
    a, b = runs.values()
    return {"runs": runs, "results_equal": all(a[k] == b[k] for k in ("mp", "value", "hard", "grad"))}


WORKERS = {"distributed": worker}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("mode", choices=("run", "launch"))
    ap.add_argument("--processes", type=int, default=2)
    ap.add_argument("--local-devices", type=int, default=1)
    ap.add_argument("--process-id", type=int, default=0)
    ap.add_argument("--coordinator", default=None, help="HOST:PORT of process 0 (run mode)")
    ap.add_argument("--slurm", action="store_true", help="run mode: let jax.distributed.initialize() read SLURM")
    ap.add_argument("--n", type=int, default=64, help="starts in the checked sweep")
    ap.add_argument("--n-train", type=int, default=64, help="training states of the value-and-gradient")
    ap.add_argument("--t-final", type=float, default=1.0)
    ap.add_argument("--dtype", default="float64", choices=("float32", "float64"))
    ap.add_argument("--time-n", type=int, default=0, help="also time the benchmark sweep on this many loops")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--timeout", type=float, default=100.0)
    ap.add_argument("--jax-defaults", action="store_true", help="no extra XLA flags (see launch())")
    args = ap.parse_args(argv)
    if args.mode == "run":
        print("RESULT " + json.dumps(run(args)), flush=True)
    else:
        res = launch(
            args.processes,
            args.local_devices,
            n=args.n,
            n_train=args.n_train,
            t_final=args.t_final,
            dtype=args.dtype,
            time_n=args.time_n,
            rounds=args.rounds,
            timeout=args.timeout,
            jax_defaults=args.jax_defaults,
        )
        print(json.dumps(res), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
