"""What the report measures of each pole set (issue 19, item 3: viz computes nothing): one batch of
verdicts over the design box, the axes, a pendulum sweep and a plane of starts, per voltage limit
(:func:`controller_measures`); :mod:`ripjax.viz.report` draws the result.

The constants fix what is measured: :data:`LIMITS` (none and 10 V), :data:`SWEEP_ANGLES` (the MP
figures' pendulum starts) and :data:`REGION_PLANE` (the region maps' plane, a
:func:`ripjax.states.plane_states` grid).  Per limit, from one :func:`ripjax.metrics.verdicts` call:

* the held and caught shares of the box, ``mean(held)`` and ``mean(caught)`` over its Sobol starts;
* the reaches, ``max d`` with every ``+/- d' e_axis``, ``d' <= d`` on the grid, held (or caught)
  (:func:`ripjax.metrics.reach_from_mask`);
* from ``x0 = [0, 0.3, 0, 0]``: the peak voltage, the arm travel, the verdict and the 2 % settling time;
* MP (eq. 27) over the sweep, and the :class:`ripjax.metrics.Category` of every start of the plane.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from ..params import Params

if TYPE_CHECKING:
    from collections.abc import Callable, Iterable

    from numpy.typing import ArrayLike

    from ..metrics import Verdicts

__all__ = ["controller_measures", "plane_categories", "region_categories", "region_plane_axes", "limit_key",
           "search_figure_measures", "search_response", "report_measures", "ReportMeasures", "LIMITS", "SWEEP_ANGLES",
           "REGION_PLANE", "SEARCH_PLANES",
           "RESPONSE_DEPTHS", "REGION_KEYS", "RESPONSE_LABELS"]

LIMITS = (None, 10.0)
"""The voltage limits every pole set is measured under: none (the paper's model) and 10 V."""

SWEEP_ANGLES = np.linspace(-1.5, 1.5, 301)
"""Initial pendulum angles (rad) of the report's MP figures."""

REGION_PLANE = ("x2", "x4", (-math.pi / 2, math.pi / 2), (-10.0, 10.0))
"""The plane of the report's region maps: pendulum angle and rate over the design box, arm at rest."""


SEARCH_PLANES = (("x1", "x2", (-math.pi, math.pi), (-math.pi / 2, math.pi / 2)),
                 ("x2", "x4", (-math.pi / 2, math.pi / 2), (-10.0, 10.0)))
"""The planes of the search figures' region maps: (horizontal state, vertical state, its range, its range)."""

REGION_KEYS = ("C1", "C2", "gradient")
"""The methods of a search setting whose region maps the search figures draw."""

RESPONSE_DEPTHS = (1.2, 1.1, 1.0, 0.95, 0.9)
"""The pendulum starts ``x0 = [0, d, 0, 0]`` (rad) tried, in order, for the search figures' response."""

RESPONSE_LABELS = {"C2": "C2", "gradient": "optimised (gradient)"}
"""The runs of the search figures' response: the method's key in a setting and its label."""


def _linearize_jit(params: Params) -> tuple:
    """``linearize`` compiled as one program (eager ``jacfwd`` costs seconds of op-by-op dispatch)."""
    import jax

    from ..linearize import linearize

    return tuple(np.asarray(M) for M in jax.jit(linearize)(params))


def limit_key(u_max: float | None) -> str:
    """The key of a voltage limit in the measures: ``"none"`` or the limit in V (``"10"``)."""
    return "none" if u_max is None else f"{float(u_max):g}"


def region_plane_axes(nx: int, ny: int) -> tuple[np.ndarray, np.ndarray]:
    """The grid values ``(xs (nx,), ys (ny,))`` of :data:`REGION_PLANE` at ``nx x ny`` points."""
    from ..states import plane_grid

    return plane_grid(*REGION_PLANE, nx, ny)[:2]


def plane_categories(gains: dict[str, ArrayLike], plane: tuple, grid: tuple[int, int], *,
                     u_max: float | None = None) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """``(xs, ys, {name: (ny, nx) categories})``: the region map of each gain over ``plane``
    (``(x axis, y axis, x range, y range)``, other states 0) on a ``grid = (nx, ny)``
    :func:`ripjax.states.plane_grid`, from one :func:`ripjax.metrics.verdicts` call per gain (t_f 5 s,
    Table 1's plant), as the search figures draw them."""
    from ..metrics import verdicts
    from ..states import plane_grid

    xs, ys, x0 = plane_grid(*plane, *grid)
    return xs, ys, {name: region_categories(verdicts(np.asarray(K), x0, u_max=u_max), ys.size, xs.size)
                    for name, K in gains.items()}


def search_response(runs: dict) -> tuple[np.ndarray, dict] | None:
    """``(x0, {label: Trajectory})``: the first start of :data:`RESPONSE_DEPTHS` from which C2 falls
    (MP >= pi, :func:`ripjax.metrics.max_pendulum_angle`) and the gradient search's gain holds, and both
    runs from it (:func:`ripjax.simulate`, t_f 5 s, under the setting's ``u_max``), labelled by
    :data:`RESPONSE_LABELS`; ``None`` if there is no such start.  ``runs``: one setting of the search's
    summary (``{"C2": record, "gradient": record, ...}``, each record with its gain ``"K"``)."""
    from ..metrics import FAIL_ANGLE, max_pendulum_angle
    from ..trajectory import simulate

    u_max = runs["gradient"]["u_max"]
    for d in RESPONSE_DEPTHS:
        x0 = np.array([0.0, d, 0.0, 0.0])
        c2 = float(max_pendulum_angle(np.asarray(runs["C2"]["K"]), x0, u_max=u_max))
        opt = float(max_pendulum_angle(np.asarray(runs["gradient"]["K"]), x0, u_max=u_max))
        if c2 >= FAIL_ANGLE and opt < FAIL_ANGLE:
            return x0, {label: simulate(np.asarray(runs[key]["K"]), x0, u_max=u_max)
                        for key, label in RESPONSE_LABELS.items()}
    return None


def search_figure_measures(summary: dict, which: Iterable[str] = ("regions", "response"), *,
                           grid: tuple[int, int] = (121, 81)) -> dict:
    """What :func:`ripjax.viz.search_figures.make_figures` draws beyond the search's records, per setting
    of ``summary`` (``{setting: runs}``): ``"regions"``, ``{(x axis, y axis): (xs, ys, {key: categories})}``
    over :data:`SEARCH_PLANES` for :data:`REGION_KEYS` (:func:`plane_categories` on a ``grid``), and
    ``"response"``, :func:`search_response` (``None`` where C2 holds from every start tried)."""
    out = {}
    for name, runs in summary.items():
        m = {}
        if "regions" in which:
            m["regions"] = {plane[:2]: plane_categories({key: runs[key]["K"] for key in REGION_KEYS}, plane, grid,
                                                        u_max=runs["gradient"]["u_max"]) for plane in SEARCH_PLANES}
        if "response" in which:
            m["response"] = search_response(runs)
        out[name] = m
    return out


def region_categories(v: Verdicts, ny: int, nx: int) -> np.ndarray:
    """The region-map categories (:func:`ripjax.metrics.categories`) of a grid of verdicts, (ny, nx)."""
    from ..metrics import categories

    return categories(v.held, v.caught).reshape(ny, nx)


def _starts(resolution: float, n_box: int, region_points: tuple[int, int]) -> tuple[dict, np.ndarray, np.ndarray]:
    """``(blocks {name: starts}, d2, d1)``: every start one limit's batch runs, by block, and the reach grids."""
    from ..metrics import axis_states
    from ..states import DEFAULT_REGION, plane_grid, sobol_states

    d2 = np.linspace(0.0, 1.5, int(np.ceil(1.5 / resolution)) + 1)
    d1 = np.linspace(0.0, math.pi, int(np.ceil(math.pi / max(resolution, 1e-2))) + 1)
    plane = plane_grid(*REGION_PLANE, *region_points)[2]
    blocks = {"box": sobol_states(n_box, DEFAULT_REGION, seed=0), "x2+": axis_states("x2", d2),
              "x2-": axis_states("x2", -d2), "x1+": axis_states("x1", d1), "x1-": axis_states("x1", -d1),
              "x1=1": axis_states("x1", [1.0]), "x2=0.3": axis_states("x2", [0.3]),
              "sweep": axis_states("x2", SWEEP_ANGLES), "plane": plane}
    return blocks, d2, d1


def _limit_measures(v: Verdicts, part: Callable, k03: int, d2: np.ndarray, d1: np.ndarray, settling: float | None,
                    u_max: float | None, region_points: tuple[int, int]) -> dict:
    """One limit's measures of one gain from its batch's verdicts ``v`` (``part(a, block)``: a block's rows)."""
    from ..closed_loop import VERDICTS
    from ..metrics import reach_from_mask

    held, caught = np.asarray(v.held), np.asarray(v.caught)
    nx, ny = region_points

    def reach(ok, axis, d):
        return reach_from_mask(part(ok, f"{axis}+"), part(ok, f"{axis}-"), d)

    return {
        "u_max": u_max,
        "held_box": float(part(held, "box").mean()),
        "caught_box": float(part(caught, "box").mean()),
        "reach_x2_held": reach(held, "x2", d2),
        "reach_x2_caught": reach(caught, "x2", d2),
        "reach_x1_held": reach(held, "x1", d1),
        "reach_x1_caught": reach(caught, "x1", d1),
        "mp_x1_1.0_rad": float(part(v.mp, "x1=1")[0]),
        "peak_u_x2_0.3_V": float(v.peak_u[k03]),
        "arm_travel_x2_0.3_rad": float(v.arm_travel[k03]),
        "verdict_x2_0.3": VERDICTS[int(v.verdict[k03])],
        "settling_x2_0.3_s": settling,
        "sweep": part(v.mp, "sweep"),
        "sweep_caught": part(caught, "sweep"),
        "regions": region_categories(type(v)(*(part(np.asarray(a), "plane") for a in v)), ny, nx),
    }


def controller_measures(pole_sets: dict, params: Params, *, limits: Iterable[float | None] = LIMITS,
                        resolution: float = 1e-3, t_final: float = 5.0, dt: float = 1e-3, n_box: int = 1024,
                        region_points: tuple[int, int] = (49, 33), step: Callable[[str], None] | None = None) -> dict:
    """Measures of each pole set of ``pole_sets`` (``{name: poles}``) on ``params`` under each limit.

    Returns ``{name: {"K": [...], "by_limit": {"none" | "10": measures}}}``; per limit (one
    :func:`ripjax.metrics.verdicts` call over all starts, so held and caught come from the same runs):

    * ``held_box``, ``caught_box``: shares of ``n_box`` scrambled Sobol starts (seed 0) in
      :data:`ripjax.states.DEFAULT_REGION`;
    * ``reach_x2_held``/``reach_x2_caught`` (grid ``resolution`` up to 1.5 rad) and
      ``reach_x1_held``/``reach_x1_caught`` (grid ``max(resolution, 0.01)`` up to pi), as
      :func:`ripjax.metrics.axis_reach` defines them;
    * ``mp_x1_1.0_rad``: MP from ``[1, 0, 0, 0]`` (experiment 1 at d = 1);
    * from ``[0, 0.3, 0, 0]``: ``peak_u_x2_0.3_V``, ``arm_travel_x2_0.3_rad``, ``verdict_x2_0.3``
      (``"held"``/``"fell"``/...) and ``settling_x2_0.3_s`` (2 % band; ``None``: not settled or fell);
    * ``sweep``, ``sweep_caught``: MP and caught over :data:`SWEEP_ANGLES` (pendulum starts);
    * ``regions``: (ny, nx) categories over :data:`REGION_PLANE` with ``region_points = (nx, ny)``.
    """
    from ..metrics import settling_seconds, verdicts
    from ..place import place

    A, B, _, _ = _linearize_jit(params)
    blocks, d2, d1 = _starts(resolution, n_box, region_points)
    cuts = dict(zip(blocks, np.cumsum([0] + [b.shape[0] for b in blocks.values()])[:-1], strict=True))
    x0 = np.concatenate(list(blocks.values()))
    kw = dict(params=params, t_final=t_final, dt=dt)

    def part(a, key):
        return a[cuts[key]:cuts[key] + blocks[key].shape[0]]

    k03 = cuts["x2=0.3"]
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
            settling = settling_seconds(v.settling_time[k03])  # None: fell, or not settled by t_f
            by_limit[limit_key(u_max)] = _limit_measures(v, part, k03, d2, d1, settling, u_max, region_points)
        out[name] = {"K": K.tolist(), "by_limit": by_limit}
    return out


class ReportMeasures(NamedTuple):
    """What the report's optimised-poles section draws (:func:`report_measures`; viz draws, issue 19)."""

    sets: dict
    """``{name: entry}``: C1, C2 (``{"poles", "u_max": None}``) and the optimised sets, in the page's order"""
    entries: dict
    """the optimised sets alone, as read (what the optimiser recorded beside each)"""
    measures: dict
    """:func:`controller_measures` of every set of :attr:`sets`"""
    resolution: float
    n_box: int
    region_points: tuple[int, int]
    t_final: float
    dt: float


def report_measures(entries: dict, params: Params, *, resolution: float = 1e-3, n_box: int = 1024,
                    region_points: tuple[int, int] = (49, 33), t_final: float = 5.0, dt: float = 1e-3,
                    step: Callable[[str], None] | None = None) -> ReportMeasures:
    """The measures of C1, C2 and the optimised sets ``entries`` (``{name: {"poles", "u_max", ...}}``, as
    ``ripjax.viz.recorded.load_optimized_sets`` reads them) for :func:`ripjax.viz.report.build_report`:
    :func:`controller_measures` with these settings, and the settings themselves (the page states them)."""
    from ..place import C1, C2

    sets = {"C1": {"poles": C1, "u_max": None}, "C2": {"poles": C2, "u_max": None}}
    sets.update(entries)
    measures = controller_measures({n: e["poles"] for n, e in sets.items()}, params, resolution=resolution,
                                   n_box=n_box, region_points=region_points, t_final=t_final, dt=dt, step=step)
    return ReportMeasures(sets, entries, measures, resolution, n_box, tuple(region_points), t_final, dt)
