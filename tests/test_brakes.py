"""The brake system: load-proportional split, the wheel-slip limiter (ABS-like), and what the
typical driver's car does with them."""

import jax.numpy as jnp
import numpy as np
import pytest

import pendjax as pj
from pendjax.manoeuvre import BrakeSystem, Inputs, OpenLoop, TwoTrack, initial_state, simulate
from pendjax.manoeuvre.brakes import ABS_SLIP, typical_brakes

TIRE = pj.tires.MagicFormula(B=10.0, C=1.9, E=0.97, mu=1.0, Bx=12.0, Cx=1.65, Ex=0.5)
VEHICLE = pj.Vehicle(m=2000.0, Iz=4030.0, lf=1.30, lr=1.55, h=0.70, T=1.50, Rw=0.36, Iw=1.8)


def test_equal_and_load_proportional_splits_and_the_limiter_by_hand():
    Fz = jnp.array([1000.0, 3000.0, 500.0, 1500.0])
    rolling = jnp.zeros(4)
    equal = BrakeSystem().wheel_torques(400.0, 200.0, Fz, rolling)
    np.testing.assert_allclose(equal, [200.0, 200.0, 100.0, 100.0])
    by_load = BrakeSystem(by_load=True).wheel_torques(400.0, 200.0, Fz, rolling)
    np.testing.assert_allclose(by_load, [100.0, 300.0, 50.0, 150.0])
    # limiter at |s| = 0.1, band 0.05: full above s = −0.1, half at −0.125, none below −0.15
    slip = jnp.array([-0.05, -0.125, -0.15, -0.6])
    limited = BrakeSystem(slip_limit=0.1).wheel_torques(400.0, 200.0, Fz, slip)
    np.testing.assert_allclose(limited, [200.0, 100.0, 0.0, 0.0], atol=1e-12)
    # an axle with no load at all keeps the equal split instead of dividing by zero
    lifted = BrakeSystem(by_load=True).wheel_torques(400.0, 200.0, jnp.array([0.0, 0, 1, 3]),
                                                      rolling)
    np.testing.assert_allclose(lifted, [200.0, 200.0, 50.0, 150.0])
    assert typical_brakes() == BrakeSystem(by_load=True, slip_limit=ABS_SLIP)


@pytest.mark.parametrize("kw, word", [({"slip_limit": 1.5}, "1.5"), ({"slip_limit": 0.0}, "0.0"),
                                      ({"band": -0.1}, "-0.1")])
def test_bad_brake_settings_are_refused_with_the_value(kw, word):
    with pytest.raises(ValueError, match=word):
        BrakeSystem(**kw)


def _hard_brake(brakes):
    """Braking torques far past the tires' grip from 0.1 s on, straight, from 20 m/s."""
    on = lambda b: jnp.array([0.0, b, b])
    knots = Inputs(delta=on(0.0), drive_f=on(0.0), drive_r=on(0.0), brake_f=on(12000.0),
                   brake_r=on(8000.0))
    model = TwoTrack(VEHICLE, TIRE, TIRE, brakes=brakes)
    return simulate(model, OpenLoop(jnp.array([0.0, 0.1, 1.0]), knots),
                    initial_state(model, 20.0), 1.0)


def test_the_slip_limiter_keeps_hard_braked_wheels_from_locking_and_brakes_harder():
    t, plain = _hard_brake(BrakeSystem())
    _, limited = _hard_brake(BrakeSystem(slip_limit=0.1))
    late = (t > 0.4) & (t < 1.0)
    assert np.all(np.asarray(plain.slip)[late] < -0.9)  # without the limiter: locked
    slip = np.asarray(limited.slip)[late]
    assert np.all(slip > -0.1 - 0.05 - 1e-3) and np.all(slip < -0.02)
    # the tire's braking peak lies near s = −0.1 and a locked tire slides at less than the peak
    # (the Magic Formula's F_x(−1) < F_x,max), so the limited car decelerates harder
    assert float(np.mean(np.asarray(limited.ax)[late])) < float(np.mean(
        np.asarray(plain.ax)[late])) - 0.3
