"""The designer page's user actions: new poles (dragged, typed, split or merged), the plane, grid and
overlay selectors, the PNG download and "Optimise from here".  :class:`Actions` is a part of
:class:`ripjax.design.app.DesignPage`.
"""

from __future__ import annotations

import base64
import math

import numpy as np

from ..errors import InputError
from .engine import (
    PLANES,
    STATE_LABELS,
    check_grid,
    check_poles,
    parse_pole_text,
    plane_axes,
)
from .figure import design_figure_png
from .panels import pole_text, poles_from_columns


class Actions:
    """What the page does when the user acts (a part of :class:`~ripjax.design.app.DesignPage`)."""

    # -- user actions ---------------------------------------------------------------------------
    def _new_poles(self, p, *, write=True, from_user=True, dragging=False):
        self.poles = check_poles(p)
        if from_user and self.optimiser.running:
            self._opt_aborted = True
            self.optimiser.stop()
        if write:
            self._write_poles()
        else:
            self.pole_input.value = pole_text(self.poles)
        self.pole_error.text = ""
        self._set_messages()
        if not dragging:  # while a pole is being dragged only the (fast) time response follows it
            self._request_map()
        self._request_traj()
        self._refresh_export()

    def _on_poles_data(self, attr, old, new):
        if self._writing:
            return
        try:
            p = poles_from_columns(new)
        except InputError as exc:
            self.pole_error.text = f"<span class='rj-err'>{exc}</span>"
            self._write_poles()
            return
        try:
            dragging = bool(int(list(new.get("dragging", [0]))[0]))
        except (TypeError, ValueError, IndexError):
            dragging = False
        self._new_poles(p, write=False, dragging=dragging)

    def _set_poles_from_text(self, text):
        try:
            p = parse_pole_text(text, self.settings.optimized_path)
        except InputError as exc:
            self.pole_error.text = f"<span class='rj-err' data-error='1'>✗ {exc}</span>"
            return
        self._new_poles(p)
        self._fit_view(only_if_outside=True)

    def _on_pole_text(self, attr, old, new):
        if new.strip() == pole_text(self.poles):
            return
        self._set_poles_from_text(new)

    def _structure(self, op):
        idx = self.poles_src.selected.indices
        index = int(idx[0]) if idx else None
        try:
            p = op(self.poles, index)
        except InputError as exc:
            self.pole_error.text = f"<span class='rj-err'>✗ {exc}</span>"
            return
        self.poles_src.selected.indices = []
        self._new_poles(p)

    def _on_map_tap(self, event):
        if event.x is None or event.y is None or not (math.isfinite(event.x) and math.isfinite(event.y)):
            return
        (ix, xlo, xhi), (iy, ylo, yhi) = plane_axes(self.plane, self.settings.region)
        x0 = np.zeros(4)
        x0[ix] = float(np.clip(event.x, xlo, xhi))
        x0[iy] = float(np.clip(event.y, ylo, yhi))
        self.x0 = x0
        self.start_src.data = {"x": [x0[ix]], "y": [x0[iy]]}
        self._request_traj()
        self._refresh_export()

    def _update_plane_view(self):
        (ix, xlo, xhi), (iy, ylo, yhi) = plane_axes(self.plane, self.settings.region)
        rm = self.rmap
        rm.x_range.start, rm.x_range.end = xlo, xhi
        rm.y_range.start, rm.y_range.end = ylo, yhi
        rm.xaxis.axis_label, rm.yaxis.axis_label = STATE_LABELS[ix], STATE_LABELS[iy]
        rm.title.text = f"Region map, {self.n} × {self.n} starts (the other two states start at 0)"
        self.start_src.data = {"x": [self.x0[ix]], "y": [self.x0[iy]]}

    def _on_plane(self, attr, old, new):
        if new not in PLANES:
            return
        self.plane = new
        # the marked start keeps the components this plane shows; the others go to 0
        (ix, _, _), (iy, _, _) = plane_axes(new, self.settings.region)
        x0 = np.zeros(4)
        x0[ix], x0[iy] = self.x0[ix], self.x0[iy]
        self.x0 = x0
        self._update_plane_view()
        self._request_map()
        self._request_traj()
        self._request_overlays()
        self._refresh_export()

    def _on_grid(self, attr, old, new):
        try:
            self.n = check_grid(new)
        except InputError as exc:
            self._set_messages([str(exc)])
            return
        self._update_plane_view()
        self._request_map()
        self._request_overlays()
        self._refresh_export()

    def _on_overlays(self, attr, old, new):
        self.overlays = {("C1", "C2")[i] for i in new if i in (0, 1)}
        self._request_overlays()
        self._refresh_export()

    def _request_png(self):
        r = self._last_map[1] if self._last_map else None
        resp = self._last_resp
        if r is None or resp is None:
            self.copy_note.text = "<span class='rj-box'>Wait until the views are computed.</span>"
            return
        self.copy_note.text = "<span class='rj-box'>Drawing the figure…</span>"
        ol = self.engine.open_loop
        self.worker.submit((self.id, "png"), lambda: design_figure_png(r, resp, ol, self.settings),
                           lambda res, err: self._next_tick(self._apply_png, res, err), priority=3)

    def _apply_png(self, data, err):
        if err is not None:
            self.copy_note.text = f"<span class='rj-err'>Could not draw the figure: {err}</span>"
            return
        self.png.text = ""
        self.png.text = "data:image/png;base64," + base64.b64encode(data).decode()
        self.copy_note.text = "<span class='rj-box'>Saved ripjax_design.png (s-plane, region map, response).</span>"

    # -- optimiser ------------------------------------------------------------------------------
    def _start_optimiser(self):
        if self.optimiser.running:
            return
        for page in list(self.registry.pages.values()):
            if page is not self and page.optimiser.running:
                self.opt_progress.text = ("<span class='rj-err'>The optimiser is running in another tab; "
                                          "stop it there first.</span>")
                return
        self._opt_aborted = False
        self.b_opt.disabled, self.b_stop.disabled = True, False
        self.opt_progress.text = "<span class='rj-box'>starting…</span>"
        self.optimiser.start(self.poles.copy(), float(self.opt_seconds.value),
                             lambda info: self._next_tick(self._apply_opt, info))

    def _stop_optimiser(self):
        self.optimiser.stop()
        self.opt_progress.text += " <span class='rj-box'>(stopping after this step)</span>"

    def _apply_opt(self, info):
        if info.get("error"):
            self.opt_progress.text = f"<span class='rj-err'>The optimiser stopped: {info['error']}</span>"
            self.b_opt.disabled, self.b_stop.disabled = False, True
            return
        start = info.get("start_caught")
        best = info.get("best_caught")
        secs = float(self.opt_seconds.value)
        frac = min(1.0, info.get("elapsed", 0.0) / secs) if secs > 0 else 1.0
        if info["done"]:
            self.b_opt.disabled, self.b_stop.disabled = False, True
            if self._opt_aborted:
                self.opt_progress.text = "<span class='rj-box'>Optimiser stopped: you moved the poles.</span>"
                return
            if best is not None and best > start:
                self._new_poles(info["best_poles"], from_user=False)
                self._fit_view(only_if_outside=True)
                msg = (f"Done ({info['phase']}, {info['step']} steps, {info['elapsed']:.1f} s): caught "
                       f"{start:.3f} → <b data-opt-best='{best:.6f}'>{best:.3f}</b>; the poles are the best set found.")
            else:
                if info.get("best_poles") is not None:
                    self._new_poles(info["best_poles"], from_user=False)
                msg = (f"Done ({info['phase']}, {info['step']} steps): no set with a larger caught fraction than "
                       f"{start if start is not None else float('nan'):.3f} was found; the poles are unchanged.")
            self.opt_progress.text = f"<span class='rj-box' data-opt-done='1'>{msg}</span>"
            return
        if info.get("phase", "").startswith("compiling"):
            self.opt_progress.text = (f"<span class='rj-box'>⏳ {info['phase']}… (caught now "
                                      f"{start:.3f})</span>")
            return
        nums = info["numbers"]
        self.opt_progress.text = (
            f"<span class='rj-box'><progress value='{frac:.3f}' max='1' style='width:120px'></progress> "
            f"step {info['step']}, {info['elapsed']:.1f} / {secs:g} s · this step caught "
            f"{nums['caught_fraction']:.3f} · best {best:.3f} (start {start:.3f})</span>")
        # show the iterate as it moves (numbers come from the map job)
        self._new_poles(info["poles"], from_user=False)

