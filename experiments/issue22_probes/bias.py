# ruff: noqa  (exploratory probes, kept exactly as run)
# Exploratory probe of issue 22 (kept as run; numbers quoted in docs/search.md). Run from the repository root:
#   python experiments/issue22_probes/bias.py    (surrogate gradient along the segment vs central differences of the hard fraction)
import numpy as np, jax, jax.numpy as jnp, dataclasses
from ripjax.search.gradient import SearchSettings, IdealProblem, make_value_and_grad, hard_objective
from ripjax.search.problem import sobol_states
t0 = np.array([1.284, -1.152, 0.041, -1.337]); t1 = np.array([1.373, -1.267, -0.022, -1.42]); d = t1 - t0
s = SearchSettings(init="C2", n_train=1024)
pr = IdealProblem(s, validate=False)
V = jnp.asarray(sobol_states(2**14, s.region, seed=5), jnp.float32)
for q in (0.9, None):
    vg = make_value_and_grad(dataclasses.replace(s, grad_clip_quantile=q), pr.X)
    for temps in [(0.15,0.3,0.25),(0.1,0.05,0.15)]:
        g,(sur,_) = vg(jnp.asarray(t0, jnp.float32), *(jnp.float32(v) for v in temps))
        print("clip", q, temps, "g.d", float(jnp.dot(g, jnp.asarray(d, jnp.float32))), np.round(np.asarray(g),4), flush=True)
F = lambda t: hard_objective(pr.gain(jnp.asarray(t, jnp.float32)), V, s)
for h in (0.25, 0.5):
    print("FD hard along d, h", h, (F(t0 + h*d) - F(t0 - h*d)) / (2*h), flush=True)
