"""Calling a model's right-hand side with a chosen `math` namespace, and in split (SoA) form."""

from __future__ import annotations

import jax.numpy as jnp

from ..fastmath import EXACT


def model_rhs(model, x, cond, math=EXACT):
    """`model.rhs(x, cond, math)`, omitting `math` for the exact namespace (user models need not
    accept it)."""
    if math is EXACT:
        return model.rhs(x, cond)
    return model.rhs(x, cond, math=math)


def split_rhs(model, beta, r, cond, math=EXACT):
    """(β̇_r, ṙ) for state components given as separate arrays (structure of arrays)."""
    out = model_rhs(model, jnp.stack([beta, r], axis=-1), cond, math)
    return out[..., 0], out[..., 1]
