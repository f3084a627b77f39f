# ruff: noqa  (exploratory probes, kept exactly as run)
# Exploratory probe of issue 22 (kept as run; numbers quoted in docs/search.md). Run from the repository root:
#   python experiments/issue22_probes/line2.py   (hard and surrogate along the pole-space segment stall -> CMA-ES)
import json, numpy as np, jax, jax.numpy as jnp
from ripjax.search.gradient import SearchSettings, IdealProblem
from ripjax.search.space import poles_to_theta
s = SearchSettings(init="C2", n_train=1024)
pr = IdealProblem(s, validate=False)
a0 = np.array([-2.0, -47.0, -2.0, 1.2]); a1 = np.array([-2.506, -49.58, -1.478, 0.679])
for a in np.linspace(0, 1, 6):
    r1, r2, re, im = a0 + a*(a1-a0)
    t = jnp.asarray(poles_to_theta([r1, r2, re+1j*im, re-1j*im]), jnp.float32)
    out = [a, pr.train_score(t)]
    for temps in [(0.15,0.3,0.25),(0.1,0.05,0.15)]:
        g,(sur,_) = pr.vg(t, *(jnp.float32(v) for v in temps))
        out += [float(sur)]
    print(" ".join(f"{v:.4f}" for v in out), np.round(np.asarray(t),3), flush=True)
