"""The default labeller (coarse-to-fine descent, mixed precision, extended horizon) against
brute force: the same labels point for point on a test set of conditions, and thin features that
no corner sampling would see — a one-cell-wide unstable tongue, a small stable island — are
found on fields constructed to have them."""

import jax.numpy as jnp
import numpy as np
import pytest

import pendjax as pj
from pendjax.dynamics import AbstractModel
from pendjax.fastmath import EXACT
from pendjax.region.refine import lines, strides

from helpers import model_a, reference_a

GRID = pj.StateGrid(beta_r=(-0.5, 0.5, 49), r=(-1.5, 1.5, 49))
DEEP = pj.RegionOptions(grid=GRID, coarse=2)
"""49² with four levels (strides 16, 8, 4, 2) instead of the default two, to exercise the
descent."""
REFERENCE = pj.RegionOptions(grid=GRID, method="grid", precision="float64")
"""Float64 brute force with the same horizon policy: the labels the default must reproduce."""


def _conditions(rows):
    fields = ("delta", "vx", "slip_f", "slip_r", "load_shift")
    return pj.Condition(**{f: jnp.array([float(r.get(f, pj.conventions.NOMINAL[f])) for r in rows])
                           for f in fields})


def the_test_set():
    """50 conditions of reference vehicle A: nominal, steering both ways, the approach to and the
    passage of the fold, braking, slip on either axle, speed, and random combinations."""
    dc = reference_a()["critical_steering"][0]       # δ_c at v_x 25, ΔF −0.05
    rows = [{}]
    rows += [{"delta": d} for d in (-0.03, -0.01, 0.01, 0.02, 0.03, 0.04)]
    rows += [{"delta": f * dc["delta_c"], "vx": dc["vx"], "load_shift": dc["load_shift"]}
             for f in (0.5, 0.9, 0.97, 0.99, 1.01, 1.03, 1.2)]
    rows += [{"load_shift": s} for s in (-0.02, -0.05, -0.1, -0.15)]
    rows += [{"load_shift": -0.1, "slip_f": -0.1}, {"load_shift": -0.05, "slip_r": -0.05}]
    rows += [{"slip_r": s} for s in (-0.1, -0.05, 0.05, 0.1, 0.2)]
    rows += [{"slip_f": s} for s in (-0.1, 0.1)] + [{"slip_f": 0.1, "slip_r": 0.1}]
    rows += [{"vx": v} for v in (10.0, 15.0, 20.0, 30.0, 35.0, 40.0)]
    rng = np.random.default_rng(13)
    while len(rows) < 50:
        rows.append(dict(delta=rng.uniform(-0.04, 0.04), vx=rng.uniform(12, 38),
                         slip_f=rng.uniform(-0.1, 0.1), slip_r=rng.uniform(-0.1, 0.1),
                         load_shift=rng.uniform(-0.1, 0.1)))
    return _conditions(rows)


@pytest.fixture(scope="module")
def test_set_reference():
    cond = the_test_set()
    return cond, pj.stable_region(model_a(), cond, options=REFERENCE)


@pytest.mark.parametrize("options", [pj.RegionOptions(grid=GRID), DEEP,
                                     DEEP.replace(precision="float64"),
                                     REFERENCE.replace(precision="mixed")],
                         ids=["default", "deep", "deep-float64", "grid-mixed"])
def test_labels_equal_float64_brute_force_on_the_test_set(test_set_reference, options):
    cond, ref = test_set_reference
    assert int(cond.vx.shape[0]) >= 50
    out = pj.stable_region(model_a(), cond, options=options)
    np.testing.assert_array_equal(np.asarray(out.labels), np.asarray(ref.labels))
    np.testing.assert_array_equal(np.asarray(out.summary.counts), np.asarray(ref.summary.counts))
    if options.method == "refine" and options.label.coarse == 2:
        # the descent integrated far less than the grid (the rest was filled)
        assert np.all(np.asarray(out.stats.integrated) < 0.8 * GRID.size)
    if options.precision == "mixed":
        # and re-checked in float64 only a part of what it integrated in float32
        assert np.all(np.asarray(out.stats.certified) < np.asarray(out.stats.integrated))
    # the test set holds what it claims: both sides of the fold, undecided-free labels
    has = np.asarray(ref.stable).any((-2, -1))
    assert has[7:11].all() and not has[11:14].any()


@pytest.mark.slow
@pytest.mark.parametrize("case", ["fiala-continuum", "multi-interval"])
def test_labels_equal_float64_brute_force_on_other_tires(case):
    # two fully sliding Fiala axles: a continuum of equilibria; the Explorer's Magic Formula car
    # at a condition whose β_r columns hold two stable intervals
    if case == "fiala-continuum":
        model = pj.presets.ford_explorer("fiala")
        cond = _conditions([{}, {"vx": 20.0}, {"delta": 0.01}, {"load_shift": -0.05}])
    else:
        model = pj.presets.ford_explorer("magic")
        cond = _conditions([dict(delta=0.038, vx=33.976, slip_f=-0.024, slip_r=-0.058,
                                 load_shift=0.009), {}])
    ref = pj.stable_region(model, cond, options=REFERENCE)
    out = pj.stable_region(model, cond, options=DEEP)
    np.testing.assert_array_equal(np.asarray(out.labels), np.asarray(ref.labels))
    if case == "multi-interval":
        assert bool(np.asarray(ref.summary.multi_interval)[0].any())


# -- constructed fields with thin features ----------------------------------------------------------


class RadialField(AbstractModel):
    """A test field: radial flow x' = λ(x)·(x − c) about a stable centre c (window-scaled rays
    are invariant, so trajectories never cross a wedge about c).

    - `wedge`: half-width (β_r, rad) at the top of the window of a wedge above c, beyond
      `reach` (r, rad/s) from it, where the flow is outward (λ = +1): its points diverge.
    - `island`: radius (window units) of a disc around c outside which the flow is outward
      (λ > 0): only the disc converges; 0 turns this off.
    """

    c: jnp.ndarray
    wedge: float = 0.0
    reach: float = 0.4
    island: float = 0.0

    def rhs(self, x, cond, math=EXACT):
        d = x - self.c
        top = 1.5 - self.c[1]
        in_wedge = (jnp.abs(d[..., 0]) * top < self.wedge * d[..., 1]) & (d[..., 1] > self.reach)
        q = d[..., 0] ** 2 + (d[..., 1] / 3.0) ** 2          # window-scaled distance², squared
        disc = (q - self.island ** 2) / (q + self.island ** 2)
        lam = jnp.where(self.island > 0, disc, jnp.where(in_wedge, 1.0, -1.0))
        return lam[..., None] * d

    def equilibrium_curve(self, beta_r, cond, math=EXACT):
        """A line through c: the field vanishes on it at c (and on the island's circle)."""
        return jnp.stack([beta_r, self.c[1] + (beta_r - self.c[0])], axis=-1)

    def check_condition(self, cond):
        pass


def _grid_point(i, j, grid=GRID):
    b, r = grid.axes()
    return jnp.array([b[i], r[j]])


def _off_lattice_column(grid=GRID, options=DEEP):
    """An odd grid column, on no line of any level but the finest (the coarse lattice misses it)."""
    first = lines(grid.shape[0], strides(grid.shape, options.label.coarse)[0])
    i = int(first[1]) + 3
    assert i % 2 == 1
    return i


def test_one_cell_wide_unstable_tongue_is_found():
    i = _off_lattice_column()
    db = GRID.spacing[0]
    model = RadialField(c=_grid_point(i, 8), wedge=0.3 * db)
    cond = pj.Condition()
    ref = pj.stable_region(model, cond, options=REFERENCE.replace(extend=1))
    labels = np.asarray(ref.labels)
    r = GRID.axes()[1]
    tongue = labels == pj.DIVERGED
    # the tongue is exactly one column wide and runs from `reach` above c to the window's top
    cols = np.flatnonzero(tongue.any(1))
    assert cols.tolist() == [i]
    assert np.all(tongue[i] == (r > float(model.c[1]) + model.reach))
    assert tongue[i].sum() > 20
    for options in (DEEP, pj.RegionOptions(grid=GRID)):
        out = pj.stable_region(model, cond, options=options.replace(extend=1))
        np.testing.assert_array_equal(np.asarray(out.labels), labels)
        assert int(out.stats.integrated) < 0.6 * GRID.size


def test_small_stable_island_is_found():
    i, j = _off_lattice_column(), 27
    model = RadialField(c=_grid_point(i, j), island=1.5 / (GRID.shape[0] - 1))
    cond = pj.Condition()
    ref = pj.stable_region(model, cond, options=REFERENCE.replace(extend=1))
    labels = np.asarray(ref.labels)
    island = labels >= 0
    # a 3 × 3 island around c, in a sea that diverges, on no line of the first two levels: only
    # its equilibrium (a seed) opens the cells around it
    assert np.array_equal(np.argwhere(island).min(0), [i - 1, j - 1])
    assert np.array_equal(np.argwhere(island).max(0), [i + 1, j + 1])
    assert island.sum() == 9
    out = pj.stable_region(model, cond, options=DEEP.replace(extend=1))
    np.testing.assert_array_equal(np.asarray(out.labels), labels)
    assert int(out.stats.integrated) < 0.6 * GRID.size


def test_strides_and_lines():
    assert strides((1024, 1024), 8) == (64, 32, 16, 8, 4, 2)
    assert strides((4096, 2048), 8) == (128, 64, 32, 16, 8, 4, 2)
    assert strides((49, 49), 2) == (16, 8, 4, 2)
    assert strides((49, 49), 8) == (4, 2)
    assert strides((10, 10), 8) == ()
    assert lines(49, 8).tolist() == [0, 8, 16, 24, 32, 40, 48]
    assert lines(50, 8).tolist() == [0, 8, 16, 24, 32, 40, 48, 49]
