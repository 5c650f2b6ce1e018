"""Shape-annotated array types of the public signatures (jaxtyping; tests/test_types.py checks them).

`*batch` is the broadcast shape of a batch of conditions (empty for one condition); `K` the
equilibrium slots, `nb`, `nr` the grid sizes along β_r and r.
"""

from __future__ import annotations

from jaxtyping import Array, ArrayLike, Bool, Complex, Float, Int

RealLike = float | Float[ArrayLike, "..."]
"""A real number or array of them (SI units), broadcastable."""
State = Float[ArrayLike, "*batch 2"]
"""States x = (β_r, r), rad and rad/s, along the last axis."""
Points = Float[Array, "*batch K 2"]
"""Equilibrium points (β_r, r) per slot."""
Kinds = Int[Array, "*batch K"]
"""`conventions.EquilibriumKind` codes per slot."""
Eigenvalues = Complex[Array, "*batch K 2"]
Mask = Bool[Array, "..."]
Labels = Int[Array, "..."]
"""Codes of `conventions.Label` (state labels) or slot indices / `conventions.Outcome` (grid)."""
GridLabels = Int[Array, "*batch nb nr"]
Column = Float[Array, "*batch nb"]
"""One value per β_r column (rad/s), NaN where the column has none."""
Scalar = Float[Array, "*batch"]

__all__ = ["Array", "RealLike", "State", "Points", "Kinds", "Eigenvalues", "Mask", "Labels",
           "GridLabels", "Column", "Scalar"]
