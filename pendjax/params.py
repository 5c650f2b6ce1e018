"""Vehicle and operating-condition parameters as pytrees (SI units).

`Vehicle` holds the rigid-body data of the car; `Condition` holds the frozen inputs of the
(β_r, r) stability analysis (docs/model.md §3). Both are `equinox.Module` pytrees: every field is a
leaf, so they pass through `jit`, `vmap` and `grad`, and a field may be an array to describe a batch.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from . import conventions as cv
from ._validate import check, check_axis, check_physical

G = 9.81
"""Gravitational acceleration, m/s² (docs/model.md §2)."""


VEHICLE_QUANTITIES = {"m": "mass", "Iz": "yaw_inertia", "lf": "length", "lr": "length",
                      "h": "height", "T": "length", "Rw": "length", "Iw": "wheel_inertia"}
"""`Vehicle` field → its quantity in `pendjax._validate.PHYSICAL_BOUNDS`."""


class Vehicle(eqx.Module):
    """Rigid-body parameters of a planar car.

    **Arguments** (each within its physical range, `pendjax._validate.PHYSICAL_BOUNDS`):
    - `m`: mass, kg, in [1, 1e+06].
    - `Iz`: yaw moment of inertia about the mass centre, kg m², in [0.001, 1e+09].
    - `lf`, `lr`: mass centre to front / rear axle, m, in [0.001, 100].
    - `h`: mass-centre height above ground, m, in [0, 100]; used by load transfer.
    - `T`: track width, m, in [0.001, 100]; two-track model only.
    - `Rw`: effective wheel rolling radius, m, in [0.001, 100].
    - `Iw`: spin inertia of one wheel, kg m², in [1e-06, 1e+05].
    """

    m: jax.Array | float
    Iz: jax.Array | float
    lf: jax.Array | float
    lr: jax.Array | float
    h: jax.Array | float = 0.55
    T: jax.Array | float = 1.5
    Rw: jax.Array | float = 0.33
    Iw: jax.Array | float = 1.5

    def __check_init__(self):
        for name in ("m", "Iz", "lf", "lr", "T", "Rw", "Iw"):
            check("Vehicle", name, getattr(self, name), lambda a: a > 0, "> 0")
        check("Vehicle", "h", self.h, lambda a: a >= 0, ">= 0")
        check_physical("Vehicle", self, VEHICLE_QUANTITIES)

    @property
    def l(self):
        """Wheelbase lf + lr, m."""
        return self.lf + self.lr


class Condition(eqx.Module):
    """Frozen inputs of the (β_r, r) model; fields broadcast against each other to form a batch.

    **Arguments:**
    - `delta`: front steering angle, rad, > 0 to the left.
    - `vx`: forward speed, m/s, in [0.1, 1000] (`conventions.VX`).
    - `slip_f`, `slip_r`: front / rear slip ratio in [−1, 1]; > 0 traction, < 0 braking,
      −1 a locked wheel.
    - `load_shift`: ΔF, fraction of the vehicle weight moved from the front axle onto the rear
      axle (ΔF < 0 under braking; the paper's percentage is 100·ΔF). Must be in (−1, 1) here; the
      model checks it against the vehicle's static axle loads.
    - `vx_dot`: v̇_x, the rate of change of the forward speed, m/s² (< 0 slowing down), frozen at
      the instant's value; `None` (the default) drops the v̇_x term of β̇_r, as the paper's
      equation (4) does (docs/model.md, "The v̇_x term"). A number or array keeps the term.
    """

    delta: jax.Array | float = 0.0
    vx: jax.Array | float = 25.0
    slip_f: jax.Array | float = 0.0
    slip_r: jax.Array | float = 0.0
    load_shift: jax.Array | float = 0.0
    vx_dot: jax.Array | float | None = None

    def __check_init__(self):
        for axis in cv.CONDITION_AXES:
            check_axis("Condition", axis, getattr(self, axis.name))
        if self.vx_dot is not None:
            check("Condition", "vx_dot", self.vx_dot, lambda a: a == a, "in m/s²")

    @property
    def shape(self) -> tuple[int, ...]:
        """Broadcast shape of the fields (() for a single condition)."""
        return jnp.broadcast_shapes(*(jnp.shape(f) for f in jax.tree.leaves(self)))

    def broadcast(self, dtype=None) -> Condition:
        """All fields as arrays of the common shape and `dtype` (None: the fields' promoted float
        dtype, Python floats counting as weak).

        The arrays are never weakly typed, so a condition built from Python floats and the same
        condition built from float arrays share one compiled function.
        """
        shape = self.shape
        dtype = jnp.result_type(*jax.tree.leaves(self), float) if dtype is None else dtype
        return jax.tree.map(lambda f: jnp.broadcast_to(jnp.asarray(f, dtype=dtype), shape), self)
