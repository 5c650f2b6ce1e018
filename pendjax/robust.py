"""Robust stable regions: the states stable for every parameter value in a box.

`robust_region(model, cond, grid, over={path: (lo, hi), ...})` samples the box on a lattice
(`samples` values per axis, its corners included), computes the stable region at each sample
(`stable_region`, method "both": the grid labels and the separatrices, one set of compiled
programs for all samples, the parameters being traced leaves of the model), intersects them, and
guards the gaps between samples with the derivatives of each β_r column's edges r_lo, r_hi with
respect to the parameters (the separatrix crossings, differentiated with the labels held as in
`pendjax.sensitivity.region_area`).

**The guard** (docs/model.md, "Robust stable regions"). In each lattice cell (sample spacing
Δ_j along axis j) and column, let L_j be the largest of |∂r_edge/∂p_j| at the cell's corners and
of the secant slopes |Δr_edge|/Δ_j along its edges, times `safety`. Under the assumption that
|∂r_edge/∂p_j| stays below L_j inside the cell, r_hi inside a one-axis cell [p_k, p_k+1] is at
least (r_k + r_k+1 − L Δ)/2 (the Lipschitz lower bound, exact for an edge linear in p), and in a
cell of several axes at least min over the corners − Σ_j L_j Δ_j/2; r_lo likewise, mirrored.
A grid point is robust where every sample calls it stable and it lies inside [max r_lo bound,
min r_hi bound] of its column.

What holds: at the sampled values the robust region is contained in each sampled region
(exactly: it is a subset of their intersection). Between samples it is an estimate, exact under
the assumption above where each column holds one stable interval; in a column where some sample
holds several intervals (`unguarded`) the inner edges are not guarded, and where no separatrix
places an edge (the labels' midpoint is used) its derivative is 0 and only the secant guards it.
"""

from __future__ import annotations

import itertools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .grid import StateGrid
from .options import RegionOptions
from .params import Condition
from .parampath import parameter_box, set_parameters
from .region import separatrices_one, stable_region
from .region.engine import region_options
from .region.queue import table_dtype
from .region.separatrix import column_crossings
from .region.summary import column_summary


class RobustRegion(eqx.Module):
    """Result of `robust_region` (one condition).

    - `stable`: (nβ, nr) bool, the robust region: stable at every sample and inside the guarded
      edges of its column.
    - `intersection`: (nβ, nr) bool, the states every sample calls stable (no guard).
    - `sampled`: (K, nβ, nr) bool, each sample's stable set; `values`: (K, d) the samples'
      parameter values, in the order of `paths` (d parameters, K = samples^d).
    - `r_lo`, `r_hi`: (K, nβ) each sample's column edges, rad/s (NaN: no stable point);
      `d_r_lo`, `d_r_hi`: (K, nβ, d) their derivatives, rad/s per parameter unit.
    - `r_lo_bound`, `r_hi_bound`: (nβ,) the guarded edges over the box, rad/s (NaN where some
      sample has no stable point in the column).
    - `unguarded`: (nβ,) bool, columns where some sample holds several stable intervals (inner
      edges not guarded).
    - `unexplained`: int, the largest grid/separatrix disagreement count of the samples (0: the
      labels and the curves agree everywhere; `RegionSummary.unexplained`).
    - `paths` (static): the keys of `over` (a path, or a tuple of tied paths); `grid` (static):
      the `StateGrid`.
    """

    stable: jax.Array
    intersection: jax.Array
    sampled: jax.Array
    values: jax.Array
    r_lo: jax.Array
    r_hi: jax.Array
    d_r_lo: jax.Array
    d_r_hi: jax.Array
    r_lo_bound: jax.Array
    r_hi_bound: jax.Array
    unguarded: jax.Array
    unexplained: int
    paths: tuple = eqx.field(static=True)
    grid: StateGrid = eqx.field(static=True)

    def counts(self) -> dict:
        """Stable grid points: {"robust": n, "intersection": n, "sampled": [n per sample]}."""
        return {"robust": int(self.stable.sum()), "intersection": int(self.intersection.sum()),
                "sampled": [int(s) for s in np.asarray(self.sampled).sum(axis=(1, 2))]}


@eqx.filter_jit
@eqx.debug.assert_max_traces(max_traces=None)   # counted by tests (`eqx.debug.get_num_traces`)
def _edges_and_jacobian(model, cond, options: RegionOptions, stable, values, paths):
    """(edges (2, nβ), ∂edges/∂values (2, nβ, d)) of the stable mask `stable` held fixed, with
    the parameters `paths` set to `values` (d,): [r_lo, r_hi] placed by the separatrices."""
    grid = options.grid

    def edges(v):
        m = set_parameters(model, dict(zip(paths, v)))
        sep = separatrices_one(m, cond, options.preparation(separatrices=True))
        r_lo, r_hi, _, _ = column_summary(stable, column_crossings(sep, grid), grid)
        e = jnp.stack([r_lo, r_hi])
        return e, e

    jacobian, value = jax.jacfwd(edges, has_aux=True)(values)   # the separatrices traced once
    return value, jacobian


def lipschitz_bounds(r, g, axes, safety: float = 1.0):
    """(lower bound of r over the box, upper bound) per column, from samples on a lattice.

    `r`: (n_1, ..., n_d, nβ) an edge at the lattice's samples; `g`: (n_1, ..., n_d, nβ, d) its
    derivatives; `axes`: the d sample axes (1-D, ascending). In each lattice cell L_j is the
    largest |g_j| at the corners and secant slope along axis j, times `safety`; a one-axis cell
    bounds r by (r_k + r_k+1 ∓ L Δ)/2 (and by its corner values), a cell of several axes by its
    corners' extremum ∓ Σ_j L_j Δ_j/2. NaN anywhere in a column gives NaN there.
    """
    r, g = np.asarray(r, float), np.asarray(g, float)
    d = len(axes)
    if all(len(a) == 1 for a in axes):
        return r.reshape(-1, r.shape[-1])[0], r.reshape(-1, r.shape[-1])[0]
    steps = [np.diff(np.asarray(a, float)) for a in axes]
    cells = itertools.product(*[range(max(len(a) - 1, 1)) for a in axes])
    lows, highs = [], []
    for cell in cells:
        idx = tuple(slice(c, c + 2) if len(a) > 1 else slice(0, 1) for c, a in zip(cell, axes))
        rc, gc = r[idx], g[idx]                           # corners: (2 or 1, ..., nβ), (..., nβ, d)
        width, slope = np.zeros(d), []
        for j, a in enumerate(axes):
            if len(a) == 1:
                slope.append(np.zeros(r.shape[-1]))
                continue
            width[j] = steps[j][cell[j]]
            secant = np.abs(np.diff(rc, axis=j)) / width[j]
            slope.append(safety * np.maximum(
                np.max(np.abs(gc[..., j]).reshape(-1, r.shape[-1]), axis=0),
                np.max(secant.reshape(-1, r.shape[-1]), axis=0)))
        corners = rc.reshape(-1, r.shape[-1])
        spread = sum(slope[j] * width[j] / 2 for j in range(d))
        lo, hi = corners.min(axis=0), corners.max(axis=0)
        if corners.shape[0] == 2:                         # one axis: the Lipschitz bound
            total = sum(slope[j] * width[j] for j in range(d))
            lo = np.minimum(lo, 0.5 * (corners[0] + corners[1] - total))
            hi = np.maximum(hi, 0.5 * (corners[0] + corners[1] + total))
        else:
            lo, hi = lo - spread, hi + spread
        lows.append(lo)
        highs.append(hi)
    return np.min(lows, axis=0), np.max(highs, axis=0)


def robust_region(model, cond: Condition, grid=None, *, over: dict, samples: int = 3,
                  safety: float = 1.0, options: RegionOptions | None = None) -> RobustRegion:
    """The states of `grid` stable for every parameter value in the box `over` (module docstring).

    **Arguments:**
    - `model`: a model whose parameters `over` names by path (`pendjax.parampath`).
    - `cond`: one `Condition`.
    - `grid`: a `StateGrid` (default `options.grid`).
    - `over`: {path: (lo, hi)}, e.g. `{"tires.rear.mu": (0.5, 1.0)}`; lo = hi fixes a parameter; a
      key may be a tuple of paths tied to one value (`{("front.mu", "rear.mu"): (0.5, 1.0)}`: one
      road's friction under both axles).
    - `samples`: values per parameter axis (≥ 2; the ends included), so samples^d regions.
    - `safety`: factor on the Lipschitz estimate L of the guard (≥ 1).
    - `options`: `RegionOptions` (its method is replaced by "both": the edges come from the
      separatrices).

    **Returns:** a `RobustRegion`.
    """
    if cond.shape != ():
        raise ValueError(f"robust_region needs a single condition, got a batch of shape {cond.shape}")
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 2:
        raise ValueError(f"samples must be an integer >= 2, got {samples!r}")
    if not np.isfinite(safety) or safety < 1:
        raise ValueError(f"safety must be a number >= 1, got {safety!r}")
    box = parameter_box(model, over)
    paths = tuple(box)
    options = region_options(options, grid, method="both")
    dtype = table_dtype()
    axes = [np.unique(np.linspace(lo, hi, samples)) for lo, hi in box.values()]
    values = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, len(paths))
    cond = cond.broadcast(dtype)
    sampled, edges, jacobians, unexplained, multi = [], [], [], 0, None
    for v in values:
        v = jnp.asarray(v, dtype)
        region = stable_region(set_parameters(model, dict(zip(paths, v))), cond, options=options)
        e, jac = _edges_and_jacobian(model, cond, options, region.stable, v, paths)
        sampled.append(np.asarray(region.stable))
        edges.append(np.asarray(e))
        jacobians.append(np.asarray(jac))
        unexplained = max(unexplained, int(region.summary.unexplained))
        m = np.asarray(region.summary.multi_interval)
        multi = m if multi is None else multi | m
    sampled, edges, jacobians = np.stack(sampled), np.stack(edges), np.stack(jacobians)
    shape = tuple(len(a) for a in axes)
    nb = options.grid.shape[0]
    r_lo, r_hi = edges[:, 0], edges[:, 1]
    g_lo, g_hi = jacobians[:, 0], jacobians[:, 1]
    _, lo_bound = lipschitz_bounds(r_lo.reshape(shape + (nb,)), g_lo.reshape(shape + (nb, -1)),
                                   axes, safety)
    hi_bound, _ = lipschitz_bounds(r_hi.reshape(shape + (nb,)), g_hi.reshape(shape + (nb, -1)),
                                   axes, safety)
    intersection = np.all(sampled, axis=0)
    r_axis = options.grid.axes()[1]
    inside = (r_axis[None, :] >= lo_bound[:, None]) & (r_axis[None, :] <= hi_bound[:, None])
    return RobustRegion(stable=intersection & inside, intersection=intersection, sampled=sampled,
                        values=values, r_lo=r_lo, r_hi=r_hi, d_r_lo=g_lo, d_r_hi=g_hi,
                        r_lo_bound=lo_bound, r_hi_bound=hi_bound, unguarded=multi,
                        unexplained=unexplained, paths=paths, grid=options.grid)
