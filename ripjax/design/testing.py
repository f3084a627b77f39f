"""For the tests and the benchmark of ``ripjax design``: a server in a subprocess (one per process for the
test files that check the same server: :func:`shared_server`), and what the page should show computed
from the library alone (independent of :mod:`ripjax.design.engine`: the grid, the verdicts and the reaches
are rebuilt here from the library's own functions)."""

from __future__ import annotations

import atexit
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


SHARED_ARGS = ("--grid", "21", "--sobol", "256", "--float64")
"""The one server of the browser and server tests (``tests/test_design_browser.py``, ``test_design_server.py``,
one xdist group): float64, as the page's numbers are compared with this process's float64 library, on a
21 x 21 grid with 256 Sobol starts."""

_SHARED: dict[tuple, DesignServer] = {}


def shared_server(*args: str) -> DesignServer:
    """One running :class:`DesignServer` per argument list for the whole process, started on first use (again
    if it died).  Test files that check the same server share it instead of each paying a server's start
    and warm-up (issue 18); :func:`release_shared_server` stops it after the last test that needs it."""
    srv = _SHARED.get(args)
    if srv is None or not srv.alive():
        srv = _SHARED[args] = DesignServer(*args)
    return srv


def release_shared_server(request, *args: str, fixture: str = "server") -> None:
    """At a module fixture's teardown: stop the shared server of ``args`` unless a later test of this session
    (``request.session.items``, in their run order) in another module uses ``fixture``.  Stopped here, in a
    test's teardown, its CPU seconds are counted with that test (``RIPJAX_TEST_TIMES``)."""
    items = request.session.items
    mine = [k for k, item in enumerate(items) if item.module is request.module]
    later = items[max(mine) + 1:] if mine else []
    if any(fixture in getattr(item, "fixturenames", ()) for item in later):
        return
    srv = _SHARED.pop(args, None)
    if srv is not None:
        srv.stop()


@atexit.register
def _stop_shared_servers() -> None:  # a session that ended early: no server outlives this process
    for srv in list(_SHARED.values()):
        srv.stop()
    _SHARED.clear()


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
    S = cp.sobol_states(n_sobol, region, seed=0)
    # the grid and the Sobol starts in one batch: one compiled program (one batch bucket), not two
    mp_all, xf_all = mp_and_final_state(K, np.concatenate([X, S]), u_max=u_max)
    held_all = np.asarray(mp_all) < math.pi
    caught_all = held_all & np.all(np.abs(np.asarray(xf_all)) <= SETTLE, axis=1)
    g = n * n
    held, caught, held_s, caught_s = held_all[:g], caught_all[:g], held_all[g:], caught_all[g:]
    classes = np.where(caught, 2, np.where(held, 1, 0)).reshape(n, n)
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
