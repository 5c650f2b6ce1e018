"""The v̇_x term of β̇_r (`Condition.vx_dot`): against the kinematics of the body model and an
independent root finder; off by default."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import root

import pendjax as pj
from helpers import model_a

DT = 1e-4


def _rk4(f, y, dt):
    k1 = f(y)
    k2 = f(y + 0.5 * dt * k1)
    k3 = f(y + 0.5 * dt * k2)
    k4 = f(y + dt * k3)
    return y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def test_beta_r_rate_matches_the_body_kinematics():
    """β_r = atan((v_y − l_r r)/v_x) along a trajectory of paper (1a–c), v_x a state and slowing
    down (rear wheels braked): its centred difference is `rhs` with v̇_x given, not without it."""
    model = model_a()
    lr = model.vehicle.lr
    base = pj.Condition(delta=0.04, slip_r=-0.3)
    f = jax.jit(lambda y: model.body_rhs(y, base))
    y = jnp.array([20.0, 20.0 * np.tan(0.15) + lr * 0.4, 0.4])
    ys = [y]
    for _ in range(2):
        ys.append(_rk4(f, ys[-1], DT))
    ys = np.asarray(ys)
    beta_r = np.arctan((ys[:, 1] - lr * ys[:, 2]) / ys[:, 0])
    fd = np.array([(beta_r[2] - beta_r[0]) / (2 * DT), (ys[2, 2] - ys[0, 2]) / (2 * DT)])
    vx, vx_dot = float(ys[1, 0]), float(f(ys[1])[0])
    assert vx_dot < -1.0  # the check is of a car that slows down
    x = jnp.array([beta_r[1], ys[1, 2]])
    with_term = np.asarray(model.rhs(x, pj.Condition(delta=0.04, vx=vx, slip_r=-0.3, vx_dot=vx_dot)))
    without = np.asarray(model.rhs(x, pj.Condition(delta=0.04, vx=vx, slip_r=-0.3)))
    np.testing.assert_allclose(with_term, fd, atol=1e-6)
    assert abs(without[0] - fd[0]) > 1e-3


def _independent_roots(model, delta, vx, vx_dot):
    """(β_r, r) equilibria from the body model: ṙ = 0 and v̇_yr = v_yr v̇_x / v_x (β_r constant),
    scipy's root from a grid of seeds, deduplicated."""
    lr = model.vehicle.lr
    body = jax.jit(lambda y: model.body_rhs(y, pj.Condition(delta=delta, vx=vx)))

    def residual(z):
        b, r = z
        vy = vx * np.tan(b) + lr * r
        f = np.asarray(body(jnp.array([vx, vy, r])))
        return [f[1] - lr * f[2] - np.tan(b) * vx_dot, f[2]]

    found = []
    for b0 in np.linspace(-0.6, 0.6, 13):
        for r0 in np.linspace(-1.5, 1.5, 7):
            sol = root(residual, [b0, r0], tol=1e-13)
            if sol.success and np.max(np.abs(residual(sol.x))) < 1e-9 and abs(sol.x[0]) < 0.7:
                if not any(np.max(np.abs(sol.x - p)) < 1e-6 for p in found):
                    found.append(sol.x)
    return np.array(sorted(found, key=lambda p: p[0]))


@pytest.mark.parametrize("vx_dot", [-5.0, 3.0])
def test_equilibria_with_vx_dot_match_an_independent_root_finder(vx_dot):
    model = model_a()
    delta, vx = 0.03, 20.0
    options = pj.EquilibriumOptions(window=((-0.7, 0.7), (-3.0, 3.0)))
    eq = pj.equilibria(model, pj.Condition(delta=delta, vx=vx, vx_dot=vx_dot), options)
    got = np.asarray(eq.points)[np.asarray(eq.valid)]
    ref = _independent_roots(model, delta, vx, vx_dot)
    assert len(ref) >= 3
    np.testing.assert_allclose(got, ref, atol=1e-8)
    plain = pj.equilibria(model, pj.Condition(delta=delta, vx=vx), options)
    moved = np.asarray(plain.points)[np.asarray(plain.valid)]
    assert moved.shape != got.shape or np.max(np.abs(moved - got)) > 1e-3


def test_vx_dot_zero_is_the_plain_model_and_none_is_the_default():
    model = model_a()
    assert pj.Condition().vx_dot is None
    x = jnp.array([[0.1, 0.3], [-0.2, 0.5]])
    plain, zero = pj.Condition(delta=0.03, vx=20.0), pj.Condition(delta=0.03, vx=20.0, vx_dot=0.0)
    np.testing.assert_allclose(model.rhs(x, zero), model.rhs(x, plain), rtol=1e-15, atol=1e-15)
    a, b = pj.equilibria(model, plain), pj.equilibria(model, zero)
    np.testing.assert_array_equal(a.valid, b.valid)
    np.testing.assert_allclose(a.points, b.points, rtol=1e-14, atol=1e-14)


def test_a_non_finite_vx_dot_is_refused_by_name():
    with pytest.raises(ValueError, match=r"Condition\.vx_dot must be a finite number"):
        pj.Condition(vx_dot=float("nan"))


def test_with_vx_dot_reads_vx_dot_as_a_x_plus_r_v_y_at_the_labelled_instants():
    """a_x = v̇_x − r v_y (the two-track's body-frame acceleration), so v̇_x = a_x + r v_y."""
    from types import SimpleNamespace

    from pendjax.manoeuvre import DriverRun, with_vx_dot

    ax, r, vy = np.array([-2.0, -1.0, 0.5, 1.0]), np.array([0.1, 0.2, 0.3, 0.4]), np.full(4, 2.0)
    cond = pj.Condition(vx=jnp.array([20.0, 21.0]))
    run = DriverRun("x", np.arange(4.0), SimpleNamespace(ax=ax, r=r, vy=vy), None, np.arange(2.0),
                    np.zeros(2, np.int8), True, np.zeros((2, 2)), cond, label_every=2)
    got = with_vx_dot(run)
    np.testing.assert_allclose(got.vx_dot, [-2.0 + 0.2, 0.5 + 0.6])
    np.testing.assert_array_equal(got.vx, cond.vx)
