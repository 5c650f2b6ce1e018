"""The hybrid tire's closed-form slip-angle derivative (`jax.custom_jvp`, pendjax.tires.slope):
its values, first and second derivatives and its other tangents, against finite differences and
against automatic differentiation of the tire's formulas written out here from its docstring."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import pendjax as pj
from pendjax.tires import HybridLuGre

TIRES = {
    "paper rear": pj.presets.ford_explorer_paper().rear,
    "load-dependent, viscous": HybridLuGre(sigma2x=0.002, sigma2y=0.003, patch_exponent=0.5,
                                           mu_load=-0.2, stribeck_exponent=0.7),
}
# (α, s, F_n, u): adhesion and sliding, traction and braking, small and large ζ_c/Z
POINTS = [(0.03, 0.0, 4000.0, 25.0), (-0.08, 0.02, 5200.0, 18.0), (0.15, -0.05, 3000.0, 30.0),
          (0.004, 0.01, 4905.0, 25.0), (-0.4, 0.2, 6000.0, 12.0), (0.07, -0.3, 4500.0, 22.0)]


def docstring_forces(t, alpha, s, Fn, u):
    """(F_x, F_y) of `HybridLuGre` from its docstring's model, in the original variables (R_w ω,
    v_r, Z_i, ζ_c), for 0 < |s| < 1 or s = 0 with α ≠ 0."""
    Rw = jnp.where(s >= 0, u / (1.0 - s), (1.0 + s) * u)  # R_w ω
    vrx, vry = Rw - u, u * jnp.tan(alpha)
    vr = jnp.sqrt(vrx**2 + vry**2)
    k = jnp.maximum(1.0 + t.mu_load * (Fn / t.Fn0 - 1.0), 0.05)
    g = k * (t.mu_c + (t.mu_s - t.mu_c) * jnp.exp(-(vr / t.v_s) ** t.stribeck_exponent))
    Ln = t.L * (Fn / t.Fn0) ** t.patch_exponent
    theta = Ln**2 / t.L * t.Fn0 * jnp.hypot(t.sigma0x * vrx / Rw, t.sigma0y * vry / Rw) / (
        4.0 * k * t.mu_s * Fn)
    zc = Ln * jnp.maximum(0.0, 1.0 - theta)
    c = zc / Ln
    f_ref = 1.5 * t.Fn0 / t.L
    out = []
    for v_ri, sigma0, sigma2 in ((vrx, t.sigma0x, t.sigma2x), (vry, t.sigma0y, t.sigma2y)):
        Z = Rw * g / (sigma0 * vr)
        adhesion = f_ref * (zc - Z * (1.0 - jnp.exp(-zc / Z)))
        out.append(v_ri / vr * g * (adhesion + Fn * (1.0 - 3.0 * c**2 + 2.0 * c**3))
                   + sigma2 * v_ri * Fn)
    return jnp.stack(out)


def forces(t, *args):
    return jnp.stack(t.forces(*args))


def d_alpha(fun):
    return jax.jacfwd(fun, argnums=1)


def central(fun, x, h):
    return (fun(x + h) - fun(x - h)) / (2.0 * h)


@pytest.mark.parametrize("name", TIRES)
@pytest.mark.parametrize("point", POINTS)
def test_the_slope_is_the_derivative_of_the_docstring_model(name, point):
    t = TIRES[name]
    args = tuple(jnp.float64(v) for v in point)
    # the value: the tire's (bit for bit the same under the custom JVP) and the docstring's
    np.testing.assert_array_equal(forces(t, *args), jnp.stack(t._forces(*args)))
    ref = docstring_forces(t, *args)
    np.testing.assert_allclose(forces(t, *args), ref, rtol=1e-9, atol=1e-6)
    slope = d_alpha(forces)(t, *args)
    _, explicit = t.forces_and_alpha_slope(*args)
    np.testing.assert_array_equal(slope, jnp.stack(explicit))
    scale = 1e-9 * float(jnp.max(jnp.abs(slope))) + 1e-6
    np.testing.assert_allclose(slope, d_alpha(docstring_forces)(t, *args), rtol=1e-8, atol=scale)
    fd = central(lambda a: forces(t, a, *args[1:]), args[0], 1e-6)
    np.testing.assert_allclose(slope, fd, rtol=1e-6, atol=1e-6 * float(jnp.max(jnp.abs(slope))))
    # jit and reverse mode agree with the forward-mode slope
    np.testing.assert_allclose(jax.jit(d_alpha(forces))(t, *args), slope, rtol=1e-14, atol=1e-9)
    grad_y = jax.grad(lambda a: t.forces(a, *args[1:])[1])(args[0])
    np.testing.assert_allclose(grad_y, slope[1], rtol=1e-14, atol=1e-9)


@pytest.mark.parametrize("point", POINTS)
def test_second_derivatives_along_alpha(point):
    """∂²F/∂α² through the closed-form rule: against autodiff of the docstring model and central
    differences of the slope; the tire's plain autodiff (`_forces`) gives the same numbers."""
    t = TIRES["load-dependent, viscous"]
    args = tuple(jnp.float64(v) for v in point)
    curv = jax.jacfwd(d_alpha(forces), argnums=1)(t, *args)
    plain = jax.jacfwd(d_alpha(lambda tt, *a: jnp.stack(tt._forces(*a))), argnums=1)(t, *args)
    scale = 1e-8 * float(jnp.max(jnp.abs(curv))) + 1e-5
    np.testing.assert_allclose(curv, plain, rtol=1e-9, atol=scale)
    np.testing.assert_allclose(curv, jax.jacfwd(d_alpha(docstring_forces), argnums=1)(t, *args),
                               rtol=1e-6, atol=scale)
    fd = central(lambda a: d_alpha(forces)(t, a, *args[1:]), args[0], 1e-5)
    np.testing.assert_allclose(curv, fd, rtol=1e-5, atol=1e-5 * float(jnp.max(jnp.abs(curv))))
    # reverse over forward: the Hessian of F_y in α by grad of the closed-form slope
    hess = jax.grad(lambda a: d_alpha(forces)(t, a, *args[1:])[1])(args[0])
    np.testing.assert_allclose(hess, curv[1], rtol=1e-12, atol=scale)


@pytest.mark.parametrize("point", POINTS[1:4])  # s ≠ 0: the slip ratio's kink
def test_the_other_tangents_and_the_mixed_derivative(point):
    """Slip ratio, load, speed and a parameter (the rule's autodiff part), alone and together
    with α, and ∂²F/∂α∂μ_s (the sensitivity of a Jacobian), against the docstring model."""
    t = eqx.tree_at(lambda tt: tt.mu_s, TIRES["load-dependent, viscous"], jnp.float64(1.2))
    args = tuple(jnp.float64(v) for v in point)
    for argnum in (2, 3, 4):
        got = jax.jacfwd(forces, argnums=argnum)(t, *args)
        want = jax.jacfwd(docstring_forces, argnums=argnum)(t, *args)
        np.testing.assert_allclose(got, want, rtol=1e-8, atol=1e-8 * float(jnp.max(jnp.abs(want))))
    by_mu = lambda fun: jax.jacfwd(lambda m, *a: fun(eqx.tree_at(lambda tt: tt.mu_s, t, m), *a))
    np.testing.assert_allclose(by_mu(forces)(t.mu_s, *args), by_mu(docstring_forces)(t.mu_s, *args),
                               rtol=1e-8, atol=1e-6)
    tangent = (jnp.float64(0.3), jnp.float64(-0.2), jnp.float64(7.0), jnp.float64(0.5))
    both = jax.jvp(lambda *a: forces(t, *a), args, tangent)[1]
    np.testing.assert_allclose(both, jax.jvp(lambda *a: docstring_forces(t, *a), args, tangent)[1],
                               rtol=1e-8, atol=1e-6)
    mixed = by_mu(d_alpha(forces))(t.mu_s, *args)
    np.testing.assert_allclose(mixed, by_mu(d_alpha(docstring_forces))(t.mu_s, *args),
                               rtol=1e-7, atol=1e-6 * float(jnp.max(jnp.abs(mixed))) + 1e-6)
    fd = central(lambda m: d_alpha(forces)(eqx.tree_at(lambda tt: tt.mu_s, t, m), *args), t.mu_s, 1e-6)
    np.testing.assert_allclose(mixed, fd, rtol=1e-5, atol=1e-5 * float(jnp.max(jnp.abs(mixed))))


def test_zero_slip_and_the_batch():
    """At s = α = 0 the slope is the cornering stiffness (3/4) σ0y L F_n0 (q = 0), with no NaN;
    a batch of α under vmap gives the pointwise slopes."""
    t = TIRES["paper rear"]
    zero = jnp.float64(0.0)
    slope = d_alpha(forces)(t, zero, zero, jnp.float64(t.Fn0), jnp.float64(25.0))
    np.testing.assert_allclose(slope, [0.0, t.cornering_stiffness()], rtol=1e-12, atol=1e-9)
    alphas = jnp.linspace(-0.3, 0.3, 7)
    rest = (jnp.float64(0.05), jnp.float64(4200.0), jnp.float64(20.0))
    batch = jax.vmap(lambda a: d_alpha(forces)(t, a, *rest))(alphas)
    for a, row in zip(alphas, batch):
        np.testing.assert_allclose(row, d_alpha(forces)(t, a, *rest), rtol=1e-14, atol=1e-9)
