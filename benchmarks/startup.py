"""Start-up time of the ``ripjax`` command and of ``import ripjax`` (issue 23, item 4).

    python benchmarks/startup.py [--repeats 5]

Each line is the median wall-clock of ``--repeats`` fresh processes (the same interpreter as this one),
with the load average at the start.  Targets: ``ripjax measure --help`` and a one-line argument error
under 0.5 s at load <= 2, because neither imports JAX (the parser is built from the subcommand modules,
which import NumPy, JAX and the core only when they run).  ``import ripjax`` is as cheap (its core names
are imported on first use); the first use of a core name imports JAX, which is most of a command's
start-up.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time

CASES = {
    "ripjax --help": [sys.executable, "-m", "ripjax.cli", "--help"],
    "ripjax measure --help": [sys.executable, "-m", "ripjax.cli", "measure", "--help"],
    "argument error (ripjax measure --n-validation x)":
        [sys.executable, "-m", "ripjax.cli", "measure", "--n-validation", "x"],
    "value error before JAX (ripjax sweep --range 1 -1)":
        [sys.executable, "-m", "ripjax.cli", "sweep", "--range", "1", "-1", "--out", "s"],
    "python -c 'import ripjax'": [sys.executable, "-c", "import ripjax"],
    "import ripjax; ripjax.simulate (imports JAX)": [sys.executable, "-c", "import ripjax; ripjax.simulate"],
    "python -c 'pass' (the interpreter alone)": [sys.executable, "-c", "pass"],
}


def time_case(cmd, repeats: int) -> float:
    env = {**os.environ, "RIPJAX_CACHE_DIR": "off"}
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        subprocess.run(cmd, capture_output=True, env=env, check=False)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5, help="processes per case (default 5)")
    a = ap.parse_args(argv)
    print(f"load average {os.getloadavg()[0]:.1f}, {os.cpu_count()} CPUs, median of {a.repeats} runs")
    for name, cmd in CASES.items():
        print(f"  {time_case(cmd, a.repeats):6.3f} s  {name}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
