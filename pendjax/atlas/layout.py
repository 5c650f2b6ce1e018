"""How a sweep's surfaces are laid out for the classifier: `SweepMeta` (its static description:
axes, strides, limits, the cell guess of each axis) and `Data` (its arrays), both made by `load`
from a stored sweep; the algorithm over them is `pendjax.atlas.interp`'s. Imports numpy only.

A node is one (condition, β_r column) of the sweep; its row holds `FIELDS` and per stable interval
k (v_k, v_k·lo_k, v_k·hi_k) (interp's docstring says what they mean), stored field-major: an array
(fields, nodes), nodes in C order of (varying dims, β_r).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any, NamedTuple

import numpy as np

from .. import conventions as cv

TOL = 1e-6
"""Relative tolerance (of max(1, |axis end|)) for matching a fixed axis or an axis end."""

FIELDS = ("exists", "undecided", "cycle", "cycle_lo", "cycle_hi")
"""The first fields of a node row; interval k adds (v_k, v_k·lo_k, v_k·hi_k) after them."""


@dataclasses.dataclass(frozen=True, eq=False)
class SweepMeta:
    """Static description of one sweep group (hashed by identity: a cheap jit static argument).

    - `varying`: the varying condition axes, storage order; `axes`: their values; `strides`: their
      strides in the node rows (β_r's is 1); `limits`: their (lo, hi) widened by the tolerance.
    - `fixed`: axis → value of the axes with one value; `ties`: follower → leader.
    - `beta_r`: the grid's β_r axis; `r_window`: (lo, hi) of the grid's r axis; `n_r`: its points.
    - `intervals`: K, the stable intervals per node row.
    - `steps`: per varying axis, 1 / the width of the buckets of its cell guess (its spacing
      where uniform, else that of its `Data.cells` table; None: bisection), from `cell_guess`.
    - `nominal`: axis → the atlas's nominal value (its spec's `[nominal]`), which an omitted
      axis that the sweep varies takes where the sweep is chosen by coverage (`choose`).
    - `zero`: the fields (rows of `Data.rows`) that are +0.0 at every node (a sweep without
      UNDECIDED points or limit cycles: 4 of its 8 fields): their interpolation is +0.0 exactly
      at any finite query, so the rule reads nothing of them (`rule.blend`).
    - `units`: parameter axis (path) → its stored units (`unit` gives any axis's).
    """

    name: str
    varying: tuple[str, ...]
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
    zero: tuple[int, ...] = ()
    units: tuple[tuple[str, str], ...] = ()

    def unit(self, name: str) -> str:
        """The units of a condition axis (`conventions.AXES`) or of a parameter axis of the sweep
        (as stored; "" where the sweep has no such axis)."""
        axis = cv.AXES.get(name)
        return axis.units if axis is not None else dict(self.units).get(name, "")

    @functools.cached_property
    def limits(self) -> tuple[tuple[float, float], ...]:
        return tuple(widen(a[0], a[-1]) for a in self.axes)

    @functools.cached_property
    def state_limits(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """Widened (lo, hi) of β_r and of r."""
        return widen(self.beta_r[0], self.beta_r[-1]), widen(*self.r_window)

    @functools.cached_property
    def node_strides(self) -> tuple[int, ...]:
        """The strides of the varying axes and β_r in the node rows."""
        return self.strides + (1,)

    @functools.cached_property
    def r_step(self) -> float:
        """Δr, the grid's r spacing (rad/s)."""
        return (self.r_window[1] - self.r_window[0]) / (self.n_r - 1)

    def span(self, name: str) -> tuple[float, float]:
        """(first, last) value of a condition axis of the sweep (tied ones: their leader's)."""
        name = dict(self.ties).get(name, name)
        if name in self.varying:
            a = self.axes[self.varying.index(name)]
            return a[0], a[-1]
        v = dict(self.fixed)[name]
        return v, v

    @functools.cached_property
    def names(self) -> tuple[str, ...]:
        """The condition arguments of a query: the five condition axes, then the sweep's
        parameter axes (dotted paths, format version 7), varying, fixed and tied."""
        dims = (*self.varying, *(d for d, _ in self.fixed), *(f for f, _ in self.ties))
        return cv.CONDITION_NAMES + tuple(dict.fromkeys(d for d in dims if "." in d))

    @functools.cached_property
    def beta_step(self) -> float | None:
        return _inverse_step(self.beta_r)

    def describe(self) -> str:
        parts = [f"{d} [{a[0]:.4g}, {a[-1]:.4g}]" for d, a in zip(self.varying, self.axes)]
        parts += [f"{d} = {v:.4g}" for d, v in self.fixed]
        parts += [f"{f} = {lead}" for f, lead in self.ties]
        return f"sweep {self.name!r}: " + ", ".join(parts)


def _inverse_step(a) -> float | None:
    """1/h of an axis of uniform spacing h (to 1e-9 relative; so a floor(x/h) guess of the cell is
    at most one off), else None."""
    a = np.asarray(a, np.float64)
    if a.size < 2 or not a[-1] - a[0] > (a.size - 1) * np.finfo(np.float64).tiny:
        return None  # one node, or no spacing whose reciprocal is finite
    d = np.diff(a)
    h = (a[-1] - a[0]) / (len(a) - 1)
    return 1.0 / h if np.all(np.abs(d - h) <= 1e-9 * abs(h)) else None


def cell_guess(a, most: int = 1 << 16) -> tuple[float | None, Any]:
    """(1/w, table) of the floor guess of `pendjax.atlas.rule`'s cell search on a sorted axis: on
    a uniform axis w is its spacing and there is no table (None); on another w ≤ half its smallest spacing, so that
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


def widen(lo: float, hi: float) -> tuple[float, float]:
    """(lo, hi) widened by the tolerance `TOL` of their size."""
    t = TOL * max(1.0, abs(lo), abs(hi))
    return lo - t, hi + t


class Data(NamedTuple):
    """The arrays of one sweep, in the namespace's own type (numpy or jax arrays).

    `axes` (per varying dim) and `beta_r` are the axis values, `widths` per varying dim and
    then β_r the widths of their cells (a_{i+1} − a_i, so that locating a query reads one value
    less; then NaN, never read: XLA takes a gather from a one-value table for that number,
    and divides by its reciprocal, rounded apart), `cells` per varying dim the
    bucket → cell table of `cell_guess` (None for a uniform axis or bisection); `rows` the node
    rows (see the
    module docstring), nodes in C order of (varying dims, β_r), in the layout of the namespace's
    `blend`: an array (fields, nodes), field-major, as `load` gives it; `error` per node the
    margin's error bound next to it (rad/s; `margin_error`, `pendjax.atlas.bound`), NaN in a
    file older than version 5 (no stored bound).
    """

    axes: tuple
    beta_r: Any
    rows: Any
    cells: tuple
    error: Any = None
    widths: tuple = ()


def load(sweep, nominal: dict | None = None) -> tuple[SweepMeta, Data]:
    """(meta, numpy data) of a `pendjax.atlas.store.SweepData` group; `nominal`: axis → the
    atlas's nominal value (default `pendjax.conventions.NOMINAL`)."""
    shape = sweep.shape
    varying = tuple(d for d, n in zip(sweep.dims, shape) if n > 1)
    axes = tuple(np.asarray(sweep.axis(d), np.float64) for d in varying)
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
    # a LIMIT_CYCLE point is undecided as to the stable region's edge, as it was before cycles
    # were detected, so every other answer stays what it was
    undecided = undecided + np.asarray(sweep.read("n_limit_cycle_column")).reshape(-1)
    undecided = np.where(count > held, float(r.size), undecided)  # unstored intervals: unknown
    c_lo = np.asarray(sweep.read("limit_cycle_lo"), np.float64).reshape(-1)
    c_hi = np.asarray(sweep.read("limit_cycle_hi"), np.float64).reshape(-1)
    cycle = np.isfinite(c_lo) & np.isfinite(c_hi)
    error = (np.asarray(sweep.read("margin_error"), np.float64).reshape(-1)
             if "margin_error" in sweep.variables else np.full(undecided.shape, np.nan))
    columns = [np.repeat(exists, nb), undecided, cycle.astype(np.float64),
               np.where(cycle, c_lo, 0.0), np.where(cycle, c_hi, 0.0)]
    for k in range(max(1, int(held.max(initial=0)))):
        valid = (k < held) & np.isfinite(lo[:, k]) & np.isfinite(hi[:, k])
        columns += [valid.astype(np.float64), np.where(valid, lo[:, k], 0.0),
                    np.where(valid, hi[:, k], 0.0)]
    guesses = [cell_guess(a) for a in axes]
    meta = SweepMeta(name=sweep.name, varying=varying, axes=tuple(tuple(map(float, a)) for a in axes),
                     strides=strides, fixed=fixed, ties=tuple(sorted(sweep.ties.items())),
                     beta_r=tuple(map(float, beta_r)), r_window=(float(r[0]), float(r[-1])),
                     n_r=int(r.size), intervals=(len(columns) - len(FIELDS)) // 3,
                     steps=tuple(inv for inv, _ in guesses),
                     nominal=tuple({**cv.NOMINAL, **(nominal or {})}.items()),
                     zero=tuple(k for k, c in enumerate(columns)
                                if not np.any(c) and not np.any(np.signbit(c))),
                     units=tuple((d, sweep.units(d)) for d in (*sweep.dims, *sweep.ties) if "." in d))
    return meta, Data(axes=axes, beta_r=beta_r, rows=np.stack(columns),
                      cells=tuple(table for _, table in guesses), error=error,
                      widths=tuple(np.append(np.diff(a), np.nan) for a in (*axes, beta_r)))

