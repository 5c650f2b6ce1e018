"""Agility metrics on analytic trajectories (paper Remark 5, Proposition 1) and noisy data."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from pendjax.agility import agility, body_lateral_jerk, frenet_lateral_jerk, savgol


def test_circle_with_constant_side_slip_gives_kappa2_v3_sin_beta():
    R, v, beta = 30.0, 15.0, 0.2
    t = np.linspace(0.0, 4.0, 401)
    one = np.ones_like(t)
    out = agility(t, v * np.cos(beta) * one, v * np.sin(beta) * one, (v / R) * one)
    expected = (1 / R) ** 2 * v**3 * abs(np.sin(beta))
    np.testing.assert_allclose(out.J, expected, rtol=1e-12)
    np.testing.assert_allclose(out.A, v**2 / R * np.cos(beta) / 9.81, rtol=1e-12)
    np.testing.assert_allclose(out.s[-1], v * 4.0, rtol=1e-12)
    np.testing.assert_allclose(out.J_L, expected, rtol=1e-12)
    np.testing.assert_allclose(out.J_int[-1], expected * v * 4.0, rtol=1e-12)


def test_clothoid_without_side_slip_gives_v2_kappa_dot():
    v, k0, kdot = 12.0, 0.01, 0.004  # κ(t) = k0 + kdot·t, 1/m and 1/(m s)
    t = np.linspace(0.0, 5.0, 501)
    kappa = k0 + kdot * t
    out = agility(t, v * np.ones_like(t), np.zeros_like(t), kappa * v, window=21)
    np.testing.assert_allclose(out.J, v**2 * kdot, rtol=1e-9)
    # and a wrong answer is detectably wrong: J is not the circle's κ²v³|sin β| = 0
    assert np.all(out.J > 0.5)


# a generic planar motion given by speed v(t), side slip β(t) and signed curvature κ_s(t)
def _v(t):
    return 10.0 + 2.0 * jnp.sin(0.5 * t)


def _beta(t):
    return 0.2 * jnp.sin(0.7 * t + 0.3)


def _kappa(t):
    return 0.05 * jnp.cos(0.3 * t) + 0.01


def _body(t):
    """(v_x, v_y, r) with r = course rate − β̇ = κ_s v − β̇ (the Appendix's ω ≠ r)."""
    v, b = _v(t), _beta(t)
    r = _kappa(t) * v - jax.grad(_beta)(t)
    return v * jnp.cos(b), v * jnp.sin(b), r


def _accel(t):
    vx, vy, r = _body(t)
    dvx, dvy = jax.grad(lambda s: _body(s)[0])(t), jax.grad(lambda s: _body(s)[1])(t)
    return dvx - r * vy, dvy + r * vx


def _j_body(t):
    ax, _ = _accel(t)
    _, _, r = _body(t)
    return body_lateral_jerk(jax.grad(lambda s: _accel(s)[1])(t), r, ax)


def _j_frenet(t):
    dv, ddv = jax.grad(_v)(t), jax.grad(jax.grad(_v))(t)
    return frenet_lateral_jerk(_v(t), dv, ddv, _beta(t), _kappa(t), jax.grad(_kappa)(t))


def test_body_frame_and_frenet_forms_agree_on_a_generic_trajectory():
    ts = jnp.linspace(0.0, 10.0, 57)
    jb, jf = jax.vmap(_j_body)(ts), jax.vmap(_j_frenet)(ts)
    np.testing.assert_allclose(jb, jf, rtol=1e-10, atol=1e-10)
    assert float(jnp.max(jnp.abs(jb))) > 1.0  # a non-trivial jerk


def test_sampled_trajectory_reproduces_the_analytic_jerk():
    t = jnp.linspace(0.0, 10.0, 2001)
    vx, vy, r = jax.vmap(_body)(t)
    out = agility(t, vx, vy, r, window=41)
    exact = jnp.abs(jax.vmap(_j_body)(t))
    err = jnp.abs(out.J - exact)
    assert float(jnp.max(err[50:-50])) < 1e-3 * float(jnp.max(exact))


def test_savgol_reproduces_polynomials_at_the_ends():
    x = jnp.linspace(-1.0, 2.0, 31)
    y = 1.0 - 2.0 * x + 0.5 * x**2 + 0.3 * x**3
    dx = float(x[1] - x[0])
    np.testing.assert_allclose(savgol(y, dx, 9, 3, 1), -2.0 + x + 0.9 * x**2, atol=1e-10)
    np.testing.assert_allclose(savgol(y, dx, 9, 3, 2), 1.0 + 1.8 * x, atol=1e-9)
    np.testing.assert_allclose(savgol(y, dx, 9, 3, 0), y, atol=1e-12)
    with pytest.raises(ValueError):
        savgol(y, dx, 8, 3, 1)


def test_savgol_derivative_converges_on_noisy_data():
    """At a fixed span (0.2 s) the error falls as the sample rate rises; plain differences fail."""
    rng = np.random.default_rng(0)
    errors = []
    for rate in (100, 1000, 10000):
        t = np.arange(0.0, 4.0, 1.0 / rate)
        y = np.sin(2.0 * t) + 0.01 * rng.standard_normal(t.size)
        window = int(0.2 * rate) | 1
        d = np.asarray(savgol(jnp.asarray(y), 1.0 / rate, window, 3, 1))
        errors.append(np.sqrt(np.mean((d - 2.0 * np.cos(2.0 * t)) ** 2)))
    assert errors[0] > errors[1] > errors[2]
    assert errors[2] < 0.02
    t = np.arange(0.0, 4.0, 1e-3)
    y = np.sin(2.0 * t) + 0.01 * rng.standard_normal(t.size)
    raw = np.gradient(y, 1e-3)
    assert np.sqrt(np.mean((raw - 2.0 * np.cos(2.0 * t)) ** 2)) > 10 * errors[1]


def test_agility_runs_inside_jit_and_on_numpy():
    t = np.linspace(0.0, 2.0, 201)
    vx, vy, r = 10.0 + t, 0.1 * np.sin(t), 0.2 * np.cos(t)
    eager = agility(t, vx, vy, r, window=11)
    jitted = jax.jit(lambda *a: agility(*a, window=11).J_L)(t, vx, vy, r)
    np.testing.assert_allclose(jitted, eager.J_L, rtol=1e-12)
