"""Every ripjax internal the benchmarks use, in this one place (the core of commit 70615ee, "One closed
loop": ``ClosedLoop``/``make_loop``, ``metrics.mp_batch``).

The public API (``ripjax.max_pendulum_angle``, ``ripjax.place``, ``ripjax.linearize``, ``ripjax.C2``,
``ripjax.PAPER_PARAMS``) is imported directly where it is used; the search's names come from its public
face (``ripjax.search``).  What is below from the core is not public and moves with it, so that a change
there is one edit here: the closed loop's ``make_loop`` and ``mp_batch`` kernels, the model's constants,
and, for the investigations of docs/benchmarks.md only, the private RK4 step and ``sincos`` coefficients.
"""

# ruff: noqa: F401
from ripjax import sharding
from ripjax.closed_loop import BLOWUP, FREEZE_ANGLE, make_loop
from ripjax.metrics import mp_batch
from ripjax.model import model_constants
from ripjax.search import (  # the search layer's public face
    SearchSettings,
    gain_from_theta,
    make_value_and_grad,
    robust_mean_gradient,
    sobol_states,
    space,
    surrogate_batch,
)


def rk4_tuple(f, x, dt):
    """The library's classic RK4 step on a state tuple (private; imported here on use, so that a rename
    breaks only the investigation code that needs it, not the multiprocess test)."""
    from ripjax.closed_loop import _rk4

    return _rk4(f, x, dt)


def sincos_coefficients(wide: bool):
    """``((p1, p2, p3), S, C, horner)`` of ``ripjax.model.sincos`` (float64 if ``wide``, else float32):
    the Cody-Waite split of pi/2, the sin and cos polynomial coefficients, and its Horner helper."""
    from ripjax import model

    if wide:
        return model._PIO2_64, model._SIN64, model._COS64, model._horner
    return model._PIO2_32, model._SIN32, model._COS32, model._horner


def mp_kernel(K, dtype, t_final, dt):
    """ripjax's jitted MP kernel for ``u = -K x`` (the public call's, without its checks and chunking):
    ``(kernel, lower)`` with ``kernel(x (n, 4)) -> MP (n,)`` and ``lower(x)`` its ahead-of-time lowering."""
    import ripjax

    loop = make_loop(K, params=ripjax.PAPER_PARAMS, dt=dt, dtype=dtype)
    n_steps = int(round(t_final / dt))
    return (lambda xs: mp_batch(loop, xs, n_steps=n_steps)[0]), (lambda xs: mp_batch.lower(loop, xs, n_steps=n_steps))


def search_objective(settings):
    """``(forward, value_and_grad)``, both jitted, both taking ``(theta, tau, width, softness, X)``: the
    search objective (the surrogate fraction) and its value-and-gradient exactly as
    ``make_value_and_grad(settings, X)`` builds them (the same gain map, loop, surrogate arguments,
    per-start forward-mode Jacobian and ``robust_mean_gradient``), with the training states ``X`` as an
    argument instead of a closed-over constant.

    ``value_and_grad(theta, tau, width, softness, X)`` returns ``(grad, (surrogate, hard))`` like the
    library's function.  Passing ``X`` as an argument is what makes it run sharded over all devices
    (closed over, XLA compiles it for one device) and over several processes (JAX refuses to close over
    an array that spans other processes' devices).
    """
    import jax
    import jax.numpy as jnp

    import ripjax

    s, sc = settings, settings.surrogate
    lin = ripjax.linearize(s.params)
    n_steps = int(round(s.t_final / s.dt))
    dtype = jnp.result_type(float)

    def per_start(theta, tau, width, softness, X):
        K = gain_from_theta(theta, s.params, s.box, lin)
        loop = make_loop(K, params=s.params, dt=s.dt, u_max=s.u_max, sat_width=width, dtype=dtype)
        sur, hard, _, _, p = surrogate_batch(
            loop,
            X,
            tau,
            softness,
            n_steps=n_steps,
            config=sc,
            objective=s.objective,
            settle=s.settle,
            arm_limit=s.arm_limit,
        )
        return p, (sur, hard)

    jac = jax.jacfwd(per_start, has_aux=True)

    def value_and_grad(theta, tau, width, softness, X):
        J, aux = jac(theta, tau, width, softness, X)
        return robust_mean_gradient(J, s.grad_clip_quantile), aux

    return jax.jit(lambda *a: per_start(*a)[1][0]), jax.jit(value_and_grad)
