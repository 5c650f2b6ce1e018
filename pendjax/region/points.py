"""The label grids of a batch while they are being computed, and the integration of listed points.

A `LabelGrid` holds, for every grid point of every condition of a batch, its label (a slot k ≥ 0,
DIVERGED, UNDECIDED, or NOT_COMPUTED), the queue's note (`queue.MARGINAL` or an
`UndecidedReason`) and how the label was obtained (`How`). Every pass of the labeller — the
brute-force grid, the levels of the refinement, the float64 re-check, the longer horizons — is
"integrate these points and write their labels", which `integrate` does: the points are selected
on the device (`select`), integrated by the work queue in calls of a fixed size
(`queue.run_points`) and written back, and only counts reach the host (the number of selected
points, which sets the number of queue calls and the compacted size, and for a large mask first
the number of its blocks to compact: one or two syncs per pass).
"""

from __future__ import annotations

import enum
import functools

import equinox as eqx
import jax
import jax.numpy as jnp

from .._batch import bucket
from ..conventions import Outcome
from .queue import run_points


class How(enum.IntEnum):
    """How a grid point's label was obtained (`LabelGrid.how`)."""

    UNKNOWN = 0
    """Not yet labelled."""
    FILLED = 1
    """Taken from the uniform frame of the refinement cell around it (not integrated)."""
    WORKING = 2
    """Integrated by the working pass (float32 under precision "mixed"), not yet re-checked."""
    CERTIFIED = 3
    """Integrated at the certifying precision (float64, or the only precision of the mode)."""


class LabelGrid(eqx.Module):
    """Labels under construction for a batch of B conditions on an nβ × nr grid.

    - `labels`: (B, nβ, nr) int8 slot k ≥ 0 or `Outcome` (NOT_COMPUTED where UNKNOWN).
    - `notes`: (B, nβ, nr) int8 the queue's note of the last integration (0 if none).
    - `how`: (B, nβ, nr) int8 `How` codes.
    """

    labels: jax.Array
    notes: jax.Array
    how: jax.Array

    @staticmethod
    def empty(n_cond: int, shape) -> LabelGrid:
        """Every point UNKNOWN."""
        full = lambda v: jnp.full((n_cond, *shape), v, jnp.int8)
        return LabelGrid(labels=full(int(Outcome.NOT_COMPUTED)), notes=full(0),
                         how=full(int(How.UNKNOWN)))


@functools.partial(jax.jit, static_argnames="size")
def nonzero(mask, size: int):
    """(points (size,) int32, count): the flat indices of the True entries of `mask` in order,
    padded with 0, and their number (device scalar)."""
    flat = mask.reshape(-1)
    return jnp.nonzero(flat, size=size, fill_value=0)[0].astype(jnp.int32), jnp.sum(flat, dtype=jnp.int32)


_BLOCK = 32
"""A large mask is compacted through its blocks of this many entries that hold a True one."""
_DIRECT = 1 << 20
"""Masks of at most this many entries are compacted in one pass over all of them."""


def compact(flat, *, size: int, n_blocks: int, block: int):
    """The first `size` indices of the True entries of `flat` (its length a multiple of
    `block`), in order, found through the first `n_blocks` blocks of `block` entries holding one:
    a pass over the blocks, then over those blocks only. Padding indices are ≥ `flat.size`."""
    f = flat.reshape(-1, block)
    blocks = jnp.nonzero(jnp.any(f, axis=1), size=n_blocks, fill_value=f.shape[0])[0]
    sub = jnp.take(f, blocks, axis=0, mode="fill", fill_value=False)
    pos = jnp.nonzero(sub.reshape(-1), size=size, fill_value=sub.size)[0]
    first = jnp.take(blocks, pos // block, mode="fill", fill_value=f.shape[0])
    return (first * block + pos % block).astype(jnp.int32)


def _padded(mask):
    """`mask` flat, padded with False to a multiple of `_BLOCK` entries."""
    flat = mask.reshape(-1)
    return jnp.pad(flat, (0, -flat.size % _BLOCK))


@jax.jit
def _blocks(mask):
    """The number of blocks of `_BLOCK` entries of `_padded(mask)` holding a True one."""
    return jnp.sum(jnp.any(_padded(mask).reshape(-1, _BLOCK), axis=1), dtype=jnp.int32)


@functools.partial(jax.jit, static_argnames="n_blocks")
def _compact(mask, *, n_blocks: int):
    """(points, count): the flat indices of the True entries of `mask`, in order, found through
    its first `n_blocks` blocks holding one (all of them), and their number (device scalar)."""
    flat = _padded(mask)
    points = compact(flat, size=n_blocks * _BLOCK, n_blocks=n_blocks, block=_BLOCK)
    return points, jnp.sum(points < flat.size, dtype=jnp.int32)


def select(mask):
    """(points, count): the flat indices c·nβ·nr + i·nr + j of the True entries of `mask`
    (B, nβ, nr) in order (an int32 array of at least `count` entries), and their number, a host
    integer (the pass's syncs). A large mask is compacted through its blocks of `_BLOCK` entries
    holding a True one (their number is read first, a power of two of them compacted: a few
    compiled variants), so a sparse selection costs a pass over the mask, not a scatter of it."""
    if mask.size <= _DIRECT:
        points, count = nonzero(mask, size=mask.size)
        return points, int(count)
    n_blocks = int(_blocks(mask))
    if n_blocks == 0:
        return jnp.zeros(1, jnp.int32), 0
    points, count = _compact(mask, n_blocks=bucket(n_blocks))
    return points, int(count)


@functools.partial(jax.jit, static_argnums=2)
def _slice(points, start, size):
    """points[start : start + size], repeating the last index past the end."""
    return jnp.take(points, start + jnp.arange(size), mode="clip")


@functools.partial(jax.jit, donate_argnums=0)
def _write(grid: LabelGrid, points, count, labels, notes, how):
    """Write the labels and notes of the first `count` `points`, mark them `how`, and count the
    labels that changed."""
    ok = jnp.arange(points.shape[0]) < count
    size = grid.labels.size
    at = jnp.where(ok, points, size)
    old = grid.labels.reshape(-1)
    changed = jnp.sum(ok & (old[jnp.minimum(points, size - 1)] != labels), dtype=jnp.int32)
    put = lambda a, v: a.reshape(-1).at[at].set(v, mode="drop").reshape(a.shape)
    return LabelGrid(labels=put(grid.labels, labels), notes=put(grid.notes, notes),
                     how=put(grid.how, jnp.asarray(how, jnp.int8))), changed


def integrate(model, cond, cert, grid: LabelGrid, points, count: int, geometry, work, label, *,
              how: How):
    """Integrate the first `count` listed `points` (a host integer) by the queue pass `work`
    (`QueuePass`), horizon × `label.extend`, and write them into `grid` as `how`, in queue calls
    of `label.point_jobs` points (`LabelOptions`; every call of every pass has the same shapes).

    Returns (the new `LabelGrid`, the number of labels that changed: a device scalar)."""
    size = label.point_jobs
    changed = jnp.zeros((), jnp.int32)
    for start in range(0, count, size):
        n = min(size, count - start)
        chunk = _slice(points, jnp.int32(start), size)
        labels, notes, _ = run_points(model, cond, cert, chunk, n, geometry, work,
                                      scale=label.extend)
        grid, c = _write(grid, chunk, jnp.int32(n), labels, notes, int(how))
        changed = changed + c
    return grid, changed
