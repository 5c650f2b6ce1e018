"""The pendulum-turn comparison on the paper's car against the paper's qualitative results (§V,
Table III), with the typical driver's profile as the paper describes it (braking bounded by
a_x,max); the asserts record the facts that do not hold (fact 20: the aggressive typical driver
stays stable; the yaw rates are not comparable)."""

import jax.numpy as jnp
import numpy as np
import pytest

import pendjax as pj
from pendjax.manoeuvre import (BRAKING_LIMIT, agility_correlations, compare,
                               equilibrium_labeler, instant_conditions, paper_twotrack, read_inputs,
                               rear_slip_model, typical_braking, typical_driver)
from pendjax.manoeuvre.pendulum import DATA, REPORTED_LABELS
from pendjax.params import G


def test_racing_inputs_file_states_its_provenance_and_the_paper_timing():
    text = DATA.read_text()
    assert "PROVENANCE" in text and "synthetic" in text and "ford_explorer_paper" in text
    inputs, v0 = read_inputs()
    assert v0 == 20.0
    t = np.asarray(inputs.t)
    delta, brake_f = np.asarray(inputs.knots.delta), np.asarray(inputs.knots.brake_f)
    drive_r = np.asarray(inputs.knots.drive_r)
    assert np.all(np.diff(t) > 0)
    first = lambda mask: float(t[np.argmax(mask)])
    assert 3.5 < first(delta < 0) < 4.5  # counter-steer ≈ 4 s
    assert 4.5 < first(brake_f > 0) < 5.5  # brake ≈ 5 s
    late = t > 5.5
    assert 5.5 < first(late & (drive_r > 0)) < 6.5  # throttle blip ≈ 6 s
    assert 6.0 < first((t > 6.2) & (brake_f > 0)) < 7.0  # second brake ≈ 6.5 s
    assert 8.5 < first((t > 7) & (delta == 0)) < 9.5  # steering back ≈ 9 s


def test_equilibrium_labeler_separates_the_three_cases():
    """Near the origin at δ = 0: stable; far out: outside the region; half-locked rear axle
    (s_r = −0.5) while steering: no stable equilibrium at all."""
    tire = pj.tires.MagicFormula(B=10.0, C=1.9, E=0.97, mu=1.0)
    model = pj.RearSlipModel(pj.Vehicle(m=2000.0, Iz=3500.0, lf=1.5, lr=1.3), tire, tire)
    labeler = equilibrium_labeler(model, horizon=10.0, dt=0.01)
    x = jnp.array([[0.01, 0.0], [0.45, -1.4], [0.0, 0.0]])
    cond = pj.Condition(delta=jnp.array([0.0, 0.0, 0.05]), vx=25.0,
                        slip_r=jnp.array([0.0, 0.0, -0.5]))
    assert not np.any(np.asarray(pj.equilibria(model, cond).kind[2]) == pj.STABLE)
    labels = np.asarray(labeler(x, cond))
    assert labels.tolist() == [pj.Label.STABLE, pj.Label.UNSTABLE_REGION_EXISTS,
                               pj.Label.NO_STABLE_REGION]
    assert set(REPORTED_LABELS) == {pj.Label.STABLE, pj.Label.UNSTABLE_REGION_EXISTS,
                                    pj.Label.NO_STABLE_REGION, pj.Label.UNDECIDED,
                                    pj.Label.LIMIT_CYCLE}


def test_the_paper_car_runs_and_labels_with_the_calibrated_preset():
    model, paper = paper_twotrack(), pj.presets.ford_explorer_paper()
    assert float(model.vehicle.lf) == float(paper.vehicle.lf)
    assert float(model.rear.mu_s) == float(paper.rear.mu_s) < float(model.front.mu_s)
    frozen = rear_slip_model(model)
    assert float(pj.critical_steering(frozen, pj.Condition(vx=25.0))) == pytest.approx(
        np.radians(3.3), abs=1e-3)


def _corner_after_straight():
    X = np.linspace(0.0, 300.0, 601)
    Y = np.where(X > 200.0, 0.5 * (X - 200.0) ** 2 / 40.0, 0.0)
    return pj.manoeuvre.Track.from_xy(X, Y, ds=1.0)


@pytest.mark.parametrize("ax_max", [1.5, 3.0, 12.0])
def test_typical_driver_brakes_at_ax_max_within_the_vehicle_limit(ax_max):
    """The paper's a_x,max is "the magnitude of maximum longitudinal acceleration": the backward
    pass into a corner brakes at a_x,max, and the vehicle's 0.8 g bounds it only from outside."""
    model = paper_twotrack()
    driver = typical_driver(model, _corner_after_straight(), ax_max, v_start=30.0, v_max=30.0)
    v = np.asarray(driver.v_ref)
    decel = -0.5 * np.diff(v**2) / 1.0
    bound = min(ax_max, 0.8 * G)
    assert BRAKING_LIMIT == pytest.approx(0.8 * G) and typical_braking(ax_max) == bound
    assert decel.max() == pytest.approx(bound, rel=0.02)
    # the front share brakes both axles alike at that deceleration: l_r/l + a h/(g l)
    vehicle = model.vehicle
    assert driver.brake_front == pytest.approx(
        float(vehicle.lr / vehicle.l + bound * vehicle.h / (G * vehicle.l)))


def test_an_axle_slip_is_its_wheels_slips_weighted_by_their_loads():
    """A locked unloaded inner wheel (s = −0.98, 1000 N) beside a rolling loaded one (s = −0.02,
    3000 N) is an axle at s = −0.26, not the mean −0.5."""
    n = 2
    zero = jnp.zeros(n)
    Fz = jnp.array([[1000.0, 3000.0, 2000.0, 2000.0], [0.0, 0.0, 500.0, 1500.0]])
    slip = jnp.array([[-0.98, -0.02, -0.1, -0.3], [-0.4, -0.2, 0.2, 0.0]])
    four = jnp.zeros((n, 4))
    sig = pj.manoeuvre.Signals(
        X=zero, Y=zero, psi=zero, vx=zero + 20.0, vy=zero, r=zero, omega=four, ax=zero, ay=zero,
        beta=zero, beta_r=zero, load_shift=zero, Fx=four, Fy=four, Fz=Fz, slip=slip, alpha=four,
        inputs=pj.manoeuvre.Inputs(delta=zero, drive_f=zero, drive_r=zero, brake_f=zero,
                                   brake_r=zero))
    _, cond = instant_conditions(sig, paper_twotrack().vehicle)
    np.testing.assert_allclose(cond.slip_f, [(-980.0 - 60.0) / 4000.0, -0.3])  # no load: mean
    np.testing.assert_allclose(cond.slip_r, [-0.2, (100.0 + 0.0) / 2000.0])


@pytest.fixture(scope="module")
def runs():
    model = paper_twotrack()
    return compare(model, (1.5, 3.0), labeler=equilibrium_labeler(rear_slip_model(model)),
                   label_every=25, t_typical=20.0, require_finish=True)


@pytest.mark.slow
def test_racing_driver_slides_far_more_than_the_typical_driver(runs):
    """β_r: "maximum less than 5 degs" against "around 25 degs", reproduced; "though the maximum
    magnitudes of the yaw rate are comparable": not within ±25 %, the typical drivers reach only
    about half the racing driver's largest |r|."""
    racing, slow, fast = runs
    assert 20.0 < np.rad2deg(racing.max_beta_r) < 32.0
    assert np.rad2deg(slow.max_beta_r) < 5.0 and np.rad2deg(fast.max_beta_r) < 5.0
    r_max = [float(np.max(np.abs(np.asarray(run.signals.r)))) for run in runs]
    assert all(0.5 < r / r_max[0] < 0.75 for r in r_max[1:]), r_max


def _faster_and_more_agile(a, b):
    return (a.travel_time < b.travel_time, a.agility.J_L > b.agility.J_L,
            a.agility.A_L > b.agility.A_L)


@pytest.mark.slow
def test_racing_driver_is_fastest_and_most_agile(runs):
    """Sec. V-C: the racing driver outperforms the typical driver in travel time, J_L and A_L;
    the reason, "higher lateral velocities/accelerations and larger side slip angles", so that
    "the magnitude of the vehicle velocity is much larger" (here only 9 % over the a_x,max = 3
    driver); and he "utilizes a large friction capacity since [A] are large at many locations"."""
    racing, slow, fast = runs
    assert _faster_and_more_agile(racing, slow) == (True, True, True)
    assert _faster_and_more_agile(racing, fast) == (True, True, True)
    peak = lambda run, name: float(np.max(np.abs(np.asarray(getattr(run.signals, name)))))
    mean_speed = lambda run: float(np.asarray(run.agility.s)[-1]) / run.travel_time
    for run in (slow, fast):
        for name in ("vy", "ay", "beta"):
            assert peak(racing, name) > 2 * peak(run, name), name
        assert mean_speed(racing) > mean_speed(run)
    assert mean_speed(racing) < 1.2 * mean_speed(fast)  # NOT "much larger": about 9 %
    A = {run.name: np.asarray(run.agility.A) for run in runs}
    assert np.mean(A[racing.name] > 0.5) > 0.2  # A > 0.5 over a fifth of the run and more
    assert all(A[run.name].max() < 0.5 for run in (slow, fast))


@pytest.mark.slow
def test_larger_ax_max_gives_the_faster_more_agile_typical_driver(runs):
    _, slow, fast = runs
    assert _faster_and_more_agile(fast, slow) == (True, True, True)


@pytest.mark.slow
def test_racing_driver_often_leaves_the_stable_region_in_the_turn(runs):
    # "the professional racing car driver often operates the vehicle outside the stable regions
    # ..., while the typical human driver instead controls the vehicle within the stable regions"
    racing, slow, fast = runs
    turn = (100.0, 170.0)
    assert racing.label_fractions(turn)["STABLE"] < 0.75
    for run in (slow, fast):
        assert racing.label_fractions(turn)["STABLE"] < run.label_fractions(turn)["STABLE"]
        assert run.label_fractions()["STABLE"] == 1.0
    x, cond = instant_conditions(racing.signals, paper_twotrack().vehicle, 25)
    assert x.shape == (len(racing.labels), 2) and cond.shape == (len(racing.labels),)
    np.testing.assert_allclose(np.asarray(racing.label_states), np.asarray(x))


@pytest.mark.slow
def test_typical_drivers_brake_at_ax_max_and_stay_stable_throughout(runs):
    """Fact 19, "for the 1.5 m/s² case, the vehicle is under stable motion throughout":
    reproduced. Fact 20, "the increased a_x,max = 3 m/s² brings the unstable motion during short
    durations ... due to large decelerations": NOT reproduced, with braking bounded by a_x,max
    the aggressive driver decelerates at about 3 m/s², locks no wheel and stays stable."""
    _, slow, fast = runs
    for ax_max, run in ((1.5, slow), (3.0, fast)):
        ax_min = float(np.min(np.asarray(run.signals.ax)))
        assert -1.15 * ax_max < ax_min < -0.85 * ax_max  # the decelerations grow with a_x,max
        assert float(np.min(np.asarray(run.signals.slip))) > -0.2  # the limiter: no wheel locks
        assert run.label_fractions()["STABLE"] == 1.0 and not run.unstable_stretches()


@pytest.mark.slow
def test_jerk_is_not_linear_in_acceleration_only_the_running_averages_correlate(runs):
    """Fig. 14(c), "the calculated [J] is almost in a linear relationship with [A]": not for the
    instantaneous J(s), A(s); the running averages J̄(s), Ā(s) correlate, but both carry the same
    1/s, which alone makes them fall together on the straights."""
    for run in runs:
        corr = agility_correlations(run)
        assert corr["instantaneous"] < 0.6 and corr["running"] > 0.9


@pytest.mark.slow
def test_racing_driver_locks_the_front_wheels_and_loads_the_outer_tires(runs):
    """Sec. IV-A: "braking and locking the front wheels (around 7.5 s) to generate: 1) a large
    longitudinal deceleration and 2) a large lateral acceleration", and Fig. 8(c): large loads on
    the right (outer, in this left turn) tires, small ones on the left."""
    racing = runs[0]
    sig, t = racing.signals, racing.t
    slip, Fz = np.asarray(sig.slip), np.asarray(sig.Fz)
    ax, ay, beta_r = np.asarray(sig.ax), np.asarray(sig.ay), np.asarray(sig.beta_r)
    locked = (slip[:, 0] < -0.9) & (slip[:, 1] < -0.9)
    assert locked.any() and 7.0 < t[locked].min() < 7.5 < t[locked].max() < 8.5
    window = (t > t[locked].min() - 0.3) & (t < t[locked].max() + 0.3)
    assert ax.min() < -5.0 and window[np.argmin(ax)]  # the largest deceleration, under the lock
    assert window[np.argmax(np.abs(beta_r))]  # and the largest rear slip angle
    k = int(np.argmax(np.abs(ay)))
    assert ay[k] > 0.8 * G  # a left turn near the friction limit
    assert Fz[k, 1] > 4 * Fz[k, 0] and Fz[k, 3] > 4 * Fz[k, 2]  # right (outer) ≫ left
