"""The explorer's live mode: a Bokeh server app that computes the stable region at any condition.

`LiveSource(path)` reads what to explore: a TOML spec, or an atlas (its stored spec, and its nodes
to show beside the live region). `serve(source, ...)` runs the app on 127.0.0.1 (loopback only,
unless another `host` is given): per sweep of the spec, one continuous slider per varying axis
over the sweep's range (a parameter axis too: its value is set into the model as a 0-d array,
so its moves share one compiled program); each move computes `pendjax.stable_region` at that condition on a small
grid (`LIVE_GRID`² points over the spec's window, with the spec's numerics) and shows it with the
figures of `pendjax.explore.figures`, beside the nearest stored node when an atlas is given.

The conditions are traced, so the region program is compiled once (at start, after a line on
stderr saying so and before the URL is printed) and every move reuses it; the first map, the same
for every page, is computed then too, so a page request builds widgets only and never waits for a
region. The computations run one at a time on a worker thread; a move made while one runs is
computed next (the latest only), so the page never queues stale work.

An atlas's stored spec names its .tir files relative to the atlas: they are read again, and
refused unless their SHA-256 is the one the atlas recorded (its `tire_files` attribute), so the
live map never shows another car than the stored nodes.

Each computed region becomes the columns of one node (`nodes.node_columns`, as a stored node's)
in a one-row store; the server replacing it makes the page copy it into the map with the page's
own JavaScript (`pjx_node`), so a node is put on screen by one piece of code in both modes.

The page's `window.pendjaxExplorer.state()` gives the live map's condition and `seq`, the number
of regions computed in the session, and its `digest()` the live map's (see `pendjax.explore.page`).
"""

from __future__ import annotations

import concurrent.futures
import functools
import html
import pathlib
import socket
import sys
import time

import numpy as np

from .. import conventions as cv
from ..atlas.errors import AtlasError
from ..atlas.lookup import Lookup
from ..atlas.spec import AtlasSpec, load_spec
from ..atlas.store import open_atlas
from ..atlas.tire_files import stored_spec
from ..envelope import DEFAULT_K
from .figures import css_name, html_div, js, map_figure, store_data
from .nodes import SweepNodes, clipping_words, display_codes, node_columns

LIVE_GRID = 48
"""Grid points per axis of the live region (48² answers a move in well under a second)."""

LOOPBACK = ("127.0.0.1", "localhost", "::1")


class LiveSource:
    """What the live app explores: `spec` (an `AtlasSpec`: model, sweeps, window, numerics) and
    `nodes` (sweep name → `SweepNodes` of the atlas; empty for a spec).

    `path`: an atlas file (HDF5) or a TOML spec. Raises `AtlasError` / `SpecError` for a missing,
    unreadable or invalid file.
    """

    def __init__(self, path):
        import h5py

        self.path = pathlib.Path(path)
        if not self.path.exists():
            raise AtlasError(f"{self.path}: no such file")
        self.nodes: dict[str, SweepNodes] = {}
        if h5py.is_hdf5(self.path):
            lookup = Lookup.open(self.path)
            with open_atlas(self.path) as atlas:
                self.spec: AtlasSpec = stored_spec(atlas, self.path)
                self.nodes = {name: SweepNodes(atlas[name], lookup) for name in atlas.sweeps}
        else:
            self.spec = load_spec(self.path)


def initial_condition(sweep) -> dict[str, float]:
    """The condition first shown for a spec's `Sweep`: each axis at its value nearest nominal, a
    parameter axis at its first value (it has no nominal; ties follow their leaders)."""
    out = {d: float(v[np.argmin(np.abs(v - cv.NOMINAL[d]))] if d in cv.NOMINAL else v[0])
           for d, v in sweep.values.items()}
    out.update({f: out[lead] for f, lead in sweep.ties.items()})
    return out


class LiveRegions:
    """The regions of the live map: `pendjax.stable_region` of the spec's model with its numerics
    on an `n` × `n` grid over its window; `columns(cond, state)` is the node the map shows."""

    def __init__(self, spec: AtlasSpec, n: int = LIVE_GRID):
        from ..grid import StateGrid

        self.spec, self.model = spec, spec.model()
        window = spec.grid.window
        self.grid = StateGrid((*window.beta_r, n), (*window.r, n))
        self.beta_r, self.r = (np.asarray(a, float) for a in self.grid.axes())

    def units(self, path: str) -> str:
        """The units of the model parameter `path` (`parampath.parameter_axis`)."""
        from ..parampath import parameter_axis

        return parameter_axis(self.model, path).units

    def car(self, cond: dict):
        """The spec's model with the parameter axes of `cond` (its dotted keys) set, as 0-d
        arrays: every value runs the same compiled programs."""
        import jax.numpy as jnp

        from ..parampath import set_parameters

        dtype = jnp.dtype(self.spec.numerics.dtype)
        params = {k: jnp.asarray(v, dtype) for k, v in cond.items() if "." in k}
        return set_parameters(self.model, params) if params else self.model

    def region(self, cond: dict):
        """The `Region` at `cond` (the five axes, SI units, and the sweep's parameter axes)."""
        import jax.numpy as jnp

        from ..params import Condition
        from ..region import stable_region

        dtype = jnp.dtype(self.spec.numerics.dtype)
        condition = Condition(**{k: jnp.asarray(cond[k], dtype) for k in cv.CONDITION_NAMES})
        return stable_region(self.car(cond), condition, self.grid, options=self.spec.numerics.region)

    def columns(self, cond: dict, state: dict) -> dict:
        """The live map's node at `cond` (`nodes.node_columns`, with the region's inscribed
        envelope and the Beal–Gerdes one of the model at `cond`; `state`: the JSON-able state
        shown with it, to which the condition and the seconds the computation took, "seconds",
        are added)."""
        from ..beal_gerdes import handling_envelope
        from ..params import Condition

        start = time.perf_counter()
        reg = self.region(cond)
        eq = reg.equilibria
        kind = np.where(np.asarray(eq.valid), np.asarray(eq.kind), int(cv.EquilibriumKind.NONE))
        points = np.asarray(eq.points)
        exists = bool(np.any(kind == cv.EquilibriumKind.STABLE))
        codes = display_codes(np.asarray(reg.labels), exists)
        try:
            handling = handling_envelope(self.car(cond), Condition(
                **{k: cond[k] for k in cv.CONDITION_NAMES}))
        except ValueError:  # the rear tire has no force peak: no Beal–Gerdes rectangle
            handling = None
        state = {**state, "condition": cond, "seconds": time.perf_counter() - start}
        return node_columns(state, codes, self.beta_r, self.r, envelope=reg.envelope(DEFAULT_K),
                            handling=handling,
                            equilibria=(points[:, 0], points[:, 1], kind), r_lo=reg.summary.r_lo,
                            r_hi=reg.summary.r_hi, area=float(reg.summary.area),
                            counts=tuple(map(int, reg.summary.counts)),
                            clipping=clipping_words(reg.summary.edge_points,
                                                    reg.summary.edge_fraction, self.grid.window,
                                                    self.grid.shape))


class Session:
    """One browser session of the app: its widgets, and the latest-wins computation queue.

    `sweep`: the sweep shown first; `first`: the live map's node at its `initial_condition`
    (`LiveRegions.columns`, computed once by `make_server`: a page request computes no region).
    A node is shown by putting it into a one-row store (`live_store`, `stored_store`), which
    the page copies into the map (`pjx_node`)."""

    def __init__(self, doc, source: LiveSource, regions: LiveRegions, executor, sweep: str,
                 first: dict):
        from bokeh.layouts import column, row
        from bokeh.models import Select

        self.doc, self.source, self.regions, self.executor = doc, source, regions, executor
        self.busy, self.pending, self.seq = False, None, 0
        names = [s.name for s in source.spec.sweeps]
        self.select = Select(title="sweep", value=sweep, options=names, width=300,
                             css_classes=["pendjax-sweep"])
        self.sliders = column()
        self.status = html_div("", width=330, css_classes=["pendjax-status"])
        n = len(regions.beta_r)
        live = map_figure(regions.beta_r, regions.r, first, f"live: stable_region on {n} × {n}",
                          envelope_beta=regions.beta_r, width=600, css="pendjax-map-live")
        summary = html_div(first["readout"], width=330)
        self.live_store = one_row_store(doc, live, first, summary)
        views = {"live": live.view}
        panels = [column(live.figure, live.readout)]
        controls = [self.select, self.sliders, self.status, summary]
        self.stored_store = None
        if source.nodes:
            nodes = source.nodes[self.select.value]
            cols = nodes.columns(nodes.nearest(first["state"]["condition"]))
            stored = map_figure(nodes.beta_r, nodes.r, cols, "nearest stored node",
                                envelope_beta=nodes.beta_r_full, width=400,
                                css="pendjax-map-stored", legend=False)
            stored_summary = html_div(cols["readout"], width=330)
            self.stored_store = one_row_store(doc, stored, cols, stored_summary)
            views["stored"] = stored.view
            panels.append(column(stored.figure, stored.readout))
            controls += [html_div("<b>nearest stored node</b>"), stored_summary]
        self.select.on_change("value", lambda attr, old, new: self._sweep(new))
        doc.add_root(column(html_div("<h2>pendjax live explorer</h2>"), row(column(*controls), *panels)))
        doc.js_on_event("document_ready", js("pjx_api(views, () => 'live')", views=views))
        doc.title = f"pendjax live explorer: {source.path.name}"
        self._sweep(self.select.value, first)

    def _sweep(self, name: str, first: dict | None = None) -> None:
        """Show sweep `name`: its sliders, at the condition nearest nominal."""
        from bokeh.models import Slider

        sweep = self.source.spec.sweep(name)
        cond = initial_condition(sweep)
        sliders = []
        for d in sweep.varying:
            values = sweep.values[d]
            followers = [f for f, lead in sweep.ties.items() if lead == d]
            title = " = ".join(cv.AXES[a].symbol if a in cv.AXES else a for a in (d, *followers))
            title += f" [{cv.AXES[d].units if d in cv.AXES else self.regions.units(d)}]"
            s = Slider(start=float(values.min()), end=float(values.max()), value=cond[d],
                       step=float(values.max() - values.min()) / 100, title=title, format="0.[0000]",
                       width=300, css_classes=[f"pendjax-slider-live-{css_name(d)}"])
            s.on_change("value_throttled", lambda attr, old, new: self.request())
            sliders.append(s)
        self.sliders.children = sliders
        self.sweep = sweep
        if first is None:
            self.request()
        else:
            self._computed(first["state"])

    def condition(self) -> dict:
        """The five condition values the sliders (and the sweep's fixed and tied axes) give."""
        cond = {d: float(v[0]) for d, v in self.sweep.values.items()}
        for s, d in zip(self.sliders.children, self.sweep.varying):
            cond[d] = float(s.value)
        cond.update({f: cond[lead] for f, lead in self.sweep.ties.items()})
        return cond

    def request(self) -> None:
        """Compute the region at the sliders' condition (after the one running, if any)."""
        self.pending = self.condition()
        if not self.busy:
            self._submit()

    def _submit(self) -> None:
        cond, self.pending, self.busy = self.pending, None, True
        self.seq += 1
        self.status.text = "computing…"
        state = {"sweep": self.sweep.name, "seq": self.seq}
        future = self.executor.submit(self.regions.columns, cond, state)
        future.add_done_callback(lambda f: self.doc.add_next_tick_callback(functools.partial(self._done, f)))

    def _done(self, future) -> None:
        self.busy = False
        try:
            self._apply_columns(future.result())
        except Exception as err:  # shown on the page: the server keeps serving
            self.status.text = html.escape(f"error: {type(err).__name__}: {err}")
        if self.pending is not None:
            self._submit()

    def _apply_columns(self, columns: dict) -> None:
        """Show the live node `columns` and the stored node nearest its condition."""
        self.live_store.data = store_data([columns])
        self._computed(columns["state"])
        if self.stored_store is not None:
            nodes = self.source.nodes[self.sweep.name]
            nearest = nodes.columns(nodes.nearest(columns["state"]["condition"]))
            self.stored_store.data = store_data([nearest])

    def _computed(self, state: dict) -> None:
        """Say which region the live map shows (`state`: its node's) and how long it took."""
        self.status.text = (f"region {state['seq']} computed in {state['seconds']:.2f} s "
                            f"({len(self.regions.beta_r)}² grid points)")


def one_row_store(doc, view, columns: dict, summary):
    """The one-row store of a map `view` (a `MapView`), holding the node `columns`: a node put
    into it later is copied into the map and into `summary` (its `Div`) by the page. A root of
    `doc`, so the server sends the page each node put into it."""
    from bokeh.models import ColumnDataSource

    store = ColumnDataSource(store_data([columns]))
    store.js_on_change("data", js("pjx_node(s, 0)", s=view.node_args(store, summary)))
    doc.add_root(store)
    return store


def _free_port(host: str) -> int:
    with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def make_server(source: LiveSource, *, host: str = "127.0.0.1", port: int = 0,
                grid: int = LIVE_GRID, sweep: str | None = None, log=None):
    """The Bokeh `Server` of the live app (not started), with its region program compiled and
    the first map computed.

    `host`: the address to bind (loopback by default; another address exposes the app to the
    network); `port`: 0 picks a free one; `grid`: points per axis of the live region; `sweep`:
    the sweep shown first; `log`: called with one line before the compile (which takes a minute
    or more without a warm compile cache). Raises `OSError` where the address cannot be bound
    (before the compile), `AtlasError` for an unknown sweep.
    """
    from bokeh.application import Application
    from bokeh.application.handlers.function import FunctionHandler
    from bokeh.server.server import Server

    names = [s.name for s in source.spec.sweeps]
    if sweep is not None and sweep not in names:
        raise AtlasError(f"{source.path}: no sweep {sweep!r}; it has {', '.join(names)}")
    sweep = sweep or names[0]
    regions = LiveRegions(source.spec, grid)
    executor = concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="pendjax-live")
    port = port or _free_port(host)
    origins = {f"{h}:{port}" for h in ("localhost", "127.0.0.1", host)}
    if host not in LOOPBACK:
        origins |= {f"{socket.gethostname()}:{port}", f"{socket.getfqdn()}:{port}"}
    first: dict = {}  # the first map of every page, computed below (before any page is served)
    app = Application(FunctionHandler(
        lambda doc: Session(doc, source, regions, executor, sweep, first)))
    server = Server({"/": app}, address=host, port=port, allow_websocket_origin=sorted(origins))
    if log is not None:
        log(f"pendjax: compiling the live explorer's region program ({grid} × {grid} grid; a "
            "minute or more on a first run, seconds once the compile cache holds it)…")
    first.update(regions.columns(initial_condition(source.spec.sweep(sweep)),
                                {"sweep": sweep, "seq": 0}))
    return server


def serve(source: LiveSource, **kwargs) -> None:
    """Run the live app until interrupted (see `make_server`); prints its URL."""
    host = kwargs.get("host", "127.0.0.1")
    if host not in LOOPBACK:
        print(f"pendjax: warning: binding {host}: the live explorer is reachable from other "
              "machines, and anyone who reaches it can run computations here", file=sys.stderr)
    start = time.perf_counter()
    server = make_server(source, **kwargs, log=lambda line: print(line, file=sys.stderr, flush=True))
    shown = f"[{host}]" if ":" in host else host
    print(f"pendjax: live explorer of {source.path} at http://{shown}:{server.port}/ "
          f"(ready in {time.perf_counter() - start:.1f} s; Ctrl-C stops it)", flush=True)
    server.start()
    server.io_loop.start()
