"""The MacAdam preview driver follows a circle and a lane change; the velocity profile's limits."""

import jax.numpy as jnp
import numpy as np
import pytest

import pendjax as pj
from pendjax.manoeuvre import (PreviewDriver, Track, TwoTrack, cornering_stiffness, initial_state,
                               simulate, velocity_profile)
from pendjax.params import G

TIRE = pj.tires.MagicFormula(B=10.0, C=1.9, E=0.97, mu=1.0, Bx=12.0, Cx=1.65, Ex=0.5)
VEHICLE = pj.Vehicle(m=2000.0, Iz=4030.0, lf=1.30, lr=1.55, h=0.70, T=1.50, Rw=0.36, Iw=1.8)
MODEL = TwoTrack(VEHICLE, TIRE, TIRE)


def _driver(track, v_ref):
    W = VEHICLE.m * G
    C_f = cornering_stiffness(TIRE, W * VEHICLE.lr / VEHICLE.l)
    C_r = cornering_stiffness(TIRE, W * VEHICLE.lf / VEHICLE.l)
    return PreviewDriver(track=track, v_ref=v_ref, vehicle=VEHICLE, C_f=C_f, C_r=C_r)


def _distance_to(track, sig):
    """Distance of each simulated position to the (densely sampled) track, m."""
    dx = np.asarray(sig.X)[:, None] - np.asarray(track.X)[None]
    dy = np.asarray(sig.Y)[:, None] - np.asarray(track.Y)[None]
    return np.min(np.hypot(dx, dy), axis=1)


def test_cornering_stiffness_of_the_magic_formula_is_b_c_mu_fz():
    Fz = 10000.0
    np.testing.assert_allclose(cornering_stiffness(TIRE, Fz), 10.0 * 1.9 * Fz, rtol=1e-10)


@pytest.mark.slow
def test_preview_driver_follows_a_circle():
    R, v = 40.0, 14.0
    th = np.linspace(0.0, 1.8 * np.pi, 600)
    X = np.concatenate([np.linspace(-30.0, 0.0, 60, endpoint=False), R * np.sin(th)])
    Y = np.concatenate([np.zeros(60), R * (1.0 - np.cos(th))])
    track = Track.from_xy(X, Y, ds=0.25)
    driver = _driver(track, jnp.full_like(track.s, v))
    t, sig = simulate(MODEL, driver, initial_state(MODEL, v, X=-30.0), 14.0)
    err = _distance_to(track, sig)
    assert err.max() < 0.4
    on_circle = np.asarray(sig.X) > 0
    radial = np.abs(np.hypot(np.asarray(sig.X), np.asarray(sig.Y) - R) - R)
    assert radial[on_circle & (t > 8.0)].max() < 0.1  # steady state on the circle
    np.testing.assert_allclose(sig.vx[t > 4.0], v, rtol=0.01)
    r_end = float(sig.r[-1])
    np.testing.assert_allclose(r_end, np.hypot(sig.vx[-1], sig.vy[-1]) / R, rtol=0.02)


@pytest.mark.slow
def test_preview_driver_follows_a_lane_change():
    v = 15.0
    X = np.linspace(0.0, 200.0, 801)
    Y = 3.5 / (1.0 + np.exp(-(X - 80.0) / 6.0))  # 3.5 m shift over ~40 m
    track = Track.from_xy(X, Y, ds=0.25)
    driver = _driver(track, jnp.full_like(track.s, v))
    t, sig = simulate(MODEL, driver, initial_state(MODEL, v), 11.0)
    lateral = np.abs(np.asarray(sig.Y) - np.interp(np.asarray(sig.X), X, Y))
    assert lateral.max() < 0.25
    assert float(sig.Y[-1]) == pytest.approx(3.5, abs=0.05)
    assert np.max(np.abs(np.asarray(sig.inputs.delta))) > 0.01  # it did steer


def test_velocity_profile_on_a_straight_obeys_the_acceleration_limits():
    X = np.linspace(0.0, 300.0, 601)
    track = Track.from_xy(X, 0.0 * X, ds=1.0)
    v = np.asarray(velocity_profile(track, 2.0, 8.0, 4.0, v_start=10.0, v_end=5.0, v_max=40.0))
    s = np.asarray(track.s)
    forward = np.sqrt(10.0**2 + 2 * 2.0 * s)
    backward = np.sqrt(5.0**2 + 2 * 4.0 * (s[-1] - s))
    np.testing.assert_allclose(v, np.minimum(np.minimum(forward, backward), 40.0), rtol=1e-9)


def test_velocity_profile_on_a_circle_is_the_lateral_limit():
    R, ay = 50.0, 7.0
    th = np.linspace(0.0, 2 * np.pi, 2001)
    track = Track.from_xy(R * np.sin(th), R * (1 - np.cos(th)), ds=0.5)
    np.testing.assert_allclose(track.kappa[20:-20], 1.0 / R, rtol=2e-3)
    v = velocity_profile(track, 3.0, ay, v_start=5.0)
    # accelerates from 5 m/s, but the friction ellipse leaves no room at the limit speed
    vlim = np.sqrt(ay * R)
    assert float(v[0]) == pytest.approx(5.0)
    assert np.all(np.asarray(v) <= vlim * (1 + 1e-3))
    assert float(v[len(v) // 2]) == pytest.approx(vlim, rel=0.02)
    slower = velocity_profile(track, 1.5, ay, v_start=5.0)
    assert float(slower[100]) < float(v[100])
