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
* :class:`Optimiser` runs the library's gradient search step (``make_value_and_grad``) in its own
  thread, for a few seconds, stoppable between steps.

Nothing here touches JAX's global configuration; the entry point does that.
"""

from __future__ import annotations

import itertools
import math
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np

import ripjax

from ..errors import InputError
from ..place import check_pole_set
from . import _compute as cp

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

FELL, HELD, CAUGHT = 0, 1, 2




class DesignError(ValueError):
    """A user error with a one-line message for the page or the terminal."""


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


def check_poles(poles) -> np.ndarray:
    """Four finite poles, closed under conjugation, not absurdly fast; returns a (4,) complex array.

    The set goes through the library's one pole-set validation (:func:`ripjax.place.check_pole_set`, as
    the CLI's ``--poles`` and ``ripjax.place``), so a near-real pole such as ``-1+1e-10j`` is real here too."""
    try:
        p = np.asarray(poles, dtype=np.complex128).ravel()
    except (TypeError, ValueError, OverflowError):
        raise DesignError("poles must be numbers") from None
    if p.size != 4:
        raise DesignError(f"expected 4 poles, got {p.size}")
    if not np.all(np.isfinite(p)):
        raise DesignError("poles must be finite numbers")
    try:
        p = check_pole_set(p, 4)  # the library's one pole-set validation
    except InputError as exc:
        raise DesignError(str(exc)) from None
    big = float(np.abs(p).max())
    if big > MAX_POLE_MAGNITUDE:
        raise DesignError(f"a pole of magnitude {big:.4g} is too fast for the 1 ms RK4 step: keep |p| <= "
                          f"{MAX_POLE_MAGNITUDE:g}")
    return canonical_order(p)


def canonical_order(p) -> np.ndarray:
    """Pairs first (upper member, then its conjugate, slow pairs first), then the real poles, slow first."""
    p = np.asarray(p, dtype=np.complex128)
    upper = sorted([z for z in p if z.imag > 0], key=lambda z: (-z.real, z.imag))
    reals = sorted([complex(z.real, 0.0) for z in p if z.imag == 0], key=lambda z: -z.real)
    lower = [z for z in p if z.imag < 0]
    out = []
    for z in upper:
        j = int(np.argmin([abs(q - np.conj(z)) for q in lower]))
        out += [z, complex(z.real, -z.imag)]
        lower.pop(j)
    return np.array(out + reals, dtype=np.complex128)


def parse_pole_text(text: str, optimized_path=None) -> np.ndarray:
    """Whatever the CLI's ``--poles`` accepts (C1, C2, optimized:NAME, four numbers)."""
    if not isinstance(text, str):
        raise DesignError("poles must be given as text")
    if len(text) > 500:
        raise DesignError("the pole text is too long (more than 500 characters)")
    try:
        ps = cp.resolve_poles(text, optimized_path=optimized_path)
    except ValueError as exc:
        raise DesignError(str(exc).splitlines()[0]) from None
    return check_poles(ps.poles)


def pole_warnings(p, box: cp.DesignBox) -> list[str]:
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


def split_pair(p, index=None) -> np.ndarray:
    """Turn one complex pair into two real poles (the pair of ``index``, else the one nearest the axis).

    A pair ``c +/- iq`` becomes ``c +/- q`` (the search space's continuation through ``q = 0``); if
    that would put a pole at Re >= 0, the two go to ``1.5 c`` and ``0.5 c`` instead.
    """
    p = canonical_order(p)
    pairs = [i for i in range(4) if p[i].imag > 0]
    if not pairs:
        raise DesignError("there is no complex pair to split: all four poles are real")
    if index is not None and 0 <= index < 4 and p[index].imag != 0:
        z = p[index] if p[index].imag > 0 else np.conj(p[index])
        i = min(pairs, key=lambda k: abs(p[k] - z))
    else:
        i = min(pairs, key=lambda k: p[k].imag)
    c, q = p[i].real, p[i].imag
    a, b = (c - q, c + q) if c + q < -0.05 else (1.5 * c, 0.5 * c)
    rest = [z for k, z in enumerate(p) if k not in (i, i + 1)]
    return canonical_order(np.array(rest + [complex(a, 0), complex(b, 0)]))


def merge_reals(p, index=None) -> np.ndarray:
    """Turn two real poles into a complex pair: ``a, b`` -> ``(a+b)/2 +/- i |a-b|/2`` (1 if a = b).

    The two are the real pole ``index`` and its nearest real neighbour, else the closest two reals.
    """
    p = canonical_order(p)
    reals = [i for i in range(4) if p[i].imag == 0]
    if len(reals) < 2:
        raise DesignError("need two real poles to merge into a pair")
    if index is not None and index in reals:
        j = min((k for k in reals if k != index), key=lambda k: abs(p[k] - p[index]))
        i = index
    else:
        i, j = min(itertools.combinations(reals, 2), key=lambda ij: abs(p[ij[0]] - p[ij[1]]))
    a, b = p[i].real, p[j].real
    c, q = 0.5 * (a + b), 0.5 * abs(a - b)
    q = q if q > 1e-6 else 1.0
    rest = [z for k, z in enumerate(p) if k not in (i, j)]
    return canonical_order(np.array(rest + [complex(c, q), complex(c, -q)]))


def clip_to_box(p, box: cp.DesignBox) -> np.ndarray:
    """The nearest conjugate-closed set inside ``box`` (component-wise clip)."""
    p = np.asarray(p, dtype=np.complex128)
    re = np.clip(p.real, box.re_min, box.re_max)
    im = np.clip(p.imag, -box.im_max, box.im_max)
    return canonical_order(re + 1j * im)


# --------------------------------------------------------------------------------------------------
# the engine


def plane_axes(plane: str, region: cp.RegionBox):
    if plane not in PLANES:
        raise DesignError(f"unknown plane {plane!r}; choose one of {', '.join(PLANES)}")
    i, j = PLANES[plane]
    return (i, region.lower[i], region.upper[i]), (j, region.lower[j], region.upper[j])


def check_grid(n) -> int:
    try:
        n = int(n)
    except (TypeError, ValueError):
        raise DesignError(f"the grid size must be a whole number, got {n!r}") from None
    if n > MAX_GRID:
        raise DesignError(f"a {n} x {n} grid is too large: at most {MAX_GRID} x {MAX_GRID} "
                          f"({MAX_GRID ** 2} closed loops per update)")
    if n < MIN_GRID:
        raise DesignError(f"a {n} x {n} grid is too small: at least {MIN_GRID} x {MIN_GRID}")
    return n


def grid_states(plane: str, n: int, region: cp.RegionBox):
    """``(xs (n,), ys (n,), X (n*n, 4))``: start ``X[j*n + i]`` is ``(xs[i], ys[j])`` in ``plane``."""
    (i, xlo, xhi), (j, ylo, yhi) = plane_axes(plane, region)
    xs, ys = np.linspace(xlo, xhi, n), np.linspace(ylo, yhi, n)
    gx, gy = np.meshgrid(xs, ys)
    X = np.zeros((n * n, 4))
    X[:, i], X[:, j] = gx.ravel(), gy.ravel()
    return xs, ys, X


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
    peak_u: float
    settling: float  # s; inf: not settled by t_f
    seconds: float


class Engine:
    """Everything one server computes; thread-safe (each call is independent, caches are locked)."""

    def __init__(self, settings: DesignSettings = DesignSettings()):
        from ..place import plant_matrices

        self.settings = s = settings

        try:  # float64 whatever the working precision (a float32 jacfwd of a small plant is NaN)
            self.A64, self.B64 = plant_matrices(s.params)
        except InputError as exc:
            raise DesignError(str(exc)) from None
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
    def gain(self, poles) -> np.ndarray:
        p = check_poles(poles)
        try:  # concrete: NumPy float64 and checked, whatever the working precision (ripjax.place)
            K = np.asarray(ripjax.place(self.A64, self.B64, p), dtype=np.float64)
        except InputError as exc:
            raise DesignError(str(exc).splitlines()[0]) from None
        if not np.all(np.isfinite(K)):
            raise DesignError("pole placement gave a non-finite gain for these poles")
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

    def numbers(self, poles) -> tuple[np.ndarray, dict]:
        """``(K, numbers)`` without a map (used by the optimiser)."""
        K = self.gain(poles)
        held, caught, _ = self._run(K, self._numbers_X)
        return K, self._numbers(held, caught)

    def evaluate(self, poles, plane: str, n: int) -> MapResult:
        """The region map of ``plane`` on an ``n x n`` grid and the numbers, in one batched call."""
        t0 = time.perf_counter()
        n = check_grid(n)
        plane_axes(plane, self.settings.region)
        p = check_poles(poles)
        K = self.gain(p)
        xs, ys, X = self._batch(plane, n)
        held, caught, mp = self._run(K, X)
        g = n * n
        classes = np.where(caught[:g], CAUGHT, np.where(held[:g], HELD, FELL)).reshape(n, n)
        numbers = self._numbers(held[g:], caught[g:])
        return MapResult(p, K, plane, n, xs, ys, classes.astype(np.int8), mp[:g].reshape(n, n), numbers,
                         time.perf_counter() - t0)

    def response(self, poles, x0) -> Response:
        """The time response from ``x0`` (4,)."""
        t0 = time.perf_counter()
        s = self.settings
        p = check_poles(poles)
        K = self.gain(p)
        x0 = np.asarray(x0, dtype=np.float64).ravel()
        if x0.shape != (4,) or not np.all(np.isfinite(x0)):
            raise DesignError("the start needs 4 finite numbers x1, x2, x3, x4")
        t, x, u = cp.trajectory(K, x0, params=s.params, u_max=s.u_max, t_final=s.t_final, dt=s.dt)
        v = cp.verdicts(K, x0[None], params=s.params, u_max=s.u_max, t_final=s.t_final, dt=s.dt)
        held, caught, mp = bool(v.held[0]), bool(v.caught[0]), float(v.mp[0])
        settle = cp.settling_time(t, x) if held else None
        return Response(p, K, x0, t, x, u, mp, held, caught, float(np.max(np.abs(u))),
                        math.inf if settle is None else settle, time.perf_counter() - t0)

    def overlay(self, name: str, plane: str, n: int):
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

    def warm_up(self, grids=(41,), plane="x1x2"):
        """Compile the kernels (placement, time response, region maps of ``grids``, the numbers)."""
        for n in grids:
            self.evaluate(ripjax.C2, plane, n)
        self.response(ripjax.C2, [0.0, 0.3, 0.0, 0.0])
        self.numbers(ripjax.C2)


def mp_contour(xs, ys, z, level):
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

    def submit(self, key, fn, done, priority: int = 1):
        with self._cv:
            self._jobs.pop(key, None)
            self._jobs[key] = _Job(priority, next(self._seq), key, fn, done)
            self._cv.notify()

    def cancel(self, owner):
        with self._cv:
            for k in [k for k in self._jobs if k[0] == owner]:
                del self._jobs[k]

    def pending(self, owner=None) -> int:
        with self._cv:
            return sum(1 for k in self._jobs if owner is None or k[0] == owner)

    def stop(self):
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


# --------------------------------------------------------------------------------------------------
# "optimise from here"


class Optimiser:
    """The gradient search (Adam on the search space's theta, the library's value-and-grad step) from the
    current poles, for ``seconds`` or until :meth:`stop`, in its own thread.

    ``progress(info)`` is called after every step with ``info = {"step", "elapsed", "poles" (current
    iterate), "best_poles", "best_caught", "start_caught", "numbers" (of the iterate), "phase", "done"}``.
    The set reported at the end is the best iterate by the caught fraction on the engine's Sobol set,
    the start included, so the caught fraction never decreases.
    """

    _compiled: dict = {}
    _compile_lock = threading.Lock()

    def __init__(self, engine: Engine):
        self.engine = engine
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def stop(self):
        self._stop.set()

    def _settings(self):
        s = self.engine.settings
        return cp.SearchSettings(init="C2", u_max=s.u_max, steps=40, lr=s.opt_lr, n_train=s.opt_n_train,
                                 t_final=s.t_final, dt=s.dt, box=s.box, region=s.region, params=s.params)

    def step_function(self):
        """``(settings, vg)``: the jitted forward-mode value-and-grad of the surrogate (compiled once)."""
        import jax.numpy as jnp

        key = id(self.engine)
        with Optimiser._compile_lock:
            if key not in Optimiser._compiled:
                st = self._settings()
                dtype = jnp.result_type(float)
                X = jnp.asarray(cp.sobol_states(st.n_train, st.region, seed=st.train_seed), dtype)
                vg = cp.make_value_and_grad(st, X)
                theta = jnp.asarray(cp.poles_to_theta(ripjax.C2, st.box), dtype)
                vg(theta, *(jnp.asarray(v, dtype) for v in st.schedule(0)))  # compile now
                Optimiser._compiled[key] = (st, vg)
            return Optimiser._compiled[key]

    def start(self, poles, seconds: float, progress) -> None:
        if self.running:
            raise DesignError("the optimiser is already running")
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, args=(np.asarray(poles), float(seconds), progress),
                                        name="ripjax-design-optimiser", daemon=True)
        self._thread.start()

    def _run(self, poles, seconds, progress):
        import jax
        import jax.numpy as jnp
        import optax

        eng = self.engine
        info = {"step": 0, "elapsed": 0.0, "phase": "starting", "done": False, "error": None}
        try:
            box = eng.settings.box
            p0 = clip_to_box(poles, box)
            _, n0 = eng.numbers(poles)
            best_p, best_c = np.asarray(poles), n0["caught_fraction"]
            info.update(poles=p0, best_poles=best_p, best_caught=best_c, start_caught=best_c, numbers=n0)
            if not (Optimiser._compiled.get(id(eng))):
                info["phase"] = "compiling the gradient (first time only)"
                progress(dict(info))
            st, vg = self.step_function()
            dtype = jnp.result_type(float)
            theta = jnp.asarray(cp.poles_to_theta(p0, box), dtype)
            opt = optax.adam(st.lr)
            opt_state = opt.init(theta)
            t0 = time.perf_counter()
            k = 0
            info["phase"] = "optimising"
            while not self._stop.is_set() and time.perf_counter() - t0 < seconds:
                grad, _ = vg(theta, *(jnp.asarray(v, dtype) for v in st.schedule(min(k, st.steps - 1))))
                grad = jnp.where(jnp.isfinite(grad), grad, 0.0)
                updates, opt_state = opt.update(-grad, opt_state, theta)
                theta = optax.apply_updates(theta, updates)
                jax.block_until_ready(theta)
                k += 1
                # rounded to 1e-3 (readable pole strings); the numbers are those of the rounded set
                p = cp.theta_to_poles(np.asarray(theta, dtype=np.float64), box)
                p = clip_to_box(np.round(p.real, 3) + 1j * np.round(p.imag, 3), box)
                _, nums = eng.numbers(p)
                if nums["caught_fraction"] > best_c:
                    best_p, best_c = p, nums["caught_fraction"]
                info.update(step=k, elapsed=time.perf_counter() - t0, poles=p, numbers=nums,
                            best_poles=best_p, best_caught=best_c)
                progress(dict(info))
            info["phase"] = "stopped" if self._stop.is_set() else "finished"
        except Exception as exc:  # noqa: BLE001 - reported on the page
            info["error"] = f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
            info["phase"] = "failed"
        info["done"] = True
        progress(dict(info))
