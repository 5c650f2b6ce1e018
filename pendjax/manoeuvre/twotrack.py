"""Planar two-track (four-wheel) vehicle model with wheel spin and rigid-body load transfer.

Frames and signs follow docs/model.md §1: body x forward, y left, yaw rate r > 0 counter-clockwise,
steering δ > 0 to the left (front wheels, both at δ), slip angle α > 0 gives F_y > 0, signed slip
ratio s = (R_w ω − u)/max(R_w ω, u) (> 0 traction, −1 a locked wheel). Wheels are ordered
(fl, fr, rl, rr); a wheel's forces (F_x, F_y) are in its wheel-plane frame.

State vector y (shape (10,)): (X, Y, ψ, v_x, v_y, r, ω_fl, ω_fr, ω_rl, ω_rr) — ground position of
the mass centre (m), heading (rad), body-frame velocity (m/s), yaw rate (rad/s), wheel spin rates
(rad/s, > 0 rolling forward). Normal loads are the quasi-static rigid-body loads of
docs/paper.md §2, ΔF_x = m a_x h/l, ΔF_y = m a_y h/T, with a_x, a_y the body-frame
accelerations they produce (an algebraic loop, solved by `load_iters` fixed-point iterations).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from ..params import G, Vehicle
from ..region.integrate import rk4_step
from .brakes import BrakeSystem

IX, IY, IPSI, IVX, IVY, IR = range(6)
IOMEGA = slice(6, 10)
WHEELS = ("fl", "fr", "rl", "rr")
STATE_SIZE = 10


class Inputs(eqx.Module):
    """Driver inputs, held over one integration step.

    - `delta`: road-wheel steering angle of both front wheels, rad (> 0 left).
    - `drive_f`, `drive_r`: drive torque on the front / rear axle, N m (> 0 forward), split
      equally between the axle's two wheels (open differential).
    - `brake_f`, `brake_r`: brake torque magnitude on the front / rear axle, N m (≥ 0), split
      between the axle's wheels by the `TwoTrack`'s `brakes` (equally by default); it opposes
      the wheel's spin.
    """

    delta: jax.Array | float = 0.0
    drive_f: jax.Array | float = 0.0
    drive_r: jax.Array | float = 0.0
    brake_f: jax.Array | float = 0.0
    brake_r: jax.Array | float = 0.0


class Signals(eqx.Module):
    """Everything the paper plots in Figs. 8–10 at one instant (or a time series, leading axis).

    Per-wheel arrays have a last axis of 4 in the order (fl, fr, rl, rr).
    - `Fx`, `Fy`: tire forces in the wheel-plane frame, N; `Fz`: normal loads, N.
    - `slip`: slip ratios; `alpha`: slip angles, rad.
    - `vx`, `vy`, `r`: body velocity (m/s) and yaw rate (rad/s); `ax`, `ay`: body-frame
      accelerations a_x = v̇_x − r v_y, a_y = v̇_y + r v_x, m/s².
    - `beta`: side slip angle atan(v_y/v_x), rad; `beta_r`: rear-axle side slip
      atan((v_y − l_r r)/v_x), rad.
    - `load_shift`: ΔF = a_x h/(g l), fraction of the weight moved onto the rear axle.
    - `X`, `Y`, `psi`: ground position (m) and heading (rad); `omega`: wheel spins, rad/s.
    - `inputs`: the `Inputs` applied.
    """

    X: jax.Array
    Y: jax.Array
    psi: jax.Array
    vx: jax.Array
    vy: jax.Array
    r: jax.Array
    omega: jax.Array
    ax: jax.Array
    ay: jax.Array
    beta: jax.Array
    beta_r: jax.Array
    load_shift: jax.Array
    Fx: jax.Array
    Fy: jax.Array
    Fz: jax.Array
    slip: jax.Array
    alpha: jax.Array
    inputs: Inputs


class TwoTrack(eqx.Module):
    """Planar four-wheel vehicle with wheel spin dynamics and quasi-static load transfer.

    **Arguments:**
    - `vehicle`: a `Vehicle` (uses m, Iz, lf, lr, h, T, Rw, Iw).
    - `front`, `rear`: tire models (`forces(alpha, slip, Fz, vx)`, one tire); the tire's speed
      argument is the wheel-centre speed along the wheel plane, u.
    - `v_min`: low-speed guard, m/s: slip-ratio and slip-angle denominators never fall below it.
    - `omega_lock`: brake torque is T_b·tanh(ω/omega_lock) (rad/s), so a braked wheel can hold
      (almost) locked without chattering.
    - `rolling`: rolling-resistance coefficient (torque rolling·F_z·R_w against the spin).
    - `load_iters`: fixed-point iterations of the load-transfer loop (static).
    - `brakes`: the `BrakeSystem` that turns the axle brake torques into wheel torques (default:
      equal left/right split, no slip limiter).
    """

    vehicle: Vehicle
    front: object
    rear: object
    v_min: jax.Array | float = 1.0
    omega_lock: jax.Array | float = 0.5
    rolling: jax.Array | float = 0.0
    load_iters: int = eqx.field(static=True, default=5)
    brakes: BrakeSystem = BrakeSystem()

    # -- geometry and kinematics -------------------------------------------------------------------

    def wheel_positions(self):
        """Wheel contact points in the body frame, ((4,) x, (4,) y), m."""
        v = self.vehicle
        half = 0.5 * v.T
        px = jnp.stack([v.lf, v.lf, -v.lr, -v.lr]) + 0.0 * half
        py = jnp.stack([half, -half, half, -half]) + 0.0 * v.lf
        return px, py

    def wheel_kinematics(self, y, delta):
        """Wheel-plane speeds, slip angles and slip ratios: (u, w, α, s), each shape (4,)."""
        px, py = self.wheel_positions()
        vx, vy, r = y[IVX], y[IVY], y[IR]
        steer = jnp.stack([delta, delta, 0.0 * delta, 0.0 * delta])
        c, sn = jnp.cos(steer), jnp.sin(steer)
        vxw, vyw = vx - r * py, vy + r * px
        u = c * vxw + sn * vyw
        w = -sn * vxw + c * vyw
        alpha = -jnp.arctan2(w, jnp.maximum(u, self.v_min))
        spin = self.vehicle.Rw * y[IOMEGA]
        slip = jnp.clip((spin - u) / jnp.maximum(jnp.maximum(spin, u), self.v_min), -1.0, 1.0)
        return u, w, alpha, slip

    def loads(self, ax, ay):
        """Per-wheel normal loads (4,), N, for body accelerations a_x, a_y (m/s²); never < 0."""
        v = self.vehicle
        m, l = v.m, v.l
        dFx = m * ax * v.h / l
        dFy = m * ay * v.h / v.T
        front = m * G * v.lr / (2 * l) - 0.5 * dFx
        rear = m * G * v.lf / (2 * l) + 0.5 * dFx
        lat_f, lat_r = dFy * v.lr / l, dFy * v.lf / l
        Fz = jnp.stack([front - lat_f, front + lat_f, rear - lat_r, rear + lat_r])
        return jnp.maximum(Fz, 0.0)

    # -- forces ------------------------------------------------------------------------------------

    def _tire_forces(self, alpha, slip, Fz, u):
        Fxf, Fyf = self.front.forces(alpha[:2], slip[:2], Fz[:2], u[:2])
        Fxr, Fyr = self.rear.forces(alpha[2:], slip[2:], Fz[2:], u[2:])
        return jnp.concatenate([Fxf, Fxr]), jnp.concatenate([Fyf, Fyr])

    def _body_sums(self, delta, Fx, Fy):
        px, py = self.wheel_positions()
        steer = jnp.stack([delta, delta, 0.0 * delta, 0.0 * delta])
        c, sn = jnp.cos(steer), jnp.sin(steer)
        Fxb, Fyb = c * Fx - sn * Fy, sn * Fx + c * Fy
        return jnp.sum(Fxb), jnp.sum(Fyb), jnp.sum(px * Fyb - py * Fxb)

    def evaluate(self, y, inputs: Inputs):
        """(ẏ, Signals) at state y (10,) under `inputs`."""
        v = self.vehicle
        u, _, alpha, slip = self.wheel_kinematics(y, inputs.delta)

        def accel(a):
            Fz = self.loads(a[0], a[1])
            Fx, Fy = self._tire_forces(alpha, slip, Fz, u)
            FX, FY, Mz = self._body_sums(inputs.delta, Fx, Fy)
            return jnp.stack([FX / v.m, FY / v.m]), (Fz, Fx, Fy, Mz)

        a = jnp.zeros(2, dtype=jnp.result_type(y))
        a = jax.lax.fori_loop(0, self.load_iters, lambda _, a: accel(a)[0], a)
        a, (Fz, Fx, Fy, Mz) = accel(a)
        ax, ay = a[0], a[1]
        vx, vy, r, psi = y[IVX], y[IVY], y[IR], y[IPSI]
        omega = y[IOMEGA]
        half = lambda x: 0.5 * jnp.stack([x, x])
        drive = jnp.concatenate([half(inputs.drive_f), half(inputs.drive_r)])
        brake = self.brakes.wheel_torques(inputs.brake_f, inputs.brake_r, Fz, slip)
        resist = brake + self.rolling * Fz * v.Rw
        torque = drive - resist * jnp.tanh(omega / self.omega_lock) - v.Rw * Fx
        c, s = jnp.cos(psi), jnp.sin(psi)
        dy = jnp.concatenate([
            jnp.stack([vx * c - vy * s, vx * s + vy * c, r, ax + r * vy, ay - r * vx, Mz / v.Iz]),
            torque / v.Iw,
        ])
        vx_safe = jnp.maximum(vx, self.v_min)
        sig = Signals(
            X=y[IX], Y=y[IY], psi=psi, vx=vx, vy=vy, r=r, omega=omega, ax=ax, ay=ay,
            beta=jnp.arctan2(vy, vx_safe), beta_r=jnp.arctan2(vy - v.lr * r, vx_safe),
            load_shift=ax * v.h / (G * v.l), Fx=Fx, Fy=Fy, Fz=Fz, slip=slip, alpha=alpha,
            inputs=jax.tree.map(jnp.asarray, inputs),
        )
        return dy, sig

    def rhs(self, y, inputs: Inputs):
        """Time derivative ẏ (10,) of the state y under `inputs` (SI units)."""
        return self.evaluate(y, inputs)[0]

    def signals(self, y, inputs: Inputs) -> Signals:
        """The `Signals` at state y under `inputs`."""
        return self.evaluate(y, inputs)[1]


def initial_state(model: TwoTrack, vx, vy=0.0, r=0.0, X=0.0, Y=0.0, psi=0.0, delta=0.0):
    """State (10,) with the given motion and every wheel free rolling (zero slip ratio)."""
    y = jnp.zeros(STATE_SIZE, dtype=jnp.result_type(float))
    y = y.at[:6].set(jnp.stack([jnp.asarray(q, y.dtype) for q in (X, Y, psi, vx, vy, r)]))
    u, _, _, _ = model.wheel_kinematics(y, jnp.asarray(delta, y.dtype))
    return y.at[IOMEGA].set(u / model.vehicle.Rw)


class OpenLoop(eqx.Module):
    """Inputs as piecewise-linear functions of time: knot times `t` (s) and `Inputs` of knots."""

    t: jax.Array
    knots: Inputs

    def init(self, y0):
        return jnp.zeros((), jnp.result_type(y0))

    def __call__(self, t, y, state, dt):
        del y, dt
        knot = lambda k: jnp.interp(t, self.t, jnp.broadcast_to(k, jnp.shape(self.t)))
        return jax.tree.map(knot, self.knots), state


def simulate(model: TwoTrack, controller, y0, t_final: float, dt: float = 5e-4,
             substeps: int = 20):
    """Integrate the two-track model under a controller with RK4 (lax.scan, fixed step).

    **Arguments:**
    - `model`: a `TwoTrack`.
    - `controller`: a pytree with `init(y0) -> c` and `__call__(t, y, c, period) -> (Inputs, c)`;
      it is sampled every `substeps` steps (the control and output period `substeps·dt`) and its
      inputs are held in between (e.g. `OpenLoop`, `pendjax.manoeuvre.PreviewDriver`).
    - `y0`: initial state (10,), see `initial_state`.
    - `t_final`: end time, s; `dt`: RK4 step, s; `substeps`: steps per output sample (static).

    **Returns:** (t, Signals) with a leading time axis of length ⌊t_final/(dt·substeps)⌋ + 1,
    the signals at each output instant evaluated with the inputs applied from that instant.
    """
    return _simulate(model, controller, jnp.asarray(y0), float(t_final), float(dt), int(substeps))


@eqx.filter_jit
def _simulate_impl(model, controller, y0, n_out, dt, substeps):
    period = dt * substeps
    c0 = controller.init(y0)

    def step(carry, k):
        y, c = carry
        t = k * period
        inputs, c = controller(t, y, c, period)
        sig = model.signals(y, inputs)
        f = lambda z: model.rhs(z, inputs)
        y_next = jax.lax.fori_loop(0, substeps, lambda _, z: rk4_step(f, z, dt), y)
        return (y_next, c), sig

    ks = jnp.arange(n_out, dtype=y0.dtype)
    _, sig = jax.lax.scan(step, (y0, c0), ks)
    return ks * period, sig


def _simulate(model, controller, y0, t_final, dt, substeps):
    n_out = int(round(t_final / (dt * substeps))) + 1
    return _simulate_impl(model, controller, y0, n_out, jnp.asarray(dt, y0.dtype), substeps)
