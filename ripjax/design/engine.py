"""The designer's computations, off the web server's request thread.

One :class:`Engine` per server, shared by every browser tab:

* :meth:`Engine.evaluate` runs the region map of one plane and grid size *and* the numbers (held and
  caught fractions on a fixed Sobol set, the x1/x2 reaches) as **one** batched call of the library's
  closed-loop kernel.  The batch shape depends only on the grid size, so there is one compiled kernel
  per grid size and dragging a pole never recompiles.
* :meth:`Engine.response` is the time response from one start (the public :func:`ripjax.simulate`).
* :class:`Worker` is the single compute thread.  Jobs are keyed (tab, kind): a new job replaces a
  waiting one with the same key, so while a pole is dragged only the latest position is computed
  (debouncing), and time responses go before region maps.
* :class:`~ripjax.design.optimiser.Optimiser` (its own module) runs the library's gradient search on the
  search driver in its own thread, for a few seconds, stoppable between steps.

Nothing here touches JAX's global configuration; the entry point does that.
"""

from __future__ import annotations

import itertools
import math
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

import ripjax

from ..errors import InputError
from ..place import check_pole_set
from ..poles import canonical_order
from ..states import plane_grid
from . import _compute as cp

if TYPE_CHECKING:
    import os
    from collections.abc import Callable, Hashable, Iterable

    from numpy.typing import ArrayLike

    Polylines = list[tuple[np.ndarray, np.ndarray]]

PLANES = {
    "x1x2": (0, 1),
    "x2x4": (1, 3),
    "x1x3": (0, 2),
}
"""The planes of the region map: name -> (horizontal state index, vertical state index)."""

STATE_LABELS = ("x1 arm angle [rad]", "x2 pendulum angle [rad]", "x3 arm rate [rad/s]", "x4 pendulum rate [rad/s]")
GRID_SIZES = (21, 41, 61, 81, 101)
"""Grid sizes offered on the page (points per axis)."""
MAX_GRID = 121
MIN_GRID = 5
MAX_POLE_MAGNITUDE = 1000.0
"""Poles faster than this are refused: the RK4 step of 1 ms would not resolve the closed loop."""

FELL, HELD, CAUGHT = cp.Category.FELL, cp.Category.HELD, cp.Category.CAUGHT  # the one coding: ripjax.metrics.Category


@dataclass(frozen=True)
class DesignSettings:
    """What every computation of one server shares."""

    params: ripjax.Params = ripjax.PAPER_PARAMS
    u_max: float | None = None
    t_final: float = 5.0
    dt: float = 1e-3
    n_sobol: int = 1024
    reach_resolution: float = 0.01
    region: cp.RegionBox = cp.DEFAULT_REGION
    box: cp.DesignBox = cp.DEFAULT_BOX
    optimized_path: str | None = None
    opt_n_train: int = 256
    opt_lr: float = 0.1


# --------------------------------------------------------------------------------------------------
# pole sets


def check_poles(poles: ArrayLike) -> np.ndarray:
    """Four finite poles, closed under conjugation, not absurdly fast; returns a (4,) complex array.

    The set goes through the library's one pole-set validation (:func:`ripjax.place.check_pole_set`, as
    the CLI's ``--poles`` and ``ripjax.place``), so a near-real pole such as ``-1+1e-10j`` is real here too."""
    try:
        p = np.asarray(poles, dtype=np.complex128).ravel()
    except (TypeError, ValueError, OverflowError):
        raise InputError("poles must be numbers") from None
    if p.size != 4:
        raise InputError(f"expected 4 poles, got {p.size}")
    if not np.all(np.isfinite(p)):
        raise InputError("poles must be finite numbers")
    p = check_pole_set(p, 4)  # the library's one pole-set validation
    big = float(np.abs(p).max())
    if big > MAX_POLE_MAGNITUDE:
        raise InputError(f"a pole of magnitude {big:.4g} is too fast for the 1 ms RK4 step: keep |p| <= "
                          f"{MAX_POLE_MAGNITUDE:g}")
    return canonical_order(p)


def parse_pole_text(text: str, optimized_path: str | os.PathLike[str] | None = None) -> np.ndarray:
    """Whatever the CLI's ``--poles`` accepts (C1, C2, optimized:NAME, four numbers)."""
    if not isinstance(text, str):
        raise InputError("poles must be given as text")
    if len(text) > 500:
        raise InputError("the pole text is too long (more than 500 characters)")
    try:
        ps = cp.resolve_poles(text, optimized_path=optimized_path)
    except ValueError as exc:
        raise InputError(str(exc).splitlines()[0]) from None
    return check_poles(ps.poles)


def pole_warnings(p: ArrayLike, box: cp.DesignBox) -> list[str]:
    """Things worth telling about a valid pole set (it is still simulated)."""
    p = np.asarray(p, dtype=np.complex128)
    out = []
    if np.any(p.real >= 0):
        out.append("Unstable design: a closed-loop pole has Re p >= 0, so the linearised loop is not stable "
                   "and every start drifts away or falls.")
    if not box.contains(p):
        out.append(f"Outside the design box ({box.re_min:g} <= Re p <= {box.re_max:g}, |Im p| <= {box.im_max:g}): "
                   "simulated as given; 'Optimise from here' starts from the nearest set inside the box.")
    return out


# --------------------------------------------------------------------------------------------------
# the engine


def plane_axes(plane: str, region: cp.RegionBox) -> tuple[tuple[int, float, float], tuple[int, float, float]]:
    if plane not in PLANES:
        raise InputError(f"unknown plane {plane!r}; choose one of {', '.join(PLANES)}")
    i, j = PLANES[plane]
    return (i, region.lower[i], region.upper[i]), (j, region.lower[j], region.upper[j])


def check_grid(n: object) -> int:
    try:
        n = int(n)
    except (TypeError, ValueError):
        raise InputError(f"the grid size must be a whole number, got {n!r}") from None
    if n > MAX_GRID:
        raise InputError(f"a {n} x {n} grid is too large: at most {MAX_GRID} x {MAX_GRID} "
                          f"({MAX_GRID ** 2} closed loops per update)")
    if n < MIN_GRID:
        raise InputError(f"a {n} x {n} grid is too small: at least {MIN_GRID} x {MIN_GRID}")
    return n


def grid_states(plane: str, n: int, region: cp.RegionBox) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(xs (n,), ys (n,), X (n*n, 4))``: start ``X[j*n + i]`` is ``(xs[i], ys[j])`` in ``plane``."""
    (i, xlo, xhi), (j, ylo, yhi) = plane_axes(plane, region)
    return plane_grid(i, j, (xlo, xhi), (ylo, yhi), n, n)


@dataclass
class MapResult:
    """The region map and the numbers for one gain."""

    poles: np.ndarray
    K: np.ndarray
    plane: str
    n: int
    xs: np.ndarray
    ys: np.ndarray
    classes: np.ndarray  # (n, n) FELL / HELD / CAUGHT, [j, i] belongs to (xs[i], ys[j])
    mp: np.ndarray  # (n, n)
    numbers: dict
    seconds: float


@dataclass
class Response:
    poles: np.ndarray
    K: np.ndarray
    x0: np.ndarray
    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    mp: float
    held: bool
    caught: bool
    peak_u: float  # V, up to the fall for a run that fell
    settling: float  # s; inf: not settled by t_f
    seconds: float
    fell_at: float | None = None  # s: when |x2| first reached pi (or the run blew up); None if held


class Engine:
    """Everything one server computes; thread-safe (each call is independent, caches are locked)."""

    def __init__(self, settings: DesignSettings = DesignSettings()):
        from ..place import plant_matrices

        self.settings = s = settings

        # float64 whatever the working precision (a float32 jacfwd of a small plant is NaN)
        self.A64, self.B64 = plant_matrices(s.params)
        self.A, self.B = self.A64, self.B64
        self.open_loop = np.linalg.eigvals(self.A64)
        self.sobol = cp.sobol_states(s.n_sobol, s.region, seed=0)
        self.reach_d2, X2 = cp.reach_line(1, s.region.upper[1], s.reach_resolution)
        self.reach_d1, X1 = cp.reach_line(0, s.region.upper[0], s.reach_resolution)
        self._numbers_X = np.concatenate([self.sobol, X2, X1])
        self._lock = threading.Lock()
        self._batches: dict = {}
        self._overlays: dict = {}

    # -- gains ---------------------------------------------------------------------------------
    def gain(self, poles: ArrayLike) -> np.ndarray:
        p = check_poles(poles)
        try:  # concrete: NumPy float64 and checked, whatever the working precision (ripjax.place)
            K = np.asarray(ripjax.place(self.A64, self.B64, p), dtype=np.float64)
        except InputError as exc:
            raise InputError(str(exc).splitlines()[0]) from None
        if not np.all(np.isfinite(K)):
            raise InputError("pole placement gave a non-finite gain for these poles")
        return K

    # -- batches -------------------------------------------------------------------------------
    def _batch(self, plane: str, n: int):
        key = (plane, n)
        with self._lock:
            if key not in self._batches:
                xs, ys, G = grid_states(plane, n, self.settings.region)
                self._batches[key] = (xs, ys, np.concatenate([G, self._numbers_X]))
            return self._batches[key]

    def _run(self, K, X):
        s = self.settings
        return cp.evaluate_starts(K, X, params=s.params, u_max=s.u_max, t_final=s.t_final, dt=s.dt)

    def _numbers(self, held, caught) -> dict:
        S, n2 = self.sobol.shape[0], self.reach_d2.size
        h_s, c_s = held[:S], caught[:S]
        r2 = held[S : S + 2 * n2]
        r1 = held[S + 2 * n2 :]
        return {
            "held_fraction": float(np.mean(h_s)),
            "caught_fraction": float(np.mean(c_s)),
            "n_sobol": int(S),
            "reach_x2": cp.reach_from_held(self.reach_d2, r2),
            "reach_x1": cp.reach_from_held(self.reach_d1, r1),
            "reach_resolution": self.settings.reach_resolution,
        }

    def numbers(self, poles: ArrayLike) -> tuple[np.ndarray, dict]:
        """``(K, numbers)`` without a map (used by the optimiser)."""
        K = self.gain(poles)
        held, caught, _ = self._run(K, self._numbers_X)
        return K, self._numbers(held, caught)

    def evaluate(self, poles: ArrayLike, plane: str, n: int) -> MapResult:
        """The region map of ``plane`` on an ``n x n`` grid and the numbers, in one batched call."""
        t0 = time.perf_counter()
        n = check_grid(n)
        plane_axes(plane, self.settings.region)
        p = check_poles(poles)
        K = self.gain(p)
        xs, ys, X = self._batch(plane, n)
        held, caught, mp = self._run(K, X)
        g = n * n
        classes = cp.categories(held[:g], caught[:g]).reshape(n, n)
        numbers = self._numbers(held[g:], caught[g:])
        return MapResult(p, K, plane, n, xs, ys, classes.astype(np.int8), mp[:g].reshape(n, n), numbers,
                         time.perf_counter() - t0)

    def response(self, poles: ArrayLike, x0: ArrayLike) -> Response:
        """The time response from ``x0`` (4,)."""
        t0 = time.perf_counter()
        s = self.settings
        p = check_poles(poles)
        K = self.gain(p)
        x0 = np.asarray(x0, dtype=np.float64).ravel()
        if x0.shape != (4,) or not np.all(np.isfinite(x0)):
            raise InputError("the start needs 4 finite numbers x1, x2, x3, x4")
        t, x, u = cp.trajectory(K, x0, params=s.params, u_max=s.u_max, t_final=s.t_final, dt=s.dt)
        v = cp.verdicts(K, x0[None], params=s.params, u_max=s.u_max, t_final=s.t_final, dt=s.dt)
        held, caught, mp = bool(v.held[0]), bool(v.caught[0]), float(v.mp[0])
        settle = cp.settling_seconds(v.settling_time[0])  # None: fell, or not settled by t_f
        ev = float(np.asarray(v.event_time)[0])
        fell_at = None if held or not math.isfinite(ev) else ev
        # after a fall the pendulum spins and the numbers stop meaning anything: peak |u| up to the fall
        until = np.asarray(t) <= (fell_at if fell_at is not None else math.inf)
        return Response(p, K, x0, t, x, u, mp, held, caught, float(np.max(np.abs(np.asarray(u)[until]))),
                        math.inf if settle is None else settle, time.perf_counter() - t0, fell_at)

    def overlay(self, name: str, plane: str, n: int) -> Polylines:
        """The held boundary (MP = pi) of the paper's ``C1`` or ``C2`` on this plane and grid: a list of
        polylines ``[(xs, ys), ...]`` (cached)."""
        key = (name, plane, n)
        with self._lock:
            if key in self._overlays:
                return self._overlays[key]
        poles = {"C1": ripjax.C1, "C2": ripjax.C2}[name]
        r = self.evaluate(poles, plane, n)
        lines = mp_contour(r.xs, r.ys, r.mp, cp.FAIL_ANGLE)
        with self._lock:
            self._overlays[key] = lines
        return lines

    def warm_up(self, grids: Iterable[int] = (41,), plane: str = "x1x2") -> None:
        """Compile the kernels (placement, time response, region maps of ``grids``, the numbers)."""
        for n in grids:
            self.evaluate(ripjax.C2, plane, n)
        self.response(ripjax.C2, [0.0, 0.3, 0.0, 0.0])
        self.numbers(ripjax.C2)


def mp_contour(xs: ArrayLike, ys: ArrayLike, z: ArrayLike, level: float) -> Polylines:
    """Polylines of ``z = level`` on the grid ``(xs, ys)`` (``z[j, i]`` at ``(xs[i], ys[j])``)."""
    import contourpy

    z = np.where(np.isfinite(z), z, 10.0 * level)
    if not (z.min() < level < z.max()):
        return []
    gen = contourpy.contour_generator(xs, ys, z, line_type="Separate")
    return [(seg[:, 0].copy(), seg[:, 1].copy()) for seg in gen.lines(level) if len(seg) >= 2]


# --------------------------------------------------------------------------------------------------
# the compute thread


@dataclass(order=True)
class _Job:
    priority: int
    seq: int
    key: tuple = field(compare=False)
    fn: object = field(compare=False)
    done: object = field(compare=False)


class Worker:
    """One compute thread; jobs keyed ``(owner, kind)``, a newer job replaces a waiting one with the same key.

    ``submit(key, fn, done, priority)``: ``fn()`` runs on the worker; ``done(result, error)`` is then called
    on the worker with the result or the exception (the caller hands it to its own thread).
    """

    def __init__(self, name="ripjax-design-worker"):
        self._jobs: OrderedDict = OrderedDict()
        self._cv = threading.Condition()
        self._seq = itertools.count()
        self._stop = False
        self.busy = False
        self._thread = threading.Thread(target=self._loop, name=name, daemon=True)
        self._thread.start()

    def submit(self, key: tuple[Hashable, Hashable], fn: Callable[[], object],
               done: Callable[[object, BaseException | None], None], priority: int = 1) -> None:
        with self._cv:
            self._jobs.pop(key, None)
            self._jobs[key] = _Job(priority, next(self._seq), key, fn, done)
            self._cv.notify()

    def cancel(self, owner: Hashable) -> None:
        with self._cv:
            for k in [k for k in self._jobs if k[0] == owner]:
                del self._jobs[k]

    def pending(self, owner: Hashable | None = None) -> int:
        with self._cv:
            return sum(1 for k in self._jobs if owner is None or k[0] == owner)

    def stop(self) -> None:
        with self._cv:

            self._stop = True
            self._jobs.clear()
            self._cv.notify()

    def _loop(self):
        while True:
            with self._cv:
                while not self._jobs and not self._stop:
                    self._cv.wait()
                if self._stop:
                    return
                job = min(self._jobs.values())
                del self._jobs[job.key]
                self.busy = True
            try:
                result, error = job.fn(), None
            except Exception as exc:  # noqa: BLE001 - every error goes back to the page, the thread lives on
                result, error = None, exc
            finally:
                self.busy = False
            try:
                job.done(result, error)
            except Exception:  # noqa: BLE001 - a closed tab must not kill the worker
                pass
