"""The designer's "Optimise from here": the library's hybrid search (issue 22; ``ripjax optimize``'s
default) on the one search driver, from the page's poles, in its own thread: Adam steps through the
simulator (:func:`ripjax.search.driver.run_gradient`) for at most ``GRADIENT_STEPS`` steps or half the
seconds, then CMA-ES from the best set (:func:`ripjax.search.driver.run_zeroth_order`, ``sigma`` 0.15)
for the rest.

The problem is the ideal search's (:class:`ripjax.search.gradient.IdealProblem`, the engine's settings)
scored as the page shows a set: the iterate's poles rounded to 1e-3 and clipped to the design box, by
their caught fraction on the engine's Sobol set.  The budget is wall-clock seconds or the Stop button.
"""

from __future__ import annotations

import threading
import time
from typing import TYPE_CHECKING

import numpy as np

import ripjax

from ..errors import InputError
from ..poles import clip_to_box
from . import _compute as cp
from .engine import Engine

if TYPE_CHECKING:
    from collections.abc import Callable

    from numpy.typing import ArrayLike

__all__ = ["Optimiser", "GRADIENT_STEPS"]

GRADIENT_STEPS = 60
"""The gradient phase's most steps (then CMA-ES, as :mod:`ripjax.search.hybrid`)."""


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

    def stop(self) -> None:
        self._stop.set()

    def _settings(self):
        s = self.engine.settings
        return cp.SearchSettings(init="C2", u_max=s.u_max, steps=40, lr=s.opt_lr, n_train=s.opt_n_train,
                                 t_final=s.t_final, dt=s.dt, box=s.box, region=s.region, params=s.params)

    def step_function(self) -> tuple:
        """``(settings, vg)``: the jitted forward-mode value-and-grad of the surrogate (compiled once)."""
        import jax.numpy as jnp

        key = id(self.engine)
        with Optimiser._compile_lock:
            if key not in Optimiser._compiled:
                st = self._settings()
                problem = _DesignProblem(st, self.engine)
                theta = jnp.asarray(cp.poles_to_theta(ripjax.C2, st.box), problem.dtype)
                problem.value_and_grad(theta, problem.temperatures(0))  # compile now
                Optimiser._compiled[key] = (st, problem.vg)
            return Optimiser._compiled[key]

    def start(self, poles: ArrayLike, seconds: float, progress: Callable[[dict], None]) -> None:
        if self.running:
            raise InputError("the optimiser is already running")
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, args=(np.asarray(poles), float(seconds), progress),
                                        name="ripjax-design-optimiser", daemon=True)
        self._thread.start()

    def _run(self, poles, seconds, progress):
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
            problem = _DesignProblem(st, eng, vg=vg)
            theta = jnp.asarray(cp.poles_to_theta(p0, box), problem.dtype)
            opt = optax.adam(st.lr)
            state = cp.SearchState(theta, opt.init(theta), 0, 0.0,
                                   {"step": 0, "train_hard": best_c, "theta": np.asarray(theta).tolist()}, [])
            t0 = time.perf_counter()
            info["phase"] = "optimising"

            def report(step):
                nonlocal best_p
                p, nums = step.scored[1]["poles"], step.scored[1]["numbers"]
                if step.state.best["step"] == step.step:  # this step's set is the new best
                    best_p = p
                info.update(step=step.step, elapsed=time.perf_counter() - t0, poles=p, numbers=nums,
                            best_poles=best_p, best_caught=step.state.best["train_hard"])
                progress(dict(info))

            state, _ = cp.run_gradient(problem, opt, state, progress=report, steps=GRADIENT_STEPS,
                                       should_stop=lambda: self._stop.is_set()
                                       or time.perf_counter() - t0 >= 0.5 * seconds)
            if not self._stop.is_set() and time.perf_counter() - t0 < seconds:
                info["phase"] = "optimising (CMA-ES from the gradient's best)"
                self._cma_phase(problem, state.best, t0, seconds, info, progress)
            info["phase"] = "stopped" if self._stop.is_set() else "finished"
        except Exception as exc:  # noqa: BLE001 - reported on the page
            info["error"] = f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
            info["phase"] = "failed"
        info["done"] = True
        progress(dict(info))


    def _cma_phase(self, problem, best, t0, seconds, info, progress):
        from ..search.driver import CMASampler, ZerothState, run_zeroth_order

        theta = np.asarray(best["theta"], float)
        start = ZerothState.start(theta, (best["train_hard"], {}), 0.0)
        step0 = info["step"]

        def report(st):
            if st.score > info["best_caught"]:
                p = st.extras["poles"]
                info.update(best_poles=p, best_caught=st.score, poles=p, numbers=st.extras["numbers"])
            info.update(step=step0 + st.generation, elapsed=time.perf_counter() - t0)
            progress(dict(info))
            return {}

        run_zeroth_order(problem, CMASampler(theta, 0.15, 8, 1), start, record=report,
                         should_stop=lambda: self._stop.is_set() or time.perf_counter() - t0 >= seconds)


class _DesignProblem(cp.IdealProblem):
    """The ideal search's problem on the engine's settings, scored as the page shows a set: the iterate's
    poles rounded to 1e-3 (readable pole strings) and clipped to the box, by their caught fraction on the
    engine's Sobol set; the schedule held at its end after ``settings.steps`` steps."""

    def __init__(self, settings, engine: Engine, vg=None):
        super().__init__(settings, vg=vg, validate=False)
        self.engine = engine

    def temperatures(self, k: int, fraction=None):
        return self.settings.schedule(min(k, self.settings.steps - 1))

    def score(self, theta):
        box = self.settings.box
        p = cp.theta_to_poles(np.asarray(theta, dtype=np.float64), box)
        p = clip_to_box(np.round(p.real, 3) + 1j * np.round(p.imag, 3), box)
        _, nums = self.engine.numbers(p)
        return nums["caught_fraction"], {"poles": p, "numbers": nums}
