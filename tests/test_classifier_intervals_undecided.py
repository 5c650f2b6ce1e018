"""The classifier's stable intervals and UNDECIDED answers (`pendjax.atlas.interp`): synthetic
atlases with several stable intervals per column, interval counts that change inside a cell,
UNDECIDED columns and truncated columns, on the numpy, scalar and JAX paths; and a built atlas
with a deliberately short horizon."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from pendjax.atlas import rule
from pendjax.atlas.build import build_atlas
from pendjax.atlas.lookup import Label, Lookup
from pendjax.atlas.query import Atlas
from pendjax.atlas.spec import parse_spec
from pendjax.atlas.store import open_atlas
from pendjax.conventions import Outcome
from helpers import (INTERVALS_DR, INTERVALS_SPEC, TINY, gap_surfaces, interval_columns,
                     write_atlas)

@pytest.fixture(scope="module")
def path(tmp_path_factory):
    return write_atlas(tmp_path_factory.mktemp("intervals") / "intervals.h5", INTERVALS_SPEC,
                       interval_columns)


@pytest.fixture(scope="module")
def paths(path):
    """(numpy Lookup, JAX Atlas) of the synthetic atlas."""
    return Lookup.open(path), Atlas.open(path)


def answers(paths, group, **q):
    """The answers of the numpy, JAX and (per query) scalar paths."""
    lookup, atlas = paths
    a = lookup.assess(**q, group=group)
    b = atlas.assess(**{k: jnp.asarray(v) for k, v in q.items()}, group=group)
    flat = {k: np.broadcast_to(v, a.label.shape).ravel() for k, v in q.items()}
    c = [lookup.classify(**{k: float(v[i]) for k, v in flat.items()}, group=group)
         for i in range(a.label.size)]
    return a, b, c


def test_the_gap_between_two_intervals_is_unstable_on_every_path(paths):
    rng = np.random.default_rng(0)
    n = 300
    beta_r, vx = rng.uniform(-0.5, 0.25, n), rng.uniform(10, 30, n)
    lo, a, b, hi = gap_surfaces(beta_r, vx)
    for r, label in ((0.5 * (a + b), Label.UNSTABLE_REGION_EXISTS), (0.5 * (lo + a), Label.STABLE),
                     (0.5 * (b + hi), Label.STABLE)):
        expected = np.maximum(np.minimum(r - lo, a - r), np.minimum(r - b, hi - r))
        numpy, jax_path, scalar = answers(paths, "gap", beta_r=beta_r, r=r, vx=vx)
        assert np.all(numpy.label == label)
        np.testing.assert_allclose(numpy.margin, expected, atol=1e-12)  # exact: linear surfaces
        np.testing.assert_array_equal(np.asarray(jax_path.label), numpy.label)
        np.testing.assert_allclose(np.asarray(jax_path.margin), numpy.margin, rtol=0, atol=1e-12)
        assert [x.label for x in scalar] == list(numpy.label)
        np.testing.assert_allclose([x.margin for x in scalar], numpy.margin, rtol=0, atol=1e-12)
    assert np.all(numpy.undecided == 0.0)


def test_an_interval_count_changing_inside_a_cell_is_undecided_there_and_exact_at_nodes(paths):
    lookup = paths[0]
    q = dict(beta_r=0.0, delta=0.01, group="split")
    assert lookup.classify(r=0.0, vx=10.0, **q) == (Label.UNSTABLE_REGION_EXISTS, -0.2)
    assert lookup.classify(r=0.0, vx=20.0, **q) == (Label.STABLE, 1.0)
    assert lookup.classify(r=0.5, vx=10.0, **q) == (Label.STABLE, 0.3)
    for r in (-0.8, 0.0, 0.6):  # anywhere between the lowest and the highest interval edge
        label, margin = lookup.classify(r=r, vx=15.0, **q)
        assert label is Label.UNDECIDED and np.isnan(margin)
    label, margin = lookup.classify(r=1.3, vx=15.0, **q)  # outside every interval: decided
    assert label is Label.UNSTABLE_REGION_EXISTS and margin == pytest.approx(-0.3)


def test_undecided_points_next_to_an_edge_and_columns_without_stable_points(paths):
    lookup = paths[0]
    beta_r, vx = 0.4375, 30.0  # half-way between the columns 0.375 and 0.5 (1 UNDECIDED point each)
    hi = gap_surfaces(beta_r, vx)[3]
    dr = INTERVALS_DR
    out = lookup.assess(beta_r, np.array([hi - 0.1, hi + 0.1, hi + dr - 0.01, hi + dr + 0.01]),
                        vx=vx, group="gap")
    assert out.label.tolist() == [Label.STABLE, Label.UNDECIDED, Label.UNDECIDED,
                                  Label.UNSTABLE_REGION_EXISTS]
    assert np.isnan(out.margin[1:3]).all() and out.margin[3] < 0
    np.testing.assert_allclose(out.undecided, 1 / 13)
    # a column without a stable point but with an UNDECIDED one: no confident answer in it
    for r in (-1.4, 0.0, 1.4):
        assert lookup.classify(-0.5, r, vx=15.0, delta=0.01, group="split").label is Label.UNDECIDED


def test_a_column_with_more_intervals_than_stored_answers_only_inside_them(paths):
    lookup = paths[0]
    q = dict(beta_r=0.5, vx=20.0, delta=0.01, group="split")
    assert lookup.classify(r=0.0, **q) == (Label.STABLE, 0.25)
    assert lookup.classify(r=-0.75, **q).label is Label.STABLE
    for r in (0.6, 0.9, -0.4):  # in the third interval, which the file does not hold, or a gap
        assert lookup.classify(r=r, **q).label is Label.UNDECIDED
    assert lookup.assess(r=0.6, **q).undecided == 1.0


def test_numpy_and_jax_agree_on_a_million_queries(paths):
    rng = np.random.default_rng(1)
    n = 1_000_000
    q = dict(beta_r=rng.uniform(-0.5, 0.5, n), r=rng.uniform(-1.5, 1.5, n), vx=rng.uniform(10, 30, n))
    a = paths[0].assess(**q, group="gap")
    b = paths[1].assess(**{k: jnp.asarray(v) for k, v in q.items()}, group="gap")
    np.testing.assert_array_equal(np.asarray(b.label), a.label)
    np.testing.assert_allclose(np.asarray(b.margin), a.margin, rtol=0, atol=1e-12)  # NaN where NaN
    np.testing.assert_allclose(np.asarray(b.undecided), a.undecided, rtol=0, atol=1e-15)
    assert set(np.unique(a.label)) == {Label.STABLE, Label.UNSTABLE_REGION_EXISTS, Label.UNDECIDED}


def test_margin_gradient_in_the_upper_interval(paths):
    atlas = paths[1]
    x = jnp.array([0.1, 0.9, 22.0])  # β_r, r, v_x: in [b, hi], nearer hi

    def margin(x):
        return atlas.classify(x[0], x[1], vx=x[2], group="gap").margin

    lo, a, b, hi = gap_surfaces(0.1, 22.0)
    assert b < 0.9 < hi and hi - 0.9 < 0.9 - b
    np.testing.assert_allclose(margin(x), hi - 0.9, atol=1e-12)
    np.testing.assert_allclose(jax.grad(margin)(x), [0.0, -1.0, -0.01], atol=1e-12)


@pytest.mark.parametrize("d", sorted(rule.NETWORKS))
def test_sorting_networks_sort_every_input(d):
    # the 0-1 principle: a network that sorts every 0/1 input sorts every input
    bits = ((np.arange(2 ** d)[:, None] >> np.arange(d)) & 1).astype(float)
    ts = list(bits.T)
    _, weights = rule.NUMPY.simplex(0, ts, tuple(10 ** k for k in range(d)))
    values = np.stack([1.0 - np.cumsum(weights[:-1], axis=0)[k] for k in range(d)], axis=1)
    np.testing.assert_array_equal(values, -np.sort(-bits, axis=1))
    np.testing.assert_array_equal(np.sum(weights, axis=0), 1.0)


# -- a built atlas whose horizon is far too short ------------------------------------------------


@pytest.fixture(scope="module")
def short(tmp_path_factory):
    text = TINY.replace("num = 32", "num = 16").replace("critical = true", "critical = false")
    text = text.replace('dtype = "float64"',
                        'dtype = "float64"\nhorizon = { k = 0.02, t_min = 0.02, t_max = 0.02 }')
    out = tmp_path_factory.mktemp("short") / "short.h5"
    build_atlas(parse_spec(text), out, progress=False)
    return out


def test_a_short_horizon_atlas_answers_undecided_where_its_data_are(short):
    lookup = Lookup.open(short)
    with open_atlas(short) as f:
        for name in f.sweeps:
            s = f[name]
            labels = s.read("labels").reshape(s.size, *s.read("labels").shape[-2:])
            # the extended horizon (LabelOptions.extend = 64 x T) still decides most points
            assert np.mean(labels == Outcome.UNDECIDED) > 0.15
            B, R = np.meshgrid(s.axis("beta_r"), s.axis("r"), indexing="ij")
            idx = np.unravel_index(np.arange(s.size), s.shape)
            cond = {d: s.axis(d)[i][:, None, None] for d, i in zip(s.dims, idx) if s.shape[
                s.dims.index(d)] > 1}
            out = lookup.classify(B[None], R[None], group=name, **cond)
            assert np.all(out.label[labels == Outcome.UNDECIDED] == Label.UNDECIDED)
            assert np.all(out.label[labels >= 0] == Label.STABLE)
            assert np.all(np.isnan(out.margin[out.label == Label.UNDECIDED]))
