"""`worst_case`: the classifier's worst answer over an interval of one axis, exact for its
interpolant (pendjax.atlas.worst), against dense sampling of the interval on synthetic atlases with
two parameter axes (random surfaces, and smooth ones whose answers are mostly confident)."""

import numpy as np
import pytest

from pendjax.atlas import interp, rule
from pendjax.atlas.lookup import Label, Lookup, OutOfRange
from pendjax.atlas.query import Atlas

from atlas_files import TWO_PARAMETERS, TWO_SWEEPS, write_fake_sensitivity

DENSE = 20001


@pytest.fixture(scope="module", params=[False, True], ids=["random", "smooth"])
def atlas(request, tmp_path_factory):
    path = tmp_path_factory.mktemp("worst") / "two.h5"
    write_fake_sensitivity(path, TWO_PARAMETERS, smooth=request.param)
    return Lookup.open(path)


def _queries(n, seed):
    rng = np.random.default_rng(seed)
    return (rng.uniform(-0.5, 0.5, n), rng.uniform(-1.5, 1.5, n), rng.uniform(20, 30, n),
            rng.uniform(0.5, 1.0, n), rng.uniform(1.0, 1.2, n))


def _rank(label, margin):
    """The order of `worst_case`: NaN margins 0, other labels not STABLE 1, STABLE 2."""
    return np.where(np.isnan(margin), 0, np.where(label == int(Label.STABLE), 2, 1))


@pytest.mark.parametrize("path, interval, other", [
    ("tires.rear.mu", (0.55, 0.95), "vehicle.lf"), ("tires.rear.mu", (0.5, 1.0), "vehicle.lf"),
    ("vehicle.lf", (1.03, 1.2), "tires.rear.mu"), ("vx", (21.0, 29.0), "tires.rear.mu")])
def test_no_dense_sample_is_worse_than_the_worst_case_and_it_is_attained(atlas, path, interval,
                                                                         other):
    b, r, vx, mu, lf = _queries(40, 1)
    values = {"vx": vx, "tires.rear.mu": mu, "vehicle.lf": lf}
    cond = {k: v for k, v in values.items() if k != path}
    worst = atlas.worst_case(b, r, over={path: interval}, vx=cond.pop("vx", None), params=cond,
                             group="two")
    at = worst.at[path]
    assert np.all((at >= interval[0]) & (at <= interval[1]))
    given = {k: v for k, v in values.items() if k != path}
    again = atlas.classify(b, r, group="two", vx=given.pop("vx", at),
                           params={**given, **({} if path == "vx" else {path: at})})
    np.testing.assert_array_equal(again.label, worst.label)  # attained, bit for bit
    np.testing.assert_array_equal(again.margin, worst.margin)
    grid = np.linspace(*interval, DENSE)
    meta, data = atlas.metas["two"], atlas._data["two"]
    dense = {k: v[:, None] for k, v in values.items() if k != path}
    label, margin, _, _, confident, _ = interp.evaluate(rule.NUMPY, meta, data, b[:, None],
                                                        r[:, None], {**dense, path: grid})
    rank, low = _rank(label, margin), _rank(worst.label, worst.margin)
    assert np.all(low <= rank.min(1))
    same = (rank.min(1) == low) & (low > 0)
    lowest = np.where(rank == low[:, None], margin, np.inf).min(1)
    assert np.all(lowest[same] >= worst.margin[same] - 1e-12), (lowest - worst.margin)[same]
    everywhere = (confident & (label == int(Label.STABLE))).all(1)
    robust = worst.confident & (worst.label == int(Label.STABLE))
    assert np.all(robust <= everywhere)  # confidently STABLE in the worst case: at every sample
    assert np.array_equal(low == 2, rank.min(1) == 2)  # STABLE throughout, or a sample says not


def test_the_worst_case_sees_what_the_nodes_of_the_parameter_axis_miss(tmp_path):
    """Off the nodes of the other axes the interpolant's edge lo(μ) bends where μ's fraction
    crosses theirs, between μ's nodes: a state inside the interval at every node of μ (what the
    intersection of the sampled regions says) can leave it there, and the worst case says so."""
    path = tmp_path / "smooth.h5"
    write_fake_sensitivity(path, TWO_PARAMETERS, smooth=True)
    atlas = Lookup.open(path)
    b, _, vx, _, lf = _queries(40, 2)
    r0 = -0.1  # inside interval 1 ([-0.3, 1.0]), nearer its lower edge
    nodes = np.array([atlas.classify(b, r0, vx=vx, params={"tires.rear.mu": m, "vehicle.lf": lf},
                                     group="two").margin for m in (0.5, 0.7, 1.0)])
    worst = atlas.worst_case(b, r0, vx=vx, params={"vehicle.lf": lf}, group="two",
                             over={"tires.rear.mu": (0.5, 1.0)})
    lo_nodes, lo_worst = r0 - nodes.min(0), r0 - worst.margin
    gap = lo_worst > lo_nodes + 1e-6
    assert gap.sum() >= 3, (lo_worst - lo_nodes)
    r = 0.5 * (lo_worst + lo_nodes)[gap]
    b, vx, lf = b[gap], vx[gap], lf[gap]
    for m in (0.5, 0.7, 1.0):
        at_node = atlas.classify(b, r, vx=vx, params={"tires.rear.mu": m, "vehicle.lf": lf},
                                 group="two")
        assert np.all(at_node.label == int(Label.STABLE))
    worst = atlas.worst_case(b, r, vx=vx, params={"vehicle.lf": lf}, group="two",
                             over={"tires.rear.mu": (0.5, 1.0)})
    assert np.all(worst.label != int(Label.STABLE)) and not worst.confident.any()
    assert np.all(atlas.classify_robust(b, r, vx=vx).label != int(Label.STABLE))  # the box's too
    between = atlas.classify(b, r, vx=vx, group="two",
                             params={"tires.rear.mu": worst.at["tires.rear.mu"], "vehicle.lf": lf})
    assert np.all(between.label != int(Label.STABLE))
    at = worst.at["tires.rear.mu"]
    assert np.all((at > 0.5) & (at < 1.0) & (at != 0.7))  # between the nodes


def test_one_query_of_python_numbers_gets_a_label_and_floats_and_jax_agrees(atlas):
    worst = atlas.worst_case(0.1, 0.2, vx=25.0, params={"vehicle.lf": 1.1},
                             over={"rear.mu": (0.6, 0.9)})
    assert isinstance(worst.label, Label) and isinstance(worst.margin, float)
    assert isinstance(worst.at["tires.rear.mu"], float) and isinstance(worst.confident, bool)
    assert "at tires.rear.mu = " in repr(worst) and worst.sweep == "two"
    assert worst.condition["tires.rear.mu"] == pytest.approx(worst.at["tires.rear.mu"])
    jax_atlas = Atlas.open(atlas.path)
    again = jax_atlas.worst_case(0.1, 0.2, vx=25.0, params={"vehicle.lf": 1.1},
                                 over={"rear.mu": (0.6, 0.9)})
    np.testing.assert_equal((again.label, again.margin, again.at), (worst.label, worst.margin, worst.at))


@pytest.mark.parametrize("over, params, error, message", [
    ({"tires.rear.mu": (0.6, 0.9), "vehicle.lf": (1.0, 1.1)}, {}, ValueError, "for one axis"),
    ({"tires.rear.mu": 0.6}, {"vehicle.lf": 1.1}, ValueError, r"needs an interval \(lo, hi\)"),
    ({"tires.rear.mu": (0.9, 0.6)}, {"vehicle.lf": 1.1}, ValueError, "lo <= hi"),
    ({"tires.rear.mu": (0.4, 0.9)}, {"vehicle.lf": 1.1}, OutOfRange, r"\(0\.4, 0\.9\) is outside"),
    ({"delta": (0.0, 0.1)}, {"vehicle.lf": 1.1, "tires.rear.mu": 0.6}, ValueError,
     "'delta' is not an axis that"),
    ({"tires.rear.mu": (0.6, 0.9)}, {"vehicle.lf": 1.1, "tires.rear.mu": 0.6}, ValueError,
     "both in over and as a value")])
def test_a_bad_interval_is_refused_naming_it(atlas, over, params, error, message):
    with pytest.raises(error, match=message):
        atlas.worst_case(0.1, 0.2, vx=25.0, params=params, over=over, group="two")


def test_clip_clamps_the_interval_onto_the_axis(atlas):
    wide = atlas.worst_case(0.1, 0.2, vx=25.0, params={"vehicle.lf": 1.1}, group="two",
                            over={"tires.rear.mu": (0.2, 1.5)}, out_of_range="clip")
    axis = atlas.worst_case(0.1, 0.2, vx=25.0, params={"vehicle.lf": 1.1}, group="two",
                            over={"tires.rear.mu": (0.5, 1.0)})
    np.testing.assert_equal((wide.label, wide.margin, wide.at), (axis.label, axis.margin, axis.at))


def test_without_a_group_the_worst_case_is_taken_in_a_sweep_that_varies_its_axis(tmp_path):
    """An atlas whose fewest-axes sweep does not vary `over`'s axis (δ alone, then v_x alone): the
    worst case over v_x is the v_x sweep's, not a refusal from the δ sweep; an axis no sweep
    varies is refused, naming it."""
    path = tmp_path / "two_sweeps.h5"
    write_fake_sensitivity(path, TWO_SWEEPS)
    lookup = Lookup.open(path)
    b, r = np.array([0.05, -0.2, 0.3]), np.array([0.2, 0.5, -1.0])
    chosen = lookup.worst_case(b, r, over={"vx": (21.0, 29.0)})
    given = lookup.worst_case(b, r, over={"vx": (21.0, 29.0)}, group="vx")
    np.testing.assert_array_equal(chosen.label, given.label)
    np.testing.assert_array_equal(chosen.margin, given.margin)
    np.testing.assert_array_equal(chosen.at["vx"], given.at["vx"])
    with pytest.raises(ValueError, match="no sweep of this atlas varies 'tires.rear.mu'"):
        lookup.worst_case(b, r, over={"tires.rear.mu": (0.5, 1.0)})
