"""The settings of the ideal loop's pole search and its start (:mod:`ripjax.search.gradient`, issue 22).

:class:`SearchSettings` holds everything that determines a run (its fingerprint guards ``resume``),
checked when made: the start (``C1``, ``C2``, ``random`` or a pole string inside the design box,
:func:`normalise_init`), the objective, the budget, the training and validation states, the annealing
schedule of the surrogate's temperatures (:meth:`SearchSettings.schedule`) and the loop.
:func:`initial_theta` turns the start into ``theta``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import jax
import numpy as np

from .. import _checks
from .._checks import positive_float
from ..errors import InputError
from ..metrics import DEFAULT_SETTLE, SettleTolerance
from ..params import PAPER_PARAMS, Params
from ..place import C1, C2
from ..poles import format_poles, parse_poles
from .problem import DEFAULT_REGION, RegionBox
from .space import DEFAULT_BOX, DesignBox, poles_to_theta
from .surrogate import SurrogateConfig

if TYPE_CHECKING:
    from collections.abc import Callable

__all__ = ["SearchSettings", "INITS", "OBJECTIVES", "MAX_LR", "random_thetas", "normalise_init", "initial_theta"]


INITS = ("C1", "C2", "random")
"""Named starts; ``init`` may also be a pole string inside the design box."""

OBJECTIVES = ("caught", "held")
"""``caught`` (default): held and settled at t_f; ``held``: MP < pi only (the paper's criterion)."""


MAX_LR = 100.0
"""The largest Adam learning rate a search takes: beyond it one step throws theta (the design space, where
the poles span the box over a few units) past any pole the box holds, and float32 past its range."""


@dataclass(frozen=True)
class SearchSettings:
    """Everything that determines a search run (its fingerprint guards ``resume``)."""

    init: str = "C2"
    objective: str = "caught"
    u_max: float | None = None
    steps: int = 100
    seed: int = 0
    lr: float = 0.05
    n_train: int = 1024
    train_seed: int = 1
    n_validation: int = 2**14
    eval_every: int = 10
    tau_start: float = 0.3
    tau_end: float = 0.1
    width_start: float = 1.0
    width_end: float = 0.05
    t_final: float = 5.0
    dt: float = 1e-3
    box: DesignBox = DEFAULT_BOX
    region: RegionBox = DEFAULT_REGION
    surrogate: SurrogateConfig = field(default_factory=SurrogateConfig)
    params: Params = PAPER_PARAMS
    settle: SettleTolerance = DEFAULT_SETTLE
    arm_limit: float | None = None
    softness_start: float = 0.5
    softness_end: float = 0.15
    grad_clip_quantile: float | None = 0.9

    def __post_init__(self):
        object.__setattr__(self, "init", normalise_init(self.init, self.box))
        if self.objective not in OBJECTIVES:
            raise InputError(f"objective must be one of {', '.join(OBJECTIVES)}, got {self.objective!r}")
        if self.u_max is not None:
            object.__setattr__(self, "u_max", positive_float("u_max", self.u_max))
        if self.arm_limit is not None:
            object.__setattr__(self, "arm_limit", positive_float("arm_limit", self.arm_limit))
        for name in ("steps", "n_train", "eval_every", "n_validation"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 1:
                raise InputError(f"{name} must be a whole number >= 1, got {v!r}")
        for name in ("seed", "train_seed"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 0:
                raise InputError(f"{name} must be a whole number >= 0, got {v!r}")
        for name in ("lr", "tau_start", "tau_end", "width_start", "width_end", "softness_start", "softness_end"):
            positive_float(name, getattr(self, name))
        if float(self.lr) > MAX_LR:
            raise InputError(f"lr must be at most {MAX_LR:g} (a step in the design space theta; default 0.05), got "
                             f"{self.lr!r}")
        q = self.grad_clip_quantile
        if q is not None and not (isinstance(q, int | float) and 0.0 < q <= 1.0):
            raise InputError(f"grad_clip_quantile must be in (0, 1] or None, got {q!r}")
        _checks.n_steps(self.t_final, self.dt)
        for name, typ in (("box", DesignBox), ("region", RegionBox), ("surrogate", SurrogateConfig),
                          ("params", Params), ("settle", SettleTolerance)):
            if not isinstance(getattr(self, name), typ):
                raise InputError(f"{name} must be a {typ.__name__}, got {type(getattr(self, name)).__name__}")

    def to_dict(self) -> dict:
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        d["box"], d["region"] = self.box.to_dict(), self.region.to_dict()
        d["surrogate"], d["params"] = self.surrogate.to_dict(), self.params.to_dict()
        d["settle"] = self.settle.to_dict()
        d["precision"] = "float64" if jax.config.jax_enable_x64 else "float32"
        return d

    def fingerprint(self) -> str:
        return hashlib.sha256(json.dumps(self.to_dict(), sort_keys=True).encode()).hexdigest()[:16]

    def schedule(self, k: int) -> tuple[float, float, float]:
        """``(tau, width, softness)`` at step ``k``: geometric from start to end over the run."""
        f = k / max(1, self.steps - 1)
        tau = self.tau_start * (self.tau_end / self.tau_start) ** f
        width = self.width_start * (self.width_end / self.width_start) ** f
        softness = self.softness_start * (self.softness_end / self.softness_start) ** f
        return tau, width, softness


def random_thetas(seed: int, n: int) -> np.ndarray:
    """``n`` seeded draws of ``theta``, uniform over the whole design box's parameterisation."""
    return np.random.default_rng(seed).uniform(-np.pi / 2, np.pi / 2, size=(n, 4))


def normalise_init(init: str, box: DesignBox = DEFAULT_BOX) -> str:
    """``init`` as stored in the settings: ``"C1"``, ``"C2"``, ``"random"`` (any case), or a pole string
    (anything :func:`ripjax.parse_poles` reads) whose poles all lie in ``box``; refused otherwise."""
    if not isinstance(init, str):
        raise InputError(f"init must be C1, C2, random or a pole string, got {type(init).__name__}")
    key = init.strip().lower()
    if key in ("c1", "c2", "random"):
        return key.upper() if key != "random" else "random"
    try:
        poles = parse_poles(init)
    except ValueError as exc:
        raise InputError(f"init must be one of C1, C2, random or a pole string: {exc}") from None
    for p in poles:
        if not box.contains([p]):
            raise InputError(f"init pole {format_poles([p])} lies outside the design box (re in [{box.re_min:g}, "
                             f"{box.re_max:g}], |im| <= {box.im_max:g}); move it inside or widen the box")
    return format_poles(poles)


def initial_theta(init: str, seed: int, box: DesignBox = DEFAULT_BOX,
                  score: Callable[[np.ndarray], float] | None = None, n_draws: int = 16) -> np.ndarray:


    """``theta`` of C1, C2 or a pole string (exact), or a seeded random start.

    For ``"random"``: most of the box holds fast poles whose loops fail from almost every start, where
    the surrogate is flat; so ``n_draws`` seeded draws are scored with ``score(theta)`` (the training
    hard fraction) and the best one is the start.  Without ``score`` the first draw is returned.
    """
    if init == "C1":
        return poles_to_theta(C1, box)
    if init == "C2":
        return poles_to_theta(C2, box)
    if init == "random":
        draws = random_thetas(seed, n_draws if score is not None else 1)
        if score is None:
            return draws[0]
        return draws[int(np.argmax([score(t) for t in draws]))]
    return poles_to_theta(parse_poles(normalise_init(init, box)), box)
