"""Equilibria against the independent reference implementation, symmetry, eigenvalues and gradients."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import pendjax as pj
from helpers import model_a, reference_a

KIND = {"stable": pj.STABLE, "saddle": pj.SADDLE, "unstable": pj.UNSTABLE}


@pytest.mark.parametrize("case", reference_a()["cases"], ids=lambda c: str(c["condition"]))
def test_equilibria_match_the_reference_implementation(case):
    eq = pj.equilibria(model_a(), pj.Condition(**case["condition"]))
    ref = case["equilibria"]
    valid = np.asarray(eq.valid)
    assert valid.sum() == len(ref)
    pts, kinds, eigs = np.asarray(eq.points)[valid], np.asarray(eq.kind)[valid], np.asarray(eq.eigvals)[valid]
    for got_p, got_k, got_e, want in zip(pts, kinds, eigs, sorted(ref, key=lambda e: e["point"][0])):
        np.testing.assert_allclose(got_p, want["point"], atol=1e-9)
        assert got_k == KIND[want["kind"]]
        want_e = np.array([complex(*e) for e in want["eigvals"]])
        # the reference used finite-difference Jacobians: agree to their accuracy
        np.testing.assert_allclose(np.sort_complex(got_e), np.sort_complex(want_e), rtol=1e-6, atol=1e-6)


def test_zero_steering_has_a_stable_origin_and_point_symmetric_saddles():
    eq = pj.equilibria(model_a(), pj.Condition(vx=25.0))
    valid = np.asarray(eq.valid)
    pts, kinds = np.asarray(eq.points)[valid], np.asarray(eq.kind)[valid]
    assert list(kinds) == [pj.SADDLE, pj.STABLE, pj.SADDLE]
    np.testing.assert_allclose(pts[1], 0.0, atol=1e-12)
    np.testing.assert_allclose(pts[0], -pts[2], atol=1e-12)


def test_eigenvalues_are_those_of_the_autodiff_jacobian_and_residuals_vanish():
    model = model_a()
    cond = pj.Condition(delta=0.01, vx=20.0, slip_r=0.05, load_shift=-0.02)
    eq = pj.equilibria(model, cond)
    for p, e in zip(np.asarray(eq.points)[eq.valid], np.asarray(eq.eigvals)[eq.valid]):
        np.testing.assert_allclose(model.rhs(jnp.asarray(p), cond), 0.0, atol=1e-10)
        J = np.asarray(model.jacobian(jnp.asarray(p), cond))
        np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(J)), np.sort_complex(e), rtol=1e-10)


def test_batched_conditions_match_single_solves():
    model = model_a()
    vx = jnp.array([15.0, 25.0, 35.0])
    ls = jnp.array([[0.0], [-0.05]])
    batch = pj.equilibria(model, pj.Condition(vx=vx, load_shift=ls))
    assert batch.points.shape[:2] == (2, 3)
    for i in range(2):
        for j in range(3):
            one = pj.equilibria(model, pj.Condition(vx=float(vx[j]), load_shift=float(ls[i, 0])))
            np.testing.assert_array_equal(np.asarray(batch.kind[i, j]), np.asarray(one.kind))
            np.testing.assert_allclose(batch.points[i, j], one.points, atol=1e-12)


def _saddle_beta(model, cond):
    eq = pj.equilibria(model, cond)
    # the upper-left saddle (β_r < 0, r > 0): first slot, sorted by β_r
    return eq.points[0]


@pytest.mark.parametrize("which", ["vx", "load_shift", "mass", "tire_B", "delta"])
def test_equilibrium_gradients_match_central_differences(which):
    model = model_a()
    cond = pj.Condition(delta=0.01, vx=25.0, load_shift=-0.01)

    def build(p):
        m, c = model, cond
        if which == "vx":
            c = pj.Condition(delta=0.01, vx=p, load_shift=-0.01)
        elif which == "load_shift":
            c = pj.Condition(delta=0.01, vx=25.0, load_shift=p)
        elif which == "delta":
            c = pj.Condition(delta=p, vx=25.0, load_shift=-0.01)
        elif which == "mass":
            m = jax.tree_util.tree_map(lambda x: x, model)
            m = type(model)(vehicle=pj.Vehicle(m=p, Iz=3500.0, lf=1.3, lr=1.5, h=0.6), front=model.front, rear=model.rear)
        else:
            t = pj.tires.MagicFormula(B=p, C=1.9, E=0.97, mu=1.0)
            m = pj.RearSlipModel(vehicle=model.vehicle, front=t, rear=t)
        return m, c

    p0 = {"vx": 25.0, "load_shift": -0.01, "mass": 2000.0, "tire_B": 10.0, "delta": 0.01}[which]
    f = lambda p: _saddle_beta(*build(p))
    grad = np.asarray(jax.jacfwd(f)(p0))
    rgrad = np.asarray(jax.jacrev(f)(p0))
    h = 1e-5 * max(abs(p0), 1.0)
    fd = (np.asarray(f(p0 + h)) - np.asarray(f(p0 - h))) / (2 * h)
    np.testing.assert_allclose(grad, fd, rtol=1e-5, atol=1e-9)
    np.testing.assert_allclose(rgrad, grad, rtol=1e-10, atol=1e-12)


def test_float32_equilibria_agree_with_float64():
    model = model_a()
    cond = pj.Condition(delta=0.01, vx=25.0)
    e64 = pj.equilibria(model, cond)
    e32 = pj.equilibria(model, cond, dtype=jnp.float32)
    assert e32.points.dtype == jnp.float32
    np.testing.assert_array_equal(np.asarray(e32.kind), np.asarray(e64.kind))
    np.testing.assert_allclose(np.asarray(e32.points), np.asarray(e64.points), atol=1e-4)


def test_value_and_jacobian_traces_the_function_once_and_matches_the_analytic_jacobian():
    """The solvers' one forward pass (`_linalg.value_and_jacobian`): f(x) and ∂f/∂x of a field
    known in closed form, with f traced once (the value is the pass's primal)."""
    from pendjax._linalg import value_and_jacobian

    calls = []

    def f(x):
        calls.append(1)
        return jnp.stack([jnp.sin(x[0]) * x[1], jnp.exp(x[1]) - x[0] ** 2, x[0] * x[1] ** 3])

    x = jnp.array([0.3, -0.7])
    value, J = jax.jit(lambda y: value_and_jacobian(f, y))(x)
    assert len(calls) == 1
    a, b = 0.3, -0.7
    np.testing.assert_allclose(value, [np.sin(a) * b, np.exp(b) - a * a, a * b**3], rtol=1e-15)
    np.testing.assert_allclose(J, [[np.cos(a) * b, np.sin(a)], [-2 * a, np.exp(b)],
                                   [b**3, 3 * a * b**2]], rtol=1e-14)
