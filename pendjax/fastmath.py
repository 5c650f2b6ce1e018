"""Elementary functions used by the models, chosen in one place.

Tire models and the vehicle right-hand side take a `math` argument: `EXACT` (the jax.numpy
functions, the default everywhere) or a faster polynomial namespace for brute-force grids.
"""

from __future__ import annotations

from typing import Callable, NamedTuple

import jax.numpy as jnp


class MathOps(NamedTuple):
    """A namespace of elementwise functions: sin, cos, tan, atan, exp, sqrt."""

    sin: Callable
    cos: Callable
    tan: Callable
    atan: Callable
    exp: Callable
    sqrt: Callable


EXACT = MathOps(jnp.sin, jnp.cos, jnp.tan, jnp.arctan, jnp.exp, jnp.sqrt)
"""The library (XLA) functions: accurate to the last bit or two of the dtype."""
