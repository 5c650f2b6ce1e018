"""Certified neighbourhoods of stable equilibria and the integration horizon, per condition.

For a stable equilibrium x* with Jacobian A, P solves the Lyapunov equation AᵀP + PA = −I
(closed form for 2×2: three linear equations in p11, p12, p22), so V(x) = (x − x*)ᵀP(x − x*)
decreases along the linearisation at rate V̇ = −‖x − x*‖². The level c of the certified set
{V < c} is the largest of a geometric sequence of levels such that, on that level's ellipse and on
every smaller one (`rings` ellipses, `angles` points each), the nonlinear field satisfies
V̇ = 2 (x − x*)ᵀP f(x) ≤ −κ ‖x − x*‖² (κ = `margin`). A trajectory entering {V < c} therefore
converges to x* (up to the sampling of the ellipses, made dense and given the margin κ against
what lies between samples). The largest level is capped so that the ellipse spans at most
`radius` of the window width in each coordinate.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from .._linalg import solve_small
from ..conventions import EquilibriumKind
from ..equilibrium import Equilibria
from ..options import Preparation

_STABLE, _SADDLE = int(EquilibriumKind.STABLE), int(EquilibriumKind.SADDLE)


class Certificates(eqx.Module):
    """What the work queue needs of one condition (leading axes: the batch, if any).

    - `center`: (K, 2) equilibrium points (0 in slots that are not stable).
    - `P`: (K, 3) (p11, p12, p22) of V.
    - `level`: (K,) certified level c (0: the slot never certifies a point).
    - `saddle`: (K, 2) saddle points (NaN in slots that are not saddles): where an UNDECIDED
      trajectory is said to have stopped near a saddle.
    - `dt`: RK4 step, s. `max_steps`: int32, the horizon in steps.
    """

    center: jax.Array
    P: jax.Array
    level: jax.Array
    saddle: jax.Array
    dt: jax.Array
    max_steps: jax.Array


def lyapunov_matrix(A):
    """(p11, p12, p22) of the symmetric P with AᵀP + PA = −I, for (..., 2, 2) A."""
    a11, a12, a21, a22 = A[..., 0, 0], A[..., 0, 1], A[..., 1, 0], A[..., 1, 1]
    z = jnp.zeros_like(a11)
    M = jnp.stack([jnp.stack([2 * a11, 2 * a21, z], -1),
                   jnp.stack([a12, a11 + a22, a21], -1),
                   jnp.stack([z, 2 * a12, 2 * a22], -1)], -2)
    rhs = jnp.broadcast_to(jnp.array([-1.0, 0.0, -1.0], A.dtype), M.shape[:-1])
    return solve_small(M, rhs)


def _certified_level(f, center, P, widths, radius, rings, angles, margin):
    """Largest certified level c for one equilibrium (0 if none of the sampled levels passes)."""
    p11, p12, p22 = P[0], P[1], P[2]
    det = p11 * p22 - p12 * p12
    # extent of {V ≤ c} along coordinate i is sqrt(c (P⁻¹)_ii); cap it at radius·width_i
    pinv = jnp.stack([p22, p11]) / det
    c_max = jnp.min((radius * jnp.asarray(widths, P.dtype)) ** 2 / pinv)
    # e = sqrt(c) R⁻¹ u with P = RᵀR (R upper triangular), so V(e) = c |u|²
    r11 = jnp.sqrt(p11)
    r12 = p12 / r11
    r22 = jnp.sqrt(det / p11)
    theta = jnp.linspace(0.0, 2 * jnp.pi, angles, endpoint=False, dtype=P.dtype)
    u1, u2 = jnp.cos(theta), jnp.sin(theta)
    e2 = u2 / r22
    e1 = (u1 - r12 * e2) / r11
    scale = jnp.sqrt(c_max) * (0.7 ** jnp.arange(rings, dtype=P.dtype))
    e = scale[:, None, None] * jnp.stack([e1, e2], -1)[None]          # (rings, angles, 2)
    fx = f(center + e)
    pe = jnp.stack([p11 * e[..., 0] + p12 * e[..., 1], p12 * e[..., 0] + p22 * e[..., 1]], -1)
    vdot = 2 * jnp.sum(pe * fx, -1)
    ok = jnp.all((vdot <= -margin * jnp.sum(e * e, -1)) & jnp.isfinite(vdot), axis=-1)
    # ring i is certified if it and every smaller ring pass
    good = jnp.flip(jnp.cumprod(jnp.flip(ok).astype(jnp.int32))).astype(bool)
    first = jnp.argmax(good)
    level = (scale[first] ** 2) * good[first]
    return jnp.where(jnp.isfinite(level) & (det > 0) & (p11 > 0), level, 0.0)


def horizon_steps(eigvals, kind, valid, dt_max, k_slow, t_min, t_max, rho):
    """(dt, steps) from the eigenvalues of one condition's equilibria (K slots).

    T = clip(k_slow / λ_slow, t_min, t_max), λ_slow the smallest |Re λ| over stable points and
    saddles (trajectories near a saddle's stable manifold linger at its rate); dt =
    min(dt_max, ρ/|λ|_max) over all valid points, so RK4 stays well inside its stability region.
    """
    lam = jnp.abs(jnp.real(eigvals))
    slow_ok = valid & ((kind == _STABLE) | (kind == _SADDLE))
    lam_slow = jnp.min(jnp.where(slow_ok[:, None], lam, jnp.inf))
    lam_fast = jnp.max(jnp.where(valid[:, None], jnp.abs(eigvals), 0.0))
    T = jnp.clip(k_slow / lam_slow, t_min, t_max)
    dt = jnp.minimum(dt_max, rho / jnp.maximum(lam_fast, 1e-12))
    return dt, jnp.ceil(T / dt).astype(jnp.int32)


def certificates_one(model, cond, eq: Equilibria, options: Preparation, *, jacobians=None,
                     rings: int = 20, angles: int = 64, margin: float = 0.5,
                     rho: float = 0.5) -> Certificates:
    """Certificates and horizon of one condition whose equilibria are `eq` (exact functions, in
    the condition's dtype), with the window, step, horizon and certified radius of `options`.
    `jacobians` (K, 2, 2): ∂f/∂x at `eq`'s points, as `equilibria_and_jacobians` gives them
    (computed here when None). `rings` × `angles` sample points verify each level, with margin
    κ = `margin`; the RK4 step is at most ρ/|λ|_max (`rho`)."""
    prep = options.prepare
    k_slow, t_min, t_max = prep.horizon
    f = lambda x: model.rhs(x, cond)
    stable = eq.valid & (eq.kind == _STABLE)
    safe = jnp.where(stable[:, None], eq.points, 0.0)
    if jacobians is None:
        A = jax.vmap(jax.jacfwd(f))(safe)
    else:  # −I in the other slots (their P and level are dropped below): finite, so no NaN
        # reaches a gradient through the masks
        A = jnp.where(stable[:, None, None], jacobians, -jnp.eye(2, dtype=safe.dtype))
    P = lyapunov_matrix(A)
    widths = options.window.widths
    level = jax.vmap(lambda x0, p: _certified_level(f, x0, p, widths, prep.cert_radius, rings,
                                                    angles, margin))(safe, P)
    dt, steps = horizon_steps(eq.eigvals, eq.kind, eq.valid, prep.dt, k_slow, t_min, t_max, rho)
    saddle = eq.valid & (eq.kind == _SADDLE)
    return Certificates(center=safe, P=jnp.where(stable[:, None], P, 0.0),
                        level=jnp.where(stable, level, 0.0),
                        saddle=jnp.where(saddle[:, None], eq.points, jnp.nan), dt=dt, max_steps=steps)
