"""The classifier's worst answer over an interval of one parameter axis, exact for its interpolant.

`worst_case(meta, data, beta_r, r, cond, path, lo, hi)` evaluates the classifier of
`pendjax.atlas.rule` (numpy) at a finite set of values of parameter `path` in [lo, hi] per query
that provably holds its worst answer, and returns the worst. docs/atlas-format.md §4.1 gives the
argument; in short: along the interval the query's simplex changes only where the parameter
crosses a node or its fraction crosses another axis's (`breakpoints`), between those every
interpolated field is linear in the parameter, and the rule's decisions and its margin (a max of
mins of ratios of linear fields) change branch only at the roots of the linear and quadratic
expressions `_roots` lists; between two consecutive roots the answer is one monotone ratio, so
its worst lies at a root, or next to one (`OFFSETS`). Imports numpy only.

The worst answer ranks UNDECIDED and INVALID (NaN margin) lowest, then every other label that is
not STABLE by its margin, then STABLE by its margin: so a query is STABLE in the worst case only
where every candidate is, and `confident` only where every candidate is confidently STABLE (a
worst answer that is not STABLE keeps its own flag: it says the state is established not stable
at that parameter value).
"""

from __future__ import annotations

import numpy as np

from ..conventions import Label
from . import interp, rule
from .layout import FIELDS, TOL, Data, SweepMeta

OFFSETS = (1.0, 64.0, 4096.0)
"""Each candidate is also taken this many float spacings (at the interval's larger end) either
side: where the rule switches branch at a root, the side whose answer is worse is open (the
answer there tends to a value it does not take at the root), and the computed root may be a few
roundings off the rule's own switch; 4096 spacings (~1e-12 relative) stays round-off."""

CHUNK = 32
"""Queries per numpy pass (each has a few thousand candidates)."""

_STABLE = int(Label.STABLE)


def check_interval(meta: SweepMeta, path: str, interval, out_of_range: str) -> tuple:
    """(axis index in `meta.varying`, lo, hi) of the interval (lo, hi) of parameter `path`:
    ValueError naming it unless `meta` varies `path` and lo ≤ hi are finite and inside its axis
    (within `TOL`; clamped onto it with `out_of_range="clip"`)."""
    if path not in meta.varying:
        raise ValueError(f"over: {path!r} is not an axis that {meta.describe()} varies "
                         f"(its varying axes: {', '.join(meta.varying)})")
    lo, hi = bounds(path, interval)
    j = meta.varying.index(path)
    a = meta.axes[j]
    tol = TOL * max(1.0, abs(a[0]), abs(a[-1]))
    if out_of_range == "clip":
        lo, hi = min(max(lo, a[0]), a[-1]), min(max(hi, a[0]), a[-1])
    elif lo < a[0] - tol or hi > a[-1] + tol:
        raise interp.OutOfRange(f"over: {path!r} = ({lo:g}, {hi:g}) is outside [{a[0]:g}, "
                                f"{a[-1]:g}] of {meta.describe()}" + interp.ACCEPT)
    return j, min(max(lo, a[0]), a[-1]), min(max(hi, a[0]), a[-1])


def breakpoints(meta: SweepMeta, data: Data, j: int, lo: float, hi: float, beta_r, xs: list):
    """(queries, B) sorted values of varying axis `j` in [lo, hi] where a query's simplex may
    change: lo, hi, the axis's nodes between, and in each cell the value whose fraction equals
    another varying axis's or β_r's fraction at the query (`xs` and `beta_r`: (queries, 1))."""
    a = np.asarray(meta.axes[j])
    others = [rule.locate(rule.NUMPY, data.axes[i], data.widths[i], meta.axes[i], meta.steps[i],
                          x, data.cells[i])[1] for i, x in enumerate(xs) if i != j]
    others.append(rule.locate(rule.NUMPY, data.beta_r, data.widths[-1], meta.beta_r,
                              meta.beta_step, beta_r)[1])
    cells = [c for c in range(a.size - 1) if a[c] < hi and a[c + 1] > lo]
    n = beta_r.shape[0]
    points = [np.full((n, 1), lo), np.full((n, 1), hi),
              np.broadcast_to(a[(a > lo) & (a < hi)], (n, int(((a > lo) & (a < hi)).sum())))]
    for c in cells:
        points += [a[c] + t * (a[c + 1] - a[c]) for t in others]
    b = np.clip(np.concatenate([np.broadcast_to(p, (n, p.shape[1])) for p in points], 1), lo, hi)
    return np.sort(np.where(np.isnan(b), lo, b), axis=1)


def _roots(f0: dict, f1: dict, r, error, meta: SweepMeta):
    """Values s in [0, 1] (NaN: none) of a piece p = p0 + s·(p1 − p0) where a decision of the rule
    or the branch of its margin may switch: the zeros of the linear and quadratic expressions in
    s of the fields (`f0`, `f1`: name → values at the piece's ends; `error` constant on it)."""
    d = {k: f1[k] - f0[k] for k in f0}
    lin = lambda k, c=0.0, w=None: (f0[k] - c * (1.0 if w is None else f0[w]),
                                    d[k] - c * (0.0 if w is None else d[w]))
    linear = [lin("exists", c) for c in (0.5, rule.CONTESTED, 1 - rule.CONTESTED)]
    linear += [lin("undecided", c) for c in (rule.UNDECIDED_SHARE * meta.n_r, 0.5)]
    linear += [lin("cycle", c) for c in (rule.CONTESTED, 1 - rule.CONTESTED)]
    linear += [lin("cycle_lo", r, "cycle"), lin("cycle_hi", r, "cycle")]
    quadratic, terms = [], []
    for k in range(meta.intervals):
        w = f"W{k}"
        linear += [lin(w, c) for c in (0.0, 0.5, rule.CONTESTED, 1 - rule.CONTESTED)]
        if k:
            linear.append((f0[w] - f0["W0"] + rule.CONTESTED, d[w] - d["W0"]))
        for x, sign in ((f"L{k}", 1.0), (f"H{k}", -1.0)):
            linear += [lin(x, c, w) for c in (r, r + error, r - error)]
            u = (sign * (r * f0[w] - f0[x]), sign * (r * d[w] - d[x]))  # term·W (r − lo, hi − r)
            quadratic.append((u, (1.0, 0.0), (meta.r_step * f0["undecided"],  # −term = ν·Δr
                                              meta.r_step * d["undecided"]), (f0[w], d[w])))
            terms.append((u, (f0[w], d[w])))
    for i, (u, wu) in enumerate(terms):  # two terms equal: u_i·W_j = u_j·W_i
        for v, wv in terms[i + 1:]:
            quadratic.append((u, wv, (-v[0], -v[1]), wu))
    roots = [np.divide(-c, s, out=np.full(r.shape, np.nan), where=s != 0)  # c + s·slope = 0
             for c, s in ((np.broadcast_to(c, r.shape), np.broadcast_to(s, r.shape))
                          for c, s in linear)]
    for (u0, du), (v0, dv), (w0, dw), (z0, dz) in quadratic:  # u·v + w·z = 0
        roots += _quadratic(du * dv + dw * dz, u0 * dv + v0 * du + w0 * dz + z0 * dw,
                            u0 * v0 + w0 * z0, r.shape)
    s = np.stack(roots, -1)
    return np.where((s >= 0.0) & (s <= 1.0), s, np.nan)


def _quadratic(a, b, c, shape) -> list:
    """The two real roots of a·s² + b·s + c (NaN where none; the linear root where a = 0)."""
    a, b, c = (np.broadcast_to(np.asarray(x, float), shape) for x in (a, b, c))
    disc = b * b - 4.0 * a * c
    q = -0.5 * (b + np.copysign(np.sqrt(np.where(disc >= 0.0, disc, np.nan)), b))
    one = np.where(a != 0.0, q / np.where(a != 0.0, a, 1.0), -c / np.where(b != 0.0, b, np.nan))
    two = np.where(q != 0.0, c / np.where(q != 0.0, q, 1.0), np.nan)
    return [one, np.where(a != 0.0, two, np.nan)]


def _fields(meta: SweepMeta, data: Data, beta_r, xs: list, j: int, p) -> tuple[dict, object]:
    """(field name → interpolated values, error bound) at the values `p` of varying axis `j`."""
    xs = [p if i == j else x for i, x in enumerate(xs)]
    fields, error = rule.interpolate(rule.NUMPY, meta, data, beta_r, xs)
    names = [*FIELDS] + [f"{c}{k}" for k in range(meta.intervals) for c in "WLH"]
    return {k: np.broadcast_to(v, p.shape) for k, v in zip(names, fields)}, error


def candidates(meta: SweepMeta, data: Data, beta_r, r, xs: list, j: int, lo: float, hi: float):
    """(queries, M) values of varying axis `j` in [lo, hi] that hold each query's worst answer
    (`beta_r`, `r`, `xs`: (queries, 1) arrays)."""
    b = breakpoints(meta, data, j, lo, hi, beta_r, xs)
    p0, p1 = b[:, :-1], b[:, 1:]
    at_b, _ = _fields(meta, data, beta_r, xs, j, b)  # the pieces' ends, each interpolated once
    f0, f1 = ({k: v[:, :-1] for k, v in at_b.items()}, {k: v[:, 1:] for k, v in at_b.items()})
    _, error = _fields(meta, data, beta_r, xs, j, 0.5 * (p0 + p1))  # the piece's vertices
    with np.errstate(all="ignore"):
        s = _roots(f0, f1, np.broadcast_to(r, p0.shape), error, meta)
    inner = p0[..., None] + s * (p1 - p0)[..., None]
    points = np.concatenate([b, 0.5 * (p0 + p1), inner.reshape(b.shape[0], -1)], 1)
    points = np.where(np.isnan(points), lo, points)
    spacing = np.spacing(max(abs(lo), abs(hi), np.finfo(float).tiny))
    steps = np.array([0.0, *OFFSETS, *(-x for x in OFFSETS)]) * spacing
    return np.clip((points[..., None] + steps).reshape(b.shape[0], -1), lo, hi)


def worst_case(meta: SweepMeta, data: Data, beta_r, r, cond: dict, path: str, interval,
               out_of_range: str = "error") -> tuple:
    """(label, margin, undecided, error, confident, ok, arg-worst value of `path`) of queries
    (`cond`: the condition and parameter arguments, `path` omitted) over `path` in `interval`."""
    interp.check_out_of_range(out_of_range)
    j, lo, hi = check_interval(meta, path, interval, out_of_range)
    given = {k: np.asarray(v, np.float64) for k, v in cond.items() if v is not None and k != path}
    args = [np.asarray(beta_r, np.float64), np.asarray(r, np.float64), *given.values()]
    shape = np.broadcast_shapes(*(a.shape for a in args))
    flat = [np.broadcast_to(a, shape).reshape(-1, 1) for a in args]
    size = flat[0].shape[0]
    out = [np.empty(size, t) for t in (np.int8, float, float, float, bool, bool, float)]
    for start in range(0, size, CHUNK):
        b, rr, *values = (a[start:start + CHUNK] for a in flat)
        part = dict(zip(given, values))
        xs, _ = interp.resolve(meta, {**part, path: np.full_like(b, lo)})
        p = candidates(meta, data, b, rr, xs, j, lo, hi)
        label, margin, undecided, error, confident, ok = interp.evaluate(
            rule.NUMPY, meta, data, b, rr, {**part, path: p}, out_of_range)
        if out_of_range == "error":
            interp.check_inside(meta, ok, b, rr, {**part, path: p})
        k = _worst(label, margin)[:, None]
        worst = [np.take_along_axis(x, k, 1)[:, 0]
                 for x in (label, margin, undecided, error, confident, ok, p)]
        stable = worst[0] == _STABLE
        worst[4] = np.where(stable, (confident & (label == _STABLE)).all(1), worst[4])
        for whole, piece in zip(out, worst):
            whole[start:start + CHUNK] = piece
    return tuple(x.reshape(shape) for x in out)


def _worst(label, margin):
    """Per row, the index of the worst answer: NaN margins (UNDECIDED, INVALID) first, then the
    labels other than STABLE, then STABLE, each by the lowest margin (the first of equals)."""
    rank = np.where(np.isnan(margin), 0, np.where(label == _STABLE, 2, 1))
    low = rank == rank.min(1, keepdims=True)
    return np.argmin(np.where(low, np.where(np.isnan(margin), -np.inf, margin), np.inf), 1)


def bounds(path: str, interval) -> tuple[float, float]:
    """(lo, hi) of the interval given for axis `path`: ValueError naming it unless two finite
    numbers with lo ≤ hi."""
    try:
        lo, hi = (float(v) for v in interval)
    except (TypeError, ValueError):
        raise ValueError(f"over: {path!r} needs an interval (lo, hi) of two numbers, "
                         f"got {interval!r}") from None
    if not (np.isfinite(lo) and np.isfinite(hi) and lo <= hi):
        raise ValueError(f"over: {path!r} = ({lo:g}, {hi:g}) must be finite with lo <= hi")
    return lo, hi
