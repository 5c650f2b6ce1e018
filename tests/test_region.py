"""The stable-region engine: grid labels, the work queue, summaries, trends and the reference data."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import pendjax as pj
from pendjax.region import queue
from pendjax.region.separatrix import boundary_cells, dilate_cells, near_boundary, unexplained_cells

from helpers import model_a, reference_a

GRID64 = pj.StateGrid(beta_r=(-0.5, 0.5, 64), r=(-1.5, 1.5, 64))
GRID201 = pj.StateGrid(beta_r=(-0.5, 0.5, 201), r=(-1.5, 1.5, 201))


def _conditions(cases):
    fields = ("delta", "vx", "slip_f", "slip_r", "load_shift")
    return pj.Condition(**{f: jnp.array([c[f] for c in cases]) for f in fields})


def boundary_length_cells(sep, grid):
    """Length of the traced curves inside the window, in cell widths (per condition)."""
    pts = np.asarray(sep.curves)
    (b0, b1), (r0, r1) = grid.window
    db, dr = grid.spacing
    u, w = (pts[..., 0] - b0) / db, (pts[..., 1] - r0) / dr
    inside = (pts[..., 0] >= b0) & (pts[..., 0] <= b1) & (pts[..., 1] >= r0) & (pts[..., 1] <= r1)
    seg = np.hypot(np.diff(u, axis=-1), np.diff(w, axis=-1))
    ok = inside[..., 1:] & inside[..., :-1] & np.isfinite(seg)
    return np.sum(np.where(ok, seg, 0.0), axis=(-3, -2, -1))


@pytest.fixture(scope="module")
def reference_regions():
    ref = reference_a()
    cond = _conditions([c["condition"] for c in ref["cases"]])
    return ref, pj.stable_region(model_a(), cond, GRID201, method="both", fast=True)


def test_stable_fractions_match_reference_within_boundary_band(reference_regions):
    ref, region = reference_regions
    n = GRID201.size
    length = boundary_length_cells(region.separatrix, GRID201)
    for k, case in enumerate(ref["cases"]):
        ours = int(region.summary.counts[k, 0]) / n
        # points within one cell of the boundary: ≈ its length in cells, a one-cell-wide band
        tol = length[k] / n
        assert 0 < tol < 0.05
        assert abs(ours - case["stable_fraction_201x201"]) <= tol, (case["condition"], ours, tol)
        # and in fact far closer than that band
        assert abs(ours - case["stable_fraction_201x201"]) <= 0.05 * tol


def test_reference_equilibria_are_found(reference_regions):
    ref, region = reference_regions
    eq = region.equilibria
    names = {"stable": pj.STABLE, "saddle": pj.SADDLE, "unstable": pj.UNSTABLE}
    for k, case in enumerate(ref["cases"]):
        for e in case["equilibria"]:
            d = np.linalg.norm(np.asarray(eq.points[k]) - np.asarray(e["point"]), axis=-1)
            slot = int(np.nanargmin(d))
            assert d[slot] < 1e-6 and int(eq.kind[k, slot]) == names[e["kind"]]
        assert int(region.primary[k]) == int(np.flatnonzero(np.asarray(eq.kind[k]) == pj.STABLE)[0])


def test_grid_and_separatrix_agree_within_one_cell(reference_regions):
    _, region = reference_regions
    cells = boundary_cells(region.separatrix, GRID201)
    bad = unexplained_cells(region.labels, cells)
    # every cell whose corners disagree is crossed by a traced curve or next to one
    assert not bool(jnp.any(bad & ~dilate_cells(cells)))
    assert np.all(np.asarray(region.summary.unexplained) == 0)
    # and most are crossed outright
    mixed = np.asarray(unexplained_cells(region.labels, jnp.zeros_like(cells)))
    assert np.asarray(bad).sum() <= 0.02 * mixed.sum()


def test_counts_partition_the_grid_and_undecided_are_counted_with_reasons():
    cond = pj.Condition(delta=jnp.array([0.0, 0.02]))
    short = pj.RegionOptions(horizon=(1e-3, 0.2, 0.2), extend=1)
    region = pj.stable_region(model_a(), cond, GRID64, fast=True, options=short)
    labels = np.asarray(region.labels)
    counts = np.asarray(region.summary.counts)
    assert np.all(counts.sum(-1) == GRID64.size)
    assert np.all(counts[:, 2] == (labels == pj.UNDECIDED).sum((-2, -1)))
    assert np.all(counts[:, 2] > 0.3 * GRID64.size)        # a 0.2 s horizon decides few points
    assert np.all(counts[:, 3] == (labels == pj.LIMIT_CYCLE).sum((-2, -1)))
    assert pj.region.COUNT_ORDER == ("stable", "diverged", "undecided", "limit_cycle")
    # every undecided point has one reason (tests/test_undecided.py checks which)
    assert np.all(np.asarray(region.stats.reasons).sum(-1) == counts[:, 2])


@pytest.fixture(scope="module")
def trend_regions():
    base = dict(delta=0.0, vx=25.0, slip_f=0.0, slip_r=0.0, load_shift=0.0)
    sweeps = {"vx": [15.0, 20.0, 25.0, 30.0], "slip_r": [0.0, -0.03, -0.06, -0.09],
              "load_shift": [0.0, -0.02, -0.04, -0.06]}
    cases = [dict(base, **{k: v}) for k, vs in sweeps.items() for v in vs]
    return sweeps, pj.stable_region(model_a(), _conditions(cases), GRID64, method="both", fast=True)


def test_region_shrinks_with_speed_slip_and_rear_unloading(trend_regions):
    sweeps, region = trend_regions
    area = np.asarray(region.summary.area).reshape(len(sweeps), -1)
    for k, name in enumerate(sweeps):
        assert np.all(np.diff(area[k]) < 0), (name, area[k])


def test_labels_point_symmetric_at_zero_steering(trend_regions):
    sweeps, region = trend_regions
    labels = np.asarray(region.labels)
    near = np.asarray(near_boundary(boundary_cells(region.separatrix, GRID64)))
    for k in range(labels.shape[0]):                       # every trend case has δ = 0
        flipped = labels[k, ::-1, ::-1]
        differ = labels[k] != flipped
        assert not np.any(differ & ~(near[k] | near[k, ::-1, ::-1])), k


def test_single_interval_columns_and_surfaces(trend_regions):
    _, region = trend_regions
    lo, hi = np.asarray(region.summary.r_lo), np.asarray(region.summary.r_hi)
    has = np.asarray(region.stable).any(-1)
    assert np.all(np.isnan(lo) == ~has) and np.all(np.isnan(hi) == ~has)
    assert np.all(lo[has] <= hi[has])
    assert not np.any(np.asarray(region.summary.multi_interval))
    # area from the surfaces equals the reported area (single intervals)
    db = GRID64.spacing[0]
    length = np.where(has, hi - lo, 0.0)
    trap = db * (length.sum(-1) - 0.5 * (length[:, 0] + length[:, -1]))
    np.testing.assert_allclose(trap, np.asarray(region.summary.area), rtol=1e-9)


def test_area_converges_under_grid_and_step_refinement():
    cond = pj.Condition(delta=jnp.array([0.0, 0.02]))
    model = model_a()
    coarse = pj.stable_region(model, cond, GRID64, method="both", fast=True)
    fine = pj.stable_region(model, cond, pj.StateGrid(beta_r=(-0.5, 0.5, 128), r=(-1.5, 1.5, 128)),
                            method="both", fast=True)
    small_dt = pj.stable_region(model, cond, GRID64, method="both", fast=True,
                                options=pj.RegionOptions(dt=0.02))
    a0, a1, a2 = (np.asarray(r.summary.area) for r in (coarse, fine, small_dt))
    # sub-cell area: refining the grid 2× or the step 2.5× changes it by < 0.3 % (cell counting
    # on 64² would be good to ≈ one cell row, 1.5 %)
    assert np.all(np.abs(a1 - a0) / a1 < 3e-3), (a0, a1)
    assert np.all(np.abs(a2 - a0) / a2 < 3e-3), (a0, a2)


def test_fast_float32_agrees_with_exact_float64():
    cond = pj.Condition(delta=jnp.array([0.0, 0.02]), load_shift=jnp.array([0.0, -0.01]))
    model = model_a()
    exact = pj.stable_region(model, cond, GRID64, method="both", fast=False)
    fast = pj.stable_region(model, cond, GRID64, method="grid", fast=True)
    assert exact.labels.dtype == jnp.int8
    differ = np.asarray(exact.labels != fast.labels)
    near = np.asarray(near_boundary(boundary_cells(exact.separatrix, GRID64)))
    # all mismatches lie within one cell of the boundary, and they are at most 0.2 % of points
    assert not np.any(differ & ~near)
    assert differ.mean() <= 2e-3


def test_past_critical_steering_primary_region_is_empty():
    model = model_a()
    ref = reference_a()["critical_steering"][0]                     # vx 25, ΔF −0.05, δ_c ≈ 0.0158
    cond = pj.Condition(delta=jnp.array([0.5 * ref["delta_c"], 1.5 * ref["delta_c"]]), vx=ref["vx"],
                        load_shift=ref["load_shift"])
    region = pj.stable_region(model, cond, GRID64)
    labels, kind = np.asarray(region.labels), np.asarray(region.equilibria.kind)
    primary = np.asarray(region.primary)
    assert primary[0] >= 0 and kind[0, primary[0]] == pj.STABLE
    assert np.sum(labels[0] == primary[0]) > 0
    assert primary[1] == pj.conventions.NO_SLOT
    # no grid point may be taken for the missing primary: NO_SLOT is no grid outcome
    assert not np.any(labels[1] == primary[1])
    # whatever still converges goes to another stable equilibrium, under its own slot
    for k in np.unique(labels[1][labels[1] >= 0]):
        assert kind[1, k] == pj.STABLE


def test_labels_name_stable_slots_only():
    region = pj.stable_region(model_a(), pj.Condition(delta=jnp.array([0.0, 0.02])), GRID64, fast=True)
    kind = np.asarray(region.equilibria.kind)
    labels = np.asarray(region.labels)
    for c in range(2):
        found = np.unique(labels[c][labels[c] >= 0])
        assert np.all(kind[c, found] == pj.STABLE)
        # the reference car has one stable equilibrium here: the primary one
        assert found.tolist() == [int(region.primary[c])]


def test_sweep_does_not_recompile():
    model = model_a()
    before = eqx.debug.get_num_traces(queue.chunk_traces)
    base = dict(delta=jnp.zeros(2), vx=jnp.full(2, 25.0), slip_f=jnp.zeros(2), slip_r=jnp.zeros(2),
                load_shift=jnp.zeros(2))
    sweep = [dict(base), dict(base, delta=jnp.array([0.01, 0.03])), dict(base, vx=jnp.array([18.0, 33.0])),
             dict(base, slip_r=jnp.array([-0.05, 0.05])), dict(base, load_shift=jnp.array([-0.03, 0.02]))]
    tire = pj.tires.MagicFormula(B=9.0, C=1.8, E=0.9, mu=0.95)
    other = pj.RearSlipModel(vehicle=pj.Vehicle(m=1800.0, Iz=3000.0, lf=1.2, lr=1.6, h=0.6),
                             front=tire, rear=tire)
    for fields in sweep:
        pj.stable_region(model, pj.Condition(**fields), GRID64, fast=True)
    pj.stable_region(other, pj.Condition(**sweep[1]), GRID64, fast=True)
    assert eqx.debug.get_num_traces(queue.chunk_traces) - before <= 1


def test_queue_result_independent_of_lane_count():
    model = model_a()
    cond = pj.Condition(delta=jnp.array([0.0, 0.02]))
    small = pj.stable_region(model, cond, GRID64, fast=True,
                             options=pj.RegionOptions(lanes=96, steps_per_iter=3, group=32))
    large = pj.stable_region(model, cond, GRID64, fast=True)
    assert np.array_equal(np.asarray(small.labels), np.asarray(large.labels))
    assert jax.local_device_count() == 2          # the queue ran sharded over both host devices


def test_classify_states_labels():
    model = model_a()
    region = pj.stable_region(model, pj.Condition(delta=jnp.array([0.0, 0.02])), GRID64, fast=True)
    b, r = GRID64.axes()
    idx = np.random.default_rng(1).integers(0, 64, (200, 2))
    x = np.stack([b[idx[:, 0]], r[idx[:, 1]]], -1)
    expected = np.where(np.asarray(region.labels)[0, idx[:, 0], idx[:, 1]] >= 0, pj.STABLE_STATE,
                        pj.UNSTABLE_REGION_EXISTS)
    ref = reference_a()["critical_steering"][0]
    # three more states: stable; past δ_c (no stable equilibrium); outside the window
    x = np.concatenate([x, [[0.0, 0.0], [0.0, 0.0], [0.0, 3.0]]])
    cond = pj.Condition(delta=jnp.array([0.0] * 201 + [2 * ref["delta_c"], 0.0]), vx=25.0,
                        load_shift=jnp.array([0.0] * 200 + [ref["load_shift"]] * 3))
    labels = np.asarray(pj.classify_states(model, x, cond, fast=True))
    assert labels.shape == (203,)
    assert np.all(labels[:200] == expected)
    assert labels[200:].tolist() == [pj.STABLE_STATE, pj.NO_STABLE_REGION, pj.UNSTABLE_REGION_EXISTS]


def test_column_intervals_equal_a_direct_scan_of_the_runs():
    from pendjax.region.summary import column_intervals

    grid = pj.StateGrid(beta_r=(-0.5, 0.5, 30), r=(-1.5, 1.5, 40))
    rng = np.random.default_rng(1)
    stable = rng.random(grid.shape) < 0.5
    stable[3], stable[4] = False, True
    r = grid.axes()[1]
    mid = 0.5 * (r[:-1] + r[1:])
    crossings = [np.full((1, 39), np.nan), np.where(rng.random((30, 39)) < 0.5, mid + 0.01, np.nan)]
    for cross in crossings:
        out = column_intervals(jnp.asarray(stable), jnp.asarray(cross), grid, 4)
        got, count = (np.asarray(a) for a in out)
        bound = np.where(np.isfinite(cross), cross, mid) * np.ones((30, 1))
        for c in range(30):
            col = np.concatenate([[False], stable[c], [False]])
            first, last = np.flatnonzero(col[1:-1] & ~col[:-2]), np.flatnonzero(col[1:-1] & ~col[2:])
            want = np.full((4, 2), np.nan)
            for k, (i, j) in enumerate(list(zip(first, last))[:4]):
                want[k] = (r[0] if i == 0 else bound[c, i - 1], r[-1] if j == 39 else bound[c, j])
            assert count[c] == first.size
            np.testing.assert_allclose(got[c], want)
