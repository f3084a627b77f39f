"""The page: one Bokeh document per browser tab (needs the ``design`` extra: ``pip install "ripjax[design]"``).

Everything heavy goes to the shared :class:`~ripjax.design.engine.Worker`; the callbacks here run on the
server's event loop and only read widgets, queue jobs and apply finished results (through
``doc.add_next_tick_callback``, the thread-safe way into a Bokeh document).

Dragging is done in the browser (a few lines of JavaScript on the s-plane's pan events): a complex pole
drags its conjugate along, a real pole stays on the real axis.  While dragging, the poles go to the server
at most every 150 ms and the time response follows them; when the drag ends (debounced), the region map
and the numbers are recomputed for the final poles.

The page is in rooms: :class:`DesignPage` here (its state, the URL, the jobs and their results, the tab's
lifecycle), its panels in :mod:`~ripjax.design.panels` (one builder per panel, the JS and CSS of
``static/``), its user actions and the optimiser's controls in :mod:`~ripjax.design.actions`, the PNG in
:mod:`~ripjax.design.figure` and the optimiser itself in :mod:`~ripjax.design.optimiser`.
"""

from __future__ import annotations

import json
import math
import threading
import uuid
from functools import partial
from typing import TYPE_CHECKING
from urllib.parse import urlencode

import numpy as np
from bokeh.events import DocumentReady

import ripjax

from ..errors import InputError
from .actions import Actions
from .engine import (
    CAUGHT,
    FELL,
    HELD,
    PLANES,
    check_grid,
    check_poles,
    parse_pole_text,
    plane_axes,
    pole_warnings,
)
from .figure import design_figure_png  # noqa: F401 - importable from here as before
from .optimiser import Optimiser
from .panels import (  # noqa: F401 - the page's helpers, importable from here as before
    COLORS,
    Panels,
    html_numbers,
    pole_columns,
    pole_label,
    pole_text,
    poles_from_columns,
)

if TYPE_CHECKING:
    from bokeh.application import Application

    from .engine import Engine, Worker


class Registry:
    """The open tabs of one server (for the "another tab" notice)."""

    def __init__(self):
        self._lock = threading.Lock()
        self.pages: dict = {}

    def add(self, page: DesignPage) -> None:
        with self._lock:
            self.pages[page.id] = page
            pages = list(self.pages.values())
        n = self.count()
        for p in pages:
            p.notify_tabs(n)

    def remove(self, page: DesignPage) -> None:
        with self._lock:
            self.pages.pop(page.id, None)
            pages = list(self.pages.values())
        n = self.count()
        for p in pages:
            p.notify_tabs(n)

    def count(self) -> int:
        """Tabs with a live connection (a closed tab's session lingers until Bokeh expires it)."""
        with self._lock:
            pages = list(self.pages.values())
        return sum(1 for p in pages if p.connected())


class DesignPage(Panels, Actions):
    """The state and widgets of one browser tab."""

    def __init__(self, doc, engine, worker, registry: Registry, defaults: dict):
        self.doc, self.engine, self.worker, self.registry = doc, engine, worker, registry
        self.settings = engine.settings
        self.id = uuid.uuid4().hex[:12]
        self.optimiser = Optimiser(engine)
        self._opt_aborted = False
        self._writing = False
        self._closed = False
        self._seq = {"map": 0, "traj": 0}
        self._done = {"map": 0, "traj": 0}
        self._last_map = None
        self._last_resp = None
        self._messages: list[str] = []
        self._timing = {}
        self.poles = check_poles(defaults["poles"])
        self.plane = defaults.get("plane", "x1x2")
        self.n = defaults.get("grid", 41)
        self.x0 = np.asarray(defaults.get("x0", [0.0, 0.3, 0.0, 0.0]), dtype=float)
        self.overlays = set(defaults.get("overlays", ()))
        self._url_errors = []
        self._apply_url_arguments()
        self._build()
        doc.title = "ripjax design"
        doc.add_root(self.layout)
        doc.on_session_destroyed(self._on_destroyed)
        self._registered = False
        doc.on_event(DocumentReady, self._on_ready)
        self._set_messages(self._url_errors)
        self._request_all()

    # -- URL state ------------------------------------------------------------------------------
    def _apply_url_arguments(self):
        try:
            args = self.doc.session_context.request.arguments
        except AttributeError:
            args = {}

        def get(name):
            v = args.get(name)
            if not v:
                return None
            raw = v[0]
            return raw.decode("utf-8", "replace") if isinstance(raw, bytes) else str(raw)

        errs = self._url_errors
        text = get("poles")
        if text is not None:
            try:
                self.poles = parse_pole_text(text, self.settings.optimized_path)
            except InputError as exc:
                errs.append(f"The link's poles were not usable ({exc}); showing the default set instead.")
        plane = get("plane")
        if plane is not None:
            if plane in PLANES:
                self.plane = plane
            else:
                errs.append(f"Unknown plane {plane[:40]!r} in the link; choose one of {', '.join(PLANES)}.")
        grid = get("grid")
        if grid is not None:
            try:
                self.n = check_grid(grid[:12])
            except InputError as exc:
                errs.append(f"{exc}; using {self.n} x {self.n}.")
        x0 = get("x0")
        if x0 is not None:
            try:
                vals = [float(v) for v in x0[:200].split(",")]
                if len(vals) != 4 or not all(math.isfinite(v) for v in vals):
                    raise ValueError
                self.x0 = np.asarray(vals)
            except ValueError:
                errs.append(f"The link's start x0={x0[:60]!r} needs 4 comma-separated numbers; using the default.")
        ov = get("overlay")
        if ov is not None:
            self.overlays = {o for o in ov.split(",") if o in ("C1", "C2")}

    def _query(self) -> str:
        q = {"poles": ripjax.format_poles(self.poles), "plane": self.plane, "grid": str(self.n),
             "x0": ",".join(f"{v:.6g}" for v in self.x0)}
        if self.overlays:
            q["overlay"] = ",".join(sorted(self.overlays))
        return urlencode(q)

    # -- helpers --------------------------------------------------------------------------------
    def _next_tick(self, fn, *args):
        if self._closed:
            return
        try:
            self.doc.add_next_tick_callback(partial(fn, *args))
        except Exception:  # noqa: BLE001 - the session is gone
            pass

    def _set_messages(self, extra=()):
        msgs = list(extra) + pole_warnings(self.poles, self.settings.box)
        self._messages = msgs
        self.messages.text = "".join(f"<div class='rj-warn rj-box'>{m}</div>" for m in msgs)

    def connected(self) -> bool:
        if self._closed:
            return False
        try:  # Bokeh's ServerSession (not public API); without it every registered tab counts
            return self.doc.session_context._session.connection_count > 0
        except AttributeError:
            return True

    def _refresh_tabs(self):
        self.notify_tabs(self.registry.count())

    def notify_tabs(self, count: int) -> None:
        if getattr(self, "_tab_count", None) == count:
            return
        self._tab_count = count

        def apply():
            self.tabs_note.text = ("" if count <= 1 else
                                   f"<div class='rj-info rj-box'>This server is open in {count} browser tabs. Each "
                                   "tab keeps its own design; they share one compute thread, so updates may be "
                                   "slower while another tab is busy.</div>")
        self._next_tick(apply)

    def _update_status(self):
        busy = [k for k in ("map", "traj") if self._done[k] < self._seq[k]]
        if busy:
            self.status.text = ("<span class='rj-box' data-state='busy' style='color:#8a5a00'>⏳ computing "
                                + " and ".join({"map": "region map + numbers", "traj": "time response"}[k]
                                               for k in busy) + "…</span>")
        else:
            t = self._timing
            self.status.text = (f"<span class='rj-box' data-state='ready' style='color:#2b6e3f'>✓ up to date "
                                f"(map + numbers {t.get('map', 0):.2f} s, response {t.get('traj', 0):.2f} s, "
                                f"{self.n} × {self.n} grid)</span>")

    def _write_poles(self):
        self._writing = True
        try:
            self.poles_src.selected.indices = []
            self.poles_src.data = pole_columns(self.poles)
        finally:
            self._writing = False
        self.pole_input.value = pole_text(self.poles)

    def _fit_view(self, only_if_outside=False):
        p = self.poles
        xr, yr = self.splane.x_range, self.splane.y_range
        inside = all(xr.start < z.real < xr.end and yr.start < z.imag < yr.end for z in p)
        if only_if_outside and inside:
            return
        ol = self.engine.open_loop
        xs = np.concatenate([p.real, ol.real, [0.0]])
        ys = np.concatenate([p.imag, ol.imag, [0.0]])
        wx = max(6.0, xs.max() - xs.min())
        wy = max(6.0, ys.max() - ys.min())
        xr.start, xr.end = float(xs.min() - 0.12 * wx), float(xs.max() + 0.12 * wx)
        yr.start, yr.end = float(ys.min() - 0.15 * wy), float(ys.max() + 0.15 * wy)

    # -- requests -------------------------------------------------------------------------------
    def _request_all(self):
        self._request_map()
        self._request_traj()
        self._request_overlays()
        self._refresh_export()

    def _request_map(self):
        self._seq["map"] += 1
        seq, poles, plane, n = self._seq["map"], self.poles.copy(), self.plane, self.n
        self.worker.submit((self.id, "map"), lambda: self.engine.evaluate(poles, plane, n),
                           lambda res, err: self._next_tick(self._apply_map, seq, res, err), priority=1)
        self._update_status()

    def _request_traj(self):
        self._seq["traj"] += 1
        seq, poles, x0 = self._seq["traj"], self.poles.copy(), self.x0.copy()
        self.worker.submit((self.id, "traj"), lambda: self.engine.response(poles, x0),
                           lambda res, err: self._next_tick(self._apply_traj, seq, res, err), priority=0)
        self._update_status()

    def _request_overlays(self):
        for name, src in (("C1", self.c1_src), ("C2", self.c2_src)):
            if name not in self.overlays:
                src.data = {"xs": [], "ys": []}
                continue
            plane, n = self.plane, self.n
            self.worker.submit((self.id, "overlay" + name), partial(self.engine.overlay, name, plane, n),
                               lambda res, err, src=src, plane=plane, n=n:
                               self._next_tick(self._apply_overlay, src, plane, n, res, err), priority=2)

    # -- results (on the event loop) ----------------------------------------------------------------
    def _apply_map(self, seq, r, err):
        self._done["map"] = max(self._done["map"], seq)
        if err is not None:
            self._set_messages([f"Could not compute the region map: {str(err).splitlines()[0]}"])
        elif seq >= self._seq["map"] or (self._last_map is None or seq > self._last_map[0]):
            if r.plane == self.plane and r.n == self.n:
                self._last_map = (seq, r)
                (ix, xlo, xhi), (iy, ylo, yhi) = plane_axes(r.plane, self.settings.region)
                hx, hy = (xhi - xlo) / (r.n - 1), (yhi - ylo) / (r.n - 1)
                self.map_src.data = {"image": [r.classes.astype(np.float32)], "x": [xlo - hx / 2], "y": [ylo - hy / 2],
                                     "dw": [xhi - xlo + hx], "dh": [yhi - ylo + hy]}
                self.numbers.text = html_numbers(r, self._matching_resp(r), self.settings)
                self._timing["map"] = r.seconds
        self._update_status()
        self._refresh_export()

    def _matching_resp(self, r):
        resp = self._last_resp
        if resp is not None and np.allclose(resp.K, r.K) and np.allclose(resp.x0, self.x0):
            return resp
        return None

    def _apply_traj(self, seq, resp, err):
        self._done["traj"] = max(self._done["traj"], seq)
        if err is not None:
            self._set_messages([f"Could not compute the time response: {str(err).splitlines()[0]}"])
        else:
            self._last_resp = resp
            step = 5
            idx = np.r_[np.arange(0, resp.t.size, step), resp.t.size - 1] if (resp.t.size - 1) % step else \
                np.arange(0, resp.t.size, step)
            self.traj_src.data = {"t": resp.t[idx], "x1": resp.x[idx, 0], "x2": resp.x[idx, 1], "u": resp.u[idx]}
            verdict = "caught" if resp.caught else ("held, not caught" if resp.held else "fell")
            start = ", ".join(f"{v:.2f}" for v in resp.x0)
            self.resp_angles.title.text = f"Time response from x0 = [{start}]: {verdict}"
            self._timing["traj"] = resp.seconds
            if self._last_map is not None:
                r = self._last_map[1]
                self.numbers.text = html_numbers(r, self._matching_resp(r), self.settings)
        self._update_status()
        self._refresh_export()

    def _apply_overlay(self, src, plane, n, lines, err):
        if err is not None or plane != self.plane or n != self.n:
            return
        src.data = {"xs": [ln[0] for ln in lines], "ys": [ln[1] for ln in lines]}

    def _refresh_export(self):
        r = self._last_map[1] if self._last_map else None
        resp = self._last_resp
        s = self.settings
        data = {
            "tool": "ripjax design",
            "pole_string": ripjax.format_poles(self.poles),
            "poles": [[float(z.real), float(z.imag)] for z in self.poles],
            "K": None if r is None else [float(k) for k in r.K],
            "u_max": s.u_max,
            "params": s.params.to_dict() if hasattr(s.params, "to_dict") else None,
            "t_final": s.t_final,
            "dt": s.dt,
            "numbers": None if r is None else r.numbers,
            "region_map": None if r is None else {"plane": r.plane, "grid": r.n,
                                                  "caught": int((r.classes == CAUGHT).sum()),
                                                  "held_not_caught": int((r.classes == HELD).sum()),
                                                  "fell": int((r.classes == FELL).sum())},
            "start": [float(v) for v in self.x0],
            "response": None if resp is None else {"verdict": "caught" if resp.caught else
                                                   ("held" if resp.held else "fell"), "mp": resp.mp,
                                                   "peak_abs_u": resp.peak_u,
                                                   "settling_time": None if math.isinf(resp.settling)
                                                   else resp.settling},
            "query": self._query(),
        }
        from .api import strict_json

        self.export.text = json.dumps(json.loads(strict_json(data)), indent=1)  # strict JSON: no NaN/Infinity
        self.url.text = self._query()

    # -- lifecycle ------------------------------------------------------------------------------
    def _on_ready(self, event):
        if not self._registered:  # a tab that rendered the page (not a bare HTTP request)
            self._registered = True
            self.registry.add(self)
            self.doc.add_periodic_callback(self._refresh_tabs, 3000)

    def _on_destroyed(self, session_context):
        self._closed = True
        self.optimiser.stop()
        self.worker.cancel(self.id)
        if self._registered:
            self.registry.remove(self)



def make_app(engine: Engine, worker: Worker, registry: Registry, defaults: dict) -> Application:
    """The Bokeh application: one :class:`DesignPage` per session."""
    from bokeh.application import Application
    from bokeh.application.handlers import FunctionHandler

    def modify(doc):
        DesignPage(doc, engine, worker, registry, defaults)

    return Application(FunctionHandler(modify))

