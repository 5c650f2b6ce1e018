"""LIMIT_CYCLE: a state on bounded motion that does not converge is labelled as a cycle only where a
closed orbit is found (return map, period, amplitude), on a field whose cycles are known exactly:
a stable focus inside an unstable cycle of radius a inside a stable cycle of radius b (the
Bautin-type normal form ρ' = −k ρ (ρ² − a²)(ρ² − b²), θ' = ω, in window-scaled coordinates)."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import pendjax as pj
from pendjax.atlas.lookup import Lookup
from pendjax.atlas.query import Atlas
from pendjax.conventions import Label, Outcome, outcome_labels
from pendjax.dynamics import AbstractModel
from pendjax.fastmath import EXACT
from pendjax.region import cycles
from pendjax.region.engine import certify

from helpers import small_spec, write_atlas

GRID = pj.StateGrid(beta_r=(-0.5, 0.5, 33), r=(-1.5, 1.5, 33))
OPTIONS = pj.RegionOptions(grid=GRID, extend=2)
A, B, OMEGA = 0.15, 0.3, 2 * np.pi / 1.5


class Rings(AbstractModel):
    """u = β_r, w = r/3: ρ' = −k ρ (ρ² − a²)(ρ² − b²), θ' = ω (a stable focus at 0, an unstable
    cycle ρ = a, a stable cycle ρ = b of period 2π/ω; `damped` > 0: ρ' = −ε ρ instead, a weakly
    damped focus and no cycle). `damped` is a number, not a static field, so both fields run the
    same compiled programs."""

    k: float = 50.0
    damped: float = 0.0
    eps: float = 0.005

    def rhs(self, x, cond, math=EXACT):
        u, w = x[..., 0], x[..., 1] / 3.0
        q = u * u + w * w
        g = jnp.where(self.damped > 0, -self.eps, -self.k * (q - A ** 2) * (q - B ** 2))
        return jnp.stack([g * u - OMEGA * w, 3.0 * (g * w + OMEGA * u)], axis=-1)

    def equilibrium_curve(self, beta_r, cond, math=EXACT):
        return jnp.stack([beta_r, 3.0 * beta_r], axis=-1)

    def check_condition(self, cond):
        pass


def _rho():
    b, r = (np.asarray(a) for a in GRID.axes())
    return np.hypot(*np.meshgrid(b, r / 3.0, indexing="ij"))


def _detect(model, x0, scale=2):
    cert = certify(model, pj.Condition(), OPTIONS).certificates
    return _detect_compiled(model, cert, jnp.asarray(x0, jnp.float64), scale=scale)


@functools.partial(jax.jit, static_argnames="scale")
def _detect_compiled(model, cert, x0, *, scale):
    """`cycles.detect_one` compiled once per `scale` (run eagerly, each call compiles its loops
    afresh)."""
    return cycles.detect_one(model, pj.Condition(), cert, x0, box=GRID.escape_box(),
                             widths=GRID.widths, scale=scale, math=EXACT)


@pytest.mark.slow
def test_states_outside_the_unstable_cycle_are_limit_cycle_inside_stable():
    region = pj.stable_region(Rings(), pj.Condition(), options=OPTIONS)
    labels, rho = np.asarray(region.labels), _rho()
    outside, inside = rho > A + 0.05, rho < A - 0.05
    assert (labels[outside] == int(Outcome.LIMIT_CYCLE)).all()
    assert (labels[inside] >= 0).all()                       # in the focus' certified basin
    counts = dict(zip(pj.region.COUNT_ORDER, np.asarray(region.summary.counts).tolist()))
    assert counts["limit_cycle"] == (labels == int(Outcome.LIMIT_CYCLE)).sum() >= outside.sum()
    assert counts["diverged"] == 0
    assert "limit cycle" in repr(region)


def test_the_detected_cycle_has_the_known_period_amplitude_and_centre():
    for x0 in ([0.45, 0.3], [-0.2, -1.2], [0.05, 0.9]):
        cycle = _detect(Rings(), x0)
        assert bool(cycle.found)
        np.testing.assert_allclose(float(cycle.period), 2 * np.pi / OMEGA, rtol=1e-4)
        # half the extent, read at the steps: within (ω dt)²/8 ≈ 0.5 % of (b, 3b)
        np.testing.assert_allclose(np.asarray(cycle.amplitude), [B, 3 * B], rtol=6e-3)
        np.testing.assert_allclose(np.asarray(cycle.centre), [0.0, 0.0], atol=1e-3)


def test_a_weakly_damped_focus_is_no_cycle():
    # ρ shrinks by e^{-2π ε/ω} ≈ 0.8 % a turn: the return map does not close
    cycle = _detect(Rings(damped=1.0), [0.3, 0.3], scale=1)
    assert not bool(cycle.found) and np.isnan(float(cycle.period))


def test_a_state_at_rest_is_no_cycle():
    cycle = _detect(Rings(), [0.0, 0.0], scale=1)                 # the focus itself: no motion
    assert not bool(cycle.found)


@pytest.mark.slow
def test_classify_states_labels_cycles_and_keeps_no_stable_region():
    x = jnp.array([[0.05, 0.1], [0.45, 0.3], [0.0, -1.4]])
    labels = pj.classify_states(Rings(), x, pj.Condition(), options=OPTIONS)
    assert pj.conventions.label_names(labels).tolist() == ["STABLE", "LIMIT_CYCLE", "LIMIT_CYCLE"]
    # the one rule: a cycle where no stable equilibrium exists is NO_STABLE_REGION
    rule = outcome_labels(np.array([Outcome.LIMIT_CYCLE] * 2), np.array([True, False]))
    assert rule.tolist() == [Label.LIMIT_CYCLE, Label.NO_STABLE_REGION]


@pytest.mark.parametrize("codes", [Label, Outcome])
def test_limit_cycle_is_a_code_of_its_own(codes):
    values = [int(m) for m in codes]
    assert len(set(values)) == len(values) and int(codes.LIMIT_CYCLE) < 0
    assert int(Label.LIMIT_CYCLE) not in (int(Outcome.DIVERGED), int(Outcome.NOT_COMPUTED),
                                          pj.conventions.NO_SLOT, int(Label.INVALID))


# -- the classifier: answered where every bracketing node holds the cycle ------------------------

CYCLE_SPEC = small_spec("[sweep.vx]\nvx = [10.0, 20.0, 30.0]\n")


def _cycle_columns(c, beta_r, r):
    """Stable on r ∈ [−0.5, 0.5]; a LIMIT_CYCLE run r ∈ [0.75, 1.25] at v_x = 10 and 20, DIVERGED
    there at v_x = 30; DIVERGED elsewhere."""
    vx = np.asarray(c["vx"]).reshape(-1)
    n, nb = vx.size, len(beta_r)
    r = np.asarray(r)
    labels = np.where(np.abs(r) <= 0.5, 0, int(Outcome.DIVERGED))
    labels = np.broadcast_to(labels, (n, nb, r.size)).astype(np.int8).copy()
    run = (r >= 0.75) & (r <= 1.25)
    labels[(vx < 25.0)[:, None, None] & run[None, None, :] & np.ones((n, nb, 1), bool)] = \
        int(Outcome.LIMIT_CYCLE)
    return {"interval_lo": np.full((n, nb, 1), -0.5), "interval_hi": np.full((n, nb, 1), 0.5),
            "exists": np.ones(n, np.int8), "labels": labels}


@pytest.fixture(scope="module")
def cycle_atlas(tmp_path_factory):
    path = write_atlas(tmp_path_factory.mktemp("cycle") / "cycle.h5", CYCLE_SPEC, _cycle_columns)
    return Lookup.open(path), Atlas.open(path)


@pytest.mark.parametrize("vx, r, expected", [
    (10.0, 1.0, Label.LIMIT_CYCLE), (20.0, 0.75, Label.LIMIT_CYCLE),  # nodes
    (15.0, 1.0, Label.LIMIT_CYCLE), (17.5, 1.25, Label.LIMIT_CYCLE),  # both nodes hold it
    (25.0, 1.0, Label.UNDECIDED),                                     # one node holds it
    (30.0, 1.0, Label.UNSTABLE_REGION_EXISTS), (15.0, 0.0, Label.STABLE),
    (15.0, 1.4, Label.UNDECIDED)])  # cycle points count as undecided ones for the edge (3 of 13)
def test_the_classifier_answers_a_cycle_held_by_the_bracketing_nodes(cycle_atlas, vx, r, expected):
    lookup, atlas = cycle_atlas
    q = dict(beta_r=np.array([0.1, -0.3]), r=np.full(2, r), vx=np.full(2, vx))
    numpy = lookup.classify(**q)
    jax_path = atlas.classify(**{k: jnp.asarray(v) for k, v in q.items()})
    scalar = lookup.classify(0.1, r, vx=vx)
    assert [Label(v) for v in numpy.label] == [expected] * 2
    np.testing.assert_array_equal(np.asarray(jax_path.label), numpy.label)
    assert scalar.label is expected
    assert expected.name in repr(numpy) or expected is not Label.LIMIT_CYCLE


# -- the paper's car: a stable cycle about an unstable focus, between the 5-D sweep's nodes -------

CAR_CYCLE = dict(delta=0.01206, vx=25.9786, slip_f=0.02664, slip_r=0.09209, load_shift=0.04381)
"""A condition inside the default atlas's 5-D sweep, between its nodes, where the paper's car has
an unstable focus (Re λ ≈ +0.017 1/s) circled by a stable limit cycle."""


def _scipy_orbit(model, cond, x0, t_end=400.0):
    """(crossing times, crossing r, the solution) of x0's orbit through β_r = x0[0] upwards, by
    scipy's DOP853 (tolerances 1e-10): independent of pendjax's RK4 and its cycle detection."""
    import jax
    from scipy.integrate import solve_ivp
    from scipy.optimize import brentq

    f = jax.jit(lambda x: model.rhs(x, cond))
    sol = solve_ivp(lambda t, x: np.asarray(f(jnp.asarray(x))), (0.0, t_end), x0, method="DOP853",
                    rtol=1e-10, atol=1e-12, dense_output=True, max_step=0.05)
    b = sol.y[0] - x0[0]
    up = np.flatnonzero((b[:-1] < 0) & (b[1:] >= 0))
    times = np.array([brentq(lambda s: sol.sol(s)[0] - x0[0], sol.t[k], sol.t[k + 1]) for k in up])
    return times, np.array([sol.sol(t)[1] for t in times]), sol


@pytest.mark.slow
def test_a_car_state_on_a_cycle_shown_by_scipy_is_limit_cycle():
    model, cond = pj.presets.ford_explorer_paper(), pj.Condition(**CAR_CYCLE)
    eq = pj.equilibria(model, cond)
    kind, points = np.asarray(eq.kind), np.asarray(eq.points)
    assert int(pj.EquilibriumKind.STABLE) in kind                 # so the label can be a cycle
    focus = points[kind == int(pj.EquilibriumKind.UNSTABLE)][0]
    x0 = focus + np.array([0.01, 0.0])
    times, r_cross, sol = _scipy_orbit(model, cond, x0)
    period = times[-1] - times[-2]
    # scipy: the return map has a fixed point (successive crossings agree), the return time too,
    # the orbit stays in the escape box, and it keeps away from every stable equilibrium
    assert len(times) > 20 and np.ptp(r_cross[-3:]) < 1e-6
    assert np.ptp(np.diff(times)[-3:]) < 1e-5 * period
    last = sol.sol(np.linspace(times[-2], times[-1], 2000))
    box = GRID.escape_box()
    assert np.all((last[0] > box.beta_r[0]) & (last[0] < box.beta_r[1])
                  & (last[1] > box.r[0]) & (last[1] < box.r[1]))
    stable = points[kind == int(pj.EquilibriumKind.STABLE)]
    assert np.min(np.hypot(*(last[:, :, None] - stable.T[:, None, :]))) > 0.05
    # pendjax labels the state LIMIT_CYCLE, and finds scipy's period and extent
    label = pj.classify_states(model, jnp.asarray(x0), cond)
    assert pj.conventions.label_names(label) == "LIMIT_CYCLE"
    cert = certify(model, cond, pj.RegionOptions()).certificates
    cycle = cycles.detect_one(model, cond, cert, jnp.asarray(x0), box=box, widths=GRID.widths,
                              scale=64, math=EXACT)
    assert bool(cycle.found)
    # the engine's RK4 at its step (0.05 s here) against DOP853 at 1e-10: 7e-4 of the period
    np.testing.assert_allclose(float(cycle.period), period, rtol=2e-3)
    np.testing.assert_allclose(np.asarray(cycle.amplitude), 0.5 * np.ptp(last, axis=1), rtol=1e-2)
