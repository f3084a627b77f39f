"""What the report measures of each pole set: one batch of verdicts over the design box, the axes, a
pendulum sweep and a plane of starts, per voltage limit (:func:`controller_measures`).

The constants fix what is measured: :data:`LIMITS` (none and 10 V), :data:`SWEEP_ANGLES` (the MP
figures' pendulum starts) and :data:`REGION_PLANE` (the region maps' plane).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from ..params import Params

if TYPE_CHECKING:
    from collections.abc import Callable, Iterable
    from typing import Any

__all__ = ["controller_measures", "region_categories", "limit_key", "limit_text", "LIMITS", "SWEEP_ANGLES",
           "REGION_PLANE"]

LIMITS = (None, 10.0)
"""The voltage limits every pole set is measured under: none (the paper's model) and 10 V."""

SWEEP_ANGLES = np.linspace(-1.5, 1.5, 301)
"""Initial pendulum angles (rad) of the report's MP figures."""

REGION_PLANE = ("x2", "x4", (-math.pi / 2, math.pi / 2), (-10.0, 10.0))
"""The plane of the report's region maps: pendulum angle and rate over the design box, arm at rest."""


def _linearize_jit(params: Params):
    """``linearize`` compiled as one program (eager ``jacfwd`` costs seconds of op-by-op dispatch)."""
    import jax

    from ..linearize import linearize

    return tuple(np.asarray(M) for M in jax.jit(linearize)(params))


def limit_key(u_max: float | None) -> str:
    return "none" if u_max is None else f"{float(u_max):g}"


def limit_text(u_max: float | None) -> str:
    return "no voltage limit" if u_max is None else f"|u| ≤ {float(u_max):g} V"


def _plane_states(plane, nx: int, ny: int):
    from ..metrics import AXES

    ax_x, ax_y, xr, yr = plane
    xs, ys = np.linspace(*xr, nx), np.linspace(*yr, ny)
    gx, gy = np.meshgrid(xs, ys)
    x0 = np.zeros((gx.size, 4))
    x0[:, AXES[ax_x]], x0[:, AXES[ax_y]] = gx.ravel(), gy.ravel()
    return xs, ys, x0


def region_categories(v: Any, ny: int, nx: int) -> np.ndarray:
    """The region-map categories (:func:`ripjax.viz.plots.outcome_categories`) of a grid of verdicts."""
    from .regions import outcome_categories

    return outcome_categories(v).reshape(ny, nx)


def controller_measures(pole_sets: dict, params: Params, *, limits: Iterable[float | None] = LIMITS,
                        resolution: float = 1e-3, t_final: float = 5.0, dt: float = 1e-3, n_box: int = 1024,
                        region_points: tuple[int, int] = (49, 33), step: Callable[[str], None] | None = None) -> dict:
    """Measures of each pole set of ``pole_sets`` (``{name: poles}``) on ``params`` under each limit.

    Returns ``{name: {"K": [...], "by_limit": {"none" | "10": measures}}}``; per limit (one
    :func:`ripjax.metrics.verdicts` call over all starts, so held and caught come from the same runs):

    * ``held_box``, ``caught_box``: shares of ``n_box`` scrambled Sobol starts (seed 0) in
      :data:`ripjax.search.problem.DEFAULT_REGION`;
    * ``reach_x2_held``/``reach_x2_caught`` (grid ``resolution`` up to 1.5 rad) and
      ``reach_x1_held``/``reach_x1_caught`` (grid ``max(resolution, 0.01)`` up to pi), as
      :func:`ripjax.metrics.axis_reach` defines them;
    * ``mp_x1_1.0_rad``: MP from ``[1, 0, 0, 0]`` (experiment 1 at d = 1);
    * from ``[0, 0.3, 0, 0]``: ``peak_u_x2_0.3_V``, ``arm_travel_x2_0.3_rad``, ``verdict_x2_0.3``
      (``"held"``/``"fell"``/...) and ``settling_x2_0.3_s`` (2 % band; ``None``: not settled or fell);
    * ``sweep``, ``sweep_caught``: MP and caught over :data:`SWEEP_ANGLES` (pendulum starts);
    * ``regions``: (ny, nx) categories over :data:`REGION_PLANE` with ``region_points = (nx, ny)``.
    """
    from ..closed_loop import VERDICTS, simulate
    from ..metrics import axis_states, reach_from_mask, settling_time, verdicts
    from ..place import place
    from ..search.problem import DEFAULT_REGION, sobol_states

    A, B, _, _ = _linearize_jit(params)
    d2 = np.linspace(0.0, 1.5, int(np.ceil(1.5 / resolution)) + 1)
    d1 = np.linspace(0.0, math.pi, int(np.ceil(math.pi / max(resolution, 1e-2))) + 1)
    nx, ny = region_points
    _, _, plane = _plane_states(REGION_PLANE, nx, ny)
    blocks = {"box": sobol_states(n_box, DEFAULT_REGION, seed=0), "x2+": axis_states("x2", d2),
              "x2-": axis_states("x2", -d2), "x1+": axis_states("x1", d1), "x1-": axis_states("x1", -d1),
              "x1=1": axis_states("x1", [1.0]), "x2=0.3": axis_states("x2", [0.3]),
              "sweep": axis_states("x2", SWEEP_ANGLES), "plane": plane}
    cuts = dict(zip(blocks, np.cumsum([0] + [b.shape[0] for b in blocks.values()])[:-1], strict=True))
    x0 = np.concatenate(list(blocks.values()))
    kw = dict(params=params, t_final=t_final, dt=dt)

    def part(a, key):
        return a[cuts[key]:cuts[key] + blocks[key].shape[0]]

    out = {}
    for k, (name, poles) in enumerate(pole_sets.items()):
        K = np.asarray(place(A, B, np.asarray(poles, dtype=np.complex128)), dtype=np.float64)
        by_limit = {}
        for u_max in limits:
            if step is not None:
                limit = "no limit" if u_max is None else f"|u| <= {u_max:g} V"
                step(f"measures of {name} ({k + 1} of {len(pole_sets)} pole sets, {limit}): {x0.shape[0]} starts"
                     + (" (compiles first)" if k == 0 else ""))
            v = verdicts(K, x0, u_max=u_max, **kw)
            held, caught = np.asarray(v.held), np.asarray(v.caught)
            tr = simulate(K, [0.0, 0.3, 0.0, 0.0], u_max=u_max, **kw)
            k03 = cuts["x2=0.3"]
            fell03 = int(v.verdict[k03]) != 0
            by_limit[limit_key(u_max)] = {
                "u_max": u_max,
                "held_box": float(part(held, "box").mean()),
                "caught_box": float(part(caught, "box").mean()),
                "reach_x2_held": reach_from_mask(part(held, "x2+"), part(held, "x2-"), d2),
                "reach_x2_caught": reach_from_mask(part(caught, "x2+"), part(caught, "x2-"), d2),
                "reach_x1_held": reach_from_mask(part(held, "x1+"), part(held, "x1-"), d1),
                "reach_x1_caught": reach_from_mask(part(caught, "x1+"), part(caught, "x1-"), d1),
                "mp_x1_1.0_rad": float(part(v.mp, "x1=1")[0]),
                "peak_u_x2_0.3_V": float(v.peak_u[k03]),
                "arm_travel_x2_0.3_rad": float(v.arm_travel[k03]),
                "verdict_x2_0.3": VERDICTS[int(v.verdict[k03])],
                "settling_x2_0.3_s": None if fell03 else settling_time(np.asarray(tr.t), np.asarray(tr.x)),
                "sweep": part(v.mp, "sweep"),
                "sweep_caught": part(caught, "sweep"),
                "regions": region_categories(_part_verdicts(v, cuts["plane"], plane.shape[0]), ny, nx),
            }
        out[name] = {"K": K.tolist(), "by_limit": by_limit}
    return out


def _part_verdicts(v, start: int, n: int):
    return type(v)(*(np.asarray(a)[start:start + n] for a in v))
