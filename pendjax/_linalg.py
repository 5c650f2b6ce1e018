"""Small linear algebra of the (β_r, r) analyses: 2×2 invariants and eigenvalues, small solves,
Newton iterations and implicit-function roots (elementwise, fast under `vmap`)."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from .conventions import EquilibriumKind


def trace_det(J):
    """(trace, determinant) of (..., 2, 2) matrices."""
    return J[..., 0, 0] + J[..., 1, 1], J[..., 0, 0] * J[..., 1, 1] - J[..., 0, 1] * J[..., 1, 0]


def eig2(J):
    """Eigenvalues of (..., 2, 2) real matrices, larger real part (then imaginary part) first."""
    tr, det = trace_det(J)
    ctype = jnp.result_type(tr.dtype, jnp.complex64)
    root = jnp.sqrt((0.25 * tr * tr - det).astype(ctype))
    half = (0.5 * tr).astype(ctype)
    return jnp.stack([half + root, half - root], axis=-1)


def kind_of(J):
    """`EquilibriumKind` (int8) of an equilibrium from its Jacobian (..., 2, 2): SADDLE where
    det J < 0, STABLE where det J > 0 and tr J < 0, else UNSTABLE."""
    tr, det = trace_det(J)
    kind = jnp.where(det < 0, int(EquilibriumKind.SADDLE),
                     jnp.where((det > 0) & (tr < 0), int(EquilibriumKind.STABLE),
                               int(EquilibriumKind.UNSTABLE)))
    return kind.astype(jnp.int8)


def stable_direction(J):
    """Unit eigenvector of the negative eigenvalue of a saddle's 2×2 Jacobian."""
    tr, det = trace_det(J)
    lam = 0.5 * tr - jnp.sqrt(jnp.maximum(0.25 * tr * tr - det, 0.0))
    v1 = jnp.stack([J[0, 1], lam - J[0, 0]])
    v2 = jnp.stack([lam - J[1, 1], J[1, 0]])
    v = jnp.where(jnp.sum(v1 * v1) >= jnp.sum(v2 * v2), v1, v2)
    return v / jnp.sqrt(jnp.sum(v * v))


def solve_small(A, b):
    """Solve A x = b for 2×2 or 3×3 systems by Cramer's rule (elementwise, fast under vmap)."""
    n = A.shape[-1]
    if n == 2:
        _, det = trace_det(A)
        x0 = b[..., 0] * A[..., 1, 1] - A[..., 0, 1] * b[..., 1]
        x1 = A[..., 0, 0] * b[..., 1] - b[..., 0] * A[..., 1, 0]
        return jnp.stack([x0, x1], axis=-1) / det[..., None]
    if n == 3:
        c0, c1, c2 = A[..., :, 0], A[..., :, 1], A[..., :, 2]
        det = jnp.sum(c0 * jnp.cross(c1, c2), axis=-1)
        xs = [jnp.sum(b * jnp.cross(c1, c2), -1), jnp.sum(c0 * jnp.cross(b, c2), -1),
              jnp.sum(c0 * jnp.cross(c1, b), -1)]
        return jnp.stack(xs, axis=-1) / det[..., None]
    return jnp.linalg.solve(A, b[..., None])[..., 0]


def tolerance(dtype):
    """Residual tolerance of the Newton solves for `dtype` (≈ 0.1·sqrt(eps))."""
    return 0.1 * float(jnp.finfo(dtype).eps) ** 0.5


def value_and_jacobian(fun, x):
    """(fun(x), ∂fun/∂x) from one forward-mode pass: `fun` is traced once, its value being the
    primal of the pass (the same operations as a separate `fun(x)`)."""
    J, value = jax.jacfwd(lambda y: _twice(fun(y)), has_aux=True)(x)
    return value, J


def _twice(v):
    return v, v


def newton_update(x, fx, J, max_step):
    """One damped Newton step x − J⁻¹ f(x), clipped component-wise to `max_step` (the step scaled
    down as a whole, so its direction is kept; a non-finite step is no step)."""
    dx = solve_small(J, -fx)
    dx = jnp.where(jnp.isfinite(dx), dx, 0.0)
    scale = jnp.max(jnp.abs(dx) / max_step)
    return x + dx / jnp.maximum(1.0, scale)


def newton_linearised(linearise, x0, iters: int, max_step):
    """Damped Newton iterations x ← x − J⁻¹ f(x), each step clipped component-wise to `max_step`,
    on the map `linearise(x)` = (f(x), L(x)) with J = ∂f/∂x = L(x)[..., :n] (n = x's size; L may
    hold more columns, e.g. the derivative along a parameter): (x, f(x), L(x)) at the last
    iterate. One loop body of `iters` + 1 passes (the last one evaluates without stepping), so
    the model's derivative code is traced once and the caller needs no second linearisation."""
    n = x0.shape[-1]

    def step(i, carry):
        x, _, _ = carry
        fx, L = linearise(x)
        return jnp.where(i < iters, newton_update(x, fx, L[..., :n], max_step), x), fx, L

    f0, L0 = jax.eval_shape(linearise, x0)
    init = (x0, jnp.zeros(f0.shape, f0.dtype), jnp.zeros(L0.shape, L0.dtype))
    return jax.lax.fori_loop(0, iters + 1, step, init)


def computed_value(fun, args, value):
    """`value`, already computed as `fun(*args)` (e.g. by a solver on the stop-gradient model),
    with `fun`'s derivative: a `jax.custom_jvp` whose primal is `value` and whose JVP rule
    differentiates `fun(*args)` (`args` a pytree; its array leaves are the differentiated
    inputs). A program that is not differentiated holds no copy of `fun`."""
    dynamic, static = eqx.partition(args, eqx.is_array)
    call = lambda d: fun(*eqx.combine(d, static))
    passed = jax.custom_jvp(lambda d, v: v)

    def jvp(primals, tangents):
        d, v = primals
        _, tangent = jax.jvp(call, (d,), (tangents[0],))
        return v, jax.tree.map(lambda t, u: t.astype(u.dtype), tangent, v)

    passed.defjvp(jvp)
    return passed(dynamic, value)


def implicit_root(fun, x_root, jacobian=None, value=None):
    """Return x_root with exact first-order gradients of a root of `fun` (implicit function theorem).

    One Newton step from the stop-gradient root: x = x₀ − J⁻¹ f(x₀; θ) with J held constant,
    so dx/dθ = −J⁻¹ ∂f/∂θ, and the value is unchanged up to the solver tolerance. J is ∂f/∂x at
    x₀, or `jacobian` if given (a solver's last Jacobian, at an iterate within its tolerance of x₀);
    f(x₀; θ) is `value` if given (`computed_value`: f's value at x₀ with f's derivative).
    """
    x0 = jax.lax.stop_gradient(x_root)
    if jacobian is None:
        value, jacobian = value_and_jacobian(fun, x0)  # one pass: fun is traced once
    elif value is None:
        value = fun(x0)
    return x0 - solve_small(jax.lax.stop_gradient(jacobian), value)
