"""The boundary of the stable region: stable manifolds of the saddles, traced backwards in time.

From each saddle x_s the curve starts at x_s ± ε v_s (v_s the stable eigenvector, ε in window
units) and follows the reversed field normalised to unit speed in window-scaled coordinates,

    dx/ds = −W ∘ g/‖g‖,   g = f(x)/W   (W = window widths, s = arclength in window units),

with a fixed number of RK4 steps in `lax.scan`, so `jax.grad` differentiates through it. A curve
stops (its later points are NaN) once it has entered the window and left it again, or once it
leaves the escape box, or when the field vanishes (a source). In two dimensions the boundary of a
basin of attraction is made of such curves (and possibly unstable limit cycles, which this does
not trace); `boundary_cells` rasterises them for the cross-check against the grid labels.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._batch import batched
from .._linalg import stable_direction
from ..conventions import NO_SLOT, EquilibriumKind
from ..equilibrium import Equilibria, equilibria_and_jacobians
from ..grid import StateGrid
from ..options import Preparation, RegionOptions
from .integrate import rk4_step_looped


class Separatrix(eqx.Module):
    """Traced stable manifolds of the saddles (leading axes: the condition's shape).

    - `slot`: (..., S) int32, the equilibrium slot (index into `Equilibria`) of each traced saddle,
      `NO_SLOT` for unused entries (S = `SeparatrixOptions.max_saddles`).
    - `curves`: (..., S, 2, steps + 2, 2) points (β_r, r) per saddle and branch (+v_s, −v_s),
      starting at the saddle; NaN after the curve stopped and in slots that are not saddles.
    - `valid`: (..., S, 2, steps + 2) bool, where `curves` holds a point.
    - `complete`: (..., S, 2) bool, the curve stopped by leaving the window or the escape box (not
      by running out of steps or reaching a source); False for non-saddle slots.
    - `h`: the arclength step, window units (static).
    """

    slot: jax.Array
    curves: jax.Array
    valid: jax.Array
    complete: jax.Array
    h: float = eqx.field(static=True, default=1.0 / 128)


def separatrices_one(model, cond, options: Preparation, eq: Equilibria | None = None, *,
                     jacobians=None) -> Separatrix:
    """The saddles' stable manifolds of one condition across `options.window`, with
    `options.prepare.separatrix` (`SeparatrixOptions`), stopped at the escape box.

    `eq` are the condition's equilibria (searched over the escape box when None) and `jacobians`
    (K, 2, 2) ∂f/∂x at their points, as `equilibria_and_jacobians` gives them (computed here when
    None). Differentiable in `model` and `cond` (a fixed-step `lax.scan`).
    """
    if eq is None:
        eq, jacobians = equilibria_and_jacobians(model, cond, options.equilibrium_options())
    sep_opts = options.prepare.separatrix
    window, box = options.window, options.escape_window
    h, steps = sep_opts.h, sep_opts.steps
    dtype = eq.points.dtype
    W = jnp.array(window.widths, dtype)
    f = lambda x: model.rhs(x, cond)
    is_saddle = eq.valid & (eq.kind == int(EquilibriumKind.SADDLE))
    order = jnp.argsort(~is_saddle, stable=True)[:sep_opts.max_saddles]
    saddle = is_saddle[order]
    slot = jnp.where(saddle, order, NO_SLOT).astype(jnp.int32)
    xs = jnp.where(saddle[:, None], eq.points[order], 0.0)
    if jacobians is None:
        J = jax.vmap(jax.jacfwd(f))(xs)
    else:  # diag(1, −1) in the other slots (their curves are dropped): finite, so no NaN
        # reaches a gradient through the masks
        J = jnp.where(saddle[:, None, None], jacobians[order], jnp.diag(jnp.array([1.0, -1.0], dtype)))
    v = jax.vmap(stable_direction)(J * W[None, None, :] / W[None, :, None])  # window-scaled
    start = xs[:, None, :] + jnp.stack([v, -v], axis=1) * (sep_opts.eps * W)   # (S, 2, 2)
    x0 = start.reshape(-1, 2)

    def field(x):
        g = f(x) / W
        norm = jnp.sqrt(jnp.sum(g * g, axis=-1, keepdims=True))
        return -W * g / jnp.where(norm > 0, norm, 1.0), norm[..., 0]

    def inside(x, b):
        return b.contains(x[:, 0], x[:, 1])

    def step(carry, _):
        x, alive, was_in, left = carry
        # a stopped curve steps from its start instead (double where): its later points are
        # dropped, and the reverse pass multiplies their zero cotangents by finite values only
        x = jnp.where(alive[:, None], x, x0)
        x_new, n1 = rk4_step_looped(field, x, h)  # one copy of the field in the scan body
        in_w = inside(x_new, window)
        # the point that leaves the window is kept (the curve reaches the edge), later ones are not
        keep = alive & jnp.all(jnp.isfinite(x_new), axis=-1) & (n1 > 1e-9)
        alive_new = keep & inside(x_new, box) & ~(was_in & ~in_w)
        return (x_new, alive_new, was_in | in_w, left | keep & ~alive_new), (x_new, keep)

    alive0 = jnp.repeat(saddle, 2)
    init = (x0, alive0, inside(x0, window), jnp.zeros_like(alive0))
    (_, _, _, left), (xs_t, keep_t) = jax.lax.scan(step, init, None, length=steps, unroll=2)
    # each curve starts at its saddle, then x_s ± ε v_s, then the traced points
    pts = jnp.concatenate([jnp.repeat(xs, 2, axis=0)[None], x0[None], xs_t], axis=0)
    ok = jnp.concatenate([alive0[None], alive0[None], keep_t], axis=0)        # (steps+2, 2S)
    pts = jnp.where(ok[..., None], pts, jnp.nan)
    S = xs.shape[0]
    to_s = lambda a: jnp.moveaxis(a, 0, 1).reshape((S, 2) + a.shape[:1] + a.shape[2:])
    return Separatrix(slot, to_s(pts), to_s(ok), left.reshape(S, 2), h=h)


_separatrices = batched(separatrices_one)


def trace_separatrices(model, cond, options: RegionOptions | None = None, *,
                       grid: StateGrid | None = None, dtype=None) -> Separatrix:
    """Stable manifolds of all saddles of `model` at `cond` (one condition or a batch).

    **Arguments:**
    - `options`: `RegionOptions`; its `window` (the window the curves cross), `escape` and
      `prepare.separatrix` (`SeparatrixOptions`: steps, step length, start offset, saddles) are
      used.
    - `grid`: shorthand for `options.grid` (only its window is read).
    - `dtype`: floating dtype of the computation.

    **Returns:** a `Separatrix` with leading axes `cond.shape`.
    """
    options = RegionOptions() if options is None else options
    if grid is not None:
        options = options.replace(grid=StateGrid.make(grid))
    return _separatrices(model, cond, options.preparation(separatrices=True), dtype)


# -- rasterising the curves onto the grid ---------------------------------------------------------


def dense_points(sep: Separatrix, grid: StateGrid, per_cell: float = 2.0):
    """Curve points linearly interpolated to at least `per_cell` points per grid cell travelled.

    Returns (points (..., C, M, 2), valid (..., C, M)) for the C = 2K curves (invalid points are
    0, not NaN: mask them with `valid`); within a curve, consecutive valid points are less than
    1/per_cell cell apart (a step moves at most h window units in each coordinate), and a curve's
    last point is one of them (the first point of the segment it starts, valid on its own).
    """
    curves, valid = sep.curves, sep.valid
    p, q = curves[..., :-1, :], curves[..., 1:, :]
    ok = valid[..., :-1] & valid[..., 1:]
    nb, nr = grid.shape
    m = int(np.ceil(per_cell * sep.h * max(nb - 1, nr - 1))) + 1
    t = jnp.linspace(0.0, 1.0, m, endpoint=False, dtype=curves.dtype)
    q = jnp.where(ok[..., None], q, p)          # a segment past the curve's end starts at its end
    pts = p[..., None, :] + t[:, None] * (q - p)[..., None, :]              # (..., K, 2, S, m, 2)
    okm = jnp.concatenate([valid[..., :-1, None], jnp.broadcast_to(ok[..., None], ok.shape + (m - 1,))],
                          axis=-1)
    pts = jnp.where(okm[..., None], pts, 0.0)  # finite, so no NaN reaches a reverse-mode gradient
    lead = pts.shape[:-5]
    n_curves = pts.shape[-5] * pts.shape[-4]
    return pts.reshape(lead + (n_curves, -1, 2)), okm.reshape(lead + (n_curves, -1))


def boundary_cells(sep: Separatrix, grid: StateGrid) -> jax.Array:
    """(..., nβ − 1, nr − 1) bool: the grid cells (squares between four grid points) that a traced
    curve passes through.

    Exact for the piecewise-linear curve: its points are densified to under half a cell apart, so
    a segment touches the cells of its two ends and, where it changes both cell indices, the one
    corner cell it passes through first (decided by which grid line it crosses first).
    """
    grid = StateGrid.make(grid)
    pts, ok = dense_points(sep, grid)
    (b0, _), (r0, _) = grid.window
    db, dr = grid.spacing
    nb, nr = grid.shape
    u, w = (pts[..., 0] - b0) / db, (pts[..., 1] - r0) / dr
    i, j = jnp.floor(u), jnp.floor(w)
    seg = ok[..., :-1] & ok[..., 1:]
    ip, iq, jp, jq = i[..., :-1], i[..., 1:], j[..., :-1], j[..., 1:]
    both = seg & (ip != iq) & (jp != jq)
    tx = (jnp.maximum(ip, iq) - u[..., :-1]) / jnp.where(both, u[..., 1:] - u[..., :-1], 1.0)
    ty = (jnp.maximum(jp, jq) - w[..., :-1]) / jnp.where(both, w[..., 1:] - w[..., :-1], 1.0)
    ic, jc = jnp.where(tx < ty, iq, ip), jnp.where(tx < ty, jp, jq)
    cand = [(i, j, ok), (ic, jc, both)]
    n_cells = (nb - 1) * (nr - 1)
    lead = pts.shape[:-3]
    idx = []
    for ii, jj, mask in cand:
        mask = mask & (ii >= 0) & (ii < nb - 1) & (jj >= 0) & (jj < nr - 1)
        flat = jnp.where(mask, ii * (nr - 1) + jj, n_cells).astype(jnp.int32)
        idx.append(flat.reshape(lead + (-1,)))
    idx = jnp.concatenate(idx, axis=-1)
    cells = jax.vmap(lambda ix: jnp.zeros(n_cells, bool).at[ix].set(True, mode="drop"))(
        idx.reshape((-1, idx.shape[-1])))
    return cells.reshape(lead + (nb - 1, nr - 1))


def near_boundary(cells: jax.Array) -> jax.Array:
    """(..., nβ, nr) bool: grid points that are a corner of a boundary cell (within one cell)."""
    pad = [(0, 0)] * (cells.ndim - 2) + [(1, 1), (1, 1)]
    c = jnp.pad(cells, pad)
    return c[..., 1:, 1:] | c[..., :-1, 1:] | c[..., 1:, :-1] | c[..., :-1, :-1]


def dilate_cells(cells: jax.Array) -> jax.Array:
    """(..., m, n) bool: cells that are, or are one of the eight neighbours of, a True cell."""
    pad = [(0, 0)] * (cells.ndim - 2) + [(1, 1), (1, 1)]
    c = jnp.pad(cells, pad)
    m, n = cells.shape[-2:]
    out = jnp.zeros_like(cells)
    for di in range(3):
        for dj in range(3):
            out = out | c[..., di:di + m, dj:dj + n]
    return out


def unexplained_cells(labels: jax.Array, cells: jax.Array) -> jax.Array:
    """(..., nβ − 1, nr − 1) bool: cells whose four corner labels differ but that no traced curve
    crosses (they should not exist; the grid/separatrix cross-check)."""
    a, b = labels[..., :-1, :-1], labels[..., 1:, :-1]
    c, d = labels[..., :-1, 1:], labels[..., 1:, 1:]
    mixed = (a != b) | (a != c) | (a != d)
    return mixed & ~cells


def column_crossings(sep: Separatrix, grid: StateGrid) -> jax.Array:
    """(..., nβ, nr − 1): r where a traced curve crosses the column β_r = β_i inside the cell
    interval [r_j, r_{j+1}] (NaN where none does; the last crossing wins if several)."""
    grid = StateGrid.make(grid)
    pts, ok = dense_points(sep, grid, per_cell=1.5)
    (b0, _), (r0, _) = grid.window
    db, dr = grid.spacing
    nb, nr = grid.shape
    p, q = pts[..., :-1, :], pts[..., 1:, :]
    okseg = ok[..., :-1] & ok[..., 1:]
    up, uq = (p[..., 0] - b0) / db, (q[..., 0] - b0) / db
    line = jnp.maximum(jnp.floor(up), jnp.floor(uq))
    crosses = okseg & (jnp.floor(up) != jnp.floor(uq))
    du = jnp.where(crosses, uq - up, 1.0)
    t = (line - up) / du
    rc = p[..., 1] + t * (q[..., 1] - p[..., 1])
    j = jnp.floor((rc - r0) / dr)
    crosses = crosses & (line >= 0) & (line < nb) & (j >= 0) & (j < nr - 1)
    idx = jnp.where(crosses, line * (nr - 1) + j, nb * (nr - 1)).astype(jnp.int32)
    lead = idx.shape[:-2]
    flat = lambda a: a.reshape((-1, a.shape[-2] * a.shape[-1]))

    def one(ix, r):
        return jnp.full(nb * (nr - 1), jnp.nan, r.dtype).at[ix].set(r, mode="drop")

    out = jax.vmap(one)(flat(idx), flat(rc))
    return out.reshape(lead + (nb, nr - 1))
