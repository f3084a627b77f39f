"""The page: one Bokeh document per browser tab (needs the ``design`` extra: ``pip install "ripjax[design]"``).

Everything heavy goes to the shared :class:`~ripjax.design.engine.Worker`; the callbacks here run on the
server's event loop and only read widgets, queue jobs and apply finished results (through
``doc.add_next_tick_callback``, the thread-safe way into a Bokeh document).

Dragging is done in the browser (a few lines of JavaScript on the s-plane's pan events): a complex pole
drags its conjugate along, a real pole stays on the real axis.  While dragging, the poles go to the server
at most every 150 ms and the time response follows them; when the drag ends (debounced), the region map
and the numbers are recomputed for the final poles.
"""

from __future__ import annotations

import base64
import io
import itertools
import json
import math
import threading
import uuid
from functools import partial
from importlib import resources
from urllib.parse import urlencode

import numpy as np
from bokeh.events import DocumentReady, DoubleTap, Tap
from bokeh.layouts import column, row
from bokeh.models import (
    Button,
    CheckboxGroup,
    ColumnDataSource,
    CustomJS,
    Div,
    HoverTool,
    InlineStyleSheet,
    Label,
    Legend,
    LegendItem,
    LinearColorMapper,
    Range1d,
    ResetTool,
    SaveTool,
    Select,
    Span,
    TextInput,
    WheelZoomTool,
)
from bokeh.plotting import figure

import ripjax

from ..errors import InputError
from ..poles import canonical_order, merge_reals, split_pair
from .engine import (
    CAUGHT,
    FELL,
    GRID_SIZES,
    HELD,
    PLANES,
    STATE_LABELS,
    check_grid,
    check_poles,
    parse_pole_text,
    plane_axes,
    pole_warnings,
)
from .optimiser import Optimiser

COLORS = {FELL: "#d9d9d9", HELD: "#f2b134", CAUGHT: "#3a9d5d"}
PAIR_COLOR, REAL_COLOR = "#1f5fbf", "#d9480f"
OPT_SECONDS = ("3", "5", "10", "20")
PLANE_TITLES = {"x1x2": "(x1, x2): the two angles", "x2x4": "(x2, x4): the pendulum",
                "x1x3": "(x1, x3): the arm"}

# --------------------------------------------------------------------------------------------------
# browser-side code

def _static(name: str) -> str:
    """A file of ``ripjax/design/static/`` (package data, in the wheel), without its comment header."""
    text = resources.files("ripjax.design").joinpath("static", name).read_text(encoding="utf-8")
    lines = text.splitlines(keepends=True)
    while lines and lines[0].startswith(("//", "/*")):
        lines.pop(0)
    return "".join(lines)


_JS_NEAREST = "\n" + _static("nearest.js")
JS_PAN_START = _JS_NEAREST + "\n" + _static("pan_start.js")
JS_PAN = _JS_NEAREST + "\n" + _static("pan.js")
JS_PAN_END = "\n" + _static("pan_end.js")
JS_TAP_SELECT = _JS_NEAREST + "\n" + _static("tap_select.js")
JS_URL = "\n" + _static("url.js")
JS_COPY = "\n" + _static("copy.js")
JS_DOWNLOAD_JSON = "\n" + _static("download_json.js")
JS_DOWNLOAD_PNG = "\n" + _static("download_png.js")
CSS = "\n" + _static("design.css")


def _fmt(v: float) -> str:
    return f"{v:.1f}" if abs(v) >= 10 else f"{v:.2f}"


def pole_label(z: complex, kind: str) -> str:
    if kind == "real":
        return _fmt(z.real)
    return f"{_fmt(z.real)} {'+' if z.imag >= 0 else '−'} {_fmt(abs(z.imag))}j"


_SERVER_SEQ = itertools.count(1)


def pole_columns(p) -> dict:
    """The s-plane source for canonically ordered poles: pairs at (0, 1) [and (2, 3)], then reals."""
    p = canonical_order(p)
    kind, partner, color = [], [], []
    i = 0
    while i < 4:
        if p[i].imag > 0:
            kind += ["pair", "pair"]
            partner += [i + 1, i]
            color += [PAIR_COLOR, PAIR_COLOR]
            i += 2
        else:
            kind.append("real")
            partner.append(i)
            color.append(REAL_COLOR)
            i += 1
    return {
        "x": [float(z.real) for z in p],
        "y": [float(z.imag) for z in p],
        "kind": kind,
        "partner": partner,
        "color": color,
        "label": [pole_label(z, k) for z, k in zip(p, kind, strict=True)],
        # label offsets (px): pairs to the right; real poles alternately above and below the axis
        "dx": [9 if k == "pair" else -12 for k in kind],
        "dy": [-6 if k == "pair" else (-14 if n % 2 == 0 else 22) for n, k in enumerate(kind)],
        # a change marker: the browser counts up, the server down, so every write differs from the last
        "seq": [-next(_SERVER_SEQ)] * 4,
        "dragging": [0] * 4,
    }


def poles_from_columns(data) -> np.ndarray:
    """Poles from what the browser sent (validated: the browser's data is never trusted)."""
    try:
        x = [float(v) for v in data["x"]]
        y = [float(v) for v in data["y"]]
        kind = [str(k) for k in data["kind"]]
    except (KeyError, TypeError, ValueError):
        raise InputError("the page sent malformed pole data") from None
    if not (len(x) == len(y) == len(kind) == 4):
        raise InputError("the page sent malformed pole data (need 4 poles)")
    p = np.array([complex(a, 0.0 if k == "real" else b) for a, b, k in zip(x, y, kind, strict=True)])
    return check_poles(p)


def _html_numbers(r, resp, settings) -> str:
    n = r.numbers
    S = n["n_sobol"]
    K = ", ".join(f"{k:.4g}" for k in r.K)
    held_n, caught_n = round(n["held_fraction"] * S), round(n["caught_fraction"] * S)
    res = n["reach_resolution"]
    rows = [
        ("K (u = −K x)", f"<span data-k='{json.dumps([float(k) for k in r.K])}'>[{K}]</span>"),
        ("caught", f"<span class='rj-big' data-caught='{caught_n}/{S}'>{n['caught_fraction']:.3f}</span> "
                   f"({caught_n} / {S} starts of the 4-D box)"),
        ("held (MP &lt; π)", f"<span data-held='{held_n}/{S}'>{n['held_fraction']:.3f}</span> ({held_n} / {S})"),
        ("x2 reach", f"<span data-reach-x2='{n['reach_x2']!r}'>±{n['reach_x2']:.2f} rad</span> "
                     f"(pendulum starts held, {res:g} rad grid)"),
        ("x1 reach", f"<span data-reach-x1='{n['reach_x1']!r}'>±{n['reach_x1']:.2f} rad</span> (arm starts held)"),
    ]
    if resp is not None:
        verdict = "caught" if resp.caught else ("held, not caught" if resp.held else "fell")
        settle = "—" if not resp.held else ("not reached by t_f" if math.isinf(resp.settling) else
                                            f"{resp.settling:.2f} s")
        start = ", ".join(f"{v:.2f}" for v in resp.x0)
        rows += [
            ("from the start", f"[{start}]: <b data-verdict='{verdict}'>{verdict}</b>, MP = {resp.mp:.3f} rad"),
            ("peak |u|", f"<span data-peak-u='{resp.peak_u!r}'>{resp.peak_u:.2f} V</span>"
                         + (f" (limit {settings.u_max:g} V)" if settings.u_max is not None else "")),
            ("2 % settling time", f"<span data-settling='{resp.settling!r}'>{settle}</span>"),
        ]
    body = "".join(f"<tr><td class='k'>{k}</td><td>{v}</td></tr>" for k, v in rows)
    return f"<table class='rj-num'>{body}</table>"


# --------------------------------------------------------------------------------------------------


def pole_text(poles) -> str:
    """The pole box's text: the compact form the CLI prints (``-5, -4.1, -5±3j``), which the box reads back."""
    return ripjax.format_poles(poles, compact=True)


class Registry:
    """The open tabs of one server (for the "another tab" notice)."""

    def __init__(self):
        self._lock = threading.Lock()
        self.pages: dict = {}

    def add(self, page):
        with self._lock:
            self.pages[page.id] = page
            pages = list(self.pages.values())
        n = self.count()
        for p in pages:
            p.notify_tabs(n)

    def remove(self, page):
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


class DesignPage:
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

    # -- widgets --------------------------------------------------------------------------------
    def _div(self, **kw):
        return Div(stylesheets=[self._css], **kw)

    def _build(self):
        """The page: one builder per panel, then the layout (the s-plane and its controls on the left, the
        region map and the time response on the right)."""
        self._css = InlineStyleSheet(css=CSS)
        head = self._build_header()
        sp = self._build_splane()
        pole_rows, b_fit = self._build_pole_controls()
        export_row = self._build_export(b_fit)
        self._build_optimiser()
        self.numbers = self._div(text="<i>computing…</i>", name="numbers", sizing_mode="stretch_width")
        rm = self._build_region_map()
        ra, ru = self._build_response()
        left = column(
            sp,
            *pole_rows,
            export_row,
            self.copy_note,
            self._div(text="<b class='rj-box'>Numbers</b>"),
            self.numbers,
            row(self.b_opt, self.b_stop, self.opt_seconds),
            self.opt_progress,
            self.export, self.png, self.url,
            sizing_mode="stretch_width",
        )
        right = column(
            row(self.plane_sel, self.grid_sel, column(self._div(text="<span class='rj-box'>Paper's boundaries</span>"),
                                                      self.overlay_box)),
            rm,
            ra,
            ru,
            sizing_mode="stretch_width",
        )
        self.layout = column(head, self.tabs_note, self.status, self.messages, row(left, right,
                             sizing_mode="stretch_width"), sizing_mode="stretch_width")
        self._update_plane_view()
        self._fit_view(only_if_outside=True)

    def _build_header(self):
        """The title, and the status, other-tabs and message lines."""
        s = self.settings
        head = self._div(text="<div class='rj-h1'>ripjax design · pole placement for the rotary inverted pendulum</div>"
                   "<div class='rj-sub'>Drag the closed-loop poles (blue: complex pairs, orange: real). "
                   "The map shows, for starts over a plane of initial states, whether the nonlinear loop "
                   "<b style='color:#3a9d5d'>catches</b> the pendulum (held and settled at t = "
                   f"{s.t_final:g} s), only <b style='color:#c98a00'>holds</b> it (never falls past π), or lets it "
                   "<b style='color:#888'>fall</b>. Click the map to see the response from that start.</div>",
                   sizing_mode="stretch_width")
        self.status = self._div(text="starting…", name="status", sizing_mode="stretch_width")
        self.tabs_note = self._div(text="", name="tabs_note", sizing_mode="stretch_width")
        self.messages = self._div(text="", name="messages", sizing_mode="stretch_width")
        return head

    def _build_splane(self):
        """The s-plane: the design box, the open-loop poles and the draggable closed-loop poles."""
        s = self.settings
        self.poles_src = ColumnDataSource(pole_columns(self.poles), name="poles_src")
        wheel = WheelZoomTool()
        sp = figure(title="s-plane (Re p, Im p): closed-loop poles", height=360, sizing_mode="stretch_width",
                    x_range=Range1d(-14, 11), y_range=Range1d(-9, 9), tools=[wheel, ResetTool(), SaveTool()],
                    toolbar_location="above", name="splane")
        sp.toolbar.active_scroll = wheel
        sp.xaxis.axis_label, sp.yaxis.axis_label = "Re p [1/s]", "Im p [1/s]"
        box = s.box
        sp.quad(left=box.re_min, right=box.re_max, bottom=-box.im_max, top=box.im_max, fill_color="#3a9d5d",
                fill_alpha=0.07, line_color="#3a9d5d", line_dash="dashed", line_width=1.2,
                legend_label="design box")
        sp.add_layout(Span(location=0, dimension="height", line_color="#b00020", line_width=1, line_alpha=0.6))
        sp.add_layout(Span(location=0, dimension="width", line_color="#777", line_width=1))
        sp.add_layout(Label(x=0.3, y=-8.6, text="unstable →", text_font_size="11px", text_color="#b00020"))
        ol = self.engine.open_loop
        sp.scatter(ol.real, ol.imag, marker="x", size=11, line_width=2, color="#666",
                   legend_label="open loop, eig(A)")
        r = sp.scatter("x", "y", source=self.poles_src, size=15, fill_color="color", line_color="#222",
                       line_width=1.5, legend_label="closed loop (drag)", selection_line_color="#b00020",
                       selection_line_width=3.5, nonselection_fill_alpha=1.0, nonselection_line_alpha=1.0)
        sp.text("x", "y", text="label", source=self.poles_src, x_offset="dx", y_offset="dy", text_font_size="11px",
                text_color="#222", nonselection_text_alpha=1.0, selection_text_alpha=1.0)
        sp.add_tools(HoverTool(renderers=[r], tooltips=[("pole", "@label"), ("kind", "@kind")]))
        sp.legend.location = "top_left"
        sp.legend.label_text_font_size = "11px"
        sp.legend.background_fill_alpha = 0.7
        sp.toolbar.logo = None
        from bokeh.events import Pan, PanEnd, PanStart

        args = dict(src=self.poles_src, fig=sp)
        sp.js_on_event(PanStart, CustomJS(args=args, code=JS_PAN_START))
        sp.js_on_event(Pan, CustomJS(args=args, code=JS_PAN))
        sp.js_on_event(PanEnd, CustomJS(args=args, code=JS_PAN_END))
        sp.js_on_event(Tap, CustomJS(args=args, code=JS_TAP_SELECT))
        self.poles_src.on_change("data", self._on_poles_data)
        self.splane = sp
        return sp

    def _build_pole_controls(self):
        """The pole box and the buttons that change the set (C1, C2, split, merge); ``(rows, fit button)``."""
        self.pole_input = TextInput(title="Poles: C1, C2, optimized:NAME, or four numbers such as -1,-5,-1+3j,-1-3j",
                                    value=pole_text(self.poles), name="pole_input",
                                    sizing_mode="stretch_width")
        self.pole_input.on_change("value", self._on_pole_text)
        self.pole_error = self._div(text="", name="pole_error", sizing_mode="stretch_width")
        b_c1, b_c2 = Button(label="C1 (paper)", width=95), Button(label="C2 (paper)", width=95)
        b_c1.on_click(lambda: self._set_poles_from_text("C1"))
        b_c2.on_click(lambda: self._set_poles_from_text("C2"))
        self.b_split = Button(label="Split pair", width=95, name="split")
        self.b_merge = Button(label="Merge reals", width=100, name="merge")
        self.b_split.on_click(partial(self._structure, split_pair))
        self.b_merge.on_click(partial(self._structure, merge_reals))
        b_fit = Button(label="Fit view", width=80)
        b_fit.on_click(self._fit_view)
        return [self.pole_input, self.pole_error, row(b_c1, b_c2, self.b_split, self.b_merge)], b_fit

    def _build_export(self, b_fit):
        """Copy, JSON and PNG downloads, and the hidden Divs the browser reads (export, png, url)."""
        self.copy_note = self._div(text="", name="copy_note")
        b_copy = Button(label="Copy poles", width=95, name="copy")
        b_copy.js_on_click(CustomJS(args=dict(inp=self.pole_input, note=self.copy_note), code=JS_COPY))
        self.export = self._div(text="{}", visible=False, name="export")
        b_json = Button(label="Download K, poles (JSON)", width=180, name="download_json")
        b_json.js_on_click(CustomJS(args=dict(exp=self.export), code=JS_DOWNLOAD_JSON))
        self.png = self._div(text="", visible=False, name="png")
        self.png.js_on_change("text", CustomJS(code=JS_DOWNLOAD_PNG))
        b_png = Button(label="Figures (PNG)", width=110, name="download_png")
        b_png.on_click(self._request_png)
        self.url = self._div(text="", visible=False, name="url")
        self.url.js_on_change("text", CustomJS(code=JS_URL))
        return row(b_fit, b_copy, b_json, b_png)

    def _build_optimiser(self):
        """The optimiser panel ("Optimise from here"): start, stop, how long, and its progress line."""
        self.b_opt = Button(label="Optimise from here", button_type="success", width=160, name="optimise")
        self.b_stop = Button(label="Stop", button_type="danger", width=70, disabled=True, name="stop")
        self.opt_seconds = Select(title="", value="5", options=[(v, f"for {v} s") for v in OPT_SECONDS], width=90,
                                  name="opt_seconds")
        self.opt_progress = self._div(text="<span class='rj-box' style='color:#555'>Gradient search (Adam, "
                                "forward-mode derivatives through the simulator) from the current poles; keeps "
                                "the best set found.</span>", name="opt_progress", sizing_mode="stretch_width")
        self.b_opt.on_click(self._start_optimiser)
        self.b_stop.on_click(self._stop_optimiser)

    def _build_region_map(self):
        """The region map of the chosen plane, the paper's boundaries and the marked start, with its selectors."""
        s = self.settings
        (ix, xlo, xhi), (iy, ylo, yhi) = plane_axes(self.plane, s.region)
        self.map_src = ColumnDataSource({"image": [np.zeros((2, 2), dtype=np.float32)], "x": [xlo], "y": [ylo],
                                         "dw": [xhi - xlo], "dh": [yhi - ylo]}, name="map_src")
        self.cmap = LinearColorMapper(palette=[COLORS[FELL], COLORS[HELD], COLORS[CAUGHT]], low=-0.5, high=2.5)
        rm = figure(title="Region map", height=380,
                    sizing_mode="stretch_width", x_range=Range1d(xlo, xhi), y_range=Range1d(ylo, yhi),
                    tools=[SaveTool()], toolbar_location="above", name="region_map")
        rm.toolbar.logo = None
        rm.image(image="image", x="x", y="y", dw="dw", dh="dh", source=self.map_src, color_mapper=self.cmap)
        self.c1_src = ColumnDataSource({"xs": [], "ys": []}, name="c1_src")
        self.c2_src = ColumnDataSource({"xs": [], "ys": []}, name="c2_src")
        l1 = rm.multi_line("xs", "ys", source=self.c1_src, line_color="#1f5fbf", line_width=2, line_dash="dashed")
        l2 = rm.multi_line("xs", "ys", source=self.c2_src, line_color="#111", line_width=2, line_dash="dotdash")
        self.start_src = ColumnDataSource({"x": [0.0], "y": [0.0]}, name="start_src")
        rm.scatter("x", "y", source=self.start_src, marker="circle_cross", size=14, fill_alpha=0.0,
                   line_color="#b00020", line_width=2.5)
        dummies = [rm.scatter([np.nan], [np.nan], marker="square", size=12, color=COLORS[k], line_color="#777")
                   for k in (CAUGHT, HELD, FELL)]
        legend = Legend(items=[LegendItem(label="caught", renderers=[dummies[0]]),
                               LegendItem(label="held, not caught", renderers=[dummies[1]]),
                               LegendItem(label="fell", renderers=[dummies[2]]),
                               LegendItem(label="C1 held boundary", renderers=[l1]),
                               LegendItem(label="C2 held boundary", renderers=[l2])],
                        orientation="horizontal", label_text_font_size="11px", click_policy="none")
        rm.add_layout(legend, "below")
        rm.on_event(Tap, self._on_map_tap)
        rm.on_event(DoubleTap, self._on_map_tap)  # two quick clicks are a double tap, not two taps
        self.rmap = rm
        self.plane_sel = Select(title="Plane", value=self.plane, options=[(k, v) for k, v in PLANE_TITLES.items()],
                                width=215, name="plane")
        sizes = sorted(set(GRID_SIZES) | {self.n})
        self.grid_sel = Select(title="Grid", value=str(self.n), options=[(str(g), f"{g} × {g}") for g in sizes],
                               width=100, name="grid")
        self.overlay_box = CheckboxGroup(labels=["C1", "C2"], inline=True, name="overlays",
                                         active=[i for i, k in enumerate(("C1", "C2")) if k in self.overlays])
        self.plane_sel.on_change("value", self._on_plane)
        self.grid_sel.on_change("value", self._on_grid)
        self.overlay_box.on_change("active", self._on_overlays)
        return rm

    def _build_response(self):
        """The time response from the marked start: the two angles and the voltage."""
        s = self.settings
        self.traj_src = ColumnDataSource({"t": [], "x1": [], "x2": [], "u": []}, name="traj_src")
        ra = figure(title="Time response from the marked start", height=210, sizing_mode="stretch_width",
                    x_range=Range1d(0, s.t_final), tools=[SaveTool()], toolbar_location="above", name="resp_angles")
        ra.toolbar.logo = None
        ra.line("t", "x1", source=self.traj_src, color="#1f5fbf", line_width=2, legend_label="x1 arm [rad]")
        ra.line("t", "x2", source=self.traj_src, color="#d9480f", line_width=2, legend_label="x2 pendulum [rad]")
        ra.add_layout(Span(location=math.pi, dimension="width", line_dash="dotted", line_color="#b00020"))
        ra.add_layout(Span(location=-math.pi, dimension="width", line_dash="dotted", line_color="#b00020"))
        ra.legend.location = "top_right"
        ra.legend.label_text_font_size = "11px"
        ra.yaxis.axis_label = "rad"
        ru = figure(height=170, sizing_mode="stretch_width", x_range=ra.x_range, tools=[SaveTool()],
                    toolbar_location="above", name="resp_u")
        ru.toolbar.logo = None
        ru.line("t", "u", source=self.traj_src, color="#444", line_width=2, legend_label="u [V]")
        if s.u_max is not None:
            for sign in (1, -1):
                ru.add_layout(Span(location=sign * s.u_max, dimension="width", line_dash="dashed",
                                   line_color="#b00020"))
        ru.legend.location = "top_right"
        ru.legend.label_text_font_size = "11px"
        ru.xaxis.axis_label, ru.yaxis.axis_label = "t [s]", "V"
        self.resp_angles, self.resp_u = ra, ru

        return ra, ru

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

    def notify_tabs(self, count: int):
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
                self.numbers.text = _html_numbers(r, self._matching_resp(r), self.settings)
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
                self.numbers.text = _html_numbers(r, self._matching_resp(r), self.settings)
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


def design_figure_png(r, resp, open_loop, settings) -> bytes:
    """One PNG with the s-plane, the region map and the time response (matplotlib, no pyplot)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.colors import ListedColormap
    from matplotlib.figure import Figure

    fig = Figure(figsize=(13, 4.2), dpi=110, constrained_layout=True)
    FigureCanvasAgg(fig)
    a1, a2, a3 = fig.subplots(1, 3)
    p = r.poles
    box = settings.box
    a1.add_patch(__import__("matplotlib.patches", fromlist=["Rectangle"]).Rectangle(
        (box.re_min, -box.im_max), box.re_max - box.re_min, 2 * box.im_max, fc="#3a9d5d", alpha=0.08,
        ec="#3a9d5d", ls="--"))
    a1.axvline(0, color="#b00020", lw=0.8)
    a1.axhline(0, color="#777", lw=0.8)
    a1.plot(open_loop.real, open_loop.imag, "x", color="#666", ms=8, mew=2, label="open loop")
    a1.plot(p.real, p.imag, "o", color=PAIR_COLOR, mec="#222", ms=9, label="closed loop")
    lo = min(p.real.min(), open_loop.real.min(), -2)
    hi = max(open_loop.real.max(), 1)
    a1.set_xlim(lo - 0.1 * (hi - lo), hi + 0.1 * (hi - lo))
    ym = max(3.0, np.abs(p.imag).max(), np.abs(open_loop.imag).max()) * 1.3
    a1.set_ylim(-ym, ym)
    a1.set_xlabel("Re p [1/s]")
    a1.set_ylabel("Im p [1/s]")
    a1.set_title(ripjax.format_poles(p, compact=True), fontsize=10)
    a1.legend(fontsize=8, loc="upper left")
    (ix, xlo, xhi), (iy, ylo, yhi) = plane_axes(r.plane, settings.region)
    cmap = ListedColormap([COLORS[FELL], COLORS[HELD], COLORS[CAUGHT]])
    a2.pcolormesh(r.xs, r.ys, r.classes, cmap=cmap, vmin=-0.5, vmax=2.5, shading="nearest")
    a2.plot([resp.x0[ix]], [resp.x0[iy]], "o", mfc="none", mec="#b00020", ms=10, mew=2)
    a2.set_xlabel(STATE_LABELS[ix])
    a2.set_ylabel(STATE_LABELS[iy])
    n = r.numbers
    a2.set_title(f"caught {n['caught_fraction']:.3f}, held {n['held_fraction']:.3f} (4-D box); "
                 f"{r.n}×{r.n} map", fontsize=10)
    a3.plot(resp.t, resp.x[:, 0], color="#1f5fbf", label="x1 [rad]")
    a3.plot(resp.t, resp.x[:, 1], color="#d9480f", label="x2 [rad]")
    a4 = a3.twinx()
    a4.plot(resp.t, resp.u, color="#444", lw=1, alpha=0.7, label="u [V]")
    a4.set_ylabel("u [V]")
    a3.set_xlabel("t [s]")
    a3.set_ylabel("rad")
    a3.legend(fontsize=8, loc="upper right")
    a3.set_title(f"from [{', '.join(f'{v:.2f}' for v in resp.x0)}]: peak |u| {resp.peak_u:.2f} V", fontsize=10)
    fig.suptitle("ripjax design · K = [" + ", ".join(f"{k:.4g}" for k in r.K) + "]", fontsize=11)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", metadata={"Software": "ripjax design", "Comment": ripjax.format_poles(p)})
    return buf.getvalue()


def make_app(engine, worker, registry: Registry, defaults: dict):
    """The Bokeh application: one :class:`DesignPage` per session."""
    from bokeh.application import Application
    from bokeh.application.handlers import FunctionHandler

    def modify(doc):
        DesignPage(doc, engine, worker, registry, defaults)

    return Application(FunctionHandler(modify))
