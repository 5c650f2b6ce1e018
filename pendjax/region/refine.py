"""Coarse-to-fine grid labels: integrate the frames of coarse cells, split only the cells whose
frame is not uniform, fill the others.

Level s (a power of two, from the first stride S down to 2) cuts the grid into cells between the
lines i ∈ {0, s, 2s, …} ∪ {nβ − 1} and j ∈ {0, s, 2s, …} ∪ {nr − 1}. At the first level every
grid point on a line is integrated. A cell of a level is *alive* if it is a quarter of an open cell
of the level above (every cell is alive at the first level); an alive cell is *open* if its frame —
every grid point on its four edges, not only its corners — holds more than one label, or if it
holds a seed (an equilibrium inside the window; under method "both" also a point of a traced
separatrix). An open cell is split: the grid points of its middle row and column are integrated,
and its four quarters are alive at the next level. An alive cell that is not open is *closed*: its
interior is filled with the label of its frame. The frames of alive cells are always integrated
(they are lines of the first level or middle lines of their parent), so every decision is made
on integrated labels.

Why a feature one grid cell wide is not missed. Take the grid's labels as the reference (every
point integrated) and a point p that filling would label wrongly: p lies inside a closed cell
whose frame is uniform with another label. The points of p's label that are 8-connected to p (its
feature, at the grid's resolution) cannot reach the frame — they would put a second label on
it — so the whole feature lies strictly inside that cell: it is an island narrower than the cell,
touching none of the lines drawn so far. A tongue, a thin stable band or a one-cell-wide spur of
any region that is connected to the rest of its region therefore always crosses a line and is
found, however thin, and the frame rule needs no corner sampling to get lucky. What remains are
islands, and those hold what makes them: the basin of a stable equilibrium contains that
equilibrium (a seed); trajectories that leave the escape box run out of any island to the
window's edge, so a DIVERGED island cannot exist; an UNDECIDED island sits at a saddle or an
unstable equilibrium (seeds). Features connected only through a neck thinner than one grid cell
are where this argument stops (they are not features of the grid either); `LabelOptions.guard`
and the labeller's re-checks integrate every filled point near a label change.

Cost: a boundary crossing ℓ grid cells opens about ℓ/s cells of level s, each costing 2s points,
so every level costs O(ℓ) and the whole descent O(ℓ log S) plus the first level's lines,
O(n²/S): with S ∝ n (`LabelOptions.coarse` cells per axis at the first level) the time grows
with n, not n². The levels loop on the host, with one sync per level (the number of points to
integrate, which sets the number of queue calls).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from .._batch import bucket
from ..grid import StateGrid
from ..tracestore import stored
from .points import How, LabelGrid, compact, integrate, nonzero


_ALL_CELLS, _ALL_POINTS = 1 << 16, 1 << 20
"""Levels with at most `_ALL_CELLS` cells (over the batch) whose middle lines hold at most
`_ALL_POINTS` grid points enumerate all their cells (one compiled variant per level); larger ones
enumerate a power of two ≥ 4 × the open cells of the level above."""
_CELL_BLOCK = 16
"""Open cells are enumerated through the blocks of this many cells that hold one."""


def strides(shape, coarse: int) -> tuple[int, ...]:
    """The strides S, S/2, …, 2 of the levels: S is the largest power of two leaving at least
    `coarse` cells along the shorter axis (empty when the grid is too small to split)."""
    n = min(shape) - 1
    top = 1
    while 2 * top * coarse <= n:
        top *= 2
    return tuple(top >> k for k in range(top.bit_length() - 1))


def lines(n: int, s: int) -> np.ndarray:
    """Indices of the lines of stride s along an axis of n points: 0, s, 2s, … and n − 1."""
    return np.unique(np.append(np.arange(0, n - 1, s), n - 1))


def _segment_range(x, s: int, K: int, axis: int):
    """(min, max) of x over its K segments [l·s, min((l + 1)·s, n − 1)] along `axis` (ends
    included; n = x.shape[axis]): the new axis of K segments replaces `axis`."""
    n = x.shape[axis]
    pad = K * s + 1 - n
    if pad:
        last = jax.lax.slice_in_dim(x, n - 1, n, axis=axis)
        x = jnp.concatenate([x, jnp.repeat(last, pad, axis=axis)], axis=axis)
    body = jax.lax.slice_in_dim(x, 0, K * s, axis=axis)
    seg = body.reshape(x.shape[:axis] + (K, s) + x.shape[axis + 1:])
    end = jax.lax.slice_in_dim(x, s, K * s + 1, stride=s, axis=axis)
    return jnp.minimum(seg.min(axis + 1), end), jnp.maximum(seg.max(axis + 1), end)


def _on_lines(x, s: int, axis: int):
    """x at the lines of stride s along `axis` (0, s, 2s, … and the last index): a strided slice
    and, where the last index is not a multiple of s, that one slice more."""
    n = x.shape[axis]
    out = jax.lax.slice_in_dim(x, 0, n, stride=s, axis=axis)
    if (n - 1) % s:
        out = jnp.concatenate([out, jax.lax.slice_in_dim(x, n - 1, n, axis=axis)], axis=axis)
    return out


def _seeded(seeds, s: int, K: tuple[int, int], shape):
    """(B, Kβ, Kr) bool: cells of stride s within half a grid cell of a seed; `seeds` (B, M, 2)
    are grid-index coordinates (u, w), NaN where unused."""
    (Kb, Kr), (nb, nr) = K, shape
    B = seeds.shape[0]
    out = jnp.zeros((B, Kb * Kr), bool)
    rows = jnp.arange(B)[:, None]
    for du in (-0.5, 0.5):
        for dw in (-0.5, 0.5):
            u, w = seeds[..., 0] + du, seeds[..., 1] + dw
            ok = (u >= 0) & (u <= nb - 1) & (w >= 0) & (w <= nr - 1)     # False for NaN
            k = jnp.clip(jnp.floor(jnp.where(ok, u, 0.0) / s), 0, Kb - 1).astype(jnp.int32)
            l = jnp.clip(jnp.floor(jnp.where(ok, w, 0.0) / s), 0, Kr - 1).astype(jnp.int32)
            out = out.at[rows, jnp.where(ok, k * Kr + l, Kb * Kr)].set(True, mode="drop")
    return out.reshape(B, Kb, Kr)


def _split_points(open_, how, s: int, shape, cap: int):
    """(points, count): the grid points of the middle rows and columns of the open cells of
    stride s (at most `cap` of them) that are not yet integrated, as flat indices
    c·nβ·nr + i·nr + j."""
    nb, nr = shape
    B, Kb, Kr = open_.shape
    n_cells = B * Kb * Kr
    flat = jnp.pad(open_.reshape(-1), (0, -n_cells % _CELL_BLOCK))
    cells = compact(flat, size=cap, n_blocks=min(cap, flat.size // _CELL_BLOCK), block=_CELL_BLOCK)
    cells = jnp.minimum(cells, n_cells)
    c, k, l = cells // (Kb * Kr), (cells % (Kb * Kr)) // Kr, cells % Kr
    t = jnp.arange(1, s)
    half = s // 2
    row_i, row_j = jnp.broadcast_to((k * s + half)[:, None], (cap, s - 1)), l[:, None] * s + t
    col_i, col_j = k[:, None] * s + t, jnp.broadcast_to((l * s + half)[:, None], (cap, s - 1))
    i = jnp.concatenate([row_i, col_i], axis=1)
    j = jnp.concatenate([row_j, col_j], axis=1)
    centre = jnp.concatenate([jnp.zeros(s - 1, bool), t == half])
    ok = (i < nb - 1) & (j < nr - 1) & ~centre & (cells < n_cells)[:, None]
    p = c[:, None] * (nb * nr) + jnp.where(ok, i * nr + j, 0)
    ok = ok & (how.reshape(-1)[p] <= int(How.FILLED))
    flat = ok.reshape(-1)
    sel = jnp.nonzero(flat, size=flat.size, fill_value=0)[0]
    return p.reshape(-1)[sel].astype(jnp.int32), jnp.sum(flat, dtype=jnp.int32)


@stored(static_argnames=("s", "shape", "cap"))
def _level(labels, how, parent, seeds, *, s: int, shape, cap: int):
    """One level of stride s: (closed, open, fill label, points to integrate, their count, open
    count) of its cells (B, Kβ, Kr); the alive cells are the quarters of the open cells `parent`
    of stride 2s (every cell at the first level: `parent` None), at most `cap` of them open."""
    nb, nr = shape
    K = (lines(nb, s).size - 1, lines(nr, s).size - 1)
    if parent is None:
        alive = jnp.ones((labels.shape[0],) + K, bool)
    else:
        alive = _expand(_expand(parent, 2, K[0], axis=1), 2, K[1], axis=2)
    hmin, hmax = _segment_range(_on_lines(labels, s, 1), s, K[1], axis=2)   # (B, Kβ + 1, Kr)
    vmin, vmax = _segment_range(_on_lines(labels, s, 2), s, K[0], axis=1)   # (B, Kβ, Kr + 1)
    lo = jnp.minimum(jnp.minimum(hmin[:, :-1], hmin[:, 1:]), jnp.minimum(vmin[..., :-1], vmin[..., 1:]))
    hi = jnp.maximum(jnp.maximum(hmax[:, :-1], hmax[:, 1:]), jnp.maximum(vmax[..., :-1], vmax[..., 1:]))
    open_ = alive & ((lo != hi) | _seeded(seeds, s, K, shape))
    points, count = _split_points(open_, how, s, shape, cap)
    return alive & ~open_, open_, lo, points, count, jnp.sum(open_, dtype=jnp.int32)


def _frame_index(shape, s: int) -> np.ndarray:
    """Flat indices i·nr + j of the grid points on the lines of stride s."""
    nb, nr = shape
    on_line = np.zeros(shape, bool)
    on_line[lines(nb, s), :] = True
    on_line[:, lines(nr, s)] = True
    return np.flatnonzero(on_line)


@functools.partial(jax.jit, static_argnames=("s", "shape"))
def _frame(how, *, s: int, shape):
    """(points, count): the grid points on the lines of stride s not yet integrated."""
    B = how.shape[0]
    idx = _frame_index(shape, s)
    todo = how.reshape(B, -1)[:, idx] <= int(How.FILLED)
    sel, count = nonzero(todo, size=todo.size)
    p = (sel // idx.size) * (shape[0] * shape[1]) + jnp.asarray(idx, jnp.int32)[sel % idx.size]
    return p.astype(jnp.int32), count


def _expand(x, s: int, n: int, axis: int):
    """Cells along `axis` repeated to the n entries they cover (the entry s·K of an axis whose
    last index is a multiple of s belongs to the last cell): cell → its points at stride s, or
    parent cells → their children with s = 2."""
    out = jnp.repeat(x, s, axis=axis)
    have = out.shape[axis]
    if have < n:
        last = jax.lax.slice_in_dim(out, have - 1, have, axis=axis)
        out = jnp.concatenate([out, jnp.repeat(last, n - have, axis=axis)], axis=axis)
    return jax.lax.slice_in_dim(out, 0, n, axis=axis)


def _cells(n: int, s: int) -> int:
    return lines(n, s).size - 1


@functools.partial(jax.jit, static_argnames=("levels", "shape"), donate_argnums=0)
def _assemble(grid: LabelGrid, closed, fills, *, levels, shape):
    """Fill every point not integrated with the label of the closed cell around it (the finest
    level that closed one), marking it FILLED."""
    F = fills[0]
    for s, c, f in zip(levels[1:], closed[1:], fills[1:]):
        up = _expand(_expand(F, 2, _cells(shape[0], s), axis=1), 2, _cells(shape[1], s), axis=2)
        F = jnp.where(c, f, up)
    s = levels[len(fills) - 1]
    fine = _expand(_expand(F, s, shape[0], axis=1), s, shape[1], axis=2)
    todo = grid.how < int(How.WORKING)
    return LabelGrid(labels=jnp.where(todo, fine, grid.labels), notes=jnp.where(todo, 0, grid.notes),
                     how=jnp.where(todo, int(How.FILLED), grid.how).astype(jnp.int8))


def descend(model, cond, cert, grid: LabelGrid, seeds, geometry, work, label, *, shape, how: How):
    """The coarse-to-fine descent over `grid` (a batch's `LabelGrid`), integrating by the queue
    pass `work` (the working pass) with the `LabelOptions` `label` (first stride from
    `label.coarse`, horizon × `label.extend`) and writing `how`. Points already integrated are
    kept and not integrated again, so a second descent after labels changed only splits the
    cells that changed. Returns the `LabelGrid`, every point labelled."""
    levels = strides(shape, label.coarse)
    pts, n = _frame(grid.how, s=levels[0] if levels else 1, shape=shape)
    grid, _ = integrate(model, cond, cert, grid, pts, int(n), geometry, work, label, how=how)
    if not levels:
        return grid
    closed, fills = [], []
    parent = None
    cap = grid.labels.shape[0] * _cells(shape[0], levels[0]) * _cells(shape[1], levels[0])
    for s in levels:
        shut, open_, fill, pts, n, n_open = _level(grid.labels, grid.how, parent, seeds, s=s,
                                                   shape=shape, cap=cap)
        n, n_open = (int(v) for v in jax.device_get((n, n_open)))
        grid, _ = integrate(model, cond, cert, grid, pts, n, geometry, work, label, how=how)
        closed.append(shut)
        fills.append(fill)
        if n_open == 0 or s == 2:
            break
        # the open cells of the next level are quarters of these: on a large grid, enumerate at
        # most that many (a power of two, so few variants compile); on a small one, all
        parent, cells = open_, 4 * open_.size
        every = cells <= _ALL_CELLS and cells * (s - 2) <= _ALL_POINTS
        cap = cells if every else min(cells, bucket(4 * n_open))
    return _assemble(grid, tuple(closed), tuple(fills), levels=levels[:len(fills)], shape=shape)


@functools.partial(jax.jit, static_argnames="grid")
def seed_points(eq_points, curve_points, *, grid: StateGrid):
    """(B, M, 2) grid-index coordinates of the seeds: equilibria (B, K, 2) and, if given, the
    densified separatrix points (B, C, 2) (NaN where unused)."""
    (b0, _), (r0, _) = grid.window
    db, dr = grid.spacing
    pts = eq_points if curve_points is None else jnp.concatenate([eq_points, curve_points], axis=1)
    return jnp.stack([(pts[..., 0] - b0) / db, (pts[..., 1] - r0) / dr], axis=-1)
