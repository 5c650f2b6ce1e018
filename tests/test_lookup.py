"""The numpy-only classifier (`pendjax.atlas.lookup`) on a synthetic atlas whose stability
surfaces are linear in every axis, so multilinear interpolation must reproduce them exactly off
the grid; also the jax-free, one-way imports, NaN and out-of-range handling, and the sweep choice."""

import math
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from helpers import ROOT, random_full_queries, surfaces, write_random, write_synthetic
from pendjax.atlas import layout, rule, store
from pendjax.atlas import lookup as lookup_module
from pendjax.atlas.lookup import Label, Lookup, OutOfRange


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    return write_synthetic(tmp_path_factory.mktemp("atlas") / "synthetic.h5")


def test_margin_reproduces_linear_surfaces_off_grid(synthetic):
    q = random_full_queries(np.random.default_rng(1), 500)
    lo, hi = surfaces(q["beta_r"], q["delta"], q["vx"], q["slip_f"], q["slip_r"], q["load_shift"])
    out = Lookup.open(synthetic).classify(**q)
    expected = np.minimum(q["r"] - lo, hi - q["r"])
    np.testing.assert_allclose(out.margin, expected, atol=1e-12)
    np.testing.assert_array_equal(out.label, np.where(expected >= 0, Label.STABLE,
                                                      Label.UNSTABLE_REGION_EXISTS))


def test_scalar_path_equals_array_path(synthetic):
    atlas = Lookup.open(synthetic)
    q = random_full_queries(np.random.default_rng(2), 40)
    batch = atlas.classify(**q)
    for k in range(40):
        one = atlas.classify(**{name: float(v[k]) for name, v in q.items()})
        assert isinstance(one.label, Label) and isinstance(one.margin, float)
        assert one.label == batch.label[k] and one.margin == batch.margin[k]


def test_the_single_query_path_runs_the_rule_of_the_array_paths(synthetic, monkeypatch):
    """One rule: a change to `rule.classify` (here every margin set to 7 rad/s) changes the
    answers of single queries as it changes a batch's (the scalar path records the rule when a
    sweep first answers, so the atlas is opened after the change)."""
    classify = rule.classify

    def changed(xp, meta, data, beta_r, r, xs, checks, outside_invalid):
        label, margin, *rest = classify(xp, meta, data, beta_r, r, xs, checks, outside_invalid)
        return label, margin * 0.0 + 7.0, *rest

    monkeypatch.setattr(rule, "classify", changed)
    atlas = Lookup.open(synthetic)
    q = random_full_queries(np.random.default_rng(7), 20)
    q["r"] = np.zeros(20)  # inside every column's interval: finite margins
    batch = atlas.classify(**q)
    single = [atlas.classify(**{k: float(v[i]) for k, v in q.items()}).margin for i in range(20)]
    assert np.all(batch.margin == 7.0) and single == [7.0] * 20


@pytest.fixture(scope="module")
def synthetic_lookup(tmp_path_factory):
    return Lookup.open(write_random(tmp_path_factory.mktemp("random") / "random.h5"))


@settings(max_examples=300, deadline=None)
@given(data=st.data())
def test_scalar_path_equals_array_path_on_nodes_ties_and_edges(synthetic_lookup, data):
    """The scalar path (`pendjax.atlas.scalar`) against the numpy path, query by query (the
    answer, and the sweep `sweep_for` names), on an atlas of random intervals: on nodes, cell
    midpoints (fractions that tie across axes), axis ends within and beyond the tolerance,
    outside the axes, NaN and ±inf, in every `out_of_range` mode, on every sweep, named or
    chosen by coverage."""
    atlas = synthetic_lookup
    name = data.draw(st.sampled_from(atlas.groups))
    meta = atlas.metas[name]

    def value(axis):
        a = np.asarray(axis)
        k = data.draw(st.integers(0, a.size - 2))
        return data.draw(st.sampled_from([
            float(a[k]), float(0.5 * (a[k] + a[k + 1])), float(a[0] - 1e-9), float(a[-1] + 1e-9),
            data.draw(st.floats(float(a[0]), float(a[-1])))]))

    q = {"beta_r": value(meta.beta_r),
         "r": value(np.linspace(*meta.r_window, meta.n_r))}
    q.update({d: value(a) for d, a in zip(meta.varying, meta.axes)})
    for fixed, v in meta.fixed:
        if data.draw(st.booleans()):
            q[fixed] = data.draw(st.sampled_from([v, v + 1e-9]))
    if data.draw(st.integers(0, 3)) == 0:  # one argument without an answer, or outside
        outlier = data.draw(st.sampled_from(sorted(q)))
        q[outlier] = data.draw(st.sampled_from([q[outlier] + 10.0, math.nan, math.inf, -math.inf]))
    mode = data.draw(st.sampled_from(["error", "clip", "nan"]))
    group = data.draw(st.sampled_from([name, None]))  # None: the sweep chosen by coverage

    def answer(**query):
        try:
            return atlas.assess(**query, group=group, out_of_range=mode)
        except (OutOfRange, ValueError) as err:
            return type(err)

    def chosen(**query):  # the sweep choice, stated once per path
        try:
            return atlas.sweep_for(**query, group=group)
        except ValueError as err:
            return type(err)

    as_arrays = {k: np.array([v]) for k, v in q.items()}
    assert chosen(**q) == chosen(**as_arrays)
    one, batch = answer(**q), answer(**as_arrays)
    if isinstance(one, type):
        assert one is batch
        return
    assert isinstance(one.label, Label) and isinstance(one.margin, float)
    assert one.label == batch.label[0]
    np.testing.assert_array_equal([one.margin, one.undecided], [batch.margin[0], batch.undecided[0]])


@settings(max_examples=200, deadline=None)
@given(axis=st.lists(st.floats(-50.0, 50.0), min_size=2, max_size=12, unique=True),
       fractions=st.lists(st.floats(0.0, 1.0), min_size=1, max_size=40))
def test_cell_guess_locates_exactly_like_bisection(axis, fractions):
    """The cell guess (direct on a uniform axis, through the bucket table on another) gives
    bisection's cell for nodes, midpoints, points next to nodes and random points."""
    a = np.sort(np.asarray(axis))
    if np.min(np.diff(a)) < 1e-9 * (a[-1] - a[0]):
        return
    inv, table = layout.cell_guess(a)
    if inv is None:  # too many buckets: bisection
        return
    x = np.concatenate([a, 0.5 * (a[1:] + a[:-1]), np.nextafter(a, -np.inf), np.nextafter(a, np.inf),
                        a[0] + np.asarray(fractions) * (a[-1] - a[0])])
    x = np.clip(x, a[0], a[-1])
    expected = np.clip(np.searchsorted(a, x, side="right") - 1, 0, a.size - 2)
    np.testing.assert_array_equal(rule.NUMPY.cell(a, tuple(a), x, inv, table), expected)


@pytest.mark.parametrize("axis", [[0.3], [1.0, 1.0], [0.0, 5e-324], [0.0, 1e-310, 2e-310]])
def test_an_axis_with_no_finite_inverse_spacing_has_no_direct_guess(axis, recwarn):
    """One node, no span or a span whose reciprocal overflows: no 1/h guess (None) and no
    floating-point warning (a division by zero or an overflow before)."""
    assert layout._inverse_step(np.asarray(axis)) is None
    assert not [w for w in recwarn if issubclass(w.category, RuntimeWarning)]


def test_chunked_batches_equal_one_pass(synthetic, monkeypatch):
    atlas = Lookup.open(synthetic)
    q = random_full_queries(np.random.default_rng(6), 300)
    whole = atlas.classify(**q)
    monkeypatch.setattr(lookup_module, "CHUNK", 64)
    chunked = atlas.classify(**{k: v.reshape(3, 100) for k, v in q.items()})
    np.testing.assert_array_equal(chunked.label.ravel(), whole.label)
    np.testing.assert_array_equal(chunked.margin.ravel(), whole.margin)


def test_nan_columns_and_missing_equilibria(synthetic):
    atlas = Lookup.open(synthetic, group="vx")
    # β_r nodes are 0.125 apart; columns above 0.3 (nodes 0.375, 0.5) are empty: the surfaces
    # are taken from the stable node up to half-way, none beyond.
    near, far = atlas.classify(np.array([0.31, 0.33]), 0.0, vx=20.0)
    assert near.tolist() == [Label.STABLE, Label.UNSTABLE_REGION_EXISTS]
    assert far[1] == -np.inf
    # exists is 0 at vx = 40 and 1 at vx = 30: NO_STABLE_REGION beyond half-way.
    label, margin = atlas.classify(0.0, 0.0, vx=np.array([34.9, 35.1, 40.0]))
    assert label.tolist() == [Label.STABLE, Label.NO_STABLE_REGION, Label.NO_STABLE_REGION]
    np.testing.assert_allclose(margin[0], np.minimum(*[s * x for s, x in zip(
        (-1, 1), surfaces(0.0, 0.0, 30.0, 0.0, 0.0, 0.0))]))


def test_nan_inputs_are_invalid(synthetic):
    atlas = Lookup.open(synthetic, group="vx")
    label, margin = atlas.classify(np.array([0.0, np.nan, 0.0]), np.array([0.0, 0.0, 0.0]),
                                   vx=np.array([20.0, 20.0, np.nan]))
    assert label.tolist() == [Label.STABLE, Label.INVALID, Label.INVALID]
    assert np.isnan(margin[1:]).all()
    assert atlas.classify(0.0, float("nan"), vx=20.0).label is Label.INVALID


def test_out_of_range_choices(synthetic):
    atlas = Lookup.open(synthetic, group="vx")
    with pytest.raises(OutOfRange, match=r"vx = 45 is outside \[10, 40\]"):
        atlas.classify(0.0, 0.0, vx=np.array([20.0, 45.0]))
    with pytest.raises(OutOfRange, match="beta_r = 0.6"):
        atlas.classify(0.6, 0.0, vx=20.0)
    with pytest.raises(OutOfRange, match="delta = 0.01 must equal 0"):
        atlas.classify(0.0, 0.0, vx=20.0, delta=0.01)
    label, margin = atlas.classify(np.array([0.0, 0.6]), 0.0, vx=np.array([20.0, 5.0]),
                                   out_of_range="nan")
    assert label.tolist() == [Label.STABLE, Label.INVALID] and np.isnan(margin[1])
    clipped = atlas.classify(-0.7, 0.2, vx=5.0, out_of_range="clip")
    assert clipped == atlas.classify(-0.5, 0.2, vx=10.0)
    # r is never clamped: beyond the window the margin keeps falling.
    assert atlas.classify(0.0, 2.0, vx=20.0, out_of_range="clip").margin < \
        atlas.classify(0.0, 1.5, vx=20.0).margin
    # values within the tolerance of an axis end count as on it
    assert atlas.classify(0.5 + 1e-9, 0.0, vx=40.0 + 1e-9).label is Label.NO_STABLE_REGION


def test_sweep_choice(synthetic):
    atlas = Lookup.open(synthetic)
    assert atlas.groups == ("vx", "slip", "full")
    lo, hi = surfaces(0.1, 0.0, 17.0, 0.0, 0.0, 0.0)
    # only vx given: the "vx" sweep (others fixed at their values there)
    assert atlas.classify(0.1, 0.0, vx=17.0).margin == pytest.approx(min(-lo, hi), abs=1e-12)
    # a tied slip pair: the "slip" sweep; an untied pair only fits "full"
    lo, hi = surfaces(0.1, 0.0, 25.0, 0.05, 0.05, 0.0)
    assert atlas.classify(0.1, 0.0, slip_f=0.05, slip_r=0.05).margin == pytest.approx(
        min(-lo, hi), abs=1e-12)
    # the untied pair lies in "full" with the omitted axes at the nominal point (δ = 0,
    # v_x = 25, ΔF = 0), not in "slip"; nothing given: the nominal point itself
    untied = atlas.classify(0.1, 0.0, slip_f=0.05, slip_r=0.02)
    lo, hi = surfaces(0.1, 0.0, 25.0, 0.05, 0.02, 0.0)
    assert untied.margin == pytest.approx(min(-lo, hi), abs=1e-12) and untied.sweep == "full"
    assert untied.nominal == ("delta", "vx", "load_shift")
    lo, hi = surfaces(0.1, 0.0, 25.0, 0.0, 0.0, 0.0)
    nothing = atlas.classify(0.1, 0.0)
    assert nothing.margin == pytest.approx(min(-lo, hi), abs=1e-12) and nothing.nominal == ("vx",)
    full = dict(delta=0.01, vx=20.0, slip_f=0.05, slip_r=0.02, load_shift=0.0)
    lo, hi = surfaces(0.1, **full)
    assert atlas.classify(0.1, 0.0, **full).margin == pytest.approx(min(-lo, hi), abs=1e-12)
    with pytest.raises(ValueError, match="delta is required"):
        atlas.classify(0.1, 0.0, group="full", vx=20.0)


def test_incomplete_and_foreign_files_are_refused(tmp_path):
    foreign = tmp_path / "foreign.h5"
    import h5py

    h5py.File(foreign, "w").close()
    with pytest.raises(store.AtlasError, match="not a pendjax atlas"):
        Lookup.open(foreign)
    with pytest.raises(store.AtlasError, match="no such file"):
        Lookup.open(tmp_path / "missing.h5")


def assert_imports(statement: str, absent: str) -> None:
    """Run `statement` in a fresh Python and check that it did not load the module `absent`."""
    code = f"import sys; {statement}; assert {absent!r} not in sys.modules, '{absent} was imported'"
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr


@pytest.mark.parametrize("module", ["pendjax.lookup", "pendjax.atlas.lookup", "pendjax.atlas.interp",
                                    "pendjax.atlas.rule", "pendjax.atlas.layout",
                                    "pendjax.atlas.answers", "pendjax.atlas.choice",
                                    "pendjax.atlas.scalar", "pendjax.atlas.store"])
def test_numpy_readers_import_without_jax(module):
    # the packages re-export lazily, so the numpy path (lookup, interp, store) never imports JAX
    assert_imports(f"import {module}", "jax")


def test_package_names_of_the_numpy_classifier_import_without_jax():
    assert_imports("from pendjax.atlas import AtlasError, Label, Lookup, OutOfRange", "jax")


def test_atlas_read_side_does_not_import_the_short_name():
    # no upward import: the atlas modules import each other, never `pendjax.lookup`
    assert_imports("import pendjax.atlas.query, pendjax.cli", "pendjax.lookup")


def test_pendjax_lookup_re_exports_the_atlas_lookup_and_the_conventions_label():
    import pendjax.atlas
    import pendjax.lookup
    from pendjax import conventions

    assert pendjax.lookup.__all__ == lookup_module.__all__
    for name in lookup_module.__all__:
        assert getattr(pendjax.lookup, name) is getattr(lookup_module, name)
    assert pendjax.lookup.Label is pendjax.atlas.Label is conventions.Label
