"""Everything one condition needs before its grid is integrated, in one kernel.

`prepare_one(model, cond, options)` (`options` a `Preparation`) finds the equilibria over the
escape box, continues the primary equilibrium from δ = 0, certifies a Lyapunov neighbourhood of
each stable equilibrium with the integration horizon, and (methods "separatrix" and "both")
traces the saddles' stable manifolds.
`stable_region` runs it for a whole batch as one compiled program.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from ..conventions import NO_SLOT, EquilibriumKind
from ..critical import primary_one
from ..equilibrium import Equilibria, equilibria_and_jacobians
from ..grid import Window
from ..options import ContinuationOptions, Preparation
from .certificates import Certificates, certificates_one
from .separatrix import Separatrix, separatrices_one


class Certified(eqx.Module):
    """One condition's `equilibria` and the queue's `certificates` (what `classify_states` needs)."""

    equilibria: Equilibria
    certificates: Certificates


class Prepared(eqx.Module):
    """One condition (or a batch) ready for the work queue and the summary.

    - `equilibria`: the `Equilibria`, searched over the escape box.
    - `primary`: int32 slot of the primary stable equilibrium, `NO_SLOT` where none.
    - `certificates`: the queue's `Certificates` (certified sets, RK4 step, horizon).
    - `separatrix`: the traced `Separatrix`, or None for method "grid".
    """

    equilibria: Equilibria
    primary: jax.Array
    certificates: Certificates
    separatrix: Separatrix | None


def primary_slot(eq: Equilibria, point, exists, window: Window, tol: float = 1e-4):
    """Slot of the stable equilibrium nearest to `point` (`window`-scaled distance < `tol`), or
    `NO_SLOT`."""
    W = jnp.asarray(window.widths, eq.points.dtype)
    d = jnp.sqrt(jnp.sum(((eq.points - point[..., None, :]) / W) ** 2, axis=-1))
    d = jnp.where(eq.valid & (eq.kind == int(EquilibriumKind.STABLE)), d, jnp.inf)
    k = jnp.argmin(d, axis=-1)
    return jnp.where(exists & (jnp.min(d, axis=-1) < tol), k, NO_SLOT).astype(jnp.int32)


def certify_one(model, cond, options: Preparation) -> Certified:
    """Equilibria (over the escape box) and certificates of one condition."""
    return _certify_with_jacobians(model, cond, options)[0]


def _certify_with_jacobians(model, cond, options: Preparation):
    """`certify_one` and the Jacobians at the equilibria (`equilibria_and_jacobians`)."""
    eq, J = equilibria_and_jacobians(model, cond, options.equilibrium_options())
    return Certified(equilibria=eq, certificates=certificates_one(model, cond, eq, options,
                                                                  jacobians=J)), J


def prepare_one(model, cond, options: Preparation) -> Prepared:
    """Equilibria, primary slot, certificates and (where `options.separatrices`) separatrices of
    one condition; the Jacobians at the equilibria are computed once and passed on."""
    certified, J = _certify_with_jacobians(model, cond, options)
    eq = certified.equilibria
    primary = primary_one(model, cond, ContinuationOptions(window=options.window))
    sep = separatrices_one(model, cond, options, eq, jacobians=J) if options.separatrices else None
    return Prepared(equilibria=eq,
                    primary=primary_slot(eq, primary.point, primary.exists, options.window),
                    certificates=certified.certificates, separatrix=sep)
