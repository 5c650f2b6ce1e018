"""`classify_robust`: "stable for every value of the sweep's parameter axes" (pendjax.atlas.robust),
against the classifier at every parameter node (at the nodes of the other axes) and against the
exact worst case (`worst_case`) between them, on synthetic atlases of two parameter axes."""

import json

import numpy as np
import pytest

from pendjax import cli
from pendjax.atlas import report, robust, store
from pendjax.atlas.lookup import Label, Lookup
from pendjax.atlas.query import Atlas

from atlas_files import TWO_PARAMETERS, write_fake, write_fake_sensitivity

MU, LF, VX = (0.5, 0.7, 1.0), (1.0, 1.2), (20.0, 30.0)
STABLE = int(Label.STABLE)


@pytest.fixture(scope="module", params=[False, True], ids=["random", "smooth"])
def atlas(request, tmp_path_factory):
    path = tmp_path_factory.mktemp("robust") / ("smooth.h5" if request.param else "random.h5")
    write_fake_sensitivity(path, TWO_PARAMETERS, smooth=request.param)
    return Lookup.open(path)


def _nodes(atlas):
    meta = atlas.metas["two"]
    r = np.linspace(*meta.r_window, 4 * meta.n_r - 3)  # the grid's r and three between each
    b, vx, rr = np.meshgrid(meta.beta_r, VX, r, indexing="ij")
    return b, vx, rr


def test_at_the_nodes_robust_is_stable_at_every_parameter_node(atlas):
    """Containment (the robust set inside each sampled node's stable set), and where every
    parameter node holds the same intervals (the smooth atlas) equality with the intersection of
    their stable sets: at the nodes of the other axes the interpolant is then linear in the
    parameters between their nodes, so that intersection is its worst case."""
    b, vx, r = _nodes(atlas)
    robust_label = atlas.classify_robust(b, r, vx=vx).label
    every = np.ones(b.shape, bool)
    for mu in MU:
        for lf in LF:
            label = atlas.classify(b, r, vx=vx, params={"tires.rear.mu": mu, "vehicle.lf": lf}).label
            assert np.all(label[robust_label == STABLE] == STABLE)
            every &= label == STABLE
    assert np.all(every[robust_label == STABLE])
    if atlas.path.name == "smooth.h5":  # every node holds both intervals
        np.testing.assert_array_equal(robust_label == STABLE, every)
        assert every.mean() > 0.3


def test_between_the_nodes_robust_stable_is_stable_in_the_exact_worst_case(atlas):
    rng = np.random.default_rng(5)
    n = 80
    b, r, vx, lf = (rng.uniform(-0.5, 0.5, n), rng.uniform(-1.5, 1.5, n),
                    rng.uniform(20, 30, n), rng.uniform(1.0, 1.2, n))
    rob = atlas.classify_robust(b, r, vx=vx)
    worst = atlas.worst_case(b, r, vx=vx, params={"vehicle.lf": lf},
                             over={"tires.rear.mu": (0.5, 1.0)})
    sure = rob.confident & (rob.label == STABLE)  # the guarantee: a confident STABLE answer
    assert np.all(worst.label[sure] == STABLE)
    assert np.all(worst.margin[sure] >= rob.margin[sure] - 1e-12)
    assert atlas.path.name == "random.h5" or sure.sum() >= 10
    # and on these atlases every robust STABLE answer is STABLE in the worst case
    assert np.all(worst.label[rob.label == STABLE] == STABLE)


def test_the_robust_sweep_has_no_parameter_axis_and_jax_agrees(atlas):
    collapsed, _ = robust.robust_sweep(atlas.metas["two"], atlas._data["two"])
    assert collapsed.varying == ("vx",) and collapsed.names == atlas.metas["two"].names[:5]
    one = atlas.classify_robust(0.1, 0.2, vx=25.0)
    assert isinstance(one.label, Label) and one.sweep == "two"
    again = Atlas.open(atlas.path).classify_robust(0.1, 0.2, vx=25.0)
    np.testing.assert_equal((again.label, again.margin, again.confident),
                            (one.label, one.margin, one.confident))
    with pytest.raises(TypeError, match="params"):
        atlas.classify_robust(0.1, 0.2, vx=25.0, params={"tires.rear.mu": 0.6})


def test_an_atlas_without_parameter_axes_has_no_robust_answer(tmp_path):
    path = tmp_path / "tiny.h5"
    write_fake(path)
    with pytest.raises(ValueError, match="no sweep with a varying parameter axis"):
        Lookup.open(path).classify_robust(0.0, 0.1)
    with store.open_atlas(path) as f:
        assert "robust over" not in report.describe(f)
        assert all(report.sweep_json(f[name])["robust"] is None for name in f.sweeps)


def test_atlas_info_shows_the_robust_answer(atlas):
    with store.open_atlas(atlas.path) as f:
        text = report.describe(f)
        about = report.sweep_json(f["two"])["robust"]
    line = next(t for t in text.splitlines() if "robust over" in t)
    assert "tires.rear.mu [0.5, 1], vehicle.lf [1, 1.2]" in line
    assert about["over"] == {"tires.rear.mu": [0.5, 1.0], "vehicle.lf": [1.0, 1.2]}
    meta = atlas.metas["two"]
    b, vx, r = np.meshgrid(meta.beta_r, VX, np.linspace(*meta.r_window, meta.n_r), indexing="ij")
    count = (atlas.classify_robust(b, r, vx=vx).label == STABLE).sum()
    assert about["robust_points"] == count <= about["least_points"]
    assert f"{count} (beta_r, r) grid points stable for every value" in line


def test_the_cli_queries_the_robust_answer_and_the_worst_case(atlas, capsys):
    query = ["atlas", "query", str(atlas.path), "--beta-r", "0.1", "--r", "0.2", "--vx", "25",
             "--json"]
    assert cli.main([*query, "--robust"]) == 0
    robust_answer = json.loads(capsys.readouterr().out)
    expected = atlas.classify_robust(0.1, 0.2, vx=25.0)
    assert robust_answer["label"] == expected.label.name and robust_answer["sweep"] == "two"
    assert cli.main([*query, "--param", "vehicle.lf=1.1", "--worst", "tires.rear.mu=0.6:0.9"]) == 0
    worst_answer = json.loads(capsys.readouterr().out)
    expected = atlas.worst_case(0.1, 0.2, vx=25.0, params={"vehicle.lf": 1.1},
                                over={"tires.rear.mu": (0.6, 0.9)})
    assert worst_answer["label"] == expected.label.name
    assert worst_answer["condition"]["tires.rear.mu"] == expected.at["tires.rear.mu"]
    assert cli.main([*query, "--robust", "--param", "vehicle.lf=1.1"]) == 2
    assert "drop --param" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli.main([*query, "--worst", "tires.rear.mu=0.9:0.6"])
    assert "expected AXIS=LO:HI" in capsys.readouterr().err
