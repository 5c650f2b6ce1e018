"""What one node of the explorer shows, computed in Python (numpy; no Bokeh).

`node_columns` is the one function that builds a node's columns (map, equilibria, envelopes,
readout), for a stored node of an atlas (`SweepNodes.columns`, with the classifier's answers at its
grid points) and for a region the live app computed (`pendjax.explore.live.LiveRegions`). Per
shown grid point (β_r[i], r[j]) of a node:

- the *map label* (colour), its display code (`display_codes`): the `Label` of the stored outcome
  (`conventions.outcome_labels`) as an index of `DISPLAY` (INVALID, a point not computed, which a
  complete atlas has none of, is shown as UNDECIDED);
- the *classifier's* label and signed margin (rad/s, > 0 inside the region):
  `Lookup.classify(β_r[i], r[j], **node condition, group=sweep)`.

**Downsampling.** A node's map holds at most `MAX_NODE_CELLS` (128²) shown grid points and the
page at most `MAX_TOTAL_CELLS` (2²¹, 12 MB of map data before Bokeh's gzip) over all nodes of all
sweeps; above either, every k-th grid point along β_r and r is shown (the smallest k that fits,
`display_stride`). The readouts then refer to the shown points, which are stored grid points.
"""

from __future__ import annotations

import dataclasses
import html
import math

import numpy as np

from .. import conventions as cv
from ..atlas import clipped
from ..atlas.envelope_json import handling_envelopes
from ..atlas.envelopes import nodes as sweep_conditions, sweep_envelopes
from ..atlas.lookup import Lookup
from ..atlas.store import SweepData
from ..clipping import clipping_text
from ..conventions import EquilibriumKind, Label

MAX_NODE_CELLS = 128 * 128
"""Most grid points of one node's map shown at full resolution (beyond: every k-th point)."""

MAX_TOTAL_CELLS = 2 ** 21
"""Most shown grid points in one page, over all nodes of all sweeps (6 bytes each before gzip:
display code, classifier label, float32 margin; and the margin's float32 error bound and the
confident flag)."""

DISPLAY = (Label.STABLE, Label.UNSTABLE_REGION_EXISTS, Label.NO_STABLE_REGION, Label.UNDECIDED,
           Label.LIMIT_CYCLE)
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

EQ_KEYS = {EquilibriumKind.STABLE: "stable", EquilibriumKind.SADDLE: "saddle",
           EquilibriumKind.UNSTABLE: "unstable"}
"""Equilibrium kind → the key of its columns ("eq_x_<key>", "eq_y_<key>")."""

MAP_KEYS = ("image", "x", "y", "dw", "dh", "state", "c_label", "c_margin", "c_error", "c_confident")
"""The columns of a node that the map's source holds (one row: the node shown)."""


def display_codes(labels, exists) -> np.ndarray:
    """Display codes (uint8, indices of `DISPLAY`) of stored grid labels.

    `labels` (..., nβ, nr): attractor slots ≥ 0 or `Outcome` codes; `exists` (...): whether a
    stable equilibrium exists at each condition. The code of each point's `Label`
    (`conventions.outcome_labels`); INVALID (not computed) is shown as UNDECIDED.
    """
    label = cv.outcome_labels(labels, np.asarray(exists, bool)[..., None, None])
    codes = np.full(label.shape, DISPLAY.index(Label.UNDECIDED), np.uint8)
    for code, shown in enumerate(DISPLAY):
        codes[label == shown] = code
    return codes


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
    (2.29°)"); a parameter axis by its path ("tires.rear.mu = 0.8")."""
    if name not in cv.AXES:
        return f"{name} = {value:.4g}"
    axis = cv.AXES[name]
    if not math.isfinite(value):
        return f"{axis.symbol} = none"
    unit = "" if axis.units == "1" else f" {axis.units}"
    deg = f" ({math.degrees(value):.3g}°)" if axis.units == "rad" else ""
    return f"{axis.symbol} = {value:.4g}{unit}{deg}"


def float_list(a) -> list:
    """A float array as a flat list of Python floats (NaN kept: a gap in a Bokeh line; None
    would be drawn as 0)."""
    return [float(v) for v in np.asarray(a, float).ravel()]


# -- what one node shows ---------------------------------------------------------------------------


def node_columns(state: dict, codes, beta_r, r, *, equilibria, r_lo, r_hi, area: float,
                 counts: tuple[int, ...], delta_c: tuple[float, float] | None = None,
                 classified=None, clipping: str = "unknown", envelope=None,
                 handling=None) -> dict:
    """Everything one node's map and readout show, as one row of columns.

    **Arguments:** `state` (the JSON-able state of the node, `window.pendjaxExplorer.state()`;
    its "condition": the five axes, SI units); `codes` (nβ', nr') display codes at the shown
    points `beta_r`, `r` (rad, rad/s, uniform); `equilibria`: (β_r, r, kind) of the node's slots
    (rad, rad/s, `EquilibriumKind`; NaN slots and NONE left out); `r_lo`, `r_hi`: the envelope
    over the stored grid's β_r (rad/s); `area` (rad²/s); `counts` (stable, diverged, UNDECIDED,
    LIMIT_CYCLE grid points); `delta_c`: (δ_c, δ_c(−)) in rad where stored; `classified`: (labels,
    margins, errors, confident) of the classifier at the shown points (int8 `Label` codes,
    float32 rad/s, float32 rad/s, 0/1; each (nβ', nr')), or None (no classifier: the live app's
    map); `clipping`: where the window clips the node's stable set, in words (`clipping_words`);
    `envelope`: the node's stable-handling envelope (`pendjax.envelope.Envelope`), or None;
    `handling`: the hand-built Beal–Gerdes envelope of the same car at the node's condition (the
    rectangle of `pendjax.beal_gerdes.limits_envelope`), or None.

    **Returns:** the `MAP_KEYS` (one value each), "eq_x_<kind>" / "eq_y_<kind>" (lists),
    "r_lo", "r_hi" (lists), "hull_x", "hull_y" (the envelope's closed outline, rad and rad/s;
    empty lists where none), "bg_x", "bg_y" (the Beal–Gerdes rectangle's closed outline, likewise)
    and "readout" (HTML).
    """
    db, dr = beta_r[1] - beta_r[0], r[1] - r[0]
    labels, margins, errors, sure = classified if classified is not None else (np.zeros(0),) * 4
    out = {"image": np.ascontiguousarray(np.asarray(codes, np.uint8).T),
           "x": float(beta_r[0] - db / 2), "y": float(r[0] - dr / 2),
           "dw": float(db * len(beta_r)), "dh": float(dr * len(r)), "state": state,
           "c_label": np.asarray(labels, np.int8).ravel(),
           "c_margin": np.asarray(margins, np.float32).ravel(),
           "c_error": np.asarray(errors, np.float32).ravel(),
           "c_confident": np.asarray(sure, np.uint8).ravel()}
    eq_beta_r, eq_r, eq_kind = (np.asarray(a) for a in equilibria)
    ok = np.isfinite(eq_beta_r) & np.isfinite(eq_r)
    for kind, key in EQ_KEYS.items():
        sel = ok & (eq_kind == kind)
        out[f"eq_x_{key}"], out[f"eq_y_{key}"] = eq_beta_r[sel].tolist(), eq_r[sel].tolist()
    out["r_lo"], out["r_hi"] = float_list(r_lo), float_list(r_hi)
    for key, env in (("hull", envelope), ("bg", handling)):
        v = np.zeros((0, 2)) if env is None or env.empty else np.vstack([env.vertices, env.vertices[:1]])
        out[f"{key}_x"], out[f"{key}_y"] = float_list(v[:, 0]), float_list(v[:, 1])
    out["readout"] = summary_html(state["condition"], area, counts, eq_kind, delta_c, clipping)
    return out


def clipping_words(points, fraction, window, shape) -> str:
    """Where the window clips a node's stable set (its record per side of
    `pendjax.clipping.SIDES`; `window` ((β_r lo, hi), (r lo, hi)), `shape` the stored grid's),
    as the readout says it."""
    text = clipping_text(points, fraction, window, shape)
    if text == "none":
        return "window encloses the stable set"
    if text == "unknown":
        return "window clipping unknown"
    return f"⚠ stable set clipped by the window at {text}: area and r_lo/r_hi within the window"


def summary_html(cond: dict, area: float, counts: tuple[int, ...], eq_kind,
                 delta_c: tuple[float, float] | None, clipping: str = "unknown") -> str:
    """The readout of one condition: the condition (all five axes), the area (rad²/s), δ_c and
    δ_c(−) where given, the grid-point counts (stable, diverged, UNDECIDED, LIMIT_CYCLE), the
    equilibria and where the window clips the stable set (`clipping`, words)."""
    kinds = np.asarray(eq_kind)
    eqs = ", ".join(f"{int(np.count_nonzero(kinds == k))} {EQUILIBRIUM_MARKERS[k]['legend_label']}"
                    for k in EQ_KEYS)
    lines = [" · ".join(quantity(a, v) for a, v in cond.items()),
             f"area {area:.4g} rad²/s"]
    if delta_c is not None:
        pos, neg = delta_c
        lines[-1] += " · " + (quantity("delta", pos).replace("δ", "δ_c", 1) if math.isfinite(pos)
                              else "δ_c: none (no saddle-node)")
        if math.isfinite(neg):
            lines[-1] += " · " + quantity("delta", neg).replace("δ", "δ_c(−)", 1)
    n_stable, n_diverged, n_undecided, n_cycle = counts
    lines.append(f"grid points: {n_stable} stable, {n_diverged} diverged, "
                 f"{n_undecided} undecided, {n_cycle} limit cycle")
    lines.append(f"equilibria: {eqs}")
    lines.append(html.escape(clipping))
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
    units: str = ""
    """The units of a parameter axis, as stored (a condition axis: `conventions.AXES`')."""

    @property
    def unit(self) -> str:
        return cv.AXES[self.name].units if self.name in cv.AXES else self.units

    @property
    def title(self) -> str:
        symbols = " = ".join(cv.AXES[n].symbol if n in cv.AXES else n
                             for n in (self.name, *self.followers))
        return f"{symbols} [{self.unit}]"


class SweepNodes:
    """The nodes of one stored sweep as the explorer shows them.

    **Arguments:** `sweep` (a `SweepData`), `lookup` (a `Lookup` of the same file, for the
    classifier readout), `k` (show every k-th grid point), `envelope` (show each node's
    stable-handling envelope of at most this many half-planes, `sweep_envelopes`; None: none),
    `model` (the atlas's `RearSlipModel`: with `envelope`, each node's Beal–Gerdes envelope is
    shown beside it, `envelope_json.handling_envelopes`; None: not).
    """

    def __init__(self, sweep: SweepData, lookup: Lookup, k: int = 1, envelope: int | None = None,
                 model=None):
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
                   int(strides[self.dims.index(d)]), sweep.units(d)) for d in sweep.varying)
        self.beta_r_full = np.asarray(sweep.axis("beta_r"), float)
        self.beta_r, self.r = self.beta_r_full[::k], np.asarray(sweep.axis("r"), float)[::k]
        self.grid_shape = (self.beta_r_full.size, sweep.axis("r").size)
        flat = lambda name, tail: np.asarray(sweep.read(name)).reshape((self.size,) + tail)
        self.exists = flat("exists", ()).astype(bool)
        self.codes = display_codes(flat("labels", self.grid_shape)[:, ::k, ::k], self.exists)
        self.r_lo, self.r_hi = flat("r_lo", (self.grid_shape[0],)), flat("r_hi", (self.grid_shape[0],))
        self.area = flat("area", ())
        self.window = clipped.window(sweep)
        self.edges = (flat("edge_points", (4,)), flat("edge_fraction", (4,)))
        self.counts = np.stack([flat(f"n_{c}", ()) for c in ("stable", "diverged", "undecided",
                                                                    "limit_cycle")], -1)
        self.eq = [np.asarray(sweep.read(v)).reshape(self.size, -1)
                   for v in ("eq_beta_r", "eq_r", "eq_kind")]
        self.delta_c = None
        if "delta_c" in sweep.variables:
            full = lambda name: np.broadcast_to(np.expand_dims(
                np.asarray(sweep.read(name), float), self.dims.index("delta")), self.shape)
            self.delta_c = np.stack([full("delta_c").ravel(), full("delta_c_neg").ravel()], -1)
        self.sensitivity = sweep.sensitivity      # ∂r_hi/∂p (nodes, nβ, P), rad/s per unit of p
        self.d_r_hi = None if not self.sensitivity else flat(
            "d_r_hi", (self.grid_shape[0], len(self.sensitivity)))
        self._lookup = lookup
        self._conditions = sweep_conditions(sweep)
        self.envelopes = None if envelope is None else sweep_envelopes(sweep, envelope)
        self.handling = None if envelope is None or model is None else \
            [hand for _, hand in handling_envelopes(model, sweep)]

    def index(self, n: int) -> dict[str, int]:
        """Axis index of each condition dimension at flat node `n`."""
        return dict(zip(self.dims, map(int, np.unravel_index(n, self.shape))))

    def condition(self, n: int) -> dict[str, float]:
        """The condition values at flat node `n`, parameter axes first (SI units;
        `atlas.envelopes.nodes`)."""
        return dict(self._conditions[n])

    def nearest(self, cond: dict[str, float]) -> int:
        """The flat node whose value on each dimension is nearest to `cond`'s (a dimension
        `cond` does not give, such as a parameter axis at the nominal point: its first node)."""
        idx = [int(np.argmin(np.abs(self.values[d] - cond[d]))) if d in cond else 0
               for d in self.dims]
        return int(np.ravel_multi_index(idx, self.shape))

    def classified(self, n: int):
        """(labels, margins, errors, confident) of `Lookup.classify` at the shown grid points of
        node `n`."""
        b, r = np.meshgrid(self.beta_r, self.r, indexing="ij")
        cond = self.condition(n)
        params = {k: cond.pop(k) for k in list(cond) if k not in cv.AXES} or None
        answer = self._lookup.classify(b, r, group=self.name, params=params, **cond)
        return (np.asarray(answer.label, np.int8), np.asarray(answer.margin, np.float32),
                np.asarray(answer.error, np.float32), np.asarray(answer.confident, np.uint8))

    def state(self, n: int) -> dict:
        """The JSON-able description of node `n` (`window.pendjaxExplorer.state()`)."""
        return {"sweep": self.name, "node": n, "index": self.index(n), "condition": self.condition(n)}

    def columns(self, n: int) -> dict:
        """Everything node `n` shows (`node_columns`), and "delta_c" (δ_c, δ_c(−), rad, None where
        none), the area (and δ_c) along each slider's axis ("along_area_<axis>",
        "along_dc_<axis>") and, for a sweep with sensitivity datasets, "d_r_hi" (per parameter,
        ∂r_hi/∂p over the stored grid's β_r, rad/s per unit of p; None: NaN)."""
        delta_c = None if self.delta_c is None else tuple(map(float, self.delta_c[n]))
        out = node_columns(self.state(n), self.codes[n], self.beta_r, self.r,
                           equilibria=[e[n] for e in self.eq], r_lo=self.r_lo[n],
                           r_hi=self.r_hi[n], area=float(self.area[n]),
                           counts=tuple(map(int, self.counts[n])), delta_c=delta_c,
                           classified=self.classified(n),
                           clipping=clipping_words(self.edges[0][n], self.edges[1][n], self.window,
                                                   self.grid_shape),
                           envelope=None if self.envelopes is None else self.envelopes[n],
                           handling=None if self.handling is None else self.handling[n])
        out["delta_c"] = [None if delta_c is None or not math.isfinite(v) else v
                          for v in (delta_c or (math.nan, math.nan))]
        if self.d_r_hi is not None:
            out["d_r_hi"] = [float_list(self.d_r_hi[n, :, k]) for k in range(self.d_r_hi.shape[-1])]
        idx = self.index(n)
        for s in self.sliders:
            line = n + (np.arange(s.values.size) - idx[s.name]) * s.stride
            out[f"along_area_{s.name}"] = float_list(self.area[line])
            if self.delta_c is not None and s.name != "delta":  # δ_c does not depend on δ
                out[f"along_dc_{s.name}"] = float_list(self.delta_c[line, 0])
        return out

    def start(self) -> int:
        """The node shown first: the one nearest the paper's nominal point (a parameter axis at
        its first node)."""
        return self.nearest(dict(cv.NOMINAL))
