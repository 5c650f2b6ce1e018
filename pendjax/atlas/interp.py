"""The atlas classifier's one algorithm, written once against an array namespace `xp`.

`evaluate(xp, meta, data, ...)` runs unchanged with `xp` = `NUMPY` or the jax.numpy namespace that
`pendjax.atlas.query` builds with `namespace` and jits; `pendjax.atlas.scalar` writes the same
steps out in plain Python for one query of Python numbers (the microsecond path of
`pendjax.atlas.lookup`). This module imports numpy only, never JAX.

**What a node holds.** `load` lays the surfaces of a sweep out as one row per (condition, β_r
column) node with everything a query needs from it (`FIELDS`; stored field-major: the fastest
gather on numpy and XLA:CPU alike is one per field):
`exists` (0/1), `undecided` (the column's UNDECIDED grid points; all n_r of them where the column
holds more stable intervals than the file stores, since the others are unknown), and per stable
interval k < K (K: the most any column of the sweep holds, ≤ the file's `interval` dimension) its
presence v_k (0/1) and bounds v_k·lo_k, v_k·hi_k (rad/s; 0 where absent). A file older than
version 3 gives each column its envelope [r_lo, r_hi] as the one interval.

**The algorithm** (per query; docs/model.md §5 for the labels):
1. Each condition axis that varies in the sweep and β_r is located (its cell i with
   a_i ≤ x < a_{i+1}, exact: a floor guess corrected by comparisons, on a uniform axis
   directly, on another through a table of buckets half its smallest spacing wide; bisection
   where that table would be too long) with the fraction t ∈ [0, 1] inside it.
2. The node rows are interpolated piecewise linearly on the Kuhn triangulation of the cell: with
   the d fractions sorted descending, s_0 ≥ … ≥ s_{d−1} (by a sorting network, elementwise; the
   order of equal fractions does not matter: the vertex between them weighs 0), the simplex
   holding the query has the d+1 vertices v_0 = the cell's lower corner and
   v_p = v_{p−1} + one step along the axis of s_{p−1}, with weights 1 − s_0, s_0 − s_1, …,
   s_{d−1} (≥ 0, summing to 1). So a query reads d+1 rows (d = varying axes + 1), not the 2^d
   corners of a multilinear cell; the interpolant is continuous, exact at the nodes and for any
   field linear in the axes. Each field F gets F̄ = Σ_p w_p F(v_p): `E` (exists), `ν`
   (undecided points), `W_k`, `L_k`, `H_k`.
3. **Intervals** are matched by order: interval k of the query is interval k of each vertex's
   column, a vertex without one contributing nothing. It is *present* where its weight
   W_k ≥ 1/2 (the column's edge in β_r or in a condition falls half-way between nodes, like a
   nearest-node rule: no interval is made from a minority of vertices), with the bounds
   renormalised by that weight, lo_k = L_k/W_k, hi_k = H_k/W_k. Where the vertices disagree on
   the number of intervals (0 < W_k < W_0 for some k ≥ 1; never at a node) the interval count
   changes inside the cell and the matching is not to be trusted: states between lo_0 and the
   highest hi_k of any interval with W_k > 0 are *contested*.
4. `margin = max_k min(r − lo_k, hi_k − r)` over the present intervals (rad/s of yaw rate: > 0
   inside an interval, the distance to its nearer edge; < 0 outside, minus the distance to the
   nearest edge of any interval); −∞ where none is present.
5. `label`:
   - `STABLE` where r lies in a present interval (margin ≥ 0) and is not contested;
   - else, where `E ≥ 1/2`, `UNDECIDED` (margin NaN) when the stored data cannot tell: r is
     contested, or the column's undecided points may cover r: r within ν·Δr of an interval edge
     (UNDECIDED points lie next to the stable region's edge, which may then lie that far out;
     Δr the grid's r step), or more than `UNDECIDED_SHARE` of the column undecided, or no
     interval present and ν ≥ 1/2 (a column without a stable point holding undecided ones).
     STABLE answers come from converged grid points and stay STABLE;
   - else `UNSTABLE_REGION_EXISTS` where `E ≥ 1/2`, else `NO_STABLE_REGION` (existence comes
     from the equilibria, which do not depend on the integration horizon). A present interval
     implies `E ≥ 1/2` (a stable column implies `exists`).
   `undecided = ν/n_r` (the interpolated share of the column's grid points left UNDECIDED) is
   returned with every answer (`Assessment`).
6. `INVALID` (margin NaN) for a NaN input, and with `out_of_range="nan"` for a query outside the
   sweep's axes.

At the atlas's own nodes every weight is exactly 0 or 1, so stored values are reproduced bit for
bit. numpy, the scalar path and JAX run the same float64 operations in the same order (XLA's
fused multiply-adds are kept apart: `namespace`'s `rounded`), so they give the same labels and
margins bit for bit, on region edges too (`pendjax.atlas.query` says how it keeps float64
without x64).

**Axes.** An axis with one value in the sweep is fixed: a query must equal it (relative tolerance
`TOL`), or omit it. A tied axis (`slip_r = "slip_f"` in the spec) must equal its leader, or be
omitted. β_r must lie on the grid's β_r axis and r in the analysis window. `out_of_range`:
- `"error"` (default): a query outside raises `OutOfRange` (a `ValueError`) naming the argument,
  its value and the sweep's axes.
- `"clip"`: condition axes and β_r are clamped to their ranges (a fixed axis takes its value, a
  tied axis its leader's); r is never clamped: outside the window the margin is simply negative,
  as the stable region is restricted to the window (docs/model.md §5).
- `"nan"`: such queries get `INVALID` and a NaN margin.
Values within `TOL` of an axis end are clamped onto it in every mode. Every answer says where it
was computed (`_Answered`: the sweep, the condition used, the arguments clipped, the omitted axes
taken at the nominal value). Where the sweep is chosen by coverage (`choose`), an omitted axis
that a sweep varies is taken at the atlas's nominal value, so that a query inside a sweep that
varies its conditions is answered there, not clipped onto another.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import types
from typing import Any, NamedTuple

import numpy as np

from .. import _display
from .. import conventions as cv
from .._validate import real
from ..conventions import CONDITION_NAMES, Label

_AXIS_SET = frozenset(CONDITION_NAMES)

OUT_OF_RANGE = ("error", "clip", "nan")

TOL = 1e-6
"""Relative tolerance (of max(1, |axis end|)) for matching a fixed axis or an axis end."""

UNDECIDED_SHARE = 0.1
"""A query outside the stable intervals is UNDECIDED where more than this share of its column's
grid points (interpolated) is UNDECIDED."""

CONTESTED = 1e-12
"""Weight below which vertices count as agreeing on an interval (rounding of exact 0/1 sums)."""

_STABLE, _UNSTABLE, _NONE, _UNDECIDED, _INVALID = (int(v) for v in (
    Label.STABLE, Label.UNSTABLE_REGION_EXISTS, Label.NO_STABLE_REGION, Label.UNDECIDED,
    Label.INVALID))

FIELDS = ("exists", "undecided")
"""The first fields of a node row; interval k adds (v_k, v_k·lo_k, v_k·hi_k) after them."""


class _Answered:
    """Where an answer of `Classification`/`Assessment` was computed: `sweep` (the name of the
    sweep that answered), `condition` (condition axis → the value(s) the answer was computed at,
    SI units: a float per axis for a query of Python numbers, else arrays of the queries' shape;
    NaN where INVALID), `clipped` (the given arguments moved onto the sweep for some query, with
    `out_of_range="clip"`: clamped into an axis's range, or a fixed or tied axis replaced by the
    sweep's value; `moved` says per query: argument → bool or bool array) and `nominal` (the
    omitted axes that the sweep varies, taken at the atlas's nominal value; only where the sweep
    was chosen by coverage). None / () / {} for an answer rebuilt by JAX (under `jit`, where the
    caller named the sweep) or by `_replace`."""

    _where = None  # (meta, beta_r, the condition arguments as evaluated, the nominal ones)

    @property
    def sweep(self) -> str | None:
        return None if self._where is None else self._where[0].name

    @property
    def condition(self) -> dict | None:
        return None if self._where is None else _used(self)[0]

    @property
    def clipped(self) -> tuple[str, ...]:
        return tuple(k for k, mask in self.moved.items() if np.any(mask))

    @property
    def moved(self) -> dict:
        return {} if self._where is None else _used(self)[1]

    @property
    def nominal(self) -> tuple[str, ...]:
        return () if self._where is None else self._where[3]

    def where(self) -> str:
        """Where the answer of one query was computed, in words: "sweep 'full' at delta 0.02
        rad, vx 22 m/s, slip_f 0 (nominal), ...", then "; clipped onto it: vx 45 → 40 m/s" for
        the arguments moved (SI units); "" for an answer that does not know."""
        if self._where is None:
            return ""
        if np.ndim(self.label):
            raise ValueError("where() describes one query; a batch has condition and moved")
        meta, beta_r, cond, nominal = self._where
        given = dict(zip(CONDITION_NAMES, cond)) if isinstance(cond, tuple) else cond
        condition, moved = _used(self)
        unit = lambda name: "" if cv.AXES[name].units == "1" else f" {cv.AXES[name].units}"
        at = [f"{k} {v:.6g}{unit(k)}" + (" (nominal)" if k in nominal else "")
              for k, v in condition.items()]
        b0, b1 = meta.beta_r[0], meta.beta_r[-1]
        used = {**condition, "beta_r": min(max(float(beta_r), b0), b1)}
        clipped = [f"{k} {float(given.get(k, beta_r)):.6g} → {used[k]:.6g}{unit(k)}"
                   for k, mask in moved.items() if mask]
        text = f"sweep {meta.name!r} at {', '.join(at)}"
        return text + (f"; clipped onto it: {', '.join(clipped)}" if clipped else "")

    def _where_text(self) -> str:
        """"; sweep 'vx', clipped vx" (or "") for the repr."""
        if self.sweep is None:
            return ""
        text = f"; sweep {self.sweep!r}"
        for name, names in (("clipped", self.clipped), ("nominal", self.nominal)):
            text += f", {name} {' '.join(names)}" if names else ""
        return text


def answered(answer, where: tuple):
    """`answer` (a `Classification` or `Assessment`) with where it was computed: `where` =
    (sweep `meta`, the query's `beta_r`, its condition arguments as evaluated: a dict, None where
    omitted, or a tuple in `CONDITION_NAMES` order for a scalar query; the axes of them taken at
    the nominal value). Cheap (one attribute): `condition` and `moved` are worked out when read."""
    answer._where = where
    return answer


def _used(answer) -> tuple[dict, dict]:
    """(condition, moved) of an answer, cached on it (see `_Answered`)."""
    cached = answer.__dict__.get("_used")
    if cached is None:
        meta, beta_r, cond, _ = answer._where
        if isinstance(cond, tuple):  # a scalar query's values, in `CONDITION_NAMES` order
            cond = dict(zip(CONDITION_NAMES, cond))
        cached = answer.__dict__["_used"] = used_condition(meta, beta_r, cond, answer.label)
    return cached


def used_condition(meta: SweepMeta, beta_r, cond: dict, label) -> tuple[dict, dict]:
    """(condition axis → value(s) the classifier used, SI; argument → where it was moved onto
    the sweep) of queries (β_r and the condition arguments `cond`, None: omitted) answered
    with `label` from `meta`: a varying axis clamped to its range, a fixed axis its value, a
    tied axis its leader's; NaN where the label is INVALID. An argument is moved where it lies
    beyond the tolerance (`TOL`) of the sweep's range or value; floats and bools for a scalar
    `label`, else arrays of its shape."""
    shape = np.shape(label)
    out = (lambda x: x.item()) if not shape else (lambda x: x)
    invalid = np.asarray(label) == _INVALID
    ties = dict(meta.ties)
    given = {k: np.asarray(v, np.float64) for k, v in cond.items() if v is not None}
    used, moved = {}, {}
    (b_lo, b_hi) = meta.state_limits[0]
    b = np.asarray(beta_r, np.float64)
    far = {"beta_r": (b, (b < b_lo) | (b > b_hi))}
    for name in CONDITION_NAMES:
        lead = ties.get(name, name)
        if lead in meta.dims:
            a = meta.axes[meta.dims.index(lead)]
            value = np.clip(given[lead], a[0], a[-1])
        else:
            value = np.float64(dict(meta.fixed)[lead])
        used[name] = out(np.where(invalid, np.nan, np.broadcast_to(value, shape)))
        x = given.get(name)
        if x is None:
            continue
        if name in meta.dims:
            lo, hi = meta.limits[meta.dims.index(name)]
            far[name] = x, (x < lo) | (x > hi)
        else:
            first, last = meta.span(name)
            target = given[lead] if lead in meta.dims else first
            far[name] = x, np.abs(x - target) > TOL * max(1.0, abs(first), abs(last))
    for name, (x, beyond) in far.items():
        moved[name] = out(np.broadcast_to(np.isfinite(x) & beyond & ~invalid, shape))
    return used, moved


class _Labels(NamedTuple):
    label: Any
    margin: Any


class Classification(_Labels, _Answered):
    """`label` (int8 codes of `Label`; a `Label` for a scalar query) and `margin` (rad/s: the
    signed yaw-rate distance to the nearest edge of a stable interval at that β_r, > 0 inside;
    −inf where no column is stable; NaN where UNDECIDED or INVALID); a tuple of those two. The
    answers of `classify` also say where they were computed: `sweep`, `condition`, `clipped`
    and `nominal` (see `_Answered`).

    Its repr names the label and gives the margin's unit (`Classification(STABLE, margin +0.123
    rad/s; sweep 'vx')`; for arrays, the count of each label and the margins' range); `names()`
    gives the label names."""

    def names(self):
        """The label names: a `str` for a scalar query, else an object array of `str` of the
        queries' shape (`Label[name]` maps a name back to its `Label`)."""
        return _display.names(self.label, Label)

    def counts(self) -> dict[str, int]:
        """Label name → number of queries with it (labels that do not occur left out)."""
        return _display.code_counts(self.label, Label)

    def __repr__(self) -> str:
        text = _display.classification("Classification", self.label, self.margin)
        return text[:-1] + self._where_text() + ")"


class _Assessed(NamedTuple):
    label: Any
    margin: Any
    undecided: Any


class Assessment(_Assessed, _Answered):
    """A `Classification` with `undecided`: the interpolated share (0..1) of the query's column
    grid points left UNDECIDED in the atlas (NaN where INVALID); where it was computed, a
    readable repr and `names()` as `Classification`'s."""

    def names(self):
        """The label names, as `Classification.names`."""
        return _display.names(self.label, Label)

    def counts(self) -> dict[str, int]:
        """Label name → number of queries with it, as `Classification.counts`."""
        return _display.code_counts(self.label, Label)

    def __repr__(self) -> str:
        text = _display.classification("Assessment", self.label, self.margin, self.undecided)
        return text[:-1] + self._where_text() + ")"


@dataclasses.dataclass(frozen=True, eq=False)
class SweepMeta:
    """Static description of one sweep group (hashed by identity: a cheap jit static argument).

    - `dims`: the varying condition axes, storage order; `axes`: their values; `strides`: their
      strides in the node rows (β_r's is 1); `limits`: their (lo, hi) widened by the tolerance.
    - `fixed`: axis → value of the axes with one value; `ties`: follower → leader.
    - `beta_r`: the grid's β_r axis; `r_window`: (lo, hi) of the grid's r axis; `n_r`: its points.
    - `intervals`: K, the stable intervals per node row.
    - `steps`: per varying axis, 1 / the width of the buckets of its cell guess (its spacing
      where uniform, else that of its `Data.cells` table; None: bisection), from `cell_guess`.
    - `nominal`: axis → the atlas's nominal value (its spec's `[nominal]`), which an omitted
      axis that the sweep varies takes where the sweep is chosen by coverage (`choose`).
    """

    name: str
    dims: tuple[str, ...]
    axes: tuple[tuple[float, ...], ...]
    strides: tuple[int, ...]
    fixed: tuple[tuple[str, float], ...]
    ties: tuple[tuple[str, str], ...]
    beta_r: tuple[float, ...]
    r_window: tuple[float, float]
    n_r: int
    intervals: int
    steps: tuple[float | None, ...]
    nominal: tuple[tuple[str, float], ...] = tuple(cv.NOMINAL.items())

    @functools.cached_property
    def limits(self) -> tuple[tuple[float, float], ...]:
        return tuple(_widen(a[0], a[-1]) for a in self.axes)

    @functools.cached_property
    def state_limits(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """Widened (lo, hi) of β_r and of r."""
        return _widen(self.beta_r[0], self.beta_r[-1]), _widen(*self.r_window)

    @functools.cached_property
    def node_strides(self) -> tuple[int, ...]:
        """The strides of the varying axes and β_r in the node rows."""
        return self.strides + (1,)

    @property
    def r_step(self) -> float:
        """Δr, the grid's r spacing (rad/s)."""
        return (self.r_window[1] - self.r_window[0]) / (self.n_r - 1)

    def span(self, name: str) -> tuple[float, float]:
        """(first, last) value of a condition axis of the sweep (tied ones: their leader's)."""
        name = dict(self.ties).get(name, name)
        if name in self.dims:
            a = self.axes[self.dims.index(name)]
            return a[0], a[-1]
        v = dict(self.fixed)[name]
        return v, v

    @functools.cached_property
    def beta_step(self) -> float | None:
        return _inverse_step(self.beta_r)

    def describe(self) -> str:
        parts = [f"{d} [{a[0]:.4g}, {a[-1]:.4g}]" for d, a in zip(self.dims, self.axes)]
        parts += [f"{d} = {v:.4g}" for d, v in self.fixed]
        parts += [f"{f} = {lead}" for f, lead in self.ties]
        return f"sweep {self.name!r}: " + ", ".join(parts)


def _inverse_step(a) -> float | None:
    """1/h of an axis of uniform spacing h (to 1e-9 relative; so a floor(x/h) guess of the cell is
    at most one off), else None."""
    d = np.diff(np.asarray(a, np.float64))
    h = (a[-1] - a[0]) / (len(a) - 1)
    return 1.0 / h if np.all(np.abs(d - h) <= 1e-9 * abs(h)) else None


def cell_guess(a, most: int = 1 << 16) -> tuple[float | None, Any]:
    """(1/w, table) of the floor guess of `_cell` on a sorted axis: on a uniform axis w is its
    spacing and there is no table (None); on another w ≤ half its smallest spacing, so that
    table[b] (the cell holding a_0 + b·w) is within one cell of that of any x in the buckets
    b ± 1 and the guess stays exact after its two comparisons; (None, None) where that would
    take more than `most` buckets (then bisection)."""
    inv = _inverse_step(a)
    if inv is not None:
        return inv, None
    a = np.asarray(a, np.float64)
    span = a[-1] - a[0]
    buckets = int(np.ceil(2.0 * span / np.min(np.diff(a))))
    if buckets > most:
        return None, None
    edges = a[0] + np.arange(buckets) * (span / buckets)
    return buckets / span, np.clip(np.searchsorted(a, edges, side="right") - 1, 0, a.size - 2)


def _widen(lo: float, hi: float) -> tuple[float, float]:
    t = TOL * max(1.0, abs(lo), abs(hi))
    return lo - t, hi + t


class Data(NamedTuple):
    """The arrays of one sweep, in the namespace's own type (numpy or jax arrays).

    `axes` (per varying dim) and `beta_r` are the axis values, `cells` per varying dim the
    bucket → cell table of `cell_guess` (None for a uniform axis or bisection); `rows` the node
    rows (see the
    module docstring), nodes in C order of (varying dims, β_r), in the layout of the namespace's
    `blend`: an array (fields, nodes), field-major, as `load` gives it.
    """

    axes: tuple
    beta_r: Any
    rows: Any
    cells: tuple


def load(sweep, nominal: dict | None = None) -> tuple[SweepMeta, Data]:
    """(meta, numpy data) of a `pendjax.atlas.store.SweepData` group; `nominal`: axis → the
    atlas's nominal value (default `pendjax.conventions.NOMINAL`)."""
    shape = sweep.shape
    dims = tuple(d for d, n in zip(sweep.dims, shape) if n > 1)
    axes = tuple(np.asarray(sweep.axis(d), np.float64) for d in dims)
    fixed = tuple((d, float(sweep.axis(d)[0])) for d, n in zip(sweep.dims, shape) if n == 1)
    beta_r = np.asarray(sweep.axis("beta_r"), np.float64)
    r = np.asarray(sweep.axis("r"), np.float64)
    nb = beta_r.size
    strides = tuple(nb * math.prod(len(a) for a in axes[k + 1:]) for k in range(len(axes)))
    exists = np.asarray(sweep.read("exists")).reshape(-1).astype(np.float64)
    lo = np.asarray(sweep.read("interval_lo"), np.float64).reshape(exists.size * nb, -1)
    hi = np.asarray(sweep.read("interval_hi"), np.float64).reshape(lo.shape)
    count = np.asarray(sweep.read("n_intervals")).reshape(-1).astype(np.int64)
    undecided = np.asarray(sweep.read("n_undecided_column")).reshape(-1).astype(np.float64)
    held = np.minimum(count, lo.shape[1])
    undecided = np.where(count > held, float(r.size), undecided)  # unstored intervals: unknown
    columns = [np.repeat(exists, nb), undecided]
    for k in range(max(1, int(held.max(initial=0)))):
        valid = (k < held) & np.isfinite(lo[:, k]) & np.isfinite(hi[:, k])
        columns += [valid.astype(np.float64), np.where(valid, lo[:, k], 0.0),
                    np.where(valid, hi[:, k], 0.0)]
    guesses = [cell_guess(a) for a in axes]
    meta = SweepMeta(name=sweep.name, dims=dims, axes=tuple(tuple(map(float, a)) for a in axes),
                     strides=strides, fixed=fixed, ties=tuple(sorted(sweep.ties.items())),
                     beta_r=tuple(map(float, beta_r)), r_window=(float(r[0]), float(r[-1])),
                     n_r=int(r.size), intervals=(len(columns) - len(FIELDS)) // 3,
                     steps=tuple(inv for inv, _ in guesses),
                     nominal=tuple({**cv.NOMINAL, **(nominal or {})}.items()))
    return meta, Data(axes=axes, beta_r=beta_r, rows=np.stack(columns),
                      cells=tuple(table for _, table in guesses))


# -- the namespaces --------------------------------------------------------------------------------

FUNCTIONS = ("asarray", "isfinite", "minimum", "maximum", "abs", "clip", "where", "logical_not",
             "floor", "searchsorted", "inf", "nan")
"""The names `evaluate` and the array helpers use of an array module, besides `take` (a gather,
which each namespace does its fastest way), `cell` (the cell index of clamped values on a sorted
axis, exact), `simplex` (the vertices and weights of step 2) and `blend` (the weighted sum of the
vertices' fields)."""


NETWORKS = {1: (), 2: ((0, 1),), 3: ((0, 2), (0, 1), (1, 2)),
            4: ((0, 2), (1, 3), (0, 1), (2, 3), (1, 2)),
            5: ((0, 3), (1, 4), (0, 2), (1, 3), (0, 1), (2, 4), (1, 2), (3, 4), (2, 3)),
            6: ((0, 5), (1, 3), (2, 4), (1, 2), (3, 4), (0, 3), (2, 5), (0, 1), (2, 3), (4, 5),
                (1, 2), (3, 4))}
"""Sorting networks of d = 1..6 values (the fewest comparators known; d − 1 ≤ 5 condition
axes + β_r): comparator (i, j), i < j, puts the larger value at i."""


def _sorted_simplex(xp, ts: list, strides: tuple):
    """(offsets, weights) of the d+1 simplex vertices (step 2) of fractions `ts` (arrays): the
    fractions sorted descending, with their axes' strides, by a sorting network (elementwise;
    the order of equal fractions does not matter, the vertex between them weighs 0)."""
    ts, steps = list(ts), list(strides)
    for i, j in NETWORKS[len(ts)]:
        exchange = (steps[j] - steps[i]) * (ts[i] < ts[j])  # by arithmetic: 2x numpy's where
        ts[i], ts[j] = xp.maximum(ts[i], ts[j]), xp.minimum(ts[i], ts[j])
        steps[i], steps[j] = steps[i] + exchange, steps[j] - exchange
    offsets, weights, offset, previous = [0], [], 0, 1.0
    for t, step in zip(ts, steps):
        offset = offset + step
        offsets.append(offset)
        weights.append(previous - t)
        previous = t
    return offsets, weights + [previous]


def _cell(xp, axis, xc, a0: float, inv_step, table=None):
    """Cell i with axis[i] <= xc < axis[i+1] (i = n−2 at the last node) of clamped values: a
    floor guess (on a uniform axis directly, else through the bucket `table` of `cell_guess`)
    corrected by one comparison each way (exact), or bisection where `inv_step` is None."""
    n = axis.shape[0]
    if inv_step is None:
        return xp.clip(xp.searchsorted(axis, xc, side="right") - 1, 0, n - 2)
    guess = xp.floor((xc - a0) * inv_step)
    g = xp.where(guess == guess, guess, 0.0).astype(int)  # NaN: any cell
    if table is not None:
        g = xp.take(table, xp.clip(g, 0, table.shape[0] - 1))
    g = xp.clip(g, 0, n - 2)
    g = g - (xc < xp.take(axis, g))
    return g + ((xc >= xp.take(axis, g + 1)) & (g < n - 2))


def _blend(xp, columns, index, offsets: list, weights: list, query) -> list:
    """The fields Σ_p w_p F[index + offset_p] of field-major `columns` (fields, nodes): one
    gather per field and vertex, summed in vertex order (the fastest layout on numpy and on
    XLA:CPU, where it is ~2.5x a gather of node rows; each field comes out contiguous). Each
    product is rounded before it is added (`xp.rounded`, given a `query` array), as numpy does."""
    vertices = [index + offset for offset in offsets]
    fields = []
    for column in columns:
        total = xp.rounded(xp.take(column, vertices[0]) * weights[0], query)
        for vertex, weight in zip(vertices[1:], weights[1:]):
            total += xp.rounded(xp.take(column, vertex) * weight, query)  # in place on numpy
        fields.append(total)
    return fields


def namespace(module, take, rounded=lambda product, query: product) -> types.SimpleNamespace:
    """The `xp` of `evaluate` over an array module (numpy, jax.numpy): its `FUNCTIONS`, the
    elementwise cell search, sorted simplex and blend above, `take(array, index)` (a gather
    of indices known to be in bounds) and `rounded(product, query)` (the product as rounded on
    its own, never fused into the add that follows it: the identity on numpy)."""
    xp = types.SimpleNamespace(**{k: getattr(module, k) for k in FUNCTIONS}, take=take,
                               rounded=rounded)
    xp.cell = functools.partial(_cell, xp)
    xp.simplex = functools.partial(_sorted_simplex, xp)
    xp.blend = functools.partial(_blend, xp)
    return xp


NUMPY = namespace(np, np.take)
"""numpy as the `xp` of `evaluate` (`Data.rows` field-major, as `load` gives it)."""



# -- the algorithm ---------------------------------------------------------------------------------


def _plan(meta: SweepMeta, mask: tuple) -> tuple:
    """`_make_plan` of the axes given (`mask`: a truth per `CONDITION_NAMES`), cached on `meta`."""
    cache = meta.__dict__.setdefault("_plans", {})
    if mask not in cache:
        cache[mask] = _make_plan(meta, {a for a, m in zip(CONDITION_NAMES, mask) if m})
    return cache[mask]


def _make_plan(meta: SweepMeta, given: set) -> tuple:
    """The matches a query with arguments `given` must satisfy in `meta`, as
    ((argument, index of the tie's varying leader or None, fixed value, tolerance), ...)."""
    missing = [d for d in meta.dims if d not in given]
    if missing:
        raise ValueError(f"{missing[0]} is required: it varies in {meta.describe()}")
    ties, checks = dict(meta.ties), []
    for name in CONDITION_NAMES:
        if name in given and name not in meta.dims:
            lead = ties.get(name)
            lo, hi = meta.span(name)
            index = meta.dims.index(lead) if lead in meta.dims else None
            checks.append((name, index, lo, TOL * max(1.0, abs(lo), abs(hi))))
    return tuple(checks)


def resolve(meta: SweepMeta, cond: dict) -> tuple:
    """Check the condition arguments (None or absent: omitted) against the sweep; returns
    (values of the varying dims, [(value, leader index or None, fixed value, tolerance)]).

    Raises `ValueError` for an omitted varying axis, `TypeError` for an unknown one.
    """
    check_names(cond)
    get = cond.get
    checks = _plan(meta, tuple([get(a) is not None for a in CONDITION_NAMES]))
    return [cond[d] for d in meta.dims], [(cond[name], *rest) for name, *rest in checks]


def check_names(cond: dict) -> None:
    """Raise `TypeError` naming any condition argument that is not a condition axis."""
    if len(cond) > 5 or not cond.keys() <= _AXIS_SET:
        unknown = sorted(set(cond) - _AXIS_SET)
        raise TypeError(f"unknown condition argument(s) {', '.join(unknown)}; "
                        f"expected {', '.join(CONDITION_NAMES)}")


def _inside(xp, meta: SweepMeta, beta_r, r, xs: list, checks: list):
    """Per-query truth of "within the sweep's axes" (β_r, r window, varying, fixed, tied axes)."""
    (b0, b1), (r0, r1) = meta.state_limits
    ok = (beta_r >= b0) & (beta_r <= b1) & (r >= r0) & (r <= r1)
    for x, (lo, hi) in zip(xs, meta.limits):
        ok = ok & (x >= lo) & (x <= hi)
    for y, index, value, tol in checks:
        ok = ok & (xp.abs(y - (value if index is None else xs[index])) <= tol)
    return ok


def check_arguments(beta_r, r, cond: dict) -> None:
    """Raise `TypeError` naming the argument unless every query value given (None: omitted) is
    real numbers: a string, bytes, a boolean, a complex number or None posing as a state is
    refused on every path (numpy, scalar, JAX), never parsed or cast. NaN and ±inf pass: they
    are queries without an answer, labelled `INVALID`."""
    real(beta_r, "beta_r")
    real(r, "r")
    for name, value in cond.items():
        if value is not None:
            real(value, name)


def _floats(xp, beta_r, r, cond: dict, meta: SweepMeta):
    xs, checks = resolve(meta, cond)
    f = xp.asarray
    return (f(beta_r, dtype=float), f(r, dtype=float), [f(x, dtype=float) for x in xs],
            [(f(y, dtype=float), *rest) for y, *rest in checks])


def inside(xp, meta: SweepMeta, beta_r, r, cond: dict):
    """Per-query truth of "within the sweep's axes" for `classify`'s arguments (NaN: false)."""
    return _inside(xp, meta, *_floats(xp, beta_r, r, cond, meta))


def _locate(xp, axis, lo: float, hi: float, inv_step, x, table=None):
    """(cell index i, fraction t in [0, 1]) of `x` clamped to [lo, hi] on sorted `axis` (NaN: a
    valid cell, t NaN; the caller marks such queries INVALID)."""
    xc = xp.clip(x, lo, hi)
    i = xp.cell(axis, xc, lo, inv_step, table)
    a0 = xp.take(axis, i)
    return i, (xc - a0) / (xp.take(axis, i + 1) - a0)


def _interval(xp, fields: list, k: int, r):
    """(weight W_k, lo_k, hi_k, signed distance to its nearer edge, rad/s) of interval k."""
    weight, lo, hi = fields[2 + 3 * k: 5 + 3 * k]
    safe = xp.where(weight > 0.0, weight, 1.0)
    lo, hi = lo / safe, hi / safe
    return weight, lo, hi, xp.minimum(r - lo, hi - r)


def _decide(xp, meta: SweepMeta, fields: list, r):
    """(label, margin, undecided share) from the interpolated fields (steps 3–5)."""
    exist, count = fields[0], fields[1]
    weight0, lo0, top, m = _interval(xp, fields, 0, r)
    margin, split = xp.where(weight0 >= 0.5, m, -xp.inf), False
    for k in range(1, meta.intervals):
        weight, _, hi, m = _interval(xp, fields, k, r)
        margin = xp.maximum(margin, xp.where(weight >= 0.5, m, -xp.inf))
        top = xp.maximum(top, xp.where(weight > 0.0, hi, -xp.inf))
        split = split | ((weight > CONTESTED) & (weight < weight0 - CONTESTED))
    contested = split & (r >= lo0) & (r <= top)
    stable = (margin >= 0.0) & xp.logical_not(contested)
    unknown = ((-margin <= count * meta.r_step) | (count > UNDECIDED_SHARE * meta.n_r)
               | ((weight0 < 0.5) & (count >= 0.5)) | contested)
    exists = exist >= 0.5
    undecided = exists & xp.logical_not(stable) & unknown
    label = xp.where(stable, _STABLE, xp.where(undecided, _UNDECIDED,
                                               xp.where(exists, _UNSTABLE, _NONE)))
    return label, xp.where(undecided, xp.nan, margin), count / meta.n_r


def check_out_of_range(out_of_range: str) -> None:
    """Raise `ValueError` unless `out_of_range` is one of `OUT_OF_RANGE`."""
    if out_of_range not in OUT_OF_RANGE:
        raise ValueError(f"out_of_range must be one of {', '.join(map(repr, OUT_OF_RANGE))}, "
                         f"got {out_of_range!r}")


def evaluate(xp, meta: SweepMeta, data: Data, beta_r, r, cond: dict, out_of_range: str = "error"):
    """(label, margin, undecided, ok) of queries in one sweep (see the module docstring).

    `cond` maps condition axes to values (None or absent: omitted); all values broadcast. `ok` is
    false where a finite query lies outside the sweep's axes: with `out_of_range="error"` the
    caller raises there (`check_inside`), "nan" makes those queries INVALID, "clip" ignores it.
    """
    check_out_of_range(out_of_range)
    beta_r, r, xs, checks = _floats(xp, beta_r, r, cond, meta)
    finite = xp.isfinite(beta_r) & xp.isfinite(r)
    for x in (*xs, *(c[0] for c in checks)):
        finite = finite & xp.isfinite(x)
    ok = _inside(xp, meta, beta_r, r, xs, checks)
    index, ts = 0, []
    for a, axis, stride, inv, x, table in zip(meta.axes, data.axes, meta.strides, meta.steps, xs,
                                              data.cells):
        i, t = _locate(xp, axis, a[0], a[-1], inv, x, table)
        index = index + i * stride
        ts.append(t)
    ib, tb = _locate(xp, data.beta_r, meta.beta_r[0], meta.beta_r[-1], meta.beta_step, beta_r)
    ts.append(tb)
    offsets, weights = xp.simplex(ts, meta.node_strides)
    fields = xp.blend(data.rows, index + ib, offsets, weights, beta_r)
    label, margin, undecided = _decide(xp, meta, fields, r)
    bad = xp.logical_not(finite)
    if out_of_range == "nan":
        bad = bad | xp.logical_not(ok)
    label = xp.where(bad, _INVALID, label)
    margin = xp.where(bad, xp.nan, margin)
    undecided = xp.where(bad, xp.nan, undecided)
    return label, margin, undecided, ok | bad


def outside_message(meta: SweepMeta, beta_r, r, cond: dict) -> str:
    """A one-line description of the first argument (numpy values) that lies outside `meta`."""
    beta_r, r, xs, checks = _floats(np, beta_r, r, cond, meta)
    shape = np.broadcast_shapes(beta_r.shape, r.shape, *(x.shape for x in xs),
                                *(c[0].shape for c in checks))
    ranged = [("beta_r", beta_r, meta.beta_r[0], meta.beta_r[-1]), ("r", r, *meta.r_window)]
    ranged += [(d, x, a[0], a[-1]) for d, x, a in zip(meta.dims, xs, meta.axes)]
    for name, x, lo, hi in ranged:
        wlo, whi = _widen(lo, hi)
        bad = np.isfinite(x) & ((x < wlo) | (x > whi))
        if bad.any():
            return (f"{name} = {float(x[bad].flat[0]):.6g} is outside [{lo:.6g}, {hi:.6g}] of "
                    f"{meta.describe()}")
    names = [n for n in CONDITION_NAMES if n in cond and cond[n] is not None and n not in meta.dims]
    for name, (y, index, value, tol) in zip(names, checks):
        target = np.broadcast_to(value if index is None else xs[index], shape)
        y = np.broadcast_to(y, shape)
        bad = np.isfinite(y) & np.isfinite(target) & (np.abs(y - target) > tol)
        if bad.any():
            lead = dict(meta.ties).get(name)
            what = f"{lead} (tied)" if lead else f"{value:.6g}"
            return f"{name} = {float(y[bad].flat[0]):.6g} must equal {what} in {meta.describe()}"
    return f"query outside {meta.describe()}"


# -- choosing a sweep ------------------------------------------------------------------------------


def choose(xp, metas: dict[str, SweepMeta], beta_r, r, cond: dict, group: str | None,
           out_of_range: str = "clip") -> tuple[str, dict, tuple[str, ...]]:
    """(the sweep to answer numpy queries from, the condition arguments to evaluate there, the
    axes of them taken at the nominal value); a query of Python numbers goes through
    `ScalarSweep.covers` by the same rule.

    With `group` given, that one, the arguments as given; with one sweep, that one. Otherwise
    the sweep is chosen by coverage: each sweep takes the given arguments with every omitted axis
    that it varies at the atlas's nominal value (`SweepMeta.nominal`), and the first in the order
    (fewest varying axes, then file order) that holds every query (NaN queries aside) answers, so
    a query inside a sweep that varies its conditions is answered there rather than clipped onto
    another. Where none holds them all: with `out_of_range="error"` an `OutOfRange` names every
    sweep and why it cannot answer; else the one holding the most answers (of those, the one
    that moves the fewest arguments, `moved_count`) and `out_of_range` applies to the rest.
    """
    if group is not None:
        check_group(metas, group)
        return group, cond, ()
    if len(metas) == 1:
        return next(iter(metas)), cond, ()
    nan = xp.logical_not(xp.isfinite(_probe(xp, beta_r, r, cond)))
    tried = []
    for meta in sorted(metas.values(), key=lambda m: len(m.dims)):
        filled, nominal = fill_nominal(meta, cond)
        ok = inside(xp, meta, beta_r, r, filled) | nan
        count, size = (int(ok), 1) if isinstance(ok, bool) else (int(np.count_nonzero(ok)), ok.size)
        if count == size:
            return meta.name, filled, nominal
        tried.append((meta, filled, nominal, count))
    if out_of_range == "error":
        raise OutOfRange(refusal([why_not(m, beta_r, r, c, n) for m, c, n, _ in tried]))
    meta, filled, nominal, _ = max(tried, key=lambda t: (t[3], -moved_count(t[0], beta_r, t[1])))
    return meta.name, filled, nominal


def moved_count(meta: SweepMeta, beta_r, cond: dict) -> int:
    """How many arguments `out_of_range="clip"` would move onto sweep `meta` (for any query)."""
    shape = np.broadcast_shapes(np.shape(beta_r), *(np.shape(v) for v in cond.values()
                                                    if v is not None))
    moved = used_condition(meta, beta_r, cond, np.zeros(shape, np.int8))[1]
    return sum(bool(np.any(mask)) for mask in moved.values())


def why_not(meta: SweepMeta, beta_r, r, cond: dict, nominal: tuple[str, ...]) -> str:
    """Why sweep `meta` does not hold the queries (`outside_message`), naming the axes that were
    omitted and taken at the nominal value."""
    taken = f" ({', '.join(nominal)} omitted: at the nominal value)" if nominal else ""
    return outside_message(meta, beta_r, r, cond) + taken


def refusal(reasons: list[str]) -> str:
    """The message of a query that no sweep holds: why each sweep cannot answer it."""
    return "no sweep of this atlas holds this query: " + "; ".join(reasons) + ACCEPT


def fill_nominal(meta: SweepMeta, cond: dict) -> tuple[dict, tuple[str, ...]]:
    """(`cond` with each omitted axis that `meta` varies set to the nominal value, those axes)."""
    missing = tuple(d for d in meta.dims if cond.get(d) is None)
    if not missing:
        return cond, ()
    nominal = dict(meta.nominal)
    return {**cond, **{d: nominal[d] for d in missing}}, missing


def check_group(metas: dict, group: str) -> None:
    """Raise `ValueError` unless the atlas has a sweep named `group`."""
    if group not in metas:
        raise ValueError(f"no sweep {group!r} in this atlas; it has {', '.join(metas)}")


def _probe(xp, beta_r, r, cond: dict):
    """NaN wherever any given argument is NaN (broadcast over all of them)."""
    out = xp.asarray(beta_r, dtype=float) + xp.asarray(r, dtype=float)
    for v in cond.values():
        if v is not None:
            out = out + xp.asarray(v, dtype=float)
    return out


ACCEPT = "; pass out_of_range='clip' or 'nan' (CLI: --out-of-range) to accept such queries"
"""The end of an `OutOfRange` message: how to accept such queries."""


class OutOfRange(ValueError):
    """A query outside the atlas's axes with `out_of_range="error"`."""


def check_inside(meta: SweepMeta, inside_mask, beta_r, r, cond: dict) -> None:
    """Raise `OutOfRange` (naming the first offending argument) unless every query is inside."""
    if inside_mask is not True and not np.all(inside_mask):
        raise OutOfRange(outside_message(meta, beta_r, r, cond) + ACCEPT)
