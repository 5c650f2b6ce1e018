"""The atlas explorer: one self-contained HTML page (Bokeh, JavaScript callbacks) per atlas file.

`write_explorer(atlas, out)` writes a page that opens offline from disk. For the sweep chosen in
its selector it shows one slider per varying condition axis (snapping to the stored nodes), the
(β_r, r) map of the stability labels of the grid points at the node, the r_lo / r_hi envelope, the
equilibria, a readout of the condition (area, δ_c where stored, grid-point counts including
UNDECIDED), and small plots of the area (and δ_c) along each slider's axis with the node marked.
Hovering or clicking the map reads the label and signed margin of the nearest shown grid point.

Everything the page shows is computed here, in Python, from the public reader
(`pendjax.atlas.store.open_atlas`) and the numpy classifier (`pendjax.atlas.lookup.Lookup`); the
JavaScript only picks array entries by node and cell index, so the page cannot disagree with the
library. Per shown grid point (β_r[i], r[j]) of a node:

- the *map label* (colour), from the stored `labels`: a slot ≥ 0 is STABLE; DIVERGED is
  UNSTABLE_REGION_EXISTS where `exists`, else NO_STABLE_REGION; anything else (UNDECIDED) is
  UNDECIDED (`display_codes`);
- the *classifier's* label and signed margin (rad/s, > 0 inside the region):
  `Lookup.classify(β_r[i], r[j], **node condition, group=sweep)`.

**Downsampling.** A node's map holds at most `MAX_NODE_CELLS` (128²) shown grid points and the
page at most `MAX_TOTAL_CELLS` (2²¹, 12 MB of map data before Bokeh's gzip) over all nodes of all
sweeps; above either, every k-th grid point along β_r and r is shown (the smallest k that fits;
the page says so). The readouts then refer to the shown points, which are stored grid points.
The default atlas (322 nodes of 64²) is shown in full: 3.6 MB.

**Testing hooks.** The page defines `window.pendjaxExplorer` with `digest()` (the map shown for
the selected sweep: `"<nβ>x<nr>:<FNV-1a 32-bit hex>"` over its display codes — 0 STABLE, 1
UNSTABLE_REGION_EXISTS, 2 NO_STABLE_REGION, 3 UNDECIDED — one byte per shown point, β_r-major,
i.e. in the order [i, j]), `state()` (the node shown: sweep, flat node index, axis indices and
condition) and `readout()` (the text of the hover/click readout).

**Text from files.** Names, descriptions, titles and file names come from the atlas and its spec,
which anyone may have written: every such text is HTML-escaped where the page shows it as HTML
(`html_div`, TeX off) and turned into a plain token where it names a CSS class (`css_name`); a
figure's title is `PlainText` (never TeX); the rest reaches the page as data in Bokeh's document
JSON (escaped by Bokeh) or as text (the page's title, select options), never as code.

The live mode (a Bokeh server computing regions between the nodes) is
`pendjax.atlas.explore_live`; it reuses the figures and the JavaScript of this module.
"""

from __future__ import annotations

import dataclasses
import html
import json
import math
import pathlib
import re

import numpy as np

from .. import conventions as cv
from ..conventions import LABEL_COLOURS, LABEL_LEGENDS, EquilibriumKind, Label, Outcome
from .errors import AtlasError, SpecError
from .lookup import Lookup
from .spec import read_toml
from .store import SweepData, open_atlas

MAX_NODE_CELLS = 128 * 128
"""Most grid points of one node's map shown at full resolution (beyond: every k-th point)."""

MAX_TOTAL_CELLS = 2 ** 21
"""Most shown grid points in one page, over all nodes of all sweeps (6 bytes each before gzip:
display code, classifier label, float32 margin)."""

DISPLAY = (Label.STABLE, Label.UNSTABLE_REGION_EXISTS, Label.NO_STABLE_REGION, Label.UNDECIDED)
"""Display code (index) → label: the values of the map image and of the digest."""


EQUILIBRIUM_MARKERS = {
    EquilibriumKind.STABLE: dict(marker="circle", fill_color="black", line_color="black",
                                 legend_label="stable equilibrium ●"),
    EquilibriumKind.SADDLE: dict(marker="square", fill_alpha=0.0, line_color="black", line_width=2,
                                 legend_label="saddle □"),
    EquilibriumKind.UNSTABLE: dict(marker="square", fill_color="black", line_color="black",
                                   legend_label="unstable equilibrium ■"),
}
"""Equilibrium kind → Bokeh `scatter` arguments: the paper's ● stable, □ saddle, ■ unstable."""

_EQ_KEYS = {EquilibriumKind.STABLE: "stable", EquilibriumKind.SADDLE: "saddle",
            EquilibriumKind.UNSTABLE: "unstable"}


def display_codes(labels, exists) -> np.ndarray:
    """Display codes (uint8, see `DISPLAY`) of stored grid labels.

    `labels` (..., nβ, nr): attractor slots ≥ 0 or `Outcome` codes; `exists` (...): whether a
    stable equilibrium exists at each condition. Slot ≥ 0 → 0 (STABLE); DIVERGED → 1
    (UNSTABLE_REGION_EXISTS) where `exists`, else 2 (NO_STABLE_REGION); other codes → 3 (UNDECIDED).
    """
    labels = np.asarray(labels)
    exists = np.asarray(exists, bool)[..., None, None]
    unstable = np.where(exists, 1, 2)
    return np.where(labels >= 0, 0, np.where(labels == Outcome.DIVERGED, unstable, 3)).astype(np.uint8)


def display_stride(n_beta: int, n_r: int, nodes: int, max_node_cells: int = MAX_NODE_CELLS,
                   max_total_cells: int = MAX_TOTAL_CELLS) -> int:
    """The smallest k ≥ 1 such that every k-th point of an nβ × nr grid fits both budgets
    (`nodes` maps in the page)."""
    k = 1
    while True:
        cells = math.ceil(n_beta / k) * math.ceil(n_r / k)
        if (cells <= max_node_cells and cells * nodes <= max_total_cells) or k >= max(n_beta, n_r):
            return k
        k += 1


def quantity(name: str, value: float) -> str:
    """"symbol = value unit" of a condition axis, angles also in degrees (e.g. "δ = 0.04 rad
    (2.29°)")."""
    axis = cv.AXES[name]
    if not math.isfinite(value):
        return f"{axis.symbol} = none"
    unit = "" if axis.units == "1" else f" {axis.units}"
    deg = f" ({math.degrees(value):.3g}°)" if axis.units == "rad" else ""
    return f"{axis.symbol} = {value:.4g}{unit}{deg}"


def css_name(name: str) -> str:
    """`name` (a sweep's, from the file) as a CSS class token: kept where it is letters, digits,
    '_' and '-' (a spec's sweep names are), else "x-" and the hex of its UTF-8 bytes, so no
    text from a file can break or reach out of the page's class attributes."""
    return name if re.fullmatch(r"[A-Za-z0-9_-]+", name) else "x-" + name.encode().hex()


def html_div(text: str, **kwargs):
    """A Bokeh `Div` showing `text` as HTML (every text from a file in it escaped by the caller),
    "$$…$$" and other TeX delimiters shown as typed (`disable_math`)."""
    from bokeh.models import Div

    return Div(text=text, disable_math=True, **kwargs)


def float_list(a) -> list:
    """A float array as a flat list of Python floats (NaN kept: a gap in a Bokeh line; None
    would be drawn as 0)."""
    return [float(v) for v in np.asarray(a, float).ravel()]


# -- what one node shows ---------------------------------------------------------------------------


def map_columns(codes, beta_r, r, cond: dict, classified=None) -> dict:
    """The columns of the map source (one row) for display codes `codes` (nβ', nr') at the shown
    points `beta_r`, `r` (rad, rad/s, uniform) of a condition `cond` (JSON-able dict).

    `classified`: (labels, margins) of the classifier at the same points (int8 `Label` codes and
    float32 rad/s, each (nβ', nr')), or None (no classifier: the live engine's map).
    """
    db, dr = beta_r[1] - beta_r[0], r[1] - r[0]
    labels, margins = classified if classified is not None else (np.zeros(0), np.zeros(0))
    return {"image": [np.ascontiguousarray(np.asarray(codes, np.uint8).T)],
            "x": [float(beta_r[0] - db / 2)], "y": [float(r[0] - dr / 2)],
            "dw": [float(db * len(beta_r))], "dh": [float(dr * len(r))],
            "cond": [json.dumps(cond)],
            "c_label": [np.asarray(labels, np.int8).ravel()],
            "c_margin": [np.asarray(margins, np.float32).ravel()]}


def equilibrium_columns(eq_beta_r, eq_r, eq_kind) -> dict:
    """`{"eq_x_<kind>": [...], "eq_y_<kind>": [...]}` of one node's equilibrium slots (rad, rad/s;
    NaN slots and `EquilibriumKind.NONE` left out)."""
    eq_beta_r, eq_r, eq_kind = (np.asarray(a) for a in (eq_beta_r, eq_r, eq_kind))
    ok = np.isfinite(eq_beta_r) & np.isfinite(eq_r)
    out = {}
    for kind, key in _EQ_KEYS.items():
        sel = ok & (eq_kind == kind)
        out[f"eq_x_{key}"], out[f"eq_y_{key}"] = eq_beta_r[sel].tolist(), eq_r[sel].tolist()
    return out


def summary_html(cond: dict, area: float, counts: tuple[int, int, int], eq_kind,
                 delta_c: tuple[float, float] | None) -> str:
    """The readout of one condition: the condition (all five axes), the area (rad²/s), δ_c and
    δ_c(−) where given, the grid-point counts (stable, diverged, UNDECIDED) and the equilibria."""
    kinds = np.asarray(eq_kind)
    eqs = ", ".join(f"{int(np.count_nonzero(kinds == k))} {EQUILIBRIUM_MARKERS[k]['legend_label']}"
                    for k in _EQ_KEYS)
    lines = [" · ".join(quantity(a, cond[a]) for a in cv.CONDITION_NAMES),
             f"area {area:.4g} rad²/s"]
    if delta_c is not None:
        pos, neg = delta_c
        lines[-1] += " · " + (quantity("delta", pos).replace("δ", "δ_c", 1) if math.isfinite(pos)
                              else "δ_c: none (no saddle-node)")
        if math.isfinite(neg):
            lines[-1] += " · " + quantity("delta", neg).replace("δ", "δ_c(−)", 1)
    n_stable, n_diverged, n_undecided = counts
    lines.append(f"grid points: {n_stable} stable, {n_diverged} diverged, "
                 f"{n_undecided} undecided")
    lines.append(f"equilibria: {eqs}")
    return "<br>".join(lines)


# -- the stored nodes of one sweep ------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Slider:
    """One varying condition dimension of a sweep: `name`, `values` (its nodes, SI units),
    `followers` (the axes tied to it) and its `stride` in the flat node index."""

    name: str
    values: np.ndarray
    followers: tuple[str, ...]
    stride: int

    @property
    def title(self) -> str:
        axis = cv.AXES[self.name]
        symbols = " = ".join(cv.AXES[n].symbol for n in (self.name, *self.followers))
        return f"{symbols} [{axis.units}]"


class SweepNodes:
    """The nodes of one stored sweep as the explorer shows them.

    **Arguments:** `sweep` (a `SweepData`), `lookup` (a `Lookup` of the same file, for the
    classifier readout), `k` (show every k-th grid point).
    """

    def __init__(self, sweep: SweepData, lookup: Lookup, k: int = 1):
        self.name, self.description, self.k = sweep.name, sweep.description, k
        self.dims, self.shape = sweep.dims, sweep.shape
        self.size = math.prod(self.shape)
        self.values = {d: np.asarray(sweep.axis(d), float) for d in sweep.dims}
        self.ties = dict(sweep.ties)
        for follower in self.ties:
            self.values[follower] = np.asarray(sweep.axis(follower), float)
        strides = np.cumprod((1,) + self.shape[:0:-1])[::-1]
        self.sliders = tuple(
            Slider(d, self.values[d], tuple(f for f, lead in self.ties.items() if lead == d),
                   int(strides[self.dims.index(d)])) for d in sweep.varying)
        self.beta_r_full = np.asarray(sweep.axis("beta_r"), float)
        self.beta_r, self.r = self.beta_r_full[::k], np.asarray(sweep.axis("r"), float)[::k]
        self.grid_shape = (self.beta_r_full.size, sweep.axis("r").size)
        flat = lambda name, tail: np.asarray(sweep.read(name)).reshape((self.size,) + tail)
        self.exists = flat("exists", ()).astype(bool)
        self.codes = display_codes(flat("labels", self.grid_shape)[:, ::k, ::k], self.exists)
        self.r_lo, self.r_hi = flat("r_lo", (self.grid_shape[0],)), flat("r_hi", (self.grid_shape[0],))
        self.area = flat("area", ())
        self.counts = np.stack([flat(f"n_{c}", ()) for c in ("stable", "diverged", "undecided")], -1)
        self.eq = [np.asarray(sweep.read(v)).reshape(self.size, -1)
                   for v in ("eq_beta_r", "eq_r", "eq_kind")]
        self.delta_c = None
        if "delta_c" in sweep.variables:
            full = lambda name: np.broadcast_to(np.expand_dims(
                np.asarray(sweep.read(name), float), self.dims.index("delta")), self.shape)
            self.delta_c = np.stack([full("delta_c").ravel(), full("delta_c_neg").ravel()], -1)
        self._lookup = lookup

    def index(self, n: int) -> dict[str, int]:
        """Axis index of each condition dimension at flat node `n`."""
        return dict(zip(self.dims, map(int, np.unravel_index(n, self.shape))))

    def condition(self, n: int) -> dict[str, float]:
        """The five condition values at flat node `n` (SI units)."""
        idx = self.index(n)
        out = {d: float(self.values[d][idx[d]]) for d in self.dims}
        out.update({f: float(self.values[f][idx[lead]]) for f, lead in self.ties.items()})
        return {a: out[a] for a in cv.CONDITION_NAMES}

    def nearest(self, cond: dict[str, float]) -> int:
        """The flat node whose value on each dimension is nearest to `cond`'s."""
        idx = [int(np.argmin(np.abs(self.values[d] - cond[d]))) for d in self.dims]
        return int(np.ravel_multi_index(idx, self.shape))

    def classified(self, n: int):
        """(labels, margins) of `Lookup.classify` at the shown grid points of node `n`."""
        b, r = np.meshgrid(self.beta_r, self.r, indexing="ij")
        label, margin = self._lookup.classify(b, r, group=self.name, **self.condition(n))
        return np.asarray(label, np.int8), np.asarray(margin, np.float32)

    def state(self, n: int) -> dict:
        """The JSON-able description of node `n` (`window.pendjaxExplorer.state()`)."""
        return {"sweep": self.name, "node": n, "index": self.index(n), "condition": self.condition(n)}

    def columns(self, n: int) -> dict:
        """Everything node `n` shows: the map, envelope, equilibria and readout columns, and the
        area (and δ_c) along each slider's axis."""
        cond = self.condition(n)
        out = map_columns(self.codes[n], self.beta_r, self.r, self.state(n), self.classified(n))
        out.update(equilibrium_columns(*(e[n] for e in self.eq)))
        out["r_lo"], out["r_hi"] = float_list(self.r_lo[n]), float_list(self.r_hi[n])
        delta_c = None if self.delta_c is None else tuple(map(float, self.delta_c[n]))
        out["readout"] = summary_html(cond, float(self.area[n]), tuple(map(int, self.counts[n])),
                                      self.eq[2][n], delta_c)
        out["delta_c"] = [None if delta_c is None or not math.isfinite(v) else v
                          for v in (delta_c or (math.nan, math.nan))]
        idx = self.index(n)
        for s in self.sliders:
            line = n + (np.arange(s.values.size) - idx[s.name]) * s.stride
            out[f"along_area_{s.name}"] = float_list(self.area[line])
            if self.delta_c is not None and s.name != "delta":  # δ_c does not depend on δ
                out[f"along_dc_{s.name}"] = float_list(self.delta_c[line, 0])
        return out

    def start(self) -> int:
        """The node shown first: the one nearest the paper's nominal point."""
        return self.nearest(dict(cv.NOMINAL))


# -- the figures ----------------------------------------------------------------------------------

JS_LIB = r"""
const EQ_KINDS = ["stable", "saddle", "unstable"]
function pjx_digest(src) {
  // FNV-1a (32 bit) over the display codes of the shown map, beta_r-major ([i, j] order)
  const img = src.data.image[0], nr = img.shape[0], nb = img.shape[1]
  let h = 0x811c9dc5
  for (let i = 0; i < nb; i++)
    for (let j = 0; j < nr; j++)
      h = Math.imul(h ^ img[j * nb + i], 0x01000193) >>> 0
  return nb + "x" + nr + ":" + h.toString(16).padStart(8, "0")
}
function pjx_margin(m) {
  if (Number.isFinite(m)) return (m >= 0 ? "+" : "") + m.toPrecision(4)
  return Number.isNaN(m) ? "NaN" : (m > 0 ? "+inf" : "-inf")
}
function pjx_pick(v, x, y) {
  // the readout of the shown grid point nearest (x, y): its map label and, where the map has
  // one, the classifier's label and margin, all read from v.map's columns
  const b = v.beta, r = v.r, nb = b.length, nr = r.length
  const i = Math.round((x - b[0]) / (b[1] - b[0])), j = Math.round((y - r[0]) / (r[1] - r[0]))
  if (!(i >= 0 && i < nb && j >= 0 && j < nr)) return
  const d = v.map.data, code = d.image[0][j * nb + i]
  let text = "β_r = " + b[i].toPrecision(4) + " rad, r = " + r[j].toPrecision(4) + " rad/s, grid point [" +
             (i * v.k) + ", " + (j * v.k) + "]: map " + v.display[code]
  if (d.c_label[0].length > 0) {
    const c = i * nr + j
    text += "; classifier " + v.names[d.c_label[0][c]] + ", margin " + pjx_margin(d.c_margin[0][c]) + " rad/s"
  }
  v.readout.text = text
}
function pjx_show(s) {
  // copy the columns of the node the sliders point at from the store into the shown sources
  let n = 0
  for (let q = 0; q < s.sliders.length; q++) n += Math.round(s.sliders[q].value) * s.strides[q]
  const st = s.store.data
  s.view.map.data = {...s.view.map.data, image: [st.image[n]], cond: [st.cond[n]],
                     c_label: [st.c_label[n]], c_margin: [st.c_margin[n]]}
  s.env.data = {...s.env.data, r_lo: st.r_lo[n], r_hi: st.r_hi[n]}
  for (let q = 0; q < 3; q++)
    s.eqs[q].data = {x: st["eq_x_" + EQ_KINDS[q]][n], y: st["eq_y_" + EQ_KINDS[q]][n]}
  s.summary.text = st.readout[n]
  for (const a of s.along) {
    const line = {...a.line.data, area: st["along_area_" + a.dim][n]}
    if (a.has_dc) line.delta_c = st["along_dc_" + a.dim][n]
    a.line.data = line
    const at = Math.round(s.sliders[a.q].value)
    a.mark.data = {x: [a.line.data.x[at]], y: [line.area[at]]}
    for (let q = 0; q < a.spans.length; q++) a.spans[q].location = st.delta_c[n][q]
  }
}
function pjx_api(views, current) {
  // window.pendjaxExplorer: the hooks of the browser tests (and of anyone scripting the page)
  window.pendjaxExplorer = {
    digest: (name) => pjx_digest(views[name ?? current()].map),
    state: (name) => JSON.parse(views[name ?? current()].map.data.cond[0]),
    readout: (name) => views[name ?? current()].readout.text,
    sweep: () => current(),
  }
}
"""
"""The page's JavaScript: digest, margin formatting, the map readout, node display and the test
hooks. It indexes arrays only; every value it shows was computed in Python."""


def js(code: str, **args):
    """A `CustomJS` running `code` after `JS_LIB`."""
    from bokeh.models import CustomJS

    return CustomJS(args=args, code=JS_LIB + code)


def map_figure(beta_r, r, columns: dict, title: str, *, envelope_beta, k: int = 1,
               width: int = 780, css: str = "pendjax-map", legend: bool = True):
    """The (β_r, r) map: labels as an image in the paper's colours, the r_lo / r_hi envelope, the
    equilibria (● stable, □ saddle, ■ unstable) and a hover/click readout `Div`.

    **Arguments:** `beta_r`, `r`: the shown grid points (rad, rad/s; uniform); `columns`: the
    first node's columns (`map_columns` + `equilibrium_columns` + "r_lo", "r_hi" over
    `envelope_beta`, the β_r of the stored grid, rad); `k`: stride of the shown points in the
    stored grid (for the readout's indices); `width` (pixels, the legend included); `css` (the
    class of the figure; its readout `Div` gets `css + "-readout"`); `legend` (on the right).

    **Returns:** `MapView` (figure, readout, sources).
    """
    from bokeh.models import ColumnDataSource, LinearColorMapper, PlainText, Title
    from bokeh.plotting import figure

    db, dr = beta_r[1] - beta_r[0], r[1] - r[0]
    fig = figure(title=Title(text=PlainText(title)), width=width, height=520, css_classes=[css],
                 x_range=(beta_r[0] - db / 2, beta_r[-1] + db / 2),
                 y_range=(r[0] - dr / 2, r[-1] + dr / 2),
                 x_axis_label=cv.BETA_R.label, y_axis_label=cv.R.label,
                 tools="pan,wheel_zoom,box_zoom,reset,save,tap", toolbar_location="above")
    keys = ("image", "x", "y", "dw", "dh", "cond", "c_label", "c_margin")
    source = ColumnDataSource({k: columns[k] for k in keys})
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
    eqs = []
    for kind, key in _EQ_KEYS.items():
        style = dict(EQUILIBRIUM_MARKERS[kind])
        legend_label = style.pop("legend_label")
        src = ColumnDataSource({"x": columns[f"eq_x_{key}"], "y": columns[f"eq_y_{key}"]})
        fig.scatter("x", "y", source=src, size=10, **style)
        eqs.append(src)
        if legend:
            fig.scatter(**off, size=10, legend_label=legend_label, **style)
    if legend:
        fig.line(**off, color="black", line_dash="dashed", legend_label="r_lo / r_hi")
        fig.legend.label_text_font_size = "9pt"
        fig.add_layout(fig.legend[0], "right")
    readout = html_div("hover over or click the map for a grid point's label and margin",
                       width=width, css_classes=[css + "-readout"])
    view = dict(map=source, beta=[float(v) for v in beta_r], r=[float(v) for v in r], k=k,
                readout=readout, display=[label.name for label in DISPLAY],
                names={str(int(label)): label.name for label in Label})
    callback = js("pjx_pick(view, cb_obj.x, cb_obj.y)", view=view)
    fig.js_on_event("tap", callback)
    fig.js_on_event("mousemove", callback)
    return MapView(fig, readout, source, env, eqs, view)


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


def along_figure(slider: Slider, columns: dict, at: int, width: int = 300):
    """The small plot of the area (and δ_c) along one slider's axis, the node at index `at` of
    the axis marked (`columns`: that node's `SweepNodes.columns`).

    Returns (figure, `along` entry of `pjx_show`: line and mark sources, δ_c spans).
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


# -- the page -------------------------------------------------------------------------------------


def _slider(s: Slider, value: int, css: str):
    """A Bokeh slider over the node indices of `s`, showing the node's value with its unit."""
    from bokeh.models import CustomJSTickFormatter, Slider as BokehSlider

    unit = "" if cv.AXES[s.name].units == "1" else " " + cv.AXES[s.name].units
    texts = [f"{v:.4g}{unit}" + (f" ({math.degrees(v):.3g}°)" if unit == " rad" else "")
             for v in s.values]
    return BokehSlider(start=0, end=s.values.size - 1, step=1, value=value, title=s.title,
                       width=300, css_classes=[css],
                       format=CustomJSTickFormatter(args=dict(texts=texts),
                                                    code="return texts[Math.round(tick)]"))


def sweep_panel(nodes: SweepNodes, total_grid: tuple[int, int]):
    """The column of one sweep: header, sliders, map with readouts, and the along-axis plots.

    Returns (layout, the `views` entry of `pjx_api`)."""
    from bokeh.layouts import column, row
    from bokeh.models import ColumnDataSource

    start = nodes.start()
    first = nodes.columns(start)
    css = css_name(nodes.name)
    view = map_figure(nodes.beta_r, nodes.r, first, f"sweep {nodes.name}: stored labels at the node",
                      envelope_beta=nodes.beta_r_full, k=nodes.k, css=f"pendjax-map-{css}")
    store = ColumnDataSource({key: [] for key in first if key not in ("x", "y", "dw", "dh")})
    rows = [nodes.columns(n) for n in range(nodes.size)]
    store.data = {key: [r[key][0] if key in ("image", "cond", "c_label", "c_margin") else r[key]
                        for r in rows] for key in store.data}
    nb, nr = total_grid
    shown = f"{len(nodes.beta_r)} × {len(nodes.r)}"
    note = (f"full resolution, {shown} grid points" if nodes.k == 1 else
            f"<b>downsampled</b>: every {nodes.k}-th grid point along β_r and r shown ({shown} of "
            f"{nb} × {nr}; a page shows at most {MAX_NODE_CELLS} points per condition and "
            f"{MAX_TOTAL_CELLS} in all)")
    header = html_div(f"<b>{html.escape(nodes.name)}</b>: "
                      f"{html.escape(nodes.description or 'sweep')} — {nodes.size} condition(s); "
                      f"map: {note}", width=900, css_classes=[f"pendjax-note-{css}"])
    index = nodes.index(start)
    sliders = [_slider(s, index[s.name], f"pendjax-slider-{css}-{s.name}")
               for s in nodes.sliders]
    summary = html_div(first["readout"], width=420, css_classes=[f"pendjax-summary-{css}"])
    alongs = [along_figure(s, first, index[s.name]) for s in nodes.sliders]
    for q, (_, a) in enumerate(alongs):
        a["q"] = q
    args = dict(sliders=sliders, strides=[s.stride for s in nodes.sliders], store=store,
                view=view.view, env=view.env, eqs=view.eqs, summary=summary,
                along=[a for _, a in alongs])
    callback = js("pjx_show(s)", s=args)
    for slider in sliders:
        slider.js_on_change("value", callback)
    controls = column(*sliders, summary, *(f for f, _ in alongs))
    panel = column(header, row(column(view.figure, view.readout), controls))
    return panel, view.view


def _title(spec_text: str) -> str:
    """The `title` of an atlas's stored spec ("" if none or unreadable)."""
    try:
        return str(read_toml(spec_text).get("title", ""))
    except SpecError:  # bad TOML, nested too deeply, an integer too long
        return ""


def explorer_document(atlas_path, *, sweep: str | None = None,
                      max_node_cells: int = MAX_NODE_CELLS, max_total_cells: int = MAX_TOTAL_CELLS):
    """The Bokeh `Document` of the explorer of an atlas file (see the module docstring).

    `sweep`: the sweep shown first (default: the first). Raises `AtlasError` for a missing,
    foreign, damaged or incomplete file or an unknown sweep.
    """
    from bokeh.document import Document
    from bokeh.layouts import column
    from bokeh.models import Select

    path = pathlib.Path(atlas_path)
    lookup = Lookup.open(path)
    with open_atlas(path) as atlas:
        shown_first = atlas.sweeps.index(atlas[sweep or atlas.sweeps[0]].name)
        groups = [atlas[name] for name in atlas.sweeps]
        nb, nr = groups[0].axis("beta_r").size, groups[0].axis("r").size
        k = display_stride(nb, nr, sum(g.size for g in groups), max_node_cells, max_total_cells)
        nodes = [SweepNodes(g, lookup, k) for g in groups]
        first = nodes[shown_first].name
        title = _title(atlas.spec_text) or path.name
    panels, views = {}, {}
    for n in nodes:
        panels[n.name], views[n.name] = sweep_panel(n, (nb, nr))
        panels[n.name].visible = n.name == first
    select = Select(title="sweep", value=first, options=[(n.name, f"{n.name}: {n.description}")
                                                         for n in nodes],
                    css_classes=["pendjax-sweep"], width=420)
    select.js_on_change("value", js("for (const [name, p] of Object.entries(panels)) "
                                    "p.visible = name === cb_obj.value", panels=panels))
    intro = html_div(f"<h2>pendjax atlas explorer</h2><p><code>{html.escape(path.name)}</code>: "
                     f"{html.escape(title)}. Move a slider to step through the stored conditions; "
                     "hover over or click the map for the label and signed margin (rad/s, &gt; 0 "
                     "inside the stable region) of a grid point, as <code>pendjax atlas "
                     "query</code> gives them. Colours: green stable ○, red unstable with a stable "
                     "region ★, blue no stable region △, grey undecided; dashed: r_lo / r_hi.</p>",
                     width=900, css_classes=["pendjax-intro"])
    doc = Document()
    doc.add_root(column(intro, select, *panels.values()))
    doc.js_on_event("document_ready", js("pjx_api(views, () => select.value)", views=views,
                                         select=select))
    doc.title = f"pendjax explorer: {path.name}"
    return doc


def write_explorer(atlas_path, out_path, *, sweep: str | None = None, **budgets) -> pathlib.Path:
    """Write the explorer page of an atlas as one self-contained HTML file (Bokeh's JavaScript and
    all data inlined: it opens offline from disk). Returns `out_path` as a `Path`.

    `budgets`: `max_node_cells`, `max_total_cells` (see `explorer_document`). Raises `AtlasError`
    as `explorer_document` does, and where `out_path` is the atlas file itself (by any name: a
    link to it counts), which the page would replace.
    """
    from bokeh.embed import file_html
    from bokeh.resources import INLINE

    out = pathlib.Path(out_path)
    if out.exists() and pathlib.Path(atlas_path).exists() and out.samefile(atlas_path):
        raise AtlasError(f"{out}: is the atlas {atlas_path}; write the page to another file")
    doc = explorer_document(atlas_path, sweep=sweep, **budgets)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(file_html(doc, resources=INLINE, title=doc.title), encoding="utf-8")
    return out
