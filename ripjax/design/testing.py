"""For the tests and the benchmark of ``ripjax design``: a server in a subprocess, and what the page should
show computed from the library alone (independent of :mod:`ripjax.design.engine`: the grid, the verdicts
and the reaches are rebuilt here from the library's own functions)."""

from __future__ import annotations

import math
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from typing import TYPE_CHECKING

import jax
import numpy as np

import ripjax
from ripjax.metrics import mp_and_final_state

from . import _compute as cp

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

SETTLE = np.array([0.1, 0.05, 0.5, 0.5])
PLANE_AXES = {"x1x2": (0, 1), "x2x4": (1, 3), "x1x3": (0, 2)}


def _default_sigint():
    signal.signal(signal.SIGINT, signal.SIG_DFL)


class DesignServer:
    """``python -m ripjax.design --no-browser --port 0 ...`` in a subprocess; ``url`` once it listens."""

    def __init__(self, *args, timeout=120.0):
        cmd = [sys.executable, "-m", "ripjax.design", "--no-browser", "--port", "0", *args]
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        # stop() sends SIGINT, as Ctrl-C would: give the server SIGINT's default disposition even when this
        # process runs with it ignored (a background job: then the server ignored it and each stop() waited
        # its full 15 s before killing it)
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env,
                                     preexec_fn=_default_sigint if os.name == "posix" else None)
        self.lines: list[str] = []
        q: queue.Queue = queue.Queue()

        def pump():
            for line in self.proc.stdout:
                self.lines.append(line.rstrip("\n"))
                q.put(line)
            q.put(None)

        threading.Thread(target=pump, daemon=True).start()
        deadline = time.time() + timeout
        self.url = None
        while time.time() < deadline:
            try:
                line = q.get(timeout=max(0.1, deadline - time.time()))
            except queue.Empty:
                break
            if line is None:
                break
            if "serving http://" in line:
                self.url = line.split("serving ", 1)[1].split(" ", 1)[0]
                break
        if self.url is None:
            self.stop()
            raise RuntimeError("the design server did not start:\n" + "\n".join(self.lines))
        self.port = int(self.url.rstrip("/").rsplit(":", 1)[1])

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


_LIN = {}


def gain(poles: ArrayLike) -> np.ndarray:
    if "AB" not in _LIN:
        A, B, _, _ = jax.jit(ripjax.linearize)()
        _LIN["AB"] = (A, B)
    A, B = _LIN["AB"]
    return np.asarray(ripjax.place(A, B, np.asarray(poles, dtype=complex)), dtype=float)


def reference(poles: ArrayLike, *, plane: str = "x1x2", n: int = 21, n_sobol: int = 256, u_max: float | None = None,
              resolution: float = 0.01) -> dict:
    """What the page should show for ``poles``, from the library alone."""
    K = gain(poles)
    region = cp.DEFAULT_REGION
    i, j = PLANE_AXES[plane]
    xs = np.linspace(region.lower[i], region.upper[i], n)
    ys = np.linspace(region.lower[j], region.upper[j], n)
    X = np.zeros((n * n, 4))
    for jj, y in enumerate(ys):
        for ii, x in enumerate(xs):
            X[jj * n + ii, i], X[jj * n + ii, j] = x, y
    mp, xf = mp_and_final_state(K, X, u_max=u_max)
    mp, xf = np.asarray(mp), np.asarray(xf)
    held = mp < math.pi
    caught = held & np.all(np.abs(xf) <= SETTLE, axis=1)
    classes = np.where(caught, 2, np.where(held, 1, 0)).reshape(n, n)
    S = cp.sobol_states(n_sobol, region, seed=0)
    mp_s, xf_s = mp_and_final_state(K, S, u_max=u_max)
    mp_s, xf_s = np.asarray(mp_s), np.asarray(xf_s)
    held_s = mp_s < math.pi
    caught_s = held_s & np.all(np.abs(xf_s) <= SETTLE, axis=1)
    return {
        "K": K,
        "classes": classes,
        "held": int(held_s.sum()),
        "caught": int(caught_s.sum()),
        "n_sobol": int(S.shape[0]),
        "reach_x2": cp.axis_reach(K, "x2", d_max=region.upper[1], resolution=resolution, u_max=u_max),
        "reach_x1": cp.axis_reach(K, "x1", d_max=region.upper[0], resolution=resolution, u_max=u_max),
    }


def reference_response(poles: ArrayLike, x0: ArrayLike, u_max: float | None = None) -> dict:
    K = gain(poles)
    tr = ripjax.simulate(K, np.asarray(x0, dtype=float), u_max=u_max)
    t, x, u = np.asarray(tr.t), np.asarray(tr.x), np.asarray(tr.u)
    mp = float(np.abs(x[:, 1]).max())
    held = mp < math.pi
    caught = held and bool(np.all(np.abs(x[-1]) <= SETTLE))
    # the 2 % settling time: |x1| and |x2| within 2 % of the larger initial angle from then on
    angles = np.maximum(np.abs(x[:, 0]), np.abs(x[:, 1]))
    out = angles > 0.02 * angles[0]
    if not out.any():
        settle = 0.0
    else:
        last = int(np.nonzero(out)[0][-1])
        settle = math.inf if last + 1 >= len(t) else float(t[last + 1])
    verdict = "caught" if caught else ("held, not caught" if held else "fell")
    return {"peak_u": float(np.abs(u).max()), "verdict": verdict, "settling": settle, "mp": mp}
