"""A smooth, NaN-safe stand-in for "held" and "caught" (:mod:`ripjax.metrics`), for gradient search.

Every rollout runs through the one closed loop (:func:`ripjax.closed_loop.rollout`); the surrogate is
only a different :class:`~ripjax.closed_loop.Reduction`.  Per start ``x0`` under gain ``K``:

* the run is frozen when ``|x2|`` first reaches ``fall_angle`` (default 2.5 rad) or a step would blow
  up; ``x2^2`` is clamped there.  Why not pi: a pendulum that passes about 2 rad is lost (of the
  ~33,000 caught starts of C1, C2 and two other pole sets on the 2^14 validation set, one exceeded
  2.0 rad), and after the fall it whirls chaotically around the hanging position, grazing +/- pi many
  times: freezing at pi made S jump whenever a tiny change of K changed *which* graze crossed pi
  first (measured: central differences 10^3 times the exact derivative).  First passage through
  2.5 rad is a clean, transversal crossing, so S is continuous and its derivative is the real one;
* the smoothed angle ``a = sqrt(x2^2 + eps)``, maximised over chunks of ``stride`` steps;
* the soft MP ``S = (1/beta) log sum_chunks exp(beta a)`` (running log-sum-exp in the ``lax.scan``),
  so with ``MP' = min(MP, fall_angle)``

      MP' <= S <= MP' + sqrt(eps) + log(n_chunks + 1) / beta      (the overestimate is bounded:
                                                                    0.01 + 0.124 rad by default);

* the smooth **held** indicator ``p_held = sigma((threshold - S) / tau)`` (default threshold 2 rad,
  tau 0.15 rad: about 1 for a start held with MP < 1.5, about 0.03 for a fall);
* the smooth **settled** indicator, a product over the four components of
  ``sigma((tol_i - sqrt((x_i(t_f) - ref_i)^2 + eps_i)) / (softness tol_i))`` with the tolerances of
  :class:`ripjax.metrics.SettleTolerance` (``eps_i = (0.1 tol_i)^2``): each factor is in (0, 1), is
  1/2 on the band's edge and tends to the hard test as ``softness`` goes to 0; with an arm limit one
  more factor ``sigma((arm_limit - sqrt(max x1^2 + eps_a)) / (softness arm_limit))``;
* ``p_caught = p_held * p_settled``.  The means of ``p_held`` / ``p_caught`` over a training batch are
  the *surrogate fractions* the search maximises.  All factors are bounded in (0, 1); a fallen run is
  frozen at a finite state, so values and forward-mode derivatives are finite for every start.

With a voltage limit the hard clip has zero derivative where it is active; the surrogate's loop uses
``saturation="smooth"`` (softplus corners of width ``sat_width`` volts; the exact clip as the width
goes to 0), so gradients flow through saturated stretches and the search can anneal the width down.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, NamedTuple

import jax
import jax.numpy as jnp

from ..closed_loop import FAIL_ANGLE, ClosedLoop, rollout, smooth_clip
from ..errors import InputError
from ..metrics import DEFAULT_SETTLE, SettleTolerance, positive_fields

if TYPE_CHECKING:
    from jax.typing import ArrayLike

    from ..closed_loop import State, StepEvent

__all__ = ["SurrogateConfig", "SoftOutcome", "soft_outcome", "surrogate_batch", "smooth_clip", "chunking",
           "success_probability"]


@dataclass(frozen=True)
class SurrogateConfig:
    """Smoothing settings of the surrogate.

    ``beta`` (1/rad): log-sum-exp sharpness; ``eps`` (rad^2): smoothing of ``|x2|``;
    ``fall_angle`` (rad): the surrogate's runs are frozen when ``|x2|`` first reaches it;
    ``threshold`` (rad) and ``tau`` (rad): the held indicator ``sigma((threshold - S) / tau)``;
    ``sat_width`` (V): width of the smoothed saturation corners; ``softness``: the settled
    indicator's temperature relative to each tolerance.
    """

    beta: float = 50.0
    eps: float = 1e-4
    fall_angle: float = 2.5
    threshold: float = 2.0
    tau: float = 0.15
    sat_width: float = 0.5
    softness: float = 0.25

    def __post_init__(self):
        name = type(self).__name__
        positive_fields(self, f"{name}.")
        if not self.threshold < self.fall_angle <= FAIL_ANGLE:
            raise InputError(
                f"need threshold < fall_angle <= pi, got threshold={self.threshold}, fall_angle={self.fall_angle}"
            )

    def to_dict(self) -> dict:
        return asdict(self)


def success_probability(soft_mp: ArrayLike, threshold: ArrayLike, tau: ArrayLike) -> jax.Array:
    """The smooth "held" indicator ``sigma((threshold - S) / tau)``."""
    return jax.nn.sigmoid((threshold - soft_mp) / tau)


def chunking(n_steps: int, stride: int = 10) -> tuple[int, int]:
    """``(n_chunks, stride)`` covering ``n_steps``; falls back to stride 1 when it does not divide."""
    if n_steps % stride:
        return n_steps, 1
    return n_steps // stride, stride


class SoftOutcome(NamedTuple):
    """Per start: soft MP ``S``, the hard MP of the same (smoothed) loop (``fall_angle`` for a run that
    reached it), the final state, and the largest ``x1^2`` seen (for the arm limit)."""

    soft_mp: jax.Array
    mp: jax.Array
    x_final: jax.Array
    arm2: jax.Array


@dataclass(frozen=True)
class SoftMPReduction:
    """The chunked log-sum-exp of the module docstring (one ``exp`` per chunk, not per step)."""

    beta: float
    eps: float
    fall_angle: float

    def init(self, x0: jax.Array) -> dict:
        fall2 = self.fall_angle**2
        x2sq = jnp.minimum(x0[1] * x0[1], fall2)
        a0 = self.beta * jnp.sqrt(x2sq + self.eps)
        return dict(m=a0, s=jnp.ones_like(a0), mp2=x2sq, peak=jnp.zeros_like(x2sq), arm2=x0[0] * x0[0])

    def update(self, c: dict, k: jax.Array, x: State, event: StepEvent) -> dict:
        fall2 = self.fall_angle**2
        # a blow-up counts as a fall; the clamp keeps the whirling after a fall out of S and its derivatives
        x2sq = jnp.where(event.blew_up, fall2, jnp.minimum(x[1] * x[1], fall2))
        return {**c, "peak": jnp.maximum(c["peak"], x2sq), "arm2": jnp.maximum(c["arm2"], x[0] * x[0])}

    def end_chunk(self, c: dict) -> dict:
        a = self.beta * jnp.sqrt(c["peak"] + self.eps)
        m_new = jnp.maximum(c["m"], a)
        s = c["s"] * jnp.exp(c["m"] - m_new) + jnp.exp(a - m_new)
        return dict(m=m_new, s=s, mp2=jnp.maximum(c["mp2"], c["peak"]), peak=jnp.zeros_like(c["peak"]),
                    arm2=c["arm2"])

    def finish(self, c: dict, x_final: jax.Array) -> SoftOutcome:
        return SoftOutcome((c["m"] + jnp.log(c["s"])) / self.beta, jnp.sqrt(c["mp2"]), x_final, c["arm2"])


def soft_outcome(loop: ClosedLoop, x0: jax.Array, n_steps: int, config: SurrogateConfig = SurrogateConfig(),
                 stride: int | None = None) -> SoftOutcome:
    """:class:`SoftOutcome` of one start (unbatched, pure).  The horizon is ``n_steps`` RK4 steps in
    chunks of ``stride`` (default: :func:`chunking`), so ``MP' <= S <= MP' + sqrt(eps) + log(n_chunks + 1)
    / beta``."""
    n_chunks, st = chunking(n_steps) if stride is None else (n_steps // stride, stride)
    red = SoftMPReduction(config.beta, config.eps, config.fall_angle)
    return rollout(loop, x0, n_steps, red, freeze_angle=config.fall_angle, stride=st)


def settled_probability(x_final: ArrayLike, x_ref: ArrayLike, softness: ArrayLike,
                        tol: SettleTolerance = DEFAULT_SETTLE) -> jax.Array:
    """The smooth "settled at t_f" indicator of the module docstring (product of four sigmoids)."""
    ref = jnp.stack([x_ref[0], 0.0 * x_ref[1], 0.0 * x_ref[2], 0.0 * x_ref[3]])
    tols = jnp.asarray(tol.as_array(), x_final.dtype)
    dev = jnp.sqrt((x_final - ref) ** 2 + (0.1 * tols) ** 2)
    return jnp.prod(jax.nn.sigmoid((tols - dev) / (softness * tols)), axis=-1)


def arm_probability(arm2: ArrayLike, arm_limit: ArrayLike, softness: ArrayLike) -> jax.Array:
    """The smooth arm-limit indicator ``sigma((arm_limit - sqrt(max x1^2 + eps_a)) / (softness arm_limit))``."""
    travel = jnp.sqrt(arm2 + (0.01 * arm_limit) ** 2)
    return jax.nn.sigmoid((arm_limit - travel) / (softness * arm_limit))


@jax.jit(static_argnames=("n_steps", "config", "objective", "settle", "arm_limit"))
def surrogate_batch(loop: ClosedLoop, x0: jax.Array, tau: ArrayLike, softness: ArrayLike, *, n_steps: int,
                    config: SurrogateConfig = SurrogateConfig(), objective: str = "caught",
                    settle: SettleTolerance = DEFAULT_SETTLE, arm_limit: float | None = None) -> tuple:

    """The surrogate fraction over the batch ``x0`` (N, 4), and per-start details.

    ``tau`` (rad) and ``softness`` are the (annealed) temperatures of the held and settled indicators;
    ``objective``: ``"held"`` (the mean of ``p_held``) or ``"caught"`` (the mean of
    ``p_held * p_settled``).  Returns ``(surrogate, hard_fraction, soft_mp (N,), mp (N,), p (N,))``
    with ``p`` the per-start smooth indicator whose mean is the surrogate;
    ``hard_fraction`` is the share that never reached ``fall_angle`` *in the smoothed loop*
    (identical to the paper's loop without saturation).
    """
    out = jax.vmap(lambda x: soft_outcome(loop, x, n_steps, config))(x0)
    p = success_probability(out.soft_mp, config.threshold, tau)
    if objective == "caught":
        p = p * settled_probability(out.x_final, loop.x_ref, softness, settle)
        if arm_limit is not None:
            p = p * arm_probability(out.arm2, arm_limit, softness)
    elif objective != "held":
        raise InputError(f"objective must be 'held' or 'caught', got {objective!r}")
    return jnp.mean(p), jnp.mean(out.mp < config.fall_angle), out.soft_mp, out.mp, p
