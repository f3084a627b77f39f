"""What every benchmark worker shares: the workload, JAX set-up, timing, memory, and subprocess spawning.

The workload is the paper's: ``T_FINAL`` = 5 s of the nonlinear closed loop at ``DT`` = 1 ms under the
C2 gains, from x0 = [0, d, 0, 0] with d spread uniformly over [-1, 1] rad, reduced to MP (eq. 27).
A worker runs in its own process (``run.py --worker '<json>'``): a fresh JAX with its device count,
precision and XLA flags chosen before it starts, and its own peak-RSS high-water mark.
"""

from __future__ import annotations

import json
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
T_FINAL, DT = 5.0, 1e-3
HEADLINE_N = 2**15


def cores() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def peak_rss_mb() -> float:
    """This process's resident-set high-water mark (Linux reports ru_maxrss in KiB)."""
    r = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return r / 1024.0 if sys.platform != "darwin" else r / 2**20


def cpu_seconds() -> float:
    t = os.times()
    return t.user + t.system


def starts(n: int):
    """n starts x0 = [0, d, 0, 0], d = linspace(-1, 1, n) (d = 0.5 for a single start)."""
    import numpy as np

    x0 = np.zeros((n, 4))
    x0[:, 1] = np.linspace(-1.0, 1.0, n) if n > 1 else 0.5
    return x0


def midpoint_starts(n: int):
    """n starts at the midpoints of n equal cells of [-1, 1] (for the peers timed on a few loops)."""
    import numpy as np

    x0 = np.zeros((n, 4))
    x0[:, 1] = -1.0 + (2.0 * np.arange(n) + 1.0) / n
    return x0


def plant_constants(params, dt) -> list:
    """``[m L r, 4/3 m L^2, Je + m r^2, m g L, Km, Be, Kf, dt, dt / 2, dt / 6]``: what the compiled peers
    (numba, the C limit) take instead of the parameter object."""
    p = params
    return [
        p.m * p.L * p.r,
        4.0 / 3.0 * p.m * p.L**2,
        p.Je + p.m * p.r**2,
        p.m * p.g * p.L,
        p.Km,
        p.Be,
        p.Kf,
        dt,
        0.5 * dt,
        dt / 6.0,
    ]


def gains():
    import ripjax

    A, B, _, _ = ripjax.linearize()
    return ripjax.place(A, B, ripjax.C2)


def configure_jax(devices: int, dtype: str, *, mof: bool = True, entry_point: bool = True, flags: str = ""):
    """Configure JAX like an entry point does, before any JAX operation; returns the ``jax`` module.

    ``entry_point=False`` leaves JAX's defaults (one CPU device, no XLA flags).  ``flags`` are extra
    ``XLA_FLAGS`` (for the investigation scripts).
    """
    if flags:
        os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} {flags}".strip()
    import jax
    from rj import sharding

    if entry_point:
        sharding.use_all_cpu_cores(devices, multi_output_fusion=mof)
    if dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    return jax


def memory_analysis(compiled) -> dict:
    try:
        m = compiled.memory_analysis()
        return {
            "xla_temp_bytes": int(m.temp_size_in_bytes),
            "xla_argument_bytes": int(m.argument_size_in_bytes),
            "xla_output_bytes": int(m.output_size_in_bytes),
        }
    except Exception as e:  # noqa: BLE001 - backend without memory analysis
        return {"xla_memory_analysis": f"unavailable: {e}"}


def cost_analysis(compiled) -> dict:
    ca = compiled.cost_analysis()
    ca = ca[0] if isinstance(ca, list) else ca
    return {"flops": float(ca.get("flops", 0.0)), "bytes": float(ca.get("bytes accessed", 0.0))}


def seconds(fn, *args, **kwargs):
    """``(fn(*args, **kwargs), wall seconds)``."""
    t0 = time.perf_counter()
    out = fn(*args, **kwargs)
    return out, time.perf_counter() - t0


def best_interleaved(fns, repeats: int) -> list:
    """Best wall time of each function, the calls alternating (so all of them see the same load on a shared
    machine); each is called once first to compile and warm."""
    for fn in fns:
        fn()
    times = [[] for _ in fns]
    for _ in range(repeats):
        for i, fn in enumerate(fns):
            t = time.perf_counter()
            fn()
            times[i].append(time.perf_counter() - t)
    return [min(t) for t in times]


def compile_timed(jitted, *args, **kwargs):
    """Ahead-of-time ``lower(...).compile()``: ``(compiled, seconds)``.  A later call with arguments of the
    same shapes hits that cache, so the timed calls that follow measure run time only."""
    return seconds(lambda: jitted.lower(*args, **kwargs).compile())


def compile_mp(K, x0, t_final=T_FINAL):
    """Compile ripjax's MP kernel for the chunk shape the public call ``max_pendulum_angle(K, x0)`` uses.

    Returns ``(compiled, compile seconds)``; the public call then hits the compilation cache.
    """
    import numpy as np
    from rj import mp_kernel, sharding

    _, lower = mp_kernel(K, np.asarray(x0).dtype, t_final, DT)
    chunk, _ = sharding.shard_batch(np.asarray(x0).reshape(-1, 4)[: chunk_rows(len(x0))])
    return seconds(lambda: lower(chunk).compile())


def chunk_rows(n: int, chunk_per_device: int | None = None) -> int:
    """Rows per call when the public call (``sharding.map_sharded``) runs n rows on all devices."""
    import jax
    from rj import sharding

    devices = jax.devices()
    chunk = chunk_per_device or sharding.default_chunk(devices, n)
    return sharding.chunk_rows(n, len(devices), chunk)[0]


def timed(fn, *, rounds: int, budget_s: float = float("inf"), warmup: bool = True) -> dict:
    """Wall and CPU time of ``fn()`` (which must block until its result is ready): median of the rounds.

    ``cpu`` is this process's CPU seconds per wall second: about the number of cores the call kept busy
    (less than the core count when the machine is shared).  Stops early once ``budget_s`` is spent.
    """
    return interleaved({"fn": fn}, rounds=rounds, budget_s=budget_s, warmup=warmup)["fn"]


def interleaved(fns: dict, *, rounds: int, budget_s: float = float("inf"), warmup: bool = True) -> dict:
    """Like :func:`timed` for several functions, their calls interleaved round by round, so that noise
    from other jobs on a shared machine hits all of them alike.  Round 0 is the warm-up."""
    rec = {name: {"times": [], "cpu": [], "first": None} for name in fns}
    spent = 0.0
    for i in range(rounds + (1 if warmup else 0)):
        for name, fn in fns.items():
            c0, t0 = cpu_seconds(), time.perf_counter()
            fn()
            el = time.perf_counter() - t0
            spent += el
            if warmup and i == 0:
                rec[name]["first"] = el
            else:
                rec[name]["times"].append(el)
                rec[name]["cpu"].append((cpu_seconds() - c0) / el)
        if i >= 1 and spent >= budget_s:
            break
    out = {}
    for name, r in rec.items():
        med = statistics.median(r["times"])
        out[name] = {
            "run_s": med,
            "run_times_s": r["times"],
            "first_call_s": r["first"],
            "cpu_util": statistics.median(r["cpu"]),
        }
    return out


def rate_row(n: int, t: dict, **extra) -> dict:
    """A result row: loops/s from the median run time, plus the peak RSS so far."""
    return {"N": n, **t, "loops_per_s": n / t["run_s"], "rss_peak_mb": peak_rss_mb(), **extra}


def worker_env() -> dict:
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}  # each worker sets its own
    env["PYTHONPATH"] = os.pathsep.join(p for p in (env.get("PYTHONPATH"), str(HERE), str(ROOT)) if p)
    env.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")
    env.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # idle OpenMP threads (numba, the C limit) sleep, not spin
    return env


def spawn(cfg: dict, timeout_s: float = 1800) -> dict:
    """Run ``run.py --worker '<cfg>'`` in a fresh process; returns its RESULT dict plus the config."""
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, str(HERE / "run.py"), "--worker", json.dumps(cfg)],
        capture_output=True,
        text=True,
        env=worker_env(),
        timeout=timeout_s,
    )
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
    if proc.returncode != 0 or not lines:
        raise RuntimeError(f"worker {cfg['kind']} failed:\n{proc.stderr[-3000:]}")
    res = json.loads(lines[-1][len("RESULT ") :])
    res["process_wall_s"] = time.perf_counter() - t0
    res["config"] = cfg
    return res
