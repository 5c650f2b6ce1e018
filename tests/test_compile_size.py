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
from pendjax._linalg import newton_linearised, value_and_jacobian
from pendjax.equilibrium import equilibria_and_jacobians, equilibria_one
from pendjax.options import RegionOptions
from pendjax.region.certificates import certificates_one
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
    """Copies of a tire in `prepare_one`, site by site (each site a forces call of the front and
    rear axle, 2 copies, or of the rear alone in the equilibrium curve, 1):
    equilibria: ṙ along the curve on the scan (3), in the bisection body (3), the curve at the
    roots (1), the polish-and-linearise body (2); certificates: the field on the ellipses (2),
    the Jacobians passed on from the equilibria; primary: the Newton body at δ = 0 (2), the
    corrector body (2), the Newton body at δ (2), the implicit-function value (2); separatrices:
    the RK4 field in the scan body (4 stages, 8), the saddles' Jacobians passed on. Before the stages
    shared their linearisations, the same program held 34 copies (44 with separatrices)."""
    model = marked_model()
    options = RegionOptions().preparation(None, separatrices=separatrices)
    jaxpr = jax.make_jaxpr(lambda c: prepare_one(model, c, options))(COND)
    assert copies(jaxpr) == 19 + (8 if separatrices else 0)


def test_the_passed_jacobians_are_those_at_the_equilibria_and_give_the_same_certificates():
    model = model_a()
    options = RegionOptions().preparation(None)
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
    sep_opts = RegionOptions().preparation(None, separatrices=True)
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
