"""The classifier's rule, written once over a namespace `xp`: numpy (`NUMPY`), jax.numpy (the one
`pendjax.atlas.query` builds with `namespace` and jits) or the recording namespace of
`pendjax.atlas.scalar` (which compiles the rule into plain Python for one query of Python
numbers). `classify` runs steps 1–6 of `pendjax.atlas.interp`'s docstring on queries already
resolved against a sweep; the thresholds (`UNDECIDED_SHARE`, `CONTESTED`, the weight 1/2) are
stated only here. Each namespace gives the same float64 operations in the same order, so all
paths give the same answers bit for bit. Imports numpy only, never JAX.
"""

from __future__ import annotations

import functools
import types

import numpy as np

from ..conventions import Label
from .layout import FIELDS, Data, SweepMeta

UNDECIDED_SHARE = 0.1
"""A query outside the stable intervals is UNDECIDED where more than this share of its column's
grid points (interpolated) is UNDECIDED."""

CONTESTED = 1e-12
"""Weight below which vertices count as agreeing on an interval (rounding of exact 0/1 sums)."""

_STABLE, _UNSTABLE, _NONE, _UNDECIDED, _INVALID, _CYCLE = (int(v) for v in (
    Label.STABLE, Label.UNSTABLE_REGION_EXISTS, Label.NO_STABLE_REGION, Label.UNDECIDED,
    Label.INVALID, Label.LIMIT_CYCLE))


# -- the rule --------------------------------------------------------------------------------------


def classify(xp, meta: SweepMeta, data: Data, beta_r, r, xs: list, checks: list,
             outside_invalid: bool):
    """(label codes, margin, undecided share, error, confident, ok) of queries in sweep `meta`
    (steps 1–7 of `pendjax.atlas.interp`): `xs` the values of its varying dims, `checks` the
    given fixed or tied axes as `interp.resolve` gives them, all floats of the namespace. `ok` is
    false where a finite query lies outside the sweep's axes; `outside_invalid` makes those
    queries INVALID (`out_of_range="nan"`)."""
    ok = inside(xp, meta, beta_r, r, xs, checks)
    fields, error = interpolate(xp, meta, data, beta_r, xs)
    label, margin, undecided, confident = _decide(xp, meta, fields, r, error)
    bad = xp.logical_not(finite(xp, beta_r, r, xs, checks))
    if outside_invalid:
        bad = bad | xp.logical_not(ok)
    label = xp.where(bad, _INVALID, label)
    margin = xp.where(bad, xp.nan, margin)
    undecided = xp.where(bad, xp.nan, undecided)
    error = xp.where(bad, xp.nan, error)
    confident = confident & xp.logical_not(bad)
    return label, margin, undecided, error, confident, ok | bad


def interpolate(xp, meta: SweepMeta, data: Data, beta_r, xs: list) -> tuple[list, object]:
    """(the interpolated fields, the error bound) of queries at β_r and the varying dims' values
    `xs` (steps 1, 2 and 7 of `pendjax.atlas.interp`)."""
    index, ts = 0, []
    for a, axis, width, stride, inv, x, table in zip(meta.axes, data.axes, data.widths,
                                                     meta.strides, meta.steps, xs, data.cells):
        i, t = xp.locate(axis, width, a, inv, x, table)
        index = index + i * stride
        ts.append(t)
    ib, tb = xp.locate(data.beta_r, data.widths[-1], meta.beta_r, meta.beta_step, beta_r)
    ts.append(tb)
    corners, weights = xp.simplex(index + ib, ts, meta.node_strides)  # from the lower corner
    fields = xp.blend(data.rows, corners, weights, beta_r, meta.zero)
    error = xp.take(data.error, corners[0])  # the largest bound of the simplex's vertices
    for corner in corners[1:]:
        error = xp.maximum(error, xp.take(data.error, corner))
    return fields, error


def finite(xp, beta_r, r, xs: list, checks: list):
    """Per-query truth of "every value finite" of resolved queries (as `classify`'s)."""
    ok = xp.isfinite(beta_r) & xp.isfinite(r)
    for x in xs:
        ok = ok & xp.isfinite(x)
    for check in checks:
        ok = ok & xp.isfinite(check[0])
    return ok


def inside(xp, meta: SweepMeta, beta_r, r, xs: list, checks: list):
    """Per-query truth of "within the sweep's axes" (β_r, r window, varying, fixed, tied axes;
    NaN: false) of resolved queries (as `classify`'s)."""
    (b0, b1), (r0, r1) = meta.state_limits
    ok = (beta_r >= b0) & (beta_r <= b1) & (r >= r0) & (r <= r1)
    for x, (lo, hi) in zip(xs, meta.limits):
        ok = ok & (x >= lo) & (x <= hi)
    for y, index, value, tol in checks:
        ok = ok & (xp.abs(y - (value if index is None else xs[index])) <= tol)
    return ok


def locate(xp, axis, width, a: tuple, inv_step, x, table=None):
    """(cell index i, fraction t in [0, 1]) of `x` clamped to [a_0, a_{n−1}] on sorted `axis`
    (its values `a` as Python floats, `width` its cells' widths a_{i+1} − a_i; NaN: a valid
    cell, t NaN; the caller marks such queries INVALID)."""
    xc = xp.clip(x, a[0], a[-1])
    i = xp.cell(axis, a, xc, inv_step, table)
    return i, (xc - xp.take(axis, i)) / xp.take(width, i)


def _interval(xp, fields: list, k: int, r):
    """(weight W_k, lo_k, hi_k, signed distance to its nearer edge, rad/s) of interval k."""
    first = len(FIELDS) + 3 * k
    weight, lo, hi = fields[first: first + 3]
    safe = xp.where(weight > 0.0, weight, 1.0)
    lo, hi = lo / safe, hi / safe
    return weight, lo, hi, xp.minimum(r - lo, hi - r)


def _decide(xp, meta: SweepMeta, fields: list, r, error):
    """(label, margin, undecided share, confident) from the interpolated fields and the
    query's `error` bound (steps 3–5 and 7)."""
    exist, count, cycle, cycle_lo, cycle_hi = fields[:len(FIELDS)]
    weight0, lo0, top, m = _interval(xp, fields, 0, r)
    margin, split = xp.where(weight0 >= 0.5, m, -xp.inf), False
    possible = xp.where(weight0 > 0.0, m, -xp.inf)
    held = xp.where(weight0 >= 1.0 - CONTESTED, m, -xp.inf)
    for k in range(1, meta.intervals):
        weight, _, hi, m = _interval(xp, fields, k, r)
        margin = xp.maximum(margin, xp.where(weight >= 0.5, m, -xp.inf))
        possible = xp.maximum(possible, xp.where(weight > 0.0, m, -xp.inf))
        held = xp.maximum(held, xp.where(weight >= 1.0 - CONTESTED, m, -xp.inf))
        top = xp.maximum(top, xp.where(weight > 0.0, hi, -xp.inf))
        split = split | ((weight > CONTESTED) & (weight < weight0 - CONTESTED))
    contested = split & (r >= lo0) & (r <= top)
    stable = (margin >= 0.0) & xp.logical_not(contested)
    unknown = ((-margin <= count * meta.r_step) | (count > UNDECIDED_SHARE * meta.n_r)
               | ((weight0 < 0.5) & (count >= 0.5)) | contested)
    # a cycle's run of r: at r where some vertex holds one (its run interpolated like the
    # intervals); answered where every vertex holds one, contesting a stable answer
    safe = xp.where(cycle > 0.0, cycle, 1.0)
    on_cycle = (cycle > CONTESTED) & (r >= cycle_lo / safe) & (r <= cycle_hi / safe)
    both = stable & on_cycle
    stable = stable & xp.logical_not(both)
    exists = exist >= 0.5
    undecided = exists & xp.logical_not(stable) & (unknown | both)
    cycle_held = exists & xp.logical_not(stable) & xp.logical_not(both) & on_cycle & (
        cycle >= 1.0 - CONTESTED)
    label = xp.where(stable, _STABLE, xp.where(cycle_held, _CYCLE, xp.where(
        undecided, _UNDECIDED, xp.where(exists, _UNSTABLE, _NONE))))
    agreed = (exist <= CONTESTED) | (exist >= 1.0 - CONTESTED)
    outside = (possible < -error) & agreed  # beyond every interval any vertex holds, E agreed
    inside = held > error  # inside an interval every vertex holds
    # the bound covers the stable edges, not a cycle's interpolated run: a cycle is never confident
    confident = xp.logical_not(undecided | cycle_held) & (
        (stable & inside) | (xp.logical_not(stable) & outside))
    return label, xp.where(undecided, xp.nan, margin), count / meta.n_r, confident


# -- the namespaces --------------------------------------------------------------------------------

FUNCTIONS = ("asarray", "isfinite", "minimum", "maximum", "fmin", "abs", "clip", "where",
             "logical_not", "floor", "searchsorted", "inf", "nan")
"""The names `classify` and the array helpers use of an array module, besides `take` (a gather,
which each namespace does its fastest way), `cell` (the cell index of clamped values on a sorted
axis, exact), `locate` (the cell and the fraction in it: step 1), `simplex` (the vertices and
weights of step 2) and `blend` (the weighted sum of the vertices' fields)."""


NETWORKS = {1: (), 2: ((0, 1),), 3: ((0, 2), (0, 1), (1, 2)),
            4: ((0, 2), (1, 3), (0, 1), (2, 3), (1, 2)),
            5: ((0, 3), (1, 4), (0, 2), (1, 3), (0, 1), (2, 4), (1, 2), (3, 4), (2, 3)),
            6: ((0, 5), (1, 3), (2, 4), (1, 2), (3, 4), (0, 3), (2, 5), (0, 1), (2, 3), (4, 5),
                (1, 2), (3, 4))}
"""Sorting networks of d = 1..6 values (the fewest comparators known; d − 1 ≤ 5 condition
axes + β_r): comparator (i, j), i < j, puts the larger value at i."""


def sorted_simplex(xp, corner, ts: list, strides: tuple):
    """(nodes, weights) of the d+1 simplex vertices (step 2) of fractions `ts` (arrays) in the
    cell of lower corner node `corner`: the fractions sorted descending, with their axes'
    strides, by a sorting network (elementwise; the order of equal fractions does not matter,
    the vertex between them weighs 0)."""
    ts, steps = list(ts), list(strides)
    for i, j in NETWORKS[len(ts)]:
        exchange = (steps[j] - steps[i]) * (ts[i] < ts[j])  # by arithmetic: 2x numpy's where
        ts[i], ts[j] = xp.maximum(ts[i], ts[j]), xp.minimum(ts[i], ts[j])
        steps[i], steps[j] = steps[i] + exchange, steps[j] - exchange
    return vertices(corner, ts, steps)


def vertices(corner, ts: list, steps: list) -> tuple[list, list]:
    """(nodes, weights) of the simplex vertices of fractions `ts` sorted descending, with the
    strides `steps` of their axes: v_0 = `corner`, v_p = v_{p−1} + steps[p−1]; 1 − t_0,
    t_0 − t_1, …, t_{d−1}."""
    nodes, weights, node, previous = [corner], [], corner, 1.0
    for t, step in zip(ts, steps):
        node = node + step
        nodes.append(node)
        weights.append(previous - t)
        previous = t
    return nodes, weights + [previous]


SMALL_AXIS = 4
"""Axes of at most this many nodes are located by comparing with their inner nodes."""


def cell(xp, axis, a: tuple, xc, inv_step, table=None):
    """Cell i with a_i <= xc < a_{i+1} (i = n−2 at the last node) of values clamped to
    [a_0, a_{n−1}] on sorted `axis` (its values `a` as Python floats): on a short axis
    (`SMALL_AXIS`) the count of inner nodes a_k <= xc; else a floor guess (on a uniform axis
    directly, else through the bucket `table` of `cell_guess`) corrected by one comparison each
    way (exact), or bisection where `inv_step` is None. NaN: some valid cell."""
    n = len(a)
    if n <= SMALL_AXIS:  # two nodes: 0 (xc > a_1 never holds) per query, as a constant cell's
        i = 0 + (xc >= a[1] if n > 2 else xc > a[1])  # width lets XLA divide by its reciprocal
        for node in a[2:-1]:
            i = i + (xc >= node)
        return i
    if inv_step is None:
        return xp.clip(xp.searchsorted(axis, xc, side="right") - 1, 0, n - 2)
    guess = xp.floor((xc - a[0]) * inv_step)  # >= 0: xc >= a_0; fmin takes NaN to the bound
    if table is not None:
        g = xp.take(table, xp.fmin(guess, table.shape[0] - 1).astype(int))
    else:
        g = xp.fmin(guess, n - 2).astype(int)
    g = g - (xc < xp.take(axis, g))
    return g + ((xc >= xp.take(axis, g + 1)) & (g < n - 2))


def blend(xp, columns, nodes: list, weights: list, query, zero=()) -> list:
    """The fields Σ_p w_p F[v_p] of field-major `columns` (fields, nodes) at the vertices
    `nodes`: one gather per field and vertex, summed in vertex order (the fastest layout on
    numpy and on XLA:CPU, where it is ~2.5x a gather of node rows; each field comes out
    contiguous). Each
    product is rounded before it is added (`xp.rounded`, given a `query` array), as numpy does.
    The fields `zero` (`SweepMeta.zero`: +0.0 at every node) are the number 0.0, what the sum
    gives them wherever the weights are finite (≥ +0.0, the first one's product +0.0): no
    gather (NaN weights come from NaN queries, which are INVALID whatever their fields)."""
    fields = []
    for k, column in enumerate(columns):
        if k in zero:
            fields.append(0.0)
            continue
        total = xp.rounded(xp.take(column, nodes[0]) * weights[0], query)
        for vertex, weight in zip(nodes[1:], weights[1:]):
            total += xp.rounded(xp.take(column, vertex) * weight, query)  # in place on numpy
        fields.append(total)
    return fields


def namespace(module, take, rounded=lambda product, query: product) -> types.SimpleNamespace:
    """The `xp` of `classify` over an array module (numpy, jax.numpy): its `FUNCTIONS`, the
    elementwise cell search, sorted simplex and blend above, `take(array, index)` (a gather
    of indices known to be in bounds) and `rounded(product, query)` (the product as rounded on
    its own, never fused into the add that follows it: the identity on numpy)."""
    xp = types.SimpleNamespace(**{k: getattr(module, k) for k in FUNCTIONS}, take=take,
                               rounded=rounded)
    xp.cell = functools.partial(cell, xp)
    xp.locate = functools.partial(locate, xp)
    xp.simplex = functools.partial(sorted_simplex, xp)
    xp.blend = functools.partial(blend, xp)
    return xp


NUMPY = namespace(np, np.ndarray.take)
NUMPY.clip = (getattr(np, "_core", None) or np.core).umath.clip
"""numpy as the `xp` of `classify` (`Data.rows` field-major, as `load` gives it; `clip` the
ufunc itself: the loop of `np.clip` without its Python wrapper)."""
