"""Apply a per-condition function over a broadcast batch of conditions (one vmap, one compile)."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .params import Condition


def cast_floats(tree, dtype):
    """Every floating (or Python float) leaf of `tree` as a jax array of `dtype` (None: default)."""

    def cast(x):
        if isinstance(x, (bool, int)) and not isinstance(x, float):
            return x
        arr = jnp.asarray(x)
        if jnp.issubdtype(arr.dtype, jnp.floating) or isinstance(x, float):
            return arr.astype(dtype) if dtype is not None else jnp.asarray(x, dtype=float)
        return arr

    return jax.tree.map(cast, tree)


def flatten_conditions(cond: Condition, dtype=None):
    """(shape, flat) with `flat` a Condition whose fields are 1-D arrays of length prod(shape)."""
    full = cond.broadcast(dtype)
    shape = full.shape
    return shape, jax.tree.map(lambda f: f.reshape(-1), full)


def unflatten_leading(tree, shape):
    """Reshape the leading axis of every leaf to `shape`."""
    return jax.tree.map(lambda a: a.reshape(tuple(shape) + a.shape[1:]), tree)
