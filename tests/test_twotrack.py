"""The two-track model: reduction to the single-track model, energy, load transfer, wheel lock."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import pendjax as pj
from pendjax.manoeuvre import Inputs, OpenLoop, TwoTrack, initial_state, simulate
from pendjax.manoeuvre.twotrack import IOMEGA, IR, IVX, IVY
from pendjax.params import G

TIRE = pj.tires.MagicFormula(B=10.0, C=1.9, E=0.97, mu=1.0, Bx=12.0, Cx=1.65, Ex=0.5)


def explorer(**kw):
    base = dict(m=2000.0, Iz=4030.0, lf=1.30, lr=1.55, h=0.70, T=1.50, Rw=0.36, Iw=1.8)
    base.update(kw)
    return pj.Vehicle(**base)


def _with_slips(model, y, delta, s_f, s_r):
    """Set the wheel spins of state y so that the slip ratios are (s_f, s_f, s_r, s_r)."""
    u, _, _, _ = model.wheel_kinematics(y, delta)
    s = jnp.array([s_f, s_f, s_r, s_r])
    spin = jnp.where(s >= 0, u / (1.0 - s), u * (1.0 + s))
    return y.at[IOMEGA].set(spin / model.vehicle.Rw)


_evaluate = eqx.filter_jit(lambda model, y, inputs: model.evaluate(y, inputs))


def _compare_with_single_track(vehicle, states, slips):
    two = TwoTrack(vehicle, TIRE, TIRE)
    one = pj.RearSlipModel(vehicle, TIRE, TIRE)
    for vx, vy, r, delta in states:
        y = _with_slips(two, initial_state(two, vx, vy, r, delta=delta), delta, *slips)
        dy, sig = _evaluate(two, y, Inputs(delta=jnp.asarray(delta)))
        np.testing.assert_allclose(sig.slip, [slips[0]] * 2 + [slips[1]] * 2, atol=1e-12)
        cond = pj.Condition(delta=delta, vx=vx, slip_f=slips[0], slip_r=slips[1],
                            load_shift=float(sig.load_shift))
        expected = one.body_rhs(jnp.array([vx, vy, r]), cond)
        np.testing.assert_allclose(dy[IVX:IR + 1], expected, rtol=1e-6, atol=1e-6)
        # frozen-v_x form: β̇_r = cos²β_r (v̇_y − l_r ṙ)/v_x
        beta_r = jnp.arctan((vy - vehicle.lr * r) / vx)
        bdot = jnp.cos(beta_r) ** 2 * (dy[IVY] - vehicle.lr * dy[IR]) / vx
        np.testing.assert_allclose([bdot, dy[IR]], one.rhs(jnp.array([beta_r, r]), cond),
                                   rtol=1e-6, atol=1e-6)
    return sig


@pytest.mark.parametrize("slips", [(0.0, 0.0), (-0.1, 0.05)])
def test_reduces_to_the_single_track_model_for_a_narrow_car_without_cg_height(slips):
    """T → 0, h = 0: both tires of an axle see the same slip, loads are static."""
    rng = np.random.default_rng(1)
    states = [(20.0, rng.uniform(-2, 2), rng.uniform(-0.5, 0.5), rng.uniform(-0.1, 0.1))
              for _ in range(5)]
    # the limit T → 0 lies outside the physical range of a track (≥ 1 mm, PHYSICAL_BOUNDS):
    # the vehicle is built valid and its track narrowed afterwards, for this limit only
    narrow = eqx.tree_at(lambda v: v.T, explorer(h=0.0), 1e-6)
    sig = _compare_with_single_track(narrow, states, slips)
    np.testing.assert_allclose(sig.load_shift, 0.0, atol=1e-15)


def test_straight_line_longitudinal_load_shift_matches_the_single_track_delta_f():
    """h > 0, straight line: the two-track loads equal the single track's at ΔF = a_x h/(g l)."""
    sig = _compare_with_single_track(explorer(), [(20.0, 0.0, 0.0, 0.0)], (-0.08, -0.05))
    assert float(sig.load_shift) < -0.05


def _kinetic_energy(vehicle, sig):
    omega2 = jnp.sum(sig.omega**2, axis=-1)
    return 0.5 * (vehicle.m * (sig.vx**2 + sig.vy**2) + vehicle.Iz * sig.r**2 + vehicle.Iw * omega2)


def _inputs(brake_f=0.0, brake_r=0.0):
    """Brakes applied from 0.1 s on (every test simulation has this shape: one compile)."""
    on = lambda b: jnp.array([0.0, b, b])
    knots = Inputs(delta=on(0.0), drive_f=on(0.0), drive_r=on(0.0), brake_f=on(brake_f),
                   brake_r=on(brake_r))
    return OpenLoop(jnp.array([0.0, 0.1, 1.0]), knots)


def test_kinetic_energy_never_increases_without_torques():
    vehicle = explorer()
    model = TwoTrack(vehicle, TIRE, TIRE)
    y0 = initial_state(model, 15.0, vy=1.5, r=0.4)
    y0 = y0.at[IOMEGA].multiply(jnp.array([1.05, 0.9, 1.1, 0.97]))  # spins off free rolling
    _, sig = simulate(model, _inputs(), y0, 2.0)
    E = np.asarray(_kinetic_energy(vehicle, sig))
    assert np.all(np.diff(E) <= 1e-9 * E[0])
    assert E[-1] < 0.995 * E[0]  # tire slip dissipates


def test_straight_free_rolling_coast_loses_speed_only_to_rolling_resistance():
    vehicle = explorer()
    y0 = initial_state(TwoTrack(vehicle, TIRE, TIRE), 20.0)
    _, free = simulate(TwoTrack(vehicle, TIRE, TIRE), _inputs(), y0, 2.0)
    np.testing.assert_allclose(free.vx, 20.0, rtol=1e-12)
    f = 0.015
    _, sig = simulate(TwoTrack(vehicle, TIRE, TIRE, rolling=f), _inputs(), y0, 2.0)
    m_eff = vehicle.m + 4 * vehicle.Iw / vehicle.Rw**2  # spinning wheels slow down with the car
    np.testing.assert_allclose(sig.ax[50:], -f * vehicle.m * G / m_eff, rtol=2e-3)
    np.testing.assert_allclose(sig.vy, 0.0, atol=1e-12)


def test_straight_line_braking_loads_the_front_axle_by_m_ax_h_over_l():
    vehicle = explorer()
    model = TwoTrack(vehicle, TIRE, TIRE)
    _, sig = simulate(model, _inputs(3000.0, 1500.0), initial_state(model, 25.0), 2.0)
    ax = np.asarray(sig.ax)
    assert ax[-1] < -5.0  # a real stop
    static_front = vehicle.m * G * vehicle.lr / vehicle.l
    front = np.asarray(sig.Fz[:, :2].sum(axis=1))
    np.testing.assert_allclose(front - static_front, -vehicle.m * ax * vehicle.h / vehicle.l,
                               rtol=1e-3, atol=1.0)
    np.testing.assert_allclose(np.asarray(sig.Fz.sum(axis=1)), vehicle.m * G, rtol=1e-12)
    np.testing.assert_allclose(sig.Fz[:, 0], sig.Fz[:, 1], rtol=1e-12)  # no lateral transfer


def test_lateral_load_transfer_moves_m_ay_h_over_t_to_the_outer_wheels():
    vehicle = explorer()
    model = TwoTrack(vehicle, TIRE, TIRE)
    y = initial_state(model, 15.0, vy=-0.3, r=0.45, delta=0.06)
    sig = model.signals(y, Inputs(delta=0.06))
    assert float(sig.ay) > 3.0  # left turn
    left, right = sig.Fz[0] + sig.Fz[2], sig.Fz[1] + sig.Fz[3]
    np.testing.assert_allclose(right - left, 2 * vehicle.m * sig.ay * vehicle.h / vehicle.T,
                               rtol=1e-3)


def test_heavy_braking_locks_the_wheels_and_stops_without_nan():
    vehicle = explorer()
    model = TwoTrack(vehicle, TIRE, TIRE)
    t, sig = simulate(model, _inputs(12000.0, 8000.0), initial_state(model, 12.0), 2.0)
    assert all(bool(jnp.all(jnp.isfinite(leaf))) for leaf in jax.tree.leaves(sig))
    locked = np.asarray(sig.slip[(t > 0.5) & (t < 1.5)])
    assert np.all(locked < -0.9)
    assert abs(float(sig.vx[-1])) < 0.3
