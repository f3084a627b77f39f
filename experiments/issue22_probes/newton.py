# ruff: noqa  (exploratory probes, kept exactly as run)
# Exploratory probe of issue 22 (kept as run; numbers quoted in docs/search.md). Run from the repository root:
#   python experiments/issue22_probes/newton.py 128 30 0.5 0.05            (from C2)
#   START=1.284,-1.152,0.041,-1.337 FINAL=1 SE=1 python experiments/issue22_probes/newton.py 256 8 0.15 0.05
import os, sys, time, json, numpy as np, jax, jax.numpy as jnp
from ripjax.search.gradient import SearchSettings, IdealProblem, surrogate_jacobian, initial_theta
from ripjax.search.population import member_batches
B = int(sys.argv[1]); steps = int(sys.argv[2]); d0, d1 = float(sys.argv[3]), float(sys.argv[4])
se = int(os.environ.get("SE", "2"))
t_start = time.perf_counter()
s = SearchSettings(init="C2", n_train=1024, n_validation=4096, steps=steps, u_max=float(os.environ["UMAX"]) if "UMAX" in os.environ else None)
pr = IdealProblem(s, validate=False)
jac = surrogate_jacobian(s)
def per_start_p(theta, tau, w, soft, X):
    return jac.__wrapped__(theta, tau, w, soft, X) if False else None
from ripjax.search import gradient as G
from ripjax.closed_loop import make_loop
from ripjax.search.surrogate import surrogate_batch
from ripjax.linearize import linearize
from ripjax import _checks
lin = linearize(s.params); n_steps = _checks.n_steps(s.t_final, s.dt)
def p_of(theta, tau, width, softness, X):
    K = G.gain_from_theta(theta, s.params, s.box, lin)
    loop = make_loop(K, params=s.params, dt=s.dt, u_max=s.u_max, sat_width=width, dtype=jnp.float32)
    return surrogate_batch(loop, X, tau, softness, n_steps=n_steps, config=s.surrogate, objective=s.objective, settle=s.settle)[4]
@jax.jit
def gh(theta, tau, width, softness, X):
    f = lambda th: p_of(th, tau, width, softness, X)
    J = jax.jacfwd(f)(theta)
    H = jax.jacfwd(jax.jacfwd(f))(theta)
    J = jnp.where(jnp.isfinite(J), J, 0.); H = jnp.where(jnp.isfinite(H), H, 0.)
    norm = jnp.sqrt(jnp.sum(J*J, 1) + 1e-30); w = jnp.minimum(1., jnp.quantile(norm, 0.9)/norm)
    return jnp.mean(J*w[:,None], 0), jnp.mean(H*w[:,None,None], 0), jnp.mean(f(theta))
def tr_step(g, H, delta):
    e, V = np.linalg.eigh(0.5*(H+H.T)); gv = V.T @ g
    lo = max(e.max(), 0.0) + 1e-9
    step = lambda lam: V @ (gv/(lam - e))
    if np.linalg.norm(step(lo)) <= delta: return step(lo)
    hi = lo + np.linalg.norm(g)/delta + 1
    for _ in range(60):
        mid = 0.5*(lo+hi)
        if np.linalg.norm(step(mid)) > delta: lo = mid
        else: hi = mid
    return step(hi)
theta = np.asarray(initial_theta("C2", 0, s.box), float) if "START" not in os.environ else np.array([float(v) for v in os.environ["START"].split(",")])
best = pr.train_score(theta); bt = theta
val_excl = 0
print(0, round(time.perf_counter()-t_start,1), best, flush=True)
for k in range(steps):
    f = k/max(1, steps-1)
    temps = s.schedule(k) if "FINAL" not in os.environ else s.schedule(s.steps-1)
    delta = d0*(d1/d0)**f
    idx = member_batches(1024, B, 0, [0], k)[0]
    g, H, v = gh(jnp.asarray(theta, jnp.float32), *(jnp.float32(t) for t in temps), pr.X[idx])
    theta = theta + tr_step(np.asarray(g, float), np.asarray(H, float), delta)
    if (k+1) % se == 0 or k == steps-1:
        sc = pr.train_score(theta)
        if sc > best: best, bt = sc, theta.copy()
        t0 = time.perf_counter(); val = pr.validation_scores(bt)["validation"]; val_excl += time.perf_counter()-t0
        print(k+1, round(time.perf_counter()-t_start-val_excl,1), round(float(v),4), round(sc,4), round(best,4), round(val,4), flush=True)
from ripjax.search.space import theta_to_poles
print(theta_to_poles(bt))
