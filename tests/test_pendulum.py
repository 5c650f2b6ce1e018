"""The pendulum-turn comparison on the paper's car reproduces the paper's qualitative results (§V,
Table III), and records the one it does not (the gentle typical driver is not stable throughout)."""

import jax.numpy as jnp
import numpy as np
import pytest

import pendjax as pj
from pendjax.manoeuvre import (BRAKING_LIMIT, agility_correlations, compare, counterfactual_labels,
                               equilibrium_labeler, ideal_brake_front, instant_conditions,
                               paper_twotrack, read_inputs, rear_slip_model, typical_driver)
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


def test_typical_driver_brakes_at_the_vehicle_limit_not_at_ax_max():
    model = paper_twotrack()
    X = np.linspace(0.0, 300.0, 601)
    track = pj.manoeuvre.Track.from_xy(X, 0.0 * X, ds=1.0)
    driver = typical_driver(model, track, 1.5, v_start=30.0, v_max=30.0)
    # a corner after a straight: the backward pass brakes at 0.8 g, not at a_x,max = 1.5 m/s²
    Y = np.where(X > 200.0, 0.5 * (X - 200.0) ** 2 / 40.0, 0.0)
    curved = pj.manoeuvre.Track.from_xy(X, Y, ds=1.0)
    v = np.asarray(typical_driver(model, curved, 1.5, v_start=30.0, v_max=30.0).v_ref)
    decel = -0.5 * np.diff(v**2) / 1.0
    assert BRAKING_LIMIT == pytest.approx(0.8 * G)
    assert decel.max() == pytest.approx(BRAKING_LIMIT, rel=0.02) and decel.max() > 2 * 1.5
    assert driver.brake_front == pytest.approx(ideal_brake_front(model.vehicle, BRAKING_LIMIT))
    assert 0.74 < driver.brake_front < 0.76


@pytest.fixture(scope="module")
def runs():
    model = paper_twotrack()
    return compare(model, (1.5, 3.0), labeler=equilibrium_labeler(rear_slip_model(model)),
                   label_every=25, t_typical=20.0, require_finish=True)


@pytest.mark.slow
def test_racing_driver_slides_far_more_than_the_typical_driver(runs):
    racing, slow, fast = runs
    assert np.rad2deg(racing.max_beta_r) > 20.0
    assert np.rad2deg(slow.max_beta_r) < 5.0 and np.rad2deg(fast.max_beta_r) < 5.0
    # the yaw rates are comparable
    r_max = [float(np.max(np.abs(np.asarray(run.signals.r)))) for run in runs]
    assert max(r_max) < 2.0 * min(r_max)


def _faster_and_more_agile(a, b):
    return (a.travel_time < b.travel_time, a.agility.J_L > b.agility.J_L,
            a.agility.A_L > b.agility.A_L)


@pytest.mark.slow
def test_racing_driver_is_fastest_and_most_agile(runs):
    racing, slow, fast = runs
    assert _faster_and_more_agile(racing, slow) == (True, True, True)
    assert _faster_and_more_agile(racing, fast) == (True, True, True)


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
        assert run.label_fractions()["STABLE"] > 0.9
    x, cond = instant_conditions(racing.signals, paper_twotrack().vehicle, 25)
    assert x.shape == (len(racing.labels), 2) and cond.shape == (len(racing.labels),)
    np.testing.assert_allclose(np.asarray(racing.label_states), np.asarray(x))


@pytest.mark.slow
def test_aggressive_typical_driver_leaves_the_region_briefly_while_decelerating(runs):
    # "the increased a_x,max = 3 m/s² brings the unstable motion during short durations at
    # aggressive turning points ... due to large decelerations ... load shifting"
    _, slow, fast = runs
    model = paper_twotrack()
    labeler = equilibrium_labeler(rear_slip_model(model))
    stretches = fast.unstable_stretches()
    assert stretches and sum(st["t"][1] - st["t"][0] for st in stretches) < 1.5
    assert all(st["ax_min"] < -4.0 and st["load_shift_min"] < -0.1 for st in stretches)
    bad = fast.labels != pj.Label.STABLE
    no_shift = counterfactual_labels(fast, labeler, load_shift=0.0)
    no_slip = counterfactual_labels(fast, labeler, slip_f=0.0, slip_r=0.0)
    assert np.mean(no_shift[bad] == pj.Label.STABLE) >= 0.4
    assert np.all(no_slip[bad] == pj.Label.STABLE)
    # NOT the paper's "for the 1.5 m/s² case, the vehicle is under stable motion throughout":
    # on this track the gentle driver brakes into the same tight spot at the same speed
    assert [st["s"] for st in slow.unstable_stretches()] == [st["s"] for st in stretches]


@pytest.mark.slow
def test_running_averages_of_jerk_and_acceleration_are_nearly_linear(runs):
    # "the calculated [J] is almost in a linear relationship with [A] as shown in Fig. 14(c)"
    for run in runs:
        corr = agility_correlations(run)
        assert corr["running"] > 0.9 > corr["instantaneous"]
