"""The atlas classifier's one algorithm, written once against a namespace `xp`.

`evaluate(xp, meta, data, ...)` checks a sweep's queries against its axes and runs the rule of
`pendjax.atlas.rule` (`rule.classify`, the steps below) unchanged with `xp` = `rule.NUMPY`, the
jax.numpy namespace that `pendjax.atlas.query` builds with `rule.namespace` and jits, or
`rule.SCALAR` (plain Python on floats: `pendjax.atlas.scalar`, the microsecond path of
`pendjax.atlas.lookup` for one query of Python numbers). The layout of a sweep is
`pendjax.atlas.layout`'s, the answers `pendjax.atlas.answers`', the choice of sweep
`pendjax.atlas.choice`'s. This module imports numpy only, never JAX.

**What a node holds.** `load` lays the surfaces of a sweep out as one row per (condition, β_r
column) node with everything a query needs from it (`FIELDS`; stored field-major: the fastest
gather on numpy and XLA:CPU alike is one per field):
`exists` (0/1), `undecided` (the column's UNDECIDED and LIMIT_CYCLE grid points — neither is
known to be on either side of the stable region's edge —; all n_r of them where the column
holds more stable intervals than the file stores, since the others are unknown), `cycle` (1
where the column's LIMIT_CYCLE points form one run of grid points) and `cycle·lo`, `cycle·hi`
(that run's lowest and highest r, rad/s; 0 where there is none), and per stable
interval k < K (K: the most any column of the sweep holds, ≤ the file's `interval` dimension) its
presence v_k (0/1) and bounds v_k·lo_k, v_k·hi_k (rad/s; 0 where absent). A file older than
version 3 gives each column its envelope [r_lo, r_hi] as the one interval. A field that is +0.0
at every node of the sweep (`SweepMeta.zero`: `undecided` and the cycle fields of a sweep without
UNDECIDED points and limit cycles) interpolates to +0.0 exactly, and is not read (`rule.blend`).

**The algorithm** (per query; docs/model.md §5 for the labels):
1. Each condition axis that varies in the sweep and β_r is located (its cell i with
   a_i ≤ x < a_{i+1}, exact: on an axis of at most `rule.SMALL_AXIS` nodes the count of inner
   nodes ≤ x; on a longer one a floor guess corrected by comparisons, on a uniform axis
   directly, on another through a table of buckets half its smallest spacing wide; bisection
   where that table would be too long) with the fraction t ∈ [0, 1] inside it, (x − a_i) over
   the cell's width a_{i+1} − a_i (stored per cell when the sweep is loaded).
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
   - a **limit cycle's run** [C_lo/C, C_hi/C] (interpolated as the intervals are) holds r where
     C > 0: where also every vertex holds a run (C = 1) and `E ≥ 1/2`, `LIMIT_CYCLE` (margin as
     for the labels below); where r is also in a present stable interval, the two contest it:
     `UNDECIDED` (never at a node, where the two are disjoint);
   - else `UNSTABLE_REGION_EXISTS` where `E ≥ 1/2`, else `NO_STABLE_REGION` (existence comes
     from the equilibria, which do not depend on the integration horizon). A present interval
     implies `E ≥ 1/2` (a stable column implies `exists`).
   `undecided = ν/n_r` (the interpolated share of the column's grid points left UNDECIDED) is
   returned with every answer (`Assessment`).
6. `INVALID` (margin NaN) for a NaN input, and with `out_of_range="nan"` for a query outside the
   sweep's axes.
7. `error` (rad/s) is the largest stored error bound (`margin_error`, `pendjax.atlas.bound`;
   NaN in a file older than version 5) of the simplex's vertices, and `confident` says the label
   is established: decided, and STABLE with r inside an interval that every vertex holds
   (weight 1) by more than `error`, or another label with r farther than `error` from every
   interval any vertex holds (weight > 0) and all vertices agreeing on `exists`. NaN error and
   INVALID queries are never confident. docs/atlas-format.md §2.3 justifies the bound.

At the atlas's own nodes every weight is exactly 0 or 1, so stored values are reproduced bit for
bit. numpy, the scalar path and JAX run the same float64 operations in the same order (XLA's
fused multiply-adds are kept apart: `rule.namespace`'s `rounded`), so they give the same labels and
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
was computed (`answers._Answered`: the sweep, the condition used, the arguments clipped, the omitted axes
taken at the nominal value). Where the sweep is chosen by coverage (`choice.choose`), an omitted axis
that a sweep varies is taken at the atlas's nominal value, so that a query inside a sweep that
varies its conditions is answered there, not clipped onto another.
"""

from __future__ import annotations

import numpy as np

from .._validate import real
from ..conventions import CONDITION_NAMES, canonical_path
from . import rule
from .answers import Assessment as Assessment  # re-exported: tests/test_display.py imports them here
from .answers import Classification as Classification
from .layout import TOL, Data, SweepMeta, widen

_AXIS_SET = frozenset(CONDITION_NAMES)

OUT_OF_RANGE = ("error", "clip", "nan")
"""The `out_of_range` modes (see the module docstring)."""


# -- queries against a sweep -----------------------------------------------------------------------


def _plan(meta: SweepMeta, mask: tuple) -> tuple:
    """`_make_plan` of the axes given (`mask`: a truth per `SweepMeta.names`), cached on `meta`."""
    cache = meta.__dict__.setdefault("_plans", {})
    if mask not in cache:
        cache[mask] = _make_plan(meta, {a for a, m in zip(meta.names, mask) if m})
    return cache[mask]


def _make_plan(meta: SweepMeta, given: set) -> tuple:
    """The matches a query with arguments `given` must satisfy in `meta`, as
    ((argument, index of the tie's varying leader or None, fixed value, tolerance), ...)."""
    missing = [d for d in meta.varying if d not in given]
    if missing:
        raise ValueError(f"{missing[0]} is required: it varies in {meta.describe()}")
    ties, checks = dict(meta.ties), []
    for name in meta.names:
        if name in given and name not in meta.varying:
            lead = ties.get(name)
            lo, hi = meta.span(name)
            index = meta.varying.index(lead) if lead in meta.varying else None
            checks.append((name, index, lo, TOL * max(1.0, abs(lo), abs(hi))))
    return tuple(checks)


def resolve(meta: SweepMeta, cond: dict) -> tuple:
    """Check the condition arguments (None or absent: omitted) against the sweep; returns
    (values of the varying dims, [(value, leader index or None, fixed value, tolerance)]).

    Raises `ValueError` for an omitted varying axis, `TypeError` for an unknown one.
    """
    check_names(cond, meta)
    get = cond.get
    checks = _plan(meta, tuple([get(a) is not None for a in meta.names]))
    return [cond[d] for d in meta.varying], [(cond[name], *rest) for name, *rest in checks]


def check_names(cond: dict, meta: SweepMeta | None = None) -> None:
    """Raise `TypeError` naming any condition argument that is not a condition axis (or a
    parameter axis of the sweep `meta`)."""
    allowed = _AXIS_SET if meta is None else frozenset(meta.names)
    if len(cond) > len(allowed) or not cond.keys() <= allowed:
        unknown = sorted(set(cond) - allowed)
        where = "" if meta is None else f" of {meta.describe()}"
        raise TypeError(f"unknown condition argument(s) {', '.join(unknown)}; "
                        f"expected {', '.join(CONDITION_NAMES if meta is None else meta.names)}"
                        f"{where}")


def query_parameters(params) -> dict:
    """The `params` argument of a query ({parameter path: value(s)}, None: none) with the paths
    in their stored spelling (`conventions.canonical_path`); TypeError for anything but a dict
    of string keys."""
    if params is None:
        return {}
    if not isinstance(params, dict) or not all(isinstance(k, str) for k in params):
        raise TypeError("params must be a dict {parameter path: value}, e.g. "
                        f"{{'tires.rear.mu': 0.8}}, got {params!r}")
    return {canonical_path(k): v for k, v in params.items()}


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
    return rule.inside(xp, meta, *_floats(xp, beta_r, r, cond, meta))



def check_out_of_range(out_of_range: str) -> None:
    """Raise `ValueError` unless `out_of_range` is one of `OUT_OF_RANGE`."""
    if out_of_range not in OUT_OF_RANGE:
        raise ValueError(f"out_of_range must be one of {', '.join(map(repr, OUT_OF_RANGE))}, "
                         f"got {out_of_range!r}")


def evaluate(xp, meta: SweepMeta, data: Data, beta_r, r, cond: dict, out_of_range: str = "error"):
    """(label, margin, undecided, error, confident, ok) of queries in one sweep (see the module
    docstring).

    `cond` maps condition axes to values (None or absent: omitted); all values broadcast. `ok` is
    false where a finite query lies outside the sweep's axes: with `out_of_range="error"` the
    caller raises there (`check_inside`), "nan" makes those queries INVALID, "clip" ignores it.
    """
    check_out_of_range(out_of_range)
    return rule.classify(xp, meta, data, *_floats(xp, beta_r, r, cond, meta), out_of_range == "nan")


def outside_message(meta: SweepMeta, beta_r, r, cond: dict) -> str:
    """A one-line description of the first argument (numpy values) that lies outside `meta`."""
    beta_r, r, xs, checks = _floats(np, beta_r, r, cond, meta)
    shape = np.broadcast_shapes(beta_r.shape, r.shape, *(x.shape for x in xs),
                                *(c[0].shape for c in checks))
    ranged = [("beta_r", beta_r, meta.beta_r[0], meta.beta_r[-1]), ("r", r, *meta.r_window)]
    ranged += [(d, x, a[0], a[-1]) for d, x, a in zip(meta.varying, xs, meta.axes)]
    for name, x, lo, hi in ranged:
        wlo, whi = widen(lo, hi)
        bad = np.isfinite(x) & ((x < wlo) | (x > whi))
        if bad.any():
            return (f"{name} = {float(x[bad].flat[0]):.6g} is outside [{lo:.6g}, {hi:.6g}] of "
                    f"{meta.describe()}")
    names = [n for n in meta.names if n in cond and cond[n] is not None and n not in meta.varying]
    for name, (y, index, value, tol) in zip(names, checks):
        target = np.broadcast_to(value if index is None else xs[index], shape)
        y = np.broadcast_to(y, shape)
        bad = np.isfinite(y) & np.isfinite(target) & (np.abs(y - target) > tol)
        if bad.any():
            lead = dict(meta.ties).get(name)
            what = f"{lead} (tied)" if lead else f"{value:.6g}"
            return f"{name} = {float(y[bad].flat[0]):.6g} must equal {what} in {meta.describe()}"
    return f"query outside {meta.describe()}"



ACCEPT = "; pass out_of_range='clip' or 'nan' (CLI: --out-of-range) to accept such queries"
"""The end of an `OutOfRange` message: how to accept such queries."""


class OutOfRange(ValueError):
    """A query outside the atlas's axes with `out_of_range="error"`."""


def check_inside(meta: SweepMeta, inside_mask, beta_r, r, cond: dict) -> None:
    """Raise `OutOfRange` (naming the first offending argument) unless every query is inside."""
    if inside_mask is not True and not np.all(inside_mask):
        raise OutOfRange(outside_message(meta, beta_r, r, cond) + ACCEPT)
