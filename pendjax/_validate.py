"""Construction-time checks for parameter pytrees that stay silent under tracing.

Checks run only on concrete values (Python numbers, numpy arrays, concrete jax arrays); inside
`jit`/`vmap`/`grad` the leaves are tracers and the checks are skipped, so validation never breaks
a transformation.
"""

from __future__ import annotations

import jax
import numpy as np


def concrete(value):
    """`value` as a numpy array, or None when it is a tracer (inside a transformation)."""
    if isinstance(value, jax.core.Tracer):
        return None
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError) as err:
        raise TypeError(f"expected a number or numeric array, got {value!r}") from err


def check(owner: str, name: str, value, ok, allowed: str) -> None:
    """Raise ValueError naming `owner.name` and the value unless `ok(array)` holds everywhere.

    NaN is always rejected. `allowed` says in words what is accepted, e.g. "> 0".
    """
    arr = concrete(value)
    if arr is None:
        return
    if np.any(np.isnan(arr)):
        raise ValueError(f"{owner}.{name} must be a number {allowed}, got NaN ({value!r})")
    bad = ~np.asarray(ok(arr), dtype=bool)
    if np.any(bad):
        shown = arr if arr.ndim == 0 else arr[bad].ravel()[:5]
        raise ValueError(f"{owner}.{name} must be {allowed}, got {shown.tolist()!r}")
