"""The explorer's Bokeh figures and widgets, shared by the page (`page`) and the live app (`live`).

A node is shown by copying its columns (`nodes.node_columns`) from a *store* (a
`ColumnDataSource`, one row per node: `store_data`) into the shown sources; that copy is written
once, in JavaScript (`pjx_node` in `explorer.js`, the package's data file that every `CustomJS`
here starts with: `js`). The page's store holds every node of a sweep and its sliders pick the
row; the live app's holds the one node it computed last, and the server replacing it triggers
the same copy.

**Text from files.** Names, descriptions, titles and file names come from the atlas and its spec,
which anyone may have written: every such text is HTML-escaped where the page shows it as HTML
(`html_div`, TeX off) and turned into a plain token where it names a CSS class (`css_name`); a
figure's title is `PlainText` (never TeX); the rest reaches the page as data in Bokeh's document
JSON (escaped by Bokeh) or as text (the page's title, select options), never as code.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib.resources
import math
import re

from .. import conventions as cv
from ..conventions import LABEL_COLOURS, LABEL_LEGENDS, Label
from .nodes import DISPLAY, EQ_KEYS, EQUILIBRIUM_MARKERS, MAP_KEYS, Slider

JS_FILE = "explorer.js"

ENVELOPE_COLOUR = "#7b2d8e"
"""The colour of a node's stable-handling envelope on the map (`pendjax.envelope`)."""

HANDLING_COLOUR = "#e66100"
"""The colour of the hand-built Beal–Gerdes envelope on the map (`pendjax.beal_gerdes`; dashed)."""
"""The package data file holding the explorer's JavaScript."""


@functools.cache
def js_library() -> str:
    """The text of `JS_FILE` (`pendjax/explore/explorer.js`): digest, margin formatting, the map
    readout, node display and the test hooks."""
    return importlib.resources.files(__package__).joinpath(JS_FILE).read_text(encoding="utf-8")


def js(code: str, **args):
    """A `CustomJS` running `code` after the explorer's JavaScript (`js_library`)."""
    from bokeh.models import CustomJS

    return CustomJS(args=args, code=js_library() + code)


def css_name(name: str) -> str:
    """`name` (a sweep's from the file, an axis's or a parameter path) as one CSS class token,
    distinct names giving distinct tokens: a plain name (letters, digits, '_' and '-', no "--",
    not starting "x-": a spec's sweep names and the condition axes) as it is; a parameter path
    ("tires.rear.mu", whose dots a CSS selector would read as classes) with each "." written
    "--" ("tires--rear--mu"); anything else "x-" and the hex of its UTF-8 bytes, so no text from
    a file can break or reach out of the page's class attributes."""
    if re.fullmatch(r"[A-Za-z0-9_-]+", name) and "--" not in name and not name.startswith("x-"):
        return name
    if re.fullmatch(r"[A-Za-z0-9_]+(\.[A-Za-z0-9_]+)+", name):
        return name.replace(".", "--")
    return "x-" + name.encode().hex()


def html_div(text: str, **kwargs):
    """A Bokeh `Div` showing `text` as HTML (every text from a file in it escaped by the caller),
    "$$…$$" and other TeX delimiters shown as typed (`disable_math`)."""
    from bokeh.models import Div

    return Div(text=text, disable_math=True, **kwargs)


def store_data(rows: list[dict]) -> dict:
    """The data of a store: the columns of each node in `rows` (`nodes.node_columns`), one row
    each, less the map's placement ("x", "y", "dw", "dh": the same for every node of a sweep)."""
    keys = [key for key in rows[0] if key not in ("x", "y", "dw", "dh")]
    return {key: [row[key] for row in rows] for key in keys}


@dataclasses.dataclass
class MapView:
    """The models of a `map_figure`: the figure, its readout `Div`, the map, envelope and
    equilibrium sources, and `view` (the arguments of the page's `pjx_pick`)."""

    figure: object
    readout: object
    map: object
    env: object
    eqs: list
    view: dict
    hull: object = None
    bg: object = None

    def node_args(self, store, summary, along=(), sliders=(), strides=(), sens=None) -> dict:
        """The arguments of `pjx_node` / `pjx_show` for this map, the node summary `Div`, the
        along-axis plots of the page (`along_figure`) and the source of its ∂r_hi/∂p plot
        (`sensitivity_figure`; None: none), reading the nodes from `store`."""
        return dict(store=store, view=self.view, env=self.env, eqs=self.eqs, hull=self.hull,
                    bg=self.bg, summary=summary, sens=sens,
                    along=list(along), sliders=list(sliders), strides=list(strides))


def map_figure(beta_r, r, columns: dict, title: str, *, envelope_beta, k: int = 1,
               width: int = 780, css: str = "pendjax-map", legend: bool = True) -> MapView:
    """The (β_r, r) map: labels as an image in the paper's colours, the r_lo / r_hi envelope, the
    node's stable-handling envelope (a polygon, columns "hull_x", "hull_y"; none: empty), the
    hand-built Beal–Gerdes envelope beside it (a dashed rectangle, "bg_x", "bg_y"), the
    equilibria (● stable, □ saddle, ■ unstable) and a hover/click readout `Div`.

    **Arguments:** `beta_r`, `r`: the shown grid points (rad, rad/s; uniform); `columns`: the
    first node's columns (`nodes.node_columns`, with "r_lo", "r_hi" over `envelope_beta`, the
    β_r of the stored grid, rad); `k`: stride of the shown points in the stored grid (for the
    readout's indices); `width` (pixels, the legend included); `css` (the class of the figure;
    its readout `Div` gets `css + "-readout"`); `legend` (on the right).
    """
    from bokeh.models import ColumnDataSource, LinearColorMapper, PlainText, Title
    from bokeh.plotting import figure

    db, dr = beta_r[1] - beta_r[0], r[1] - r[0]
    fig = figure(title=Title(text=PlainText(title)), width=width, height=520, css_classes=[css],
                 x_range=(beta_r[0] - db / 2, beta_r[-1] + db / 2),
                 y_range=(r[0] - dr / 2, r[-1] + dr / 2),
                 x_axis_label=cv.BETA_R.label, y_axis_label=cv.R.label,
                 tools="pan,wheel_zoom,box_zoom,reset,save,tap", toolbar_location="above")
    source = ColumnDataSource({key: [columns[key]] for key in MAP_KEYS})
    palette = [LABEL_COLOURS[label] for label in DISPLAY]
    fig.image(image="image", x="x", y="y", dw="dw", dh="dh", source=source, global_alpha=0.6,
              color_mapper=LinearColorMapper(palette=palette, low=-0.5, high=len(palette) - 0.5))
    off = dict(x=[beta_r[0] - 100 * db], y=[r[0] - 100 * dr])  # legend-only points, off the map
    for label in DISPLAY if legend else ():
        fig.scatter(**off, marker="square", size=12, color=LABEL_COLOURS[label], alpha=0.6,
                    legend_label=LABEL_LEGENDS[label])
    env = ColumnDataSource({"beta": [float(v) for v in envelope_beta], "r_lo": columns["r_lo"],
                            "r_hi": columns["r_hi"]})
    for name in ("r_lo", "r_hi"):
        fig.line("beta", name, source=env, color="black", line_dash="dashed", line_width=1.5)
    hull = ColumnDataSource({"x": columns["hull_x"], "y": columns["hull_y"]})
    fig.line("x", "y", source=hull, color=ENVELOPE_COLOUR, line_width=2.5)
    handling = dict(color=HANDLING_COLOUR, line_dash="dashed", line_width=2.5)
    bg = ColumnDataSource({"x": columns["bg_x"], "y": columns["bg_y"]})
    fig.line("x", "y", source=bg, **handling)
    eqs = []
    for kind, key in EQ_KEYS.items():
        style = dict(EQUILIBRIUM_MARKERS[kind])
        legend_label = style.pop("legend_label")
        src = ColumnDataSource({"x": columns[f"eq_x_{key}"], "y": columns[f"eq_y_{key}"]})
        fig.scatter("x", "y", source=src, size=10, **style)
        eqs.append(src)
        if legend:
            fig.scatter(**off, size=10, legend_label=legend_label, **style)
    if legend:
        fig.line(**off, color="black", line_dash="dashed", legend_label="r_lo / r_hi")
        fig.line(**off, color=ENVELOPE_COLOUR, line_width=2.5, legend_label="stable-handling envelope")
        fig.line(**off, **handling, legend_label="Beal–Gerdes envelope")
        fig.legend.label_text_font_size = "9pt"
        fig.add_layout(fig.legend[0], "right")
    readout = html_div("hover over or click the map for a grid point's label, margin and error",
                       width=width, css_classes=[css + "-readout"])
    view = dict(map=source, beta=[float(v) for v in beta_r], r=[float(v) for v in r], k=k,
                readout=readout, display=[label.name for label in DISPLAY],
                names={str(int(label)): label.name for label in Label})
    callback = js("pjx_pick(view, cb_obj.x, cb_obj.y)", view=view)
    fig.js_on_event("tap", callback)
    fig.js_on_event("mousemove", callback)
    return MapView(fig, readout, source, env, eqs, view, hull, bg)


SENSITIVITY_COLOURS = ("#1b9e77", "#d95f02", "#7570b3", "#e7298a", "#66a61e", "#e6ab02")
"""The line colours of the parameters in `sensitivity_figure` (cycled)."""


def sensitivity_figure(beta_r, columns: dict, parameters: list[dict], width: int = 420):
    """The node's ∂r_hi/∂p over β_r, one line per parameter (`parameters`: the sweep's
    sensitivity record; `columns["d_r_hi"]`: per parameter, the values over the stored grid's
    `beta_r`, rad/s per unit of p), with a hover readout of β_r and the value. Returns (figure,
    its source: columns "beta" and "d_<k>")."""
    from bokeh.models import ColumnDataSource, HoverTool, PlainText, Title
    from bokeh.plotting import figure

    data = {"beta": [float(v) for v in beta_r]}
    data.update({f"d_{k}": v for k, v in enumerate(columns["d_r_hi"])})
    source = ColumnDataSource(data)
    fig = figure(title=Title(text=PlainText("∂r_hi/∂p at the node (labels held)")), width=width,
                 height=520, x_axis_label=cv.BETA_R.label,
                 y_axis_label="∂r_hi/∂p [rad/s per unit of p]", css_classes=["pendjax-sens"],
                 tools="pan,wheel_zoom,box_zoom,reset,save", toolbar_location="above")
    tips = [("β_r [rad]", "@beta{0.000}")]
    for k, p in enumerate(parameters):
        unit = "" if p["units"] == "1" else f" [rad/s per {p['units']}]"
        colour = SENSITIVITY_COLOURS[k % len(SENSITIVITY_COLOURS)]
        fig.line("beta", f"d_{k}", source=source, color=colour, line_width=2,
                 legend_label=f"∂r_hi/∂{p['path']}{unit}")
        tips.append((f"∂r_hi/∂{p['path']}", f"@d_{k}{{0.000e}}"))
    fig.add_tools(HoverTool(tooltips=tips, mode="vline"))
    fig.legend.label_text_font_size = "9pt"
    fig.legend.location = "top_left"
    return fig, source


def along_figure(slider: Slider, columns: dict, at: int, width: int = 300):
    """The small plot of the area (and δ_c) along one slider's axis, the node at index `at` of
    the axis marked (`columns`: that node's `SweepNodes.columns`).

    Returns (figure, `along` entry of `pjx_node`: line and mark sources, δ_c spans).
    """
    from bokeh.models import ColumnDataSource, LinearAxis, Range1d, Span
    from bokeh.plotting import figure

    fig = figure(width=width, height=170, x_axis_label=slider.title, y_axis_label="area [rad²/s]",
                 tools="", toolbar_location=None)
    x = [float(v) for v in slider.values]
    line = ColumnDataSource({"x": x, "area": columns[f"along_area_{slider.name}"]})
    fig.line("x", "area", source=line, color="black")
    fig.scatter("x", "area", source=line, size=4, color="black")
    spans, has_dc = [], f"along_dc_{slider.name}" in columns
    if has_dc:
        line.data["delta_c"] = columns[f"along_dc_{slider.name}"]
        top = max((v for v in line.data["delta_c"] if math.isfinite(v)), default=0.1)
        fig.extra_y_ranges = {"dc": Range1d(0.0, 1.1 * top + 1e-3)}
        fig.add_layout(LinearAxis(y_range_name="dc", axis_label="δ_c [rad]"), "right")
        for glyph in (fig.line, fig.scatter):  # markers: a δ_c between NaNs is one point
            glyph("x", "delta_c", source=line, y_range_name="dc", color="#9467bd", line_dash="dotdash")
    if slider.name == "delta" and "delta_c" in columns:  # δ_c lies on this axis: mark it there
        for value in columns["delta_c"]:
            span = Span(location=value, dimension="height", line_color="#9467bd", line_dash="dotdash")
            fig.add_layout(span)
            spans.append(span)
    mark = ColumnDataSource({"x": [x[at]], "y": [line.data["area"][at]]})
    fig.scatter("x", "y", source=mark, size=10, color="#d62728")
    return fig, dict(dim=slider.name, line=line, mark=mark, spans=spans, has_dc=has_dc)
