"""The atlas explorer's page: one self-contained HTML file (Bokeh, JavaScript callbacks) per atlas.

`write_explorer(atlas, out)` writes a page that opens offline from disk. For the sweep chosen in
its selector it shows one slider per varying condition axis (snapping to the stored nodes), the
(β_r, r) map of the stability labels of the grid points at the node, the r_lo / r_hi envelope, the
equilibria, a readout of the condition (area, δ_c where stored, grid-point counts including
UNDECIDED), and small plots of the area (and δ_c) along each slider's axis with the node marked.
Hovering or clicking the map reads the label and signed margin of the nearest shown grid point.

Everything the page shows is computed in Python (`pendjax.explore.nodes`) from the public reader
(`pendjax.atlas.store.open_atlas`) and the numpy classifier (`pendjax.atlas.lookup.Lookup`); the
JavaScript (`explorer.js`) only picks array entries by node and cell index, so the page cannot
disagree with the library. The default atlas (484 nodes of 64², 1.98·10⁶ points of
`nodes.MAX_TOTAL_CELLS`' 2²¹) is shown in full; larger ones are downsampled
(`nodes.display_stride`; the page says so).

**Testing hooks.** The page defines `window.pendjaxExplorer` with `digest()` (the map shown for
the selected sweep: `"<nβ>x<nr>:<FNV-1a 32-bit hex>"` over its display codes — 0 STABLE, 1
UNSTABLE_REGION_EXISTS, 2 NO_STABLE_REGION, 3 UNDECIDED, 4 LIMIT_CYCLE — one byte per shown point, β_r-major,
i.e. in the order [i, j]), `state()` (the node shown: sweep, flat node index, axis indices and
condition) and `readout()` (the text of the hover/click readout).

Every text from the file is shown as text (`figures`: `html_div`, `css_name`).
"""

from __future__ import annotations

import html
import math
import pathlib

from .._outputs import atomic_write, same_file
from ..atlas.errors import AtlasError, SpecError
from ..atlas.lookup import Lookup
from ..atlas.spec import read_toml
from ..atlas.store import open_atlas
from ..atlas.tire_files import stored_spec
from .figures import (along_figure, css_name, html_div, js, map_figure, sensitivity_figure,
                      store_data)
from .nodes import MAX_NODE_CELLS, MAX_TOTAL_CELLS, Slider, SweepNodes, display_stride


def _slider(s: Slider, value: int, css: str):
    """A Bokeh slider over the node indices of `s`, showing the node's value with its unit."""
    from bokeh.models import CustomJSTickFormatter, Slider as BokehSlider

    unit = "" if s.unit in ("1", "unknown") else " " + s.unit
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
    store = ColumnDataSource(store_data([nodes.columns(n) for n in range(nodes.size)]))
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
    sliders = [_slider(s, index[s.name], f"pendjax-slider-{css}-{css_name(s.name)}")
               for s in nodes.sliders]
    summary = html_div(first["readout"], width=420, css_classes=[f"pendjax-summary-{css}"])
    alongs = [along_figure(s, first, index[s.name]) for s in nodes.sliders]
    for q, (_, a) in enumerate(alongs):
        a["q"] = q
    sens_fig, sens = (None, None) if nodes.d_r_hi is None else sensitivity_figure(
        nodes.beta_r_full, first, nodes.sensitivity)
    args = view.node_args(store, summary, along=[a for _, a in alongs], sliders=sliders,
                          strides=[s.stride for s in nodes.sliders], sens=sens)
    callback = js("pjx_show(s)", s=args)
    for slider in sliders:
        slider.js_on_change("value", callback)
    controls = column(*sliders, summary, *(f for f, _ in alongs))
    beside = [] if sens_fig is None else [sens_fig]   # ∂r_hi/∂p beside the label map
    panel = column(header, row(column(view.figure, view.readout), *beside, controls))
    return panel, view.view


def _title(spec_text: str) -> str:
    """The `title` of an atlas's stored spec ("" if none or unreadable)."""
    try:
        return str(read_toml(spec_text).get("title", ""))
    except SpecError:  # bad TOML, nested too deeply, an integer too long
        return ""


def explorer_document(atlas_path, *, sweep: str | None = None,
                      max_node_cells: int = MAX_NODE_CELLS, max_total_cells: int = MAX_TOTAL_CELLS,
                      envelope: int | None = None):
    """The Bokeh `Document` of the explorer of an atlas file (see the module docstring).

    `sweep`: the sweep shown first (default: the first); `envelope`: show each node's
    stable-handling envelope of at most this many half-planes, and beside it the Beal–Gerdes
    envelope of the atlas's model (its stored spec) at the node's condition (computed here: about
    a second per node on a 64² grid; None: neither). Raises `AtlasError` for a missing, foreign,
    damaged or incomplete file, an unknown sweep, or (with `envelope`) a .tir file the stored spec
    names that changed since the build.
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
        model = None if envelope is None else stored_spec(atlas, path).model()  # its .tir checked
        nodes = [SweepNodes(g, lookup, k, envelope, model) for g in groups]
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
                     "inside the stable region) of a grid point, with the margin's error bound "
                     "and whether the label is confident or flagged, as <code>pendjax atlas "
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

    `budgets`: `max_node_cells`, `max_total_cells`, `envelope` (see `explorer_document`). Raises
    `AtlasError` as `explorer_document` does, and where `out_path` is the atlas file itself (by any name: a
    link to it counts), which the page would replace.
    """
    from bokeh.embed import file_html
    from bokeh.resources import INLINE

    out = pathlib.Path(out_path)
    if same_file(out, atlas_path):
        raise AtlasError(f"{out}: is the atlas {atlas_path}; write the page to another file")
    doc = explorer_document(atlas_path, sweep=sweep, **budgets)
    out.parent.mkdir(parents=True, exist_ok=True)
    page = file_html(doc, resources=INLINE, title=doc.title)
    atomic_write(out, lambda tmp: pathlib.Path(tmp).write_text(page, encoding="utf-8"))
    return out
