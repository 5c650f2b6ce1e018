"""Summaries of a labelled grid: the `Region`, its stability surfaces, intervals, area, counts.

A `Region` holds the grid labels, the equilibria and three parts: its `RegionSummary` (what the
labels say: r_lo/r_hi, intervals, area, counts), its `LabelStats` (how they were reached) and the
traced `Separatrix`. `summarise_one(labels, prepared, options)` is the last kernel of
`stable_region`: from one condition's grid labels (and, where traced, the separatrix crossings of
each β_r column, which place the boundary inside its cell) it derives the `RegionSummary`;
`label_stats` the `LabelStats`. `area_one` is the differentiable area: the
separatrix kernel followed by the same column summary, with the stable mask held fixed.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from .._batch import blockwise
from .._types import Column, GridLabels, Mask, Scalar
from .._validate import is_traced
from ..clipping import edge_record
from ..conventions import Outcome, UndecidedReason
from ..equilibrium import Equilibria
from ..grid import StateGrid
from ..options import RegionOptions, Summarising
from .points import How
from .prepare import Prepared
from .separatrix import (Separatrix, boundary_cells, column_crossings, dilate_cells,
                         separatrices_one, unexplained_cells)

COUNT_ORDER = ("stable", "diverged", "undecided", "limit_cycle")
"""Order of `RegionSummary.counts`' last axis: points labelled ≥ 0, DIVERGED, UNDECIDED,
LIMIT_CYCLE."""
REASON_ORDER = tuple(r.name.lower() for r in UndecidedReason)
"""Order of `LabelStats.reasons`' last axis: the `UndecidedReason`s (saddle, slow, cycle)."""


class RegionSummary(eqx.Module):
    """What the grid labels of a `Region` say about its stable set (leading axes: the batch's).

    - `r_lo`, `r_hi`: (..., nβ) lower and upper boundary of the stable set in each β_r column,
      rad/s (the stability surfaces; the outer envelope where a column holds several intervals):
      the window edge where the stable run reaches it, else the boundary crossing between the last
      unstable and first stable point (from the separatrix where one crosses there, else the
      midpoint). NaN where the column has no stable point.
    - `intervals`: (..., nβ, M, 2) the first M (`SummaryOptions.max_intervals`) stable
      r-intervals [lo, hi] of each column, bounded as `r_lo`/`r_hi` are, ascending; NaN-padded.
    - `n_intervals`: (..., nβ) int32 number of stable intervals of each column (may exceed M).
    - `multi_interval`: (..., nβ) bool, the column holds more than one stable interval.
    - `area`: (...,) stable area within the window, rad·rad/s: each column's stable length (with
      the boundary crossings above: sub-cell accurate where the separatrix is available, otherwise
      equivalent to counting cells) integrated over β_r by the trapezoidal rule. Where the window
      clips the stable set (`clipped`) the area, `r_lo`/`r_hi` and `intervals` are those of the
      part within the window.
    - `counts`: (..., 4) int32 numbers of grid points [stable, DIVERGED, UNDECIDED, LIMIT_CYCLE]
      (`COUNT_ORDER`).
    - `unexplained`: (...,) int32 (method "both"; else None): cells whose corner labels differ
      although no traced curve crosses them nor any of their eight neighbours: disagreements
      between grid and separatrix by more than one cell (0 when they agree). Disagreements within
      one cell are expected: near the boundary the grid's fixed-step RK4 may put a point on the
      other side of a curve passing a fraction of a cell away.
    - `edge_points`: (..., 4) int32 stable grid points on each side of the window, in the order
      of `pendjax.clipping.SIDES` (β_r lo, β_r hi, r lo, r hi); > 0: the stable set goes on
      beyond the window there. `edge_fraction`: (..., 4) the stable share of each side's length
      (`pendjax.clipping.edge_record`).
    - `clipped` (a property): (..., 4) bool, `edge_points > 0`.
    """

    r_lo: Column
    r_hi: Column
    intervals: jax.Array
    n_intervals: jax.Array
    multi_interval: Mask
    area: Scalar
    counts: jax.Array
    unexplained: jax.Array | None = None
    edge_points: jax.Array | None = None
    edge_fraction: jax.Array | None = None

    @property
    def clipped(self) -> Mask | None:
        """(..., 4) bool: the window clips the stable set at each side (`edge_points > 0`)."""
        return None if self.edge_points is None else self.edge_points > 0


class LabelStats(eqx.Module):
    """How the grid labels of a `Region` were reached (leading axes: the batch's).

    - `reasons`: (..., 3) int32 the UNDECIDED points by `UndecidedReason` (`REASON_ORDER`: near
      a saddle, slow, cycle): why each is still undecided at the extended horizon.
    - `integrated`: (...,) int32 grid points integrated (the rest were filled by the
      refinement); `certified`: (...,) int32 those integrated at the certifying precision
      (under "mixed": the points re-checked in float64).
    """

    reasons: jax.Array
    integrated: jax.Array
    certified: jax.Array


class Region(eqx.Module):
    """The stable region of each condition on a `StateGrid` (leading axes: the condition's shape).

    - `labels`: (..., nβ, nr) int8: the slot k ≥ 0 (in `equilibria`) of the stable equilibrium the
      state converges to, or an `Outcome` (DIVERGED, UNDECIDED, LIMIT_CYCLE). Index [i, j] is (β_r[i], r[j]).
    - `equilibria`: the `Equilibria` (searched over the escape box, so slots may lie outside the
      window).
    - `primary`: (...,) int32 slot of the primary stable equilibrium (the one continued from the
      δ = 0 origin, `pendjax.critical.primary_equilibrium`), `NO_SLOT` where it does not exist.
    - `grid`: the `StateGrid` (static).
    - `summary`: the `RegionSummary` of the labels: stability surfaces `r_lo`/`r_hi`, stable
      `intervals`, `area`, label `counts`, and (method "both") the cross-check `unexplained`.
    - `stats`: the `LabelStats` of the labels: why points are UNDECIDED, how many were integrated
      and certified.
    - `separatrix`: the traced `Separatrix` (methods "separatrix" and "both"), else None.
    - `stable` (a property): (..., nβ, nr) bool, `labels >= 0` (the union of the basins).

    With `method="separatrix"` there are no grid labels: `labels`, `summary`, `stats` (and
    `stable`) are None.
    """

    labels: GridLabels | None
    equilibria: Equilibria
    primary: jax.Array
    grid: StateGrid = eqx.field(static=True)
    summary: RegionSummary | None = None
    stats: LabelStats | None = None
    separatrix: Separatrix | None = None

    @property
    def stable(self) -> Mask | None:
        """(..., nβ, nr) bool: `labels >= 0`, the states in the stable region (None: no labels)."""
        return None if self.labels is None else self.labels >= 0

    def __repr__(self) -> str:
        """One condition: window and grid, stable points and area (units), equilibria by kind,
        the stable intervals of the columns, UNDECIDED counts; a batch: its shape and ranges."""
        from .. import _display

        if is_traced(self):
            return eqx.tree_pformat(self)
        return _display.region(self)

    def envelope(self, k: int = 8):
        """The stable-handling envelope: a convex polygon `A x ≤ b` of at most `k` half-planes
        inside the stable set, with no non-stable grid point and no stable interval's boundary
        (the separatrix crossing where traced) in it (`pendjax.envelope.of_region`): an
        `Envelope` for one condition, an object array of them for a batch."""
        from ..envelope import of_region

        return of_region(self, k)

    def to_xarray(self, cond=None, *, decode: bool = True):
        """The region as an `xarray.Dataset` with dims (condition dims…, beta_r, r) and the
        variables (names, units, codes) of an atlas sweep; see `pendjax._xarray.region_dataset`.

        `cond`: the `Condition` the region was computed at; its fields name the batch dims and
        give their coordinates (without it the dims are `condition_0`, …). `decode`: labels and
        kinds by name (default) or as integer codes. Needs xarray.
        """
        from .._xarray import region_dataset

        return region_dataset(self, cond, decode)


# -- summaries of a label grid --------------------------------------------------------------------


def _boundaries(cross, grid: StateGrid):
    """(r axis, rb): rb (..., nβ, nr − 1) the boundary position inside each cell interval of a
    column, the crossing in `cross` where one lies in the interval, else the interval's midpoint
    (`cross` (1, nr − 1) all NaN, for no crossings, gives rb (1, nr − 1) for every column)."""
    r_axis = jnp.asarray(grid.axes()[1], cross.dtype)
    rj, rj1 = r_axis[:-1], r_axis[1:]
    ok = jnp.isfinite(cross) & (cross >= rj) & (cross <= rj1)
    return r_axis, jnp.where(ok, cross, 0.5 * (rj + rj1))


def column_summary(stable, cross, grid: StateGrid):
    """(r_lo, r_hi, multi_interval, area) of stable masks (..., nβ, nr).

    `cross` (..., nβ, nr − 1) holds boundary crossings inside each cell interval of a column (NaN:
    none known, the midpoint is used; (1, nr − 1) for the same in every column); see
    `RegionSummary`.
    """
    r_lo, r_hi, multi, length = _columns(stable, cross, grid)
    return r_lo, r_hi, multi, column_area(length, grid)


def column_area(length, grid: StateGrid):
    """Area (rad·rad/s) of the columns' stable lengths (..., nβ), rad/s, by the trapezoidal rule."""
    db = grid.spacing[0]
    w = jnp.full(grid.shape[0], db, length.dtype).at[0].set(0.5 * db).at[-1].set(0.5 * db)
    return jnp.sum(length * w, axis=-1)


def _columns(stable, cross, grid: StateGrid):
    """(r_lo, r_hi, multi_interval, stable length (rad/s)) of each column of stable masks (...,
    nβ, nr), as `column_summary`."""
    r_axis, rb = _boundaries(cross, grid)
    rj, rj1 = r_axis[:-1], r_axis[1:]
    s0, s1 = stable[..., :-1], stable[..., 1:]
    part = jnp.where(s0 & s1, rj1 - rj, jnp.where(s0, rb - rj, jnp.where(s1, rj1 - rb, 0.0)))
    length = jnp.sum(jnp.where(s0 | s1, part, 0.0), axis=-1)
    nr = grid.shape[1]
    has = jnp.any(stable, axis=-1)
    first = jnp.argmax(stable, axis=-1)
    last = nr - 1 - jnp.argmax(jnp.flip(stable, axis=-1), axis=-1)
    pick = lambda a, i: jnp.take_along_axis(jnp.broadcast_to(a, i.shape + a.shape[-1:]),
                                            jnp.clip(i, 0, nr - 2)[..., None], axis=-1)[..., 0]
    nan = jnp.array(jnp.nan, cross.dtype)
    r_lo = jnp.where(has, jnp.where(first == 0, r_axis[0], pick(rb, first - 1)), nan)
    r_hi = jnp.where(has, jnp.where(last == nr - 1, r_axis[-1], pick(rb, last)), nan)
    runs = stable[..., 0].astype(jnp.int32) + jnp.sum(s1 & ~s0, axis=-1, dtype=jnp.int32)
    return r_lo, r_hi, runs > 1, length


def column_intervals(stable, cross, grid: StateGrid, max_intervals: int):
    """(intervals (..., nβ, M, 2), n_intervals (..., nβ)) of stable masks (..., nβ, nr): the
    first M stable runs of each column, bounded like `r_lo`/`r_hi` (see `column_summary`)."""
    r_axis, rb = _boundaries(cross, grid)
    nr = grid.shape[1]
    false = jnp.zeros(stable.shape[:-1] + (1,), bool)
    start = stable & ~jnp.concatenate([false, stable[..., :-1]], axis=-1)
    end = stable & ~jnp.concatenate([stable[..., 1:], false], axis=-1)
    j = jnp.arange(nr)
    if rb.size == nr - 1:                                  # the same bounds in every column
        pick = lambda i: rb.reshape(-1)[jnp.clip(i, 0, nr - 2)]
    else:
        pick = lambda i: jnp.take_along_axis(rb, jnp.clip(i, 0, nr - 2)[..., None], axis=-1)[..., 0]
    nan = jnp.array(jnp.nan, cross.dtype)
    out, si, ei = [], jnp.full(stable.shape[:-1], -1), jnp.full(stable.shape[:-1], -1)
    for _ in range(max_intervals):
        # the next run: its first point after the last run's, and its last point
        later_s, later_e = start & (j > si[..., None]), end & (j > ei[..., None])
        used = jnp.any(later_s, axis=-1)
        si, ei = jnp.argmax(later_s, axis=-1), jnp.argmax(later_e, axis=-1)
        lo = jnp.where(si == 0, r_axis[0], pick(si - 1))
        hi = jnp.where(ei == nr - 1, r_axis[-1], pick(ei))
        out.append(jnp.stack([jnp.where(used, lo, nan), jnp.where(used, hi, nan)], axis=-1))
        si, ei = jnp.where(used, si, nr), jnp.where(used, ei, nr)
    return jnp.stack(out, axis=-2), jnp.sum(start, axis=-1, dtype=jnp.int32)


def label_counts(labels):
    """(..., 4) int32 [stable (≥ 0), DIVERGED, UNDECIDED, LIMIT_CYCLE] of label grids
    (..., nβ, nr)."""
    return jnp.sum(_column_counts(labels), axis=-2)


def _column_counts(labels):
    """(..., nβ, 4) int32 `label_counts` of each column of label grids (..., nβ, nr)."""
    count = lambda m: jnp.sum(m, axis=-1, dtype=jnp.int32)
    return jnp.stack([count(labels >= 0), count(labels == int(Outcome.DIVERGED)),
                      count(labels == int(Outcome.UNDECIDED)),
                      count(labels == int(Outcome.LIMIT_CYCLE))], axis=-1)


_COLUMNS = 64
"""β_r columns summarised at a time (`by_columns`)."""


def by_columns(fn, *grids):
    """`fn(*blocks)` over blocks of `_COLUMNS` β_r columns of `grids` (each (nβ, ...)), its
    outputs (leading axis: the block's columns) put back together (nβ, ...). XLA:CPU gives every
    intermediate of a whole-grid summary its own buffer (≈ 1.3 GB at 4096²); a block's are a
    few MB. Every column is computed as it would be alone."""
    if grids[0].shape[0] <= _COLUMNS:
        return fn(*grids)
    return blockwise(lambda blocks: fn(*blocks), grids, _COLUMNS)


def label_stats(labels, notes, how) -> LabelStats:
    """The `LabelStats` of one condition's label grid (nβ, nr) with the queue's notes and the
    labeller's `How` codes."""

    def columns(labels, notes, how):
        count = lambda m: jnp.sum(m, axis=-1, dtype=jnp.int32)
        undecided = labels == int(Outcome.UNDECIDED)
        reasons = jnp.stack([count(undecided & (notes == int(r))) for r in UndecidedReason], axis=-1)
        return reasons, count(how >= int(How.WORKING)), count(how == int(How.CERTIFIED))

    reasons, integrated, certified = jax.tree.map(lambda a: jnp.sum(a, axis=0),
                                                  by_columns(columns, labels, notes, how))
    return LabelStats(reasons=reasons, integrated=integrated, certified=certified)


def summarise_one(labels, prepared: Prepared, options: Summarising) -> RegionSummary:
    """The `RegionSummary` of one condition's label grid (nβ, nr) on `options.grid`, with the
    separatrix crossings of `prepared` where it holds one (`RegionOptions.summarising`)."""
    grid, sep = options.grid, prepared.separatrix
    dtype = prepared.equilibria.points.dtype
    if sep is None:
        cross = jnp.full((1, grid.shape[1] - 1), jnp.nan, dtype)
        bad = None
    else:
        cross = column_crossings(sep, grid)
        cells = boundary_cells(sep, grid)
        bad = jnp.sum(unexplained_cells(labels, cells) & ~dilate_cells(cells), dtype=jnp.int32)

    def columns(labels, cross):
        stable = labels >= 0
        r_lo, r_hi, _, length = _columns(stable, cross, grid)
        intervals, n_intervals = column_intervals(stable, cross, grid,
                                                   options.summary.max_intervals)
        return r_lo, r_hi, length, intervals, n_intervals, _column_counts(labels)

    if cross.shape[0] == 1:        # the same crossings in every column
        out = by_columns(lambda labels: columns(labels, cross), labels)
    else:
        out = by_columns(columns, labels, cross)
    r_lo, r_hi, length, intervals, n_intervals, counts = out
    edge_points, edge_fraction = edge_record(labels >= 0, jnp, dtype)
    return RegionSummary(r_lo=r_lo, r_hi=r_hi, intervals=intervals, n_intervals=n_intervals,
                         multi_interval=n_intervals > 1, area=column_area(length, grid),
                         counts=jnp.sum(counts, axis=0), unexplained=bad,
                         edge_points=edge_points, edge_fraction=edge_fraction)


def area_one(model, cond, options: RegionOptions, stable) -> jax.Array:
    """Stable area (rad·rad/s) of one condition with the stable mask (nβ, nr) held fixed and the
    boundary placed by the separatrix crossings: differentiable in `model` and `cond` (the
    separatrix kernel, then the column summary)."""
    sep = separatrices_one(model, cond, options.preparation(separatrices=True))
    return column_summary(jnp.asarray(stable), column_crossings(sep, options.grid), options.grid)[3]

