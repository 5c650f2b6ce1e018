"""The (β_r, r) model against the textbook linear bicycle model, the 3-DOF body model and symmetry."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import pendjax as pj
from helpers import model_a

G = 9.81


def linear_model(vx_crit_target=None):
    veh = pj.Vehicle(m=1500.0, Iz=2500.0, lf=1.1, lr=1.6)
    # per-newton cornering coefficients: rear softer than front -> oversteer
    return pj.RearSlipModel(vehicle=veh, front=pj.tires.Linear(C_alpha=18.0), rear=pj.tires.Linear(C_alpha=10.0))


def axle_stiffness(model):
    v = model.vehicle
    l = v.lf + v.lr
    Cf = model.front.C_alpha * v.m * G * v.lr / l
    Cr = model.rear.C_alpha * v.m * G * v.lf / l
    return Cf, Cr


def textbook_beta_matrix(model, vx):
    """Classic linear bicycle model in (β, r) (e.g. Rajamani, Vehicle Dynamics and Control, §2.3)."""
    v = model.vehicle
    Cf, Cr = axle_stiffness(model)
    return np.array([
        [-(Cf + Cr) / (v.m * vx), (Cr * v.lr - Cf * v.lf) / (v.m * vx**2) - 1.0],
        [(Cr * v.lr - Cf * v.lf) / v.Iz, -(Cf * v.lf**2 + Cr * v.lr**2) / (v.Iz * vx)],
    ])


def test_linear_tire_jacobian_is_the_textbook_bicycle_model_in_rear_slip_coordinates():
    model = linear_model()
    vx = 20.0
    J = np.asarray(model.jacobian(jnp.zeros(2), pj.Condition(vx=vx)))
    T = np.array([[1.0, -model.vehicle.lr / vx], [0.0, 1.0]])  # β_r = β − l_r r / v_x (linearised)
    expected = T @ textbook_beta_matrix(model, vx) @ np.linalg.inv(T)
    np.testing.assert_allclose(J, expected, rtol=1e-12, atol=1e-12)


def test_oversteer_vehicle_loses_stability_at_its_analytic_critical_speed():
    model = linear_model()
    v = model.vehicle
    Cf, Cr = axle_stiffness(model)
    l = v.lf + v.lr
    assert Cf * v.lf > Cr * v.lr  # oversteer
    v_crit = np.sqrt(Cf * Cr * l**2 / (v.m * (Cf * v.lf - Cr * v.lr)))
    for vx, kind in ((0.99 * v_crit, pj.STABLE), (1.01 * v_crit, pj.SADDLE)):
        eq = pj.equilibria(model, pj.Condition(vx=vx))
        at_origin = np.all(np.abs(np.asarray(eq.points)) < 1e-9, axis=-1)
        assert at_origin.sum() == 1
        assert int(eq.kind[at_origin][0]) == kind


def test_linear_tire_steady_turn_matches_the_understeer_gradient_formula():
    model = linear_model()
    v = model.vehicle
    Cf, Cr = axle_stiffness(model)
    l = v.lf + v.lr
    K = v.m / l * (v.lr / Cf - v.lf / Cr)  # rad per (m/s²)
    vx, delta = 12.0, 1e-4
    eq = pj.equilibria(model, pj.Condition(vx=vx, delta=delta))
    r = np.asarray(eq.points[eq.valid][:, 1])
    r_expected = vx * delta / (l + K * vx**2)
    assert np.min(np.abs(r - r_expected)) < 1e-6 * abs(r_expected)


def test_rhs_is_odd_at_zero_steering():
    model = model_a()
    x = jax.random.uniform(jax.random.PRNGKey(0), (200, 2), minval=-1, maxval=1) * jnp.array([0.5, 1.5])
    cond = pj.Condition(vx=25.0)
    np.testing.assert_allclose(model.rhs(-x, cond), -model.rhs(x, cond), rtol=1e-12, atol=1e-12)


def test_body_model_with_constant_speed_reproduces_the_rear_slip_model():
    model = model_a()
    cond = pj.Condition(delta=0.03, vx=22.0)
    x = jax.random.uniform(jax.random.PRNGKey(1), (50, 2), minval=-1, maxval=1) * jnp.array([0.4, 1.0])
    v = model.vehicle
    beta_r, r = x[:, 0], x[:, 1]
    vy = cond.vx * jnp.tan(beta_r) + v.lr * r
    y = jnp.stack([jnp.full_like(vy, cond.vx), vy, r], axis=-1)
    dy = model.body_rhs(y, cond)
    # β_r = atan((v_y − l_r r)/v_x) with v_x frozen
    dbeta = jnp.cos(beta_r) ** 2 * (dy[:, 1] - v.lr * dy[:, 2]) / cond.vx
    np.testing.assert_allclose(jnp.stack([dbeta, dy[:, 2]], -1), model.rhs(x, cond), rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("form", ["rear_slip", "beta"])
def test_small_angle_forms_converge_to_the_full_model_as_angles_vanish(form):
    model = model_a()
    v = model.vehicle
    # the small-angle form (6) assumes the dynamic index I_z = m l_f l_r only in its simplified
    # version; the general form implemented here is exact to first order for any I_z
    cond = pj.Condition(vx=25.0)
    direction = jnp.array([0.3, -0.5])
    errors = []
    for scale in (1e-1, 1e-2, 1e-3):
        x = scale * direction
        full = model.rhs(x, cond)
        if form == "rear_slip":
            approx = model.small_angle_rhs(x, cond)
        else:  # compare in β coordinates: β = β_r + l_r r/v_x to first order
            beta = jnp.arctan(jnp.tan(x[0]) + v.lr * x[1] / cond.vx)
            xb = jnp.array([beta, x[1]])
            approx_b = model.small_angle_beta_rhs(xb, cond)
            approx = jnp.array([approx_b[0] - v.lr * approx_b[1] / cond.vx, approx_b[1]])
        errors.append(float(jnp.max(jnp.abs(full - approx)) / jnp.max(jnp.abs(full))))
    # relative error falls at least linearly with the angle scale (it is O(scale²))
    assert errors[1] < 0.2 * errors[0] and errors[2] < 0.2 * errors[1]
    assert errors[2] < 1e-3
