"""The tire interface: an `AbstractTire` pytree whose `forces(alpha, slip, Fz, vx, math)` gives
(Fx, Fy).

Sign conventions (docs/model.md §1): slip angle α > 0 gives F_y > 0; slip ratio
s = (R_w ω − u)/max(R_w ω, u) > 0 (traction) gives F_x > 0, s = −1 is a locked wheel. Inputs are
in rad, dimensionless, N and m/s; forces in N, in the wheel-plane frame. An axle is two such tires
at half the axle load (`axle_forces`).

Every built-in tire (`Linear`, `MagicFormula`, `Fiala`, `HybridLuGre`) subclasses `AbstractTire`,
and so does a user-defined one: an `equinox.Module` whose fields are the parameters (leaves, so
the tire passes through `jit`, `vmap` and `grad`) and whose `forces` uses the elementary functions
of `math` (`pendjax.fastmath`: `EXACT` by default, `FAST` on brute-force grids). For example:

    class Brush(AbstractTire):
        stiffness: float  # N/rad per N of load
        mu: float

        def forces(self, alpha, slip, Fz, vx, math=EXACT):
            del vx
            Fy = self.mu * Fz * math.sin(math.atan(self.stiffness * alpha / self.mu))
            return 0.0 * Fy, Fy
"""

from __future__ import annotations

import abc
from types import MappingProxyType
from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp

from ..fastmath import EXACT, MathOps


class AbstractTire(eqx.Module):
    """Base class of every tire model: subclass it and implement `forces`.

    `QUANTITIES` (class attribute): field → its quantity in `pendjax._validate.PHYSICAL_BOUNDS`
    (unit, long name, range), the fields a tire checks against those ranges and that
    `pendjax.parampath.parameter_axis` describes; empty by default.
    """

    QUANTITIES: ClassVar = MappingProxyType({})

    @abc.abstractmethod
    def forces(self, alpha, slip, Fz, vx, math: MathOps = EXACT):
        """Longitudinal and lateral force of one tire, (F_x, F_y) in N, wheel-plane frame.

        **Arguments:**
        - `alpha`: slip angle, rad; α > 0 gives F_y > 0.
        - `slip`: signed slip ratio s in [−1, 1]; s > 0 (traction) gives F_x > 0, −1 locked.
        - `Fz`: normal load on this tire, N (≥ 0).
        - `vx`: forward speed of the wheel centre along the wheel plane, m/s (> 0).
        - `math`: the elementary-function namespace (`pendjax.fastmath.EXACT` or `FAST`).

        **Returns:** `(Fx, Fy)`, N, broadcast over the arguments.
        """


def axle_forces(tire, alpha, slip, Fz_axle, vx, math: MathOps = EXACT):
    """Forces of one axle: two identical tires at half the axle load (docs/model.md §3).

    **Arguments:** `tire` an `AbstractTire`; `alpha`, `slip`, `vx` as in `AbstractTire.forces`;
    `Fz_axle` the axle load, N; `math` the elementary-function namespace.

    **Returns:** `(Fx, Fy)` of the axle, N.
    """
    Fx, Fy = tire.forces(alpha, slip, 0.5 * Fz_axle, vx, math)
    return 2.0 * Fx, 2.0 * Fy


def axle_pair_forces(front, rear, alpha, slip, Fz_axle, vx, math: MathOps = EXACT):
    """`axle_forces` of a front and a rear axle: `alpha`, `slip`, `Fz_axle` pairs (front, rear),
    `vx` shared; returns ((F_xf, F_yf), (F_xr, F_yr)), N.

    Where both tires have one form (`same_form`), the tire is evaluated once, vmapped over the
    stacked pair, so a traced program holds one copy of its code (and of its derivatives)
    instead of two; the values are those of two separate calls (the same elementwise operations).
    """
    if not same_form(front, rear):
        return (axle_forces(front, alpha[0], slip[0], Fz_axle[0], vx, math),
                axle_forces(rear, alpha[1], slip[1], Fz_axle[1], vx, math))
    (dyn_f, static), (dyn_r, _) = eqx.partition(front, eqx.is_array), eqx.partition(rear, eqx.is_array)
    shape = jnp.broadcast_shapes(*(jnp.shape(v) for v in (*alpha, *slip, *Fz_axle)))
    pair = lambda p: jnp.stack([jnp.broadcast_to(v, shape) for v in jnp.broadcast_arrays(*p)])
    tires = jax.tree.map(lambda a, b: jnp.stack([a, b]), dyn_f, dyn_r)
    Fx, Fy = jax.vmap(lambda d, a, s, fz: axle_forces(eqx.combine(d, static), a, s, fz, vx, math))(
        tires, pair(alpha), pair(slip), pair(Fz_axle))
    return (Fx[0], Fy[0]), (Fx[1], Fy[1])


def same_form(a, b) -> bool:
    """Whether two tires differ only in the values of their array fields (same type and tree,
    equal other fields, each array the same shape and dtype, weak or not): they then stack."""
    (dyn_a, static_a), (dyn_b, static_b) = eqx.partition(a, eqx.is_array), eqx.partition(b, eqx.is_array)
    leaves_a, tree_a = jax.tree.flatten(dyn_a)
    leaves_b, tree_b = jax.tree.flatten(dyn_b)
    if tree_a != tree_b or jax.tree.structure(static_a) != jax.tree.structure(static_b):
        return False
    if any(x is not y and not _equal(x, y) for x, y in zip(jax.tree.leaves(static_a), jax.tree.leaves(static_b))):
        return False
    return all(jnp.shape(x) == jnp.shape(y) and jnp.result_type(x) == jnp.result_type(y)
               and jax.typeof(x).weak_type == jax.typeof(y).weak_type
               for x, y in zip(leaves_a, leaves_b))


def _equal(x, y) -> bool:
    try:
        return bool(type(x) is type(y) and x == y)
    except Exception:  # noqa: BLE001  (a field whose == is no bool: not comparable, not stacked)
        return False


def safe_norm(sq, math: MathOps = EXACT):
    """sqrt(sq) for sq ≥ 0, with value and gradient 0 at sq = 0 (double-where)."""
    pos = sq > 0
    return jnp.where(pos, math.sqrt(jnp.where(pos, sq, 1.0)), 0.0)
