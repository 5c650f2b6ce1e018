"""Programs that hold each heavy function once (issue 32): how many copies of the tire a condition's
prepare program holds, and that the Jacobians it computes once and passes on are the ones its
stages computed afresh before."""

import jax
import jax.extend.core as jcore
import jax.numpy as jnp
import numpy as np
import pytest

import pendjax as pj
from pendjax.conventions import EquilibriumKind
from pendjax._linalg import computed_value, newton_linearised, value_and_jacobian
from pendjax.critical import critical_steering_one, primary_one
from pendjax.equilibrium import _scan_and_bisect, equilibria_and_jacobians, equilibria_one
from pendjax.options import ContinuationOptions, RegionOptions
from pendjax.region.certificates import certificates_one
from pendjax.region.integrate import rk4_step, rk4_step_looped
from pendjax.region.prepare import prepare_one
from pendjax.region.separatrix import separatrices_one
from pendjax.tires.base import AbstractTire

from helpers import model_a

MARK = "marked_tire_forces"


def marked_tire_forces(tire, alpha, slip, Fz, vx):
    """The inner tire's forces under a `jax.jit` named `MARK`: each copy in a program is one
    equation of that name (its derivatives too: JAX keeps the name through jvp and vmap)."""
    return tire.inner.forces(alpha, slip, Fz, vx)


class Marked(AbstractTire):
    """A tire that behaves as `inner`, each of its uses in a program marked (`MARK`)."""

    inner: AbstractTire

    def forces(self, alpha, slip, Fz, vx, math=None):
        return jax.jit(marked_tire_forces)(self, alpha, slip, Fz, vx)


def copies(jaxpr) -> int:
    """Equations named `MARK` in `jaxpr` and, recursively, in its sub-jaxprs (at each use)."""
    total = 0
    for eqn in getattr(jaxpr, "jaxpr", jaxpr).eqns:
        if MARK in str(eqn.params.get("name", "")):
            total += 1
            continue
        for value in eqn.params.values():
            for item in value if isinstance(value, (tuple, list)) else (value,):
                if isinstance(item, (jcore.Jaxpr, jcore.ClosedJaxpr)):
                    total += copies(item)
    return total


def marked_model():
    a = model_a()
    return pj.RearSlipModel(vehicle=a.vehicle, front=Marked(a.front), rear=Marked(a.rear))


COND = pj.Condition(delta=jnp.float64(0.02), vx=jnp.float64(25.0))


@pytest.mark.parametrize("separatrices", [False, True])
def test_the_prepare_program_holds_each_stage_s_tire_once(separatrices):
    """Copies of a tire in `prepare_one`, site by site (each site one forces call: the front and
    rear axle stacked, `axle_pair_forces`, or the rear alone in the equilibrium curve):
    equilibria: the curve and ṙ along it in the scan-and-bisection body (2; its last pass gives
    the curve at the roots), the polish-and-linearise body (1); certificates: the field on the
    ellipses (1), the Jacobians passed on from the equilibria; primary: the continuation's one
    body (start Newton, corrector, polish at δ: 1), its implicit-function value the polish's
    last (`computed_value`); separatrices: the RK4 field in the stage loop of the scan body
    (`rk4_step_looped`: 1), the saddles' Jacobians passed on. Before the stages shared their
    linearisations, the same program held 34 copies (44 with separatrices); before the scan
    joined the bisection's body and the continuation's three Newton loops one body, 19 (27);
    before the RK4 stages were one loop body, 12 (20); before the axles were stacked and the
    curve and the primary's value were reused, 12 (14)."""
    model = marked_model()
    options = RegionOptions().preparation(separatrices=separatrices)
    jaxpr = jax.make_jaxpr(lambda c: prepare_one(model, c, options))(COND)
    assert copies(jaxpr) == 5 + (1 if separatrices else 0)


def test_the_critical_steering_program_linearises_the_continuation_once():
    """δ_c's program: the continuation's one body (1), the fold refinement's body (1: the fold
    system's second derivatives, its last pass the implicit-function value). With the start
    Newton in a loop of its own it held 8; before the axles were stacked and the fold system's
    value reused, 6."""
    model = marked_model()
    jaxpr = jax.make_jaxpr(lambda c: critical_steering_one(model, c, ContinuationOptions()))(COND)
    assert copies(jaxpr) == 2


def test_a_differentiated_program_holds_its_copies_again():
    """`computed_value` leaves its function out of a program that is not differentiated, and puts
    it back under differentiation: the gradient of the primary point needs the field again."""
    model = marked_model()
    point = lambda d: primary_one(model, pj.Condition(delta=d, vx=25.0), ContinuationOptions()).point
    assert copies(jax.make_jaxpr(point)(0.02)) == 1
    assert copies(jax.make_jaxpr(jax.jacfwd(point))(0.02)) > 1


def test_computed_value_has_the_value_passed_and_the_function_s_derivatives():
    """f(θ, x) = θ₀ sin(θ₁ x): value as passed (even a wrong one, to show it is not recomputed),
    first and second derivatives in θ those of f, forward and reverse; x's tangent counts too."""
    f = lambda th, x: th[0] * jnp.sin(th[1] * x)
    th, x = jnp.array([1.3, 0.7]), jnp.float64(0.4)
    passed = lambda th, x, v: computed_value(f, (th, x), v)
    assert float(passed(th, x, jnp.float64(5.0))) == 5.0
    exact = lambda th, x: passed(th, x, f(th, x))
    for d in (jax.grad, jax.jacfwd):
        np.testing.assert_allclose(d(exact)(th, x), d(f)(th, x), rtol=1e-15)
        np.testing.assert_allclose(d(exact, argnums=1)(th, x), d(f, argnums=1)(th, x), rtol=1e-15)
    np.testing.assert_allclose(jax.hessian(exact)(th, x), jax.hessian(f)(th, x), rtol=1e-14)
    analytic = [np.sin(0.7 * 0.4), 1.3 * 0.4 * np.cos(0.7 * 0.4)]
    np.testing.assert_allclose(jax.grad(exact)(th, x), analytic, rtol=1e-15)
    assert "sin" not in str(jax.make_jaxpr(passed)(th, x, jnp.float64(5.0)))


def _scan_and_bisect_reference(g, bs, max_points, iters):
    """The search written out in numpy: three-valued signs of g on the samples (|g| ≤ 64 ε max|g|
    counts as 0), the first `max_points` sign changes in β order, each bisected `iters` times."""
    gs = np.array([g(b) for b in bs])
    band = 64 * np.finfo(float).eps * np.max(np.abs(gs))
    sign = lambda v: 0.0 if abs(v) <= band else np.sign(v)
    changes = [i for i in range(len(bs) - 1) if sign(gs[i]) != sign(gs[i + 1])][:max_points]
    roots = []
    for i in changes:
        a, b, ga = bs[i], bs[i + 1], gs[i]
        for _ in range(iters):
            m = 0.5 * (a + b)
            gm = g(m)
            a, b, ga = (m, b, gm) if sign(gm) == sign(ga) else (a, m, ga)
        roots.append(0.5 * (a + b))
    return np.array(roots)


@pytest.mark.parametrize("scan, max_points", [(37, 8), (64, 4), (5, 8)])
def test_scan_and_bisect_finds_what_a_plain_scan_and_bisection_find(scan, max_points):
    """Roots of g(β) = (β − 0.113)(β + 0.3)(β − 0.37)·h(β), with h = 0 on [0.5, 0.62] (a continuum:
    its two edges are brackets) and a root on a sample (β = −0.3 is one for scan 37 and 5), against
    the numpy reference; scans that are no multiple of the pass width, and fewer brackets than
    slots."""
    bs = jnp.linspace(-0.5, 0.8, scan)

    def g(b):
        flat = jnp.where((b > 0.5) & (b < 0.62), 0.0, 1.0)
        return (b - 0.113) * (b + 0.3) * (b - 0.37) * flat

    with_aux = lambda v: (g(v), {"sin": jnp.sin(v)})  # an aux: returned at the roots
    beta, has, aux = jax.jit(lambda x: _scan_and_bisect(with_aux, x, max_points, 40))(bs)
    ref = _scan_and_bisect_reference(lambda b: float(g(jnp.float64(b))), np.asarray(bs), max_points, 40)
    assert int(np.sum(has)) == len(ref) and np.all(np.asarray(has)[:len(ref)])
    np.testing.assert_array_equal(np.asarray(beta)[:len(ref)], ref)
    np.testing.assert_array_equal(aux["sin"], np.sin(np.asarray(beta)))
    if scan == 37:  # every root and both edges of the continuum, to the bisection's resolution
        found = np.asarray(beta)[np.asarray(has)]
        for root in (-0.3, 0.113, 0.37, 0.5, 0.62):
            assert np.min(np.abs(found - root)) < 1e-9, root


def test_the_passed_jacobians_are_those_at_the_equilibria_and_give_the_same_certificates():
    model = model_a()
    options = RegionOptions().preparation()
    eq, J = jax.jit(lambda c: equilibria_and_jacobians(model, c, options.equilibrium_options()))(COND)
    valid = np.asarray(eq.valid)
    kinds = set(np.asarray(eq.kind)[valid].tolist())
    assert {int(EquilibriumKind.STABLE), int(EquilibriumKind.SADDLE)} <= kinds
    fresh = jax.vmap(lambda x: model.jacobian(x, COND))(eq.points[valid])
    np.testing.assert_allclose(np.asarray(J)[valid], fresh, rtol=1e-13, atol=1e-13)
    # what the old kernel returned: the same equilibria
    alone = jax.jit(lambda c: equilibria_one(model, c, options.equilibrium_options()))(COND)
    np.testing.assert_array_equal(np.asarray(alone.points), np.asarray(eq.points))
    passed = jax.jit(lambda c, e, j: certificates_one(model, c, e, options,
                                                                   jacobians=j))(COND, eq, J)
    afresh = jax.jit(lambda c, e: certificates_one(model, c, e, options))(COND, eq)
    for name in ("center", "P", "level", "saddle", "dt", "max_steps"):
        np.testing.assert_allclose(np.asarray(getattr(passed, name)),
                                   np.asarray(getattr(afresh, name)), rtol=1e-12, atol=0,
                                   err_msg=name)
    assert float(np.max(np.asarray(passed.level))) > 0
    sep_opts = RegionOptions().preparation(separatrices=True)
    s_passed = jax.jit(lambda c, e, j: separatrices_one(model, c, sep_opts, e,
                                                                   jacobians=j))(COND, eq, J)
    s_afresh = jax.jit(lambda c, e: separatrices_one(model, c, sep_opts, e))(COND, eq)
    np.testing.assert_array_equal(np.asarray(s_passed.valid), np.asarray(s_afresh.valid))
    np.testing.assert_allclose(np.asarray(s_passed.curves), np.asarray(s_afresh.curves),
                               rtol=1e-10, atol=1e-12)


def test_newton_returns_the_linearisation_at_its_last_iterate():
    """f(x) = (x0² − 2, x0 x1 − 1) has the root (√2, 1/√2); `newton_linearised` returns it with
    f and ∂f/∂x there (J in closed form), and extra columns pass through."""
    f = lambda x: jnp.stack([x[0] ** 2 - 2.0, x[0] * x[1] - 1.0])
    x, fx, J = newton_linearised(lambda y: value_and_jacobian(f, y), jnp.array([1.0, 1.0]), 30,
                                 jnp.array([1.0, 1.0]))
    np.testing.assert_allclose(x, [np.sqrt(2.0), 1.0 / np.sqrt(2.0)], rtol=1e-15)
    np.testing.assert_allclose(fx, f(x), atol=1e-15)
    np.testing.assert_allclose(J, [[2 * x[0], 0.0], [x[1], x[0]]], rtol=1e-15)
    wide = lambda y: value_and_jacobian(lambda z: f(z[:2]) + z[2], jnp.concatenate([y, jnp.zeros(1)]))
    x3, _, L = newton_linearised(wide, jnp.array([1.0, 1.0]), 30, jnp.array([1.0, 1.0]))
    np.testing.assert_array_equal(x3, x)
    np.testing.assert_allclose(L, [[2 * x[0], 0.0, 1.0], [x[1], x[0], 1.0]], rtol=1e-15)


def test_the_looped_rk4_step_is_the_plain_one():
    """`rk4_step_looped` (one evaluation site, four passes) gives `rk4_step`'s bits and f's aux at
    y, on a nonlinear field of a batch of states."""
    f = lambda y: jnp.stack([jnp.sin(y[:, 1]) - 0.3 * y[:, 0], -y[:, 0] ** 3 + jnp.cos(y[:, 1])], -1)
    y = jnp.array([[0.1, -0.4], [1.3, 2.0], [-0.7, 0.05]])
    with_aux = lambda z: (f(z), jnp.sum(z * z, axis=-1))
    got, aux = jax.jit(lambda z: rk4_step_looped(with_aux, z, 0.0625))(y)
    np.testing.assert_array_equal(got, jax.jit(lambda z: rk4_step(f, z, 0.0625))(y))
    np.testing.assert_array_equal(aux, jnp.sum(y * y, axis=-1))
