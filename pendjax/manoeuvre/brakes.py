"""The brake system of the two-track model: how an axle's brake torque reaches its two wheels.

The driver asks for a brake torque per axle (`Inputs.brake_f`, `Inputs.brake_r`, N m). A
`BrakeSystem` turns it into the four wheel torques (fl, fr, rl, rr):

- `by_load=False`: each wheel gets half of its axle's torque (an equal split, what a plain
  hydraulic circuit does); `by_load=True`: each wheel gets the share F_z,w / (F_z,left + F_z,right)
  of its axle's torque, so the unloaded inner wheel is braked less in a turn.
- `slip_limit`: a wheel-slip limiter (ABS-like): a wheel's brake torque is scaled by
  clip(1 + (s + slip_limit)/band, 0, 1), full above the slip ratio s = −slip_limit and released
  below s = −(slip_limit + band), so a braked wheel cannot lock. `None`: no limiter (a wheel locks
  when its torque exceeds what its tire can carry, as the racing driver's front wheels do).

The default `BrakeSystem()` (equal split, no limiter) is the brake of a `TwoTrack` built without
one. `ABS_SLIP` = 0.1 sits just inside the hybrid tire's braking peak (slip ≈ −0.125 at F_n0,
docs/paper.md §3.5).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

ABS_SLIP = 0.1
"""The limiter's slip-ratio threshold (magnitude) of `typical_brakes`: below the tire's peak."""


class BrakeSystem(eqx.Module):
    """Brake torque distribution and wheel-slip limiter (see the module docstring).

    - `by_load`: split each axle's torque between its wheels by their normal loads (static).
    - `slip_limit`: limiter threshold |s| (> 0), or `None` for no limiter (static).
    - `band`: slip-ratio width over which the limiter releases the torque (> 0).
    """

    by_load: bool = eqx.field(static=True, default=False)
    slip_limit: float | None = eqx.field(static=True, default=None)
    band: float = eqx.field(static=True, default=0.05)

    def __post_init__(self):
        if self.slip_limit is not None and not 0.0 < self.slip_limit < 1.0:
            raise ValueError(f"slip_limit must lie in (0, 1) or be None, got {self.slip_limit}")
        if not self.band > 0.0:
            raise ValueError(f"band must be > 0, got {self.band}")

    def wheel_torques(self, brake_f, brake_r, Fz, slip) -> jax.Array:
        """Brake torque magnitudes (4,) on (fl, fr, rl, rr), N m, from the axle torques (N m),
        the normal loads `Fz` (4,), N, and the slip ratios `slip` (4,)."""
        axle = jnp.stack([brake_f, brake_f, brake_r, brake_r])
        if self.by_load:
            pair = jnp.stack([Fz[0] + Fz[1], Fz[0] + Fz[1], Fz[2] + Fz[3], Fz[2] + Fz[3]])
            share = jnp.where(pair > 0.0, Fz / jnp.where(pair > 0.0, pair, 1.0), 0.5)
        else:
            share = 0.5 + 0.0 * Fz
        torque = axle * share
        if self.slip_limit is not None:
            torque = torque * jnp.clip(1.0 + (slip + self.slip_limit) / self.band, 0.0, 1.0)
        return torque


def typical_brakes() -> BrakeSystem:
    """The typical driver's car: load-proportional split and the limiter at `ABS_SLIP`."""
    return BrakeSystem(by_load=True, slip_limit=ABS_SLIP)
