"""The single-track vehicle models: the frozen-input (β_r, r) model and the 3-DOF body model.

State of the stability model (docs/model.md §3): x = (β_r, r), β_r the rear-axle side slip angle
(rad, tan β_r = (v_y − l_r r)/v_x) and r the yaw rate (rad/s, > 0 counter-clockwise). Inputs are
frozen in a `Condition`. Front and rear tires may be different models; each axle is two tires at
half the axle load.
"""

from __future__ import annotations

import abc

import equinox as eqx
import jax
import jax.numpy as jnp

from .conventions import load_shift_allowed, load_shift_limits
from ._validate import check, concrete
from .fastmath import EXACT, MathOps
from .params import G, Condition, Vehicle
from .tires.base import AbstractTire, axle_forces, axle_pair_forces


def axle_loads(vehicle: Vehicle, load_shift):
    """Static axle loads with a longitudinal load shift ΔF (fraction of weight), N."""
    W = vehicle.m * G
    return W * (vehicle.lr / vehicle.l - load_shift), W * (vehicle.lf / vehicle.l + load_shift)


def body_force_sums(vehicle: Vehicle, delta, Fxf, Fyf, Fxr, Fyr, math: MathOps = EXACT):
    """Body-frame force sums (F_X, F_Y, M_z) from wheel-plane axle forces (N, N, N m)."""
    sd, cd = math.sin(delta), math.cos(delta)
    front_lat = Fxf * sd + Fyf * cd
    FX = Fxf * cd - Fyf * sd + Fxr
    FY = front_lat + Fyr
    Mz = vehicle.lf * front_lat - vehicle.lr * Fyr
    return FX, FY, Mz


class AbstractModel(eqx.Module):
    """A vehicle model of the (β_r, r) stability analysis: what every kernel calls.

    Subclasses implement `rhs(x, cond, math)`, the time derivative (β̇_r, ṙ) of states x
    (..., 2) under the frozen `Condition` `cond`, with elementary functions from `math`
    (`pendjax.fastmath`), and `check_condition(cond)`, which raises ValueError naming the field
    and value for a condition the model cannot take (on concrete values; silent under tracing).
    """

    @abc.abstractmethod
    def rhs(self, x, cond: Condition, math: MathOps = EXACT):
        """(β̇_r, ṙ) in (rad/s, rad/s²), shape (..., 2)."""

    @abc.abstractmethod
    def check_condition(self, cond: Condition) -> None:
        """Raise ValueError for a condition outside what the model accepts."""

    def jacobian(self, x, cond: Condition):
        """∂f/∂x at x, shape (..., 2, 2) (forward-mode autodiff)."""
        fn = lambda y, c: jax.jacfwd(self.rhs)(y, c)
        for _ in range(jnp.ndim(x) - 1):
            fn = jax.vmap(fn)
        return fn(x, cond)


class RearSlipModel(AbstractModel):
    """The (β_r, r) single-track model with frozen inputs (docs/model.md §3).

    **Arguments:**
    - `vehicle`: a `Vehicle`.
    - `front`, `rear`: tire models (`pendjax.tires.AbstractTire`).
    """

    vehicle: Vehicle
    front: AbstractTire
    rear: AbstractTire

    def check_condition(self, cond: Condition) -> None:
        """Raise if the load shift moves more than an axle's static load (concrete values only)."""
        v = self.vehicle
        lo, hi = (concrete(b) for b in load_shift_limits(v.lf, v.lr))
        if lo is None or hi is None:
            return
        check("Condition", "load_shift", cond.load_shift, lambda a: (a > lo) & (a < hi),
              load_shift_allowed(float(lo.min()), float(hi.max())))

    def forces(self, x, cond: Condition, math: MathOps = EXACT):
        """Slip angles and axle forces at state x = (β_r, r): (α_f, α_r, F_xf, F_yf, F_xr, F_yr)."""
        v = self.vehicle
        beta_r, r = x[..., 0], x[..., 1]
        tan_br = math.tan(beta_r)
        alpha_f = cond.delta - math.atan(tan_br + v.l * r / cond.vx)
        alpha_r = -beta_r
        Fzf, Fzr = axle_loads(v, cond.load_shift)
        (Fxf, Fyf), (Fxr, Fyr) = axle_pair_forces(self.front, self.rear, (alpha_f, alpha_r),
                                                  (cond.slip_f, cond.slip_r), (Fzf, Fzr), cond.vx, math)
        return alpha_f, alpha_r, Fxf, Fyf, Fxr, Fyr

    def rhs(self, x, cond: Condition, math: MathOps = EXACT):
        """Time derivative (β̇_r, ṙ) in (rad/s, rad/s²) of x = (β_r, r), shape (..., 2)."""
        v = self.vehicle
        _, _, Fxf, Fyf, Fxr, Fyr = self.forces(x, cond, math)
        _, FY, Mz = body_force_sums(v, cond.delta, Fxf, Fyf, Fxr, Fyr, math)
        beta_r, r = x[..., 0], x[..., 1]
        rdot = Mz / v.Iz
        cb = math.cos(beta_r)
        bdot = cb * cb * (FY / (v.m * cond.vx) - v.lr * rdot / cond.vx - r)
        if cond.vx_dot is not None:  # d/dt atan(v_yr/v_x) with v̇_x ≠ 0 (docs/model.md)
            bdot = bdot - math.sin(beta_r) * cb * cond.vx_dot / cond.vx
        return jnp.stack([bdot, rdot], axis=-1)

    def equilibrium_curve(self, beta_r, cond: Condition, math: MathOps = EXACT):
        """Points (β_r, r(β_r)) where β̇_r = 0 and M_z = 0 would hold together, shape (..., 2).

        With ṙ = 0 (M_z = 0) the front lateral force is l_r F_yr / l_f, so β̇_r = 0 gives
        r = l F_yr(β_r) / (l_f m v_x): every equilibrium lies on this curve, and is a root of the
        scalar `rhs(curve)[..., 1]` (ṙ along the curve). F_yr depends on β_r alone (α_r = −β_r).
        With the v̇_x term (`cond.vx_dot` given) the same steps give
        r = (l F_yr(β_r) / (l_f m) − v̇_x tan β_r) / v_x: still a curve, still exact.
        """
        v = self.vehicle
        _, Fzr = axle_loads(v, cond.load_shift)
        _, Fyr = axle_forces(self.rear, -beta_r, cond.slip_r, Fzr, cond.vx, math)
        r = v.l * Fyr / (v.lf * v.m * cond.vx)
        if cond.vx_dot is not None:
            r = r - math.tan(beta_r) * cond.vx_dot / cond.vx
        return jnp.stack([beta_r + 0.0 * r, r], axis=-1)

    # -- the paper's other forms, for comparison --------------------------------------------------

    def body_rhs(self, y, cond: Condition):
        """Paper (1a–c) with slip angles (2): y = (v_x, v_y, r) → (v̇_x, v̇_y, ṙ), SI units.

        Steering and slip ratios come from `cond`; `cond.vx` is ignored (v_x is a state here).
        """
        v = self.vehicle
        vx, vy, r = y[..., 0], y[..., 1], y[..., 2]
        alpha_f = cond.delta - jnp.arctan((vy + v.lf * r) / vx)
        alpha_r = -jnp.arctan((vy - v.lr * r) / vx)
        Fzf, Fzr = axle_loads(v, cond.load_shift)
        Fxf, Fyf = axle_forces(self.front, alpha_f, cond.slip_f, Fzf, vx)
        Fxr, Fyr = axle_forces(self.rear, alpha_r, cond.slip_r, Fzr, vx)
        FX, FY, Mz = body_force_sums(v, cond.delta, Fxf, Fyf, Fxr, Fyr)
        return jnp.stack([FX / v.m + vy * r, FY / v.m - vx * r, Mz / v.Iz], axis=-1)

    def small_angle_rhs(self, x, cond: Condition):
        """Paper (6), general small-angle form of (4): (β_r, r) → (β̇_r, ṙ), lateral forces only.

        Uses α_f ≈ δ − β_r − l r/v_x, α_r = −β_r, cos δ ≈ 1, and drops F_x (slip ratios enter only
        through the tire's combined-slip reduction of F_y).
        """
        v = self.vehicle
        beta_r, r = x[..., 0], x[..., 1]
        alpha_f = cond.delta - beta_r - v.l * r / cond.vx
        Fzf, Fzr = axle_loads(v, cond.load_shift)
        _, Fyf = axle_forces(self.front, alpha_f, cond.slip_f, Fzf, cond.vx)
        _, Fyr = axle_forces(self.rear, -beta_r, cond.slip_r, Fzr, cond.vx)
        mv = v.m * cond.vx
        bdot = ((1 - v.m * v.lf * v.lr / v.Iz) * Fyf + (1 + v.m * v.lr**2 / v.Iz) * Fyr) / mv - r
        rdot = (v.lf * Fyf - v.lr * Fyr) / v.Iz
        return jnp.stack([bdot, rdot], axis=-1)

    def small_angle_beta_rhs(self, x, cond: Condition):
        """Paper (5), the classic small-angle (β, r) model: x = (β, r) → (β̇, ṙ)."""
        v = self.vehicle
        beta, r = x[..., 0], x[..., 1]
        alpha_f = cond.delta - beta - v.lf * r / cond.vx
        alpha_r = -beta + v.lr * r / cond.vx
        Fzf, Fzr = axle_loads(v, cond.load_shift)
        _, Fyf = axle_forces(self.front, alpha_f, cond.slip_f, Fzf, cond.vx)
        _, Fyr = axle_forces(self.rear, alpha_r, cond.slip_r, Fzr, cond.vx)
        return jnp.stack([(Fyf + Fyr) / (v.m * cond.vx) - r, (v.lf * Fyf - v.lr * Fyr) / v.Iz], axis=-1)
