"""The designer page's panels: one builder per panel (header, s-plane, pole box, export, optimiser, region
map, time response), the browser-side code they attach (``static/``) and the helpers that turn poles and
numbers into what the widgets show.  :class:`Panels` is a part of :class:`ripjax.design.app.DesignPage`.
"""

from __future__ import annotations

import itertools
import json
import math
from functools import partial
from importlib import resources
from typing import TYPE_CHECKING

import numpy as np
from bokeh.events import DoubleTap, Tap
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
    check_poles,
    plane_axes,
)

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from .engine import DesignSettings, MapResult, Response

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


def pole_columns(p: ArrayLike) -> dict:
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


def poles_from_columns(data: dict) -> np.ndarray:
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


def html_numbers(r: MapResult, resp: Response, settings: DesignSettings) -> str:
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
            ("from the start", f"[{start}]: <b data-verdict='{verdict}'>{verdict}</b>, "
                               + (f"MP = {resp.mp:.3f} rad" if resp.fell_at is None
                                  else f"fell at t = {resp.fell_at:.2f} s")),
            ("peak |u|", f"<span data-peak-u='{resp.peak_u!r}'>{resp.peak_u:.2f} V</span>"
                         + (" up to the fall" if resp.fell_at is not None else "")
                         + (f" (limit {settings.u_max:g} V)" if settings.u_max is not None else "")),
            ("2 % settling time", f"<span data-settling='{resp.settling!r}'>{settle}</span>"),
        ]
    body = "".join(f"<tr><td class='k'>{k}</td><td>{v}</td></tr>" for k, v in rows)
    return f"<table class='rj-num'>{body}</table>"


# --------------------------------------------------------------------------------------------------


def pole_text(poles: ArrayLike) -> str:
    """The pole box's text: the compact form the CLI prints (``-5, -4.1, -5±3j``), which the box reads back."""
    return ripjax.format_poles(poles, compact=True)



class Panels:
    """The widgets of one tab (a part of :class:`~ripjax.design.app.DesignPage`: the callbacks they connect
    are its methods)."""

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

