"""The exported C controller of a worked example on the *true* plant's rig (issue 21).

Compiles ``DIR/NAME.c`` (written by ``ripjax export``) with the system compiler, loads it with ctypes and
runs it as the controller of a rig loop whose plant is the true one, stepped by RK4 at ``--dt`` on the
independent NumPy transcription of the model (:func:`ripjax.search.verify.numpy_dynamics`): encoder counts
``round(x / q)``, the voltage held over each sample ``Ts``.  Beside it, ripjax's own
:func:`ripjax.rig.rig_verdicts` of the same gain on that plant.  Prints one line per start (MP, held,
caught) and writes nothing::

    python experiments/export_on_true_plant.py --controller examples/identify/controller \\
        --plant examples/identify/true_plant.toml --rig srv02-rotpen
"""

from __future__ import annotations

import argparse
import ctypes
import json
import shutil
import subprocess
import tempfile
from pathlib import Path

import jax
import numpy as np


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--controller", required=True, help="the folder ripjax export --format c wrote")
    p.add_argument("--plant", required=True, help="the true plant (a parameter file or a preset)")
    p.add_argument("--rig", required=True, help="the rig profile (for its sampling; the C holds its own numbers)")
    p.add_argument("--t-final", type=float, default=5.0)
    p.add_argument("--dt", type=float, default=1e-3)
    p.add_argument("--starts", default="0.1,0.2,0.3,0.4,0.5,0.6,0.7",
                   help="pendulum starts x2(0) [rad] (x = [0, x2, 0, 0])")
    args = p.parse_args(argv)
    jax.config.update("jax_enable_x64", True)  # an entry point: ripjax's reference in float64

    from ripjax.metrics import FAIL_ANGLE, settled_mask
    from ripjax.params import load_params
    from ripjax.rig import load_rig, rig_verdicts
    from ripjax.search.verify import numpy_dynamics

    folder, plant, rig = Path(args.controller), load_params(args.plant), load_rig(args.rig)
    rec = json.loads((folder / "run.json").read_text())
    spec = rec["results"]["controller"]
    name = rec["settings"]["name"]
    cc = shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        raise SystemExit("no C compiler (gcc or cc) on PATH")
    so = Path(tempfile.mkdtemp()) / f"lib{name}.so"
    subprocess.run([cc, "-std=c99", "-O2", "-ffp-contract=off", "-fPIC", "-shared", "-nostdlib", "-Wl,--no-undefined",
                    "-o", str(so), str(folder / f"{name}.c")], check=True)
    lib = ctypes.CDLL(str(so))
    step = getattr(lib, f"{name}_step_counts")
    step.restype, step.argtypes = ctypes.c_double, [ctypes.c_void_p, ctypes.c_int64, ctypes.c_int64]
    init = getattr(lib, f"{name}_init")

    class State(ctypes.Structure):  # NAME_state of NAME.h
        _fields_ = [("theta_prev", ctypes.c_double * 2), ("v", ctypes.c_double * 2), ("started", ctypes.c_int)]

    K, Ts, q, z = np.array(spec["K"]), spec["Ts"], spec["q"], np.array(spec["counts_at_zero"])
    dt, T = args.dt, args.t_final
    n_sub = int(round(Ts / dt))
    starts = np.array([[0.0, float(d), 0.0, 0.0] for d in args.starts.split(",")])
    ref = rig_verdicts(K, starts, rig=rig.replace(Ts=Ts, counts_per_rev=spec["counts_per_rev"],
                                                  omega_c=spec["omega_c"]), params=plant, t_final=T, dt=dt)
    print(f"{folder}/{name}.c on {args.plant} ({args.rig}: Ts = {Ts:g} s), {T:g} s per start:")
    agree = caught_c = 0
    for k, x0 in enumerate(starts):
        state = State()
        init(ctypes.byref(state))
        x, mp = x0.copy(), abs(x0[1])
        for _ in range(int(round(T / Ts))):
            c = np.rint(x[:2] / q).astype(np.int64) + z
            u = step(ctypes.byref(state), int(c[0]), int(c[1]))
            for _ in range(n_sub):
                f = lambda y, u=u: numpy_dynamics(y, u, plant)  # noqa: E731
                k1 = f(x)
                k2 = f(x + 0.5 * dt * k1)
                k3 = f(x + 0.5 * dt * k2)
                k4 = f(x + dt * k3)
                x = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
                mp = max(mp, abs(x[1]))
        held = bool(mp < FAIL_ANGLE)
        caught = held and bool(settled_mask(x))
        same = (held, caught) == (bool(ref.held[k]), bool(ref.caught[k]))
        agree += same
        caught_c += caught
        print(f"  x2(0) = {x0[1]:g}: the C: MP {mp:.4f} rad, held {held}, caught {caught}; ripjax's rig: MP "
              f"{float(ref.mp[k]):.4f} rad, held {bool(ref.held[k])}, caught {bool(ref.caught[k])}")
    print(f"verdicts agree on {agree} of {len(starts)} starts; caught: {caught_c} by the C, "
          f"{int(np.sum(ref.caught))} by ripjax's rig")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
