"""The one fixed-step integrator of pendjax: a classical Runge–Kutta (RK4) step over any pytree.

Used by the grid work queue (states as separate β_r and r arrays), the phase-portrait
trajectories, the separatrix tracing (arclength form) and the two-track manoeuvre model.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def rk4_step(f, y, dt, k1=None):
    """One classical RK4 step of ẏ = f(y).

    **Arguments:**
    - `f`: the field, a pytree → the same pytree (e.g. a tuple (β̇_r, ṙ) of arrays).
    - `y`: the state; `dt`: the step (broadcasts against the leaves).
    - `k1`: f(y) if the caller has it already (saves one evaluation).

    **Returns:** y + dt/6 (k1 + 2 (k2 + k3) + k4).
    """
    axpy = lambda a, k, h: jax.tree.map(lambda u, v: u + h * v, a, k)
    k1 = f(y) if k1 is None else k1
    k2 = f(axpy(y, k1, 0.5 * dt))
    k3 = f(axpy(y, k2, 0.5 * dt))
    k4 = f(axpy(y, k3, dt))
    w = dt / 6.0
    return jax.tree.map(lambda u, a, b, c, d: u + w * (a + 2.0 * (b + c) + d), y, k1, k2, k3, k4)


def rk4_step_looped(f, y, dt):
    """`rk4_step` with its four evaluations of f as the passes of one `fori_loop` body, so a
    program holds one copy of f instead of four (the same operations, the same result).

    **Arguments:** `f`: the field, an array → (the same-shaped array, aux), aux any pytree;
    `y`: the state (an array); `dt`: the step (a scalar).

    **Returns:** (y + dt/6 (k1 + 2 (k2 + k3) + k4), aux of the first evaluation, at y).
    """
    shift = jnp.stack([jnp.zeros_like(dt), 0.5 * dt, 0.5 * dt, jnp.asarray(dt)])
    k0, aux0 = jax.eval_shape(f, y)
    init = (jnp.zeros((4,) + k0.shape, k0.dtype),
            jax.tree.map(lambda s: jnp.zeros(s.shape, s.dtype), aux0))

    def stage(i, carry):
        ks, aux = carry
        # stage i evaluates at y + c_i dt k_{i-1} (c = 0, 1/2, 1/2, 1; stage 0 at y itself)
        z = jnp.where(i == 0, y, y + shift[i] * ks[jnp.maximum(i - 1, 0)])
        k, a = f(z)
        return ks.at[i].set(k), jax.tree.map(lambda new, old: jnp.where(i == 0, new, old), a, aux)

    ks, aux = jax.lax.fori_loop(0, 4, stage, init)
    w = dt / 6.0
    return y + w * (ks[0] + 2.0 * (ks[1] + ks[2]) + ks[3]), aux
