"""The re-check: which labels are integrated again, at the certifying precision, before they are
trusted — so the default ("mixed") labels are the float64 labels by construction.

A label is trusted as it is only if it was integrated at the certifying precision (`How.CERTIFIED`)
or nothing around it could have changed under that precision. Under precision "mixed" the grid
is first labelled in float32 with polynomial functions, whose trajectories differ from the
float64 ones by rounding. A float32 label is integrated again in float64 with the library
functions when

- any grid point within `guard` cells of it (8-neighbourhood, repeated) carries another label:
  rounding can only move a state across the region's boundary if the boundary passes within a
  cell of it (a trajectory that stays away from the boundary stays in its basin, and one that
  approaches a saddle does so because it starts near the saddle's stable manifold — the
  boundary); or
- the queue noted that it was decided close to a threshold (`queue.MARGINAL`: just inside its
  certified level, just past the escape box's edge, or in the last two checks before the
  horizon), where float64 could decide a check later or differently.

- it is UNDECIDED (after the extended horizon, `LabelOptions.extend`): the point the user
  would learn nothing about gets the float64 path before it is reported.

Filled labels of the refinement (`How.FILLED`) near a label change or UNDECIDED are integrated
the same way (under every precision), so a fill never decides a point next to a boundary. A
round that changes labels can create new label changes: the rounds repeat until one changes
nothing, and after a round that changed a label the refinement's descent is run again (cells
whose frame changed are split).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from ..conventions import Outcome
from .points import How, select
from .queue import MARGINAL

_UNDECIDED = int(Outcome.UNDECIDED)


def near_change(labels, guard: int):
    """(..., nβ, nr) bool: grid points within `guard` cells (Chebyshev distance) of two
    8-neighbours with different labels, for labels (..., nβ, nr)."""
    nb, nr = labels.shape[-2:]
    lead = [(0, 0)] * (labels.ndim - 2)
    p = jnp.pad(labels, lead + [(1, 1), (1, 1)], mode="edge")
    out = jnp.zeros(labels.shape, bool)
    for di in range(3):
        for dj in range(3):
            if (di, dj) != (1, 1):
                out = out | (p[..., di:di + nb, dj:dj + nr] != labels)
    if guard > 1:
        w = 2 * guard - 1
        window = (1,) * (labels.ndim - 2) + (w, w)
        out = jax.lax.reduce_window(out.astype(jnp.int8), jnp.int8(0), jax.lax.max, window,
                                    (1,) * labels.ndim, "SAME") > 0
    return out


@functools.partial(jax.jit, static_argnames="guard")
def recheck_mask(grid, *, guard: int):
    """(B, nβ, nr) bool: the labels of `grid` (a `LabelGrid`) to integrate again at the
    certifying precision (see the module docstring)."""
    lab, how = grid.labels, grid.how
    loose = (how == int(How.FILLED)) | (how == int(How.WORKING))
    undecided = lab == _UNDECIDED
    marginal = (how == int(How.WORKING)) & (grid.notes == MARGINAL) & ~undecided
    return loose & (near_change(lab, guard) | undecided) | marginal


def verify(grid, certify_points, redescend=None, *, guard: int):
    """Re-check `grid` until a round changes no label (see the module docstring).

    **Arguments:**
    - `grid`: the batch's `LabelGrid`.
    - `certify_points(grid, points, count)`: integrates listed points at the certifying
      precision, returns (grid, number of labels changed).
    - `redescend(grid)`: the refinement's descent, run after a round that changed labels (None
      for brute-force labels, which fill nothing).
    - `guard`: as for `recheck_mask`.

    **Returns:** the `LabelGrid`. One sync per round (the number of points), one more for the
    number changed.
    """
    while True:
        points, count = select(recheck_mask(grid, guard=guard))
        if count == 0:
            return grid
        grid, changed = certify_points(grid, points, count)
        if int(changed) == 0:
            return grid
        if redescend is not None:
            grid = redescend(grid)
