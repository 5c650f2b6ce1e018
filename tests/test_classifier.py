"""The JAX classifier (`pendjax.atlas.query.Atlas`): it agrees with the numpy path, its margin's
gradient matches finite differences, it reproduces the stored labels of a built atlas at the
atlas's own nodes, and `pendjax atlas query` round-trips a CSV."""

import csv
import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import pendjax as pj
from pendjax.atlas import store
from pendjax.atlas.spec import parse_spec
from pendjax.atlas import query
from pendjax.atlas.query import Atlas
from pendjax.cli import main
from pendjax.atlas.lookup import Label, Lookup
from pendjax.conventions import Outcome
from helpers import random_full_queries, surfaces, write_random, write_synthetic

ROOT = pathlib.Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    return write_synthetic(tmp_path_factory.mktemp("atlas") / "synthetic.h5")


@pytest.fixture(scope="module")
def atlas(synthetic):
    """One `Atlas` for the module, so its compiled kernels are shared between tests."""
    return Atlas.open(synthetic)


def mixed_queries(rng, n):
    """Queries of the "full" sweep over its whole range, with NaNs and a few outside it."""
    q = random_full_queries(rng, n)
    q["beta_r"] = rng.uniform(-0.55, 0.55, n)
    q["vx"][::17] = np.nan
    return q


def test_jax_and_numpy_paths_agree(synthetic, atlas):
    q = mixed_queries(np.random.default_rng(3), 3000)
    assert 3000 > query.CHUNK and 3000 % query.CHUNK  # the chunked path, its last chunk overlapping
    a, b = Lookup.open(synthetic).classify(**q, out_of_range="nan"), \
        atlas.classify(**q, out_of_range="nan")
    np.testing.assert_array_equal(np.asarray(b.label), a.label)
    np.testing.assert_allclose(np.asarray(b.margin), a.margin, rtol=1e-13, atol=1e-14)
    for code in (Label.INVALID, Label.STABLE, Label.UNSTABLE_REGION_EXISTS):
        assert np.any(a.label == code)
    assert np.any(a.margin == -np.inf)


@pytest.mark.parametrize("group", ["slip", "full"])
def test_jax_margins_and_errors_are_the_numpy_bits_on_two_node_axes(synthetic, atlas, group):
    """On a sweep whose varying axes have two nodes (one cell: the width of every query's cell
    the same number, which XLA would divide by as a reciprocal, one rounding off) and on the
    five-axis sweep, JAX gives numpy's margins and error bounds bit for bit (x64)."""
    meta = Lookup.open(synthetic).metas[group]
    rng = np.random.default_rng(12)
    n = query.CHUNK + 77
    q = {"beta_r": rng.uniform(-0.5, 0.25, n), "r": rng.uniform(-1.5, 1.5, n)}
    q.update({d: rng.uniform(a[0], a[-1], n) for d, a in zip(meta.varying, meta.axes)})
    assert group == "full" or {len(a) for a in meta.axes} == {2}
    a = Lookup.open(synthetic).classify(**q, group=group)
    b = atlas.classify(**{k: jnp.asarray(v) for k, v in q.items()}, group=group)
    assert np.isfinite(a.margin).sum() > n // 2
    for x, y in ((b.margin, a.margin), (b.error, a.error)):
        assert np.asarray(x).tobytes() == np.asarray(y).tobytes()


def test_jax_and_numpy_paths_agree_on_random_intervals(tmp_path):
    """On an atlas of 0–2 random intervals per column (nonlinear surfaces, UNDECIDED points),
    over every sweep: the same labels, margins to 1e-12 rad/s, the same UNDECIDED shares, for
    a batch larger than a chunk and for a single query."""
    path = write_random(tmp_path / "random.h5")
    lookup, atlas = Lookup.open(path), Atlas.open(path)
    rng = np.random.default_rng(8)
    for name, meta in lookup.metas.items():
        n = 2 * query.CHUNK + 123
        q = {"beta_r": rng.uniform(meta.beta_r[0], meta.beta_r[-1], n),
             "r": rng.uniform(*meta.r_window, n)}
        q.update({d: rng.uniform(a[0], a[-1], n) for d, a in zip(meta.varying, meta.axes)})
        a = lookup.assess(**q, group=name)
        for b in (atlas.assess(**q, group=name),
                  atlas.assess(**{k: v[:1] for k, v in q.items()}, group=name)):
            m = b.label.shape[0]
            np.testing.assert_array_equal(np.asarray(b.label), a.label[:m])
            np.testing.assert_allclose(np.asarray(b.margin), a.margin[:m], rtol=0, atol=1e-12)
            np.testing.assert_allclose(np.asarray(b.undecided), a.undecided[:m], rtol=0, atol=1e-15)
        assert len(set(a.label.tolist())) >= 3  # several labels, UNDECIDED among them somewhere


def test_margin_sign_agrees_with_label(atlas):
    q = mixed_queries(np.random.default_rng(4), 2000)
    label, margin = (np.asarray(x) for x in atlas.classify(**q, out_of_range="nan"))
    valid = label != Label.INVALID
    assert np.all((margin[valid] >= 0) == (label[valid] == Label.STABLE))
    assert np.all(np.isnan(margin[~valid]))


def test_margin_gradient_matches_finite_differences(atlas):
    point = dict(beta_r=0.07, r=0.3, vx=21.0)

    def margin(x):
        return atlas.classify(x[0], x[1], vx=x[2], group="vx").margin

    x = jnp.array(list(point.values()))
    grad = jax.grad(margin)(x)
    h = 1e-6
    fd = [(margin(x + h * e) - margin(x - h * e)) / (2 * h) for e in jnp.eye(3)]
    np.testing.assert_allclose(grad, fd, rtol=1e-6)
    # independently: the nearer surface is r_hi here, linear in every argument
    lo, hi = surfaces(point["beta_r"], 0.0, point["vx"], 0.0, 0.0, 0.0)
    assert hi - point["r"] < point["r"] - lo
    np.testing.assert_allclose(grad, [-0.3, -1.0, -0.01], rtol=1e-9)


def test_jit_and_vmap(synthetic, atlas):
    fn = jax.jit(lambda at, b, r, vx: at.classify(b, r, vx=vx, group="vx"))
    b = jnp.linspace(-0.4, 0.2, 7)
    out = fn(atlas, b, 0.1, 22.0)
    ref = Lookup.open(synthetic).classify(np.asarray(b), 0.1, vx=22.0, group="vx")
    np.testing.assert_array_equal(np.asarray(out.label), ref.label)
    one = jax.vmap(lambda bb: atlas.classify(bb, 0.1, vx=22.0, group="vx").margin)(b)
    np.testing.assert_allclose(one, ref.margin, rtol=1e-13)
    with pytest.raises(Exception, match="outside the axes of sweep 'vx'"):
        jax.block_until_ready(fn(atlas, b, 0.1, 45.0))
    with pytest.raises(ValueError, match="pass group="):
        jax.jit(lambda r: atlas.classify(0.0, r, vx=22.0).margin)(0.1)


def test_out_of_range_is_reported_not_extrapolated(synthetic):
    atlas = Atlas.open(synthetic, group="vx")
    with pytest.raises(ValueError, match=r"vx = 45 is outside \[10, 40\]"):
        atlas.classify(0.0, 0.0, vx=45.0)
    label, margin = atlas.classify(jnp.array([0.0, 0.0]), 0.0, vx=jnp.array([20.0, 45.0]),
                                   out_of_range="nan")
    assert label.tolist() == [Label.STABLE, Label.INVALID] and np.isnan(margin[1])


def test_refuses_incomplete_file(tmp_path, synthetic):
    part = tmp_path / "x.h5.part"
    part.write_bytes(synthetic.read_bytes())
    import h5py

    with h5py.File(part, "r+") as f:
        f.attrs["complete"] = np.int8(0)
    with pytest.raises(store.AtlasError, match="incomplete atlas"):
        Atlas.open(part)


def test_cli_csv_round_trip(tmp_path, synthetic, capsys):
    rng = np.random.default_rng(5)
    n = 50
    q = {"beta_r": rng.uniform(-0.5, 0.5, n), "r": rng.uniform(-1.5, 1.5, n),
         "vx": rng.uniform(10, 40, n)}
    samples, result = tmp_path / "samples.csv", tmp_path / "labels.csv"
    with open(samples, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(list(q))
        w.writerows(zip(*(map(repr, v.tolist()) for v in q.values())))
    assert main(["atlas", "query", str(synthetic), "--csv", str(samples), "--out", str(result),
                 "--group", "vx"]) == 0
    with open(result, newline="") as f:
        rows = list(csv.DictReader(f))
    ref = Lookup.open(synthetic).classify(**q, group="vx")
    assert [r["label"] for r in rows] == [Label(x).name for x in ref.label]
    np.testing.assert_array_equal([float(r["margin"]) for r in rows], ref.margin)
    np.testing.assert_array_equal([float(r["vx"]) for r in rows], q["vx"])


def test_cli_single_query_and_degrees(synthetic, capsys):
    assert main(["atlas", "query", str(synthetic), "--beta-r", "0.1", "--r", "0.2", "--vx", "17"]) == 0
    lo, hi = surfaces(0.1, 0.0, 17.0, 0.0, 0.0, 0.0)
    assert capsys.readouterr().out.split()[:3] == ["STABLE", "margin", f"{min(0.2 - lo, hi - 0.2):+.6g}"]
    deg = lambda x: float(np.degrees(x))
    assert main(["atlas", "query", str(synthetic), "--beta-r", repr(deg(0.1)), "--r", repr(deg(0.2)),
                 "--vx", "17", "--deg"]) == 0
    assert capsys.readouterr().out.split()[2] == f"{min(0.2 - lo, hi - 0.2):+.6g}"
    # 5.7 given without --deg is read as rad: outside the window, an error, not a guess
    assert main(["atlas", "query", str(synthetic), "--beta-r", "5.7", "--r", "0", "--vx", "17"]) == 2
    assert "beta_r = 5.7 is outside" in capsys.readouterr().err


# -- a built atlas (atlas/tiny.toml on a 16 x 16 grid): the classifier at the atlas's nodes-------------------------------------


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    if not hasattr(pj, "stable_region"):
        pytest.skip("pj.stable_region (the region engine) is not available yet")
    from pendjax.atlas import build_atlas

    text = (ROOT / "atlas" / "tiny.toml").read_text()
    text = text.replace("num = 32", "num = 16").replace("critical = true", "critical = false")
    out = tmp_path_factory.mktemp("tiny") / "tiny.h5"
    build_atlas(parse_spec(text), out, progress=False)
    return out


def node_labels(sweep):
    """Per condition, the classifier label derived from the stored `labels` grid, and a mask of
    the (β_r) columns where r_lo/r_hi describe it exactly (one interval, nothing undecided)."""
    labels = sweep.read("labels").reshape(sweep.size, *sweep.read("labels").shape[-2:])
    exists = sweep.read("exists").reshape(-1).astype(bool)
    multi = sweep.read("multi_interval").reshape(sweep.size, -1).astype(bool)
    derived = np.where(labels >= 0, Label.STABLE,
                       np.where(exists[:, None, None], Label.UNSTABLE_REGION_EXISTS,
                                Label.NO_STABLE_REGION))
    exact = ~multi & ~np.any(labels == Outcome.UNDECIDED, axis=-1)
    return derived, exact


def test_grid_nodes_reproduce_stored_labels(tiny):
    atlas = Atlas.open(tiny)
    with store.open_atlas(tiny) as f:
        for name in f.sweeps:
            s = f[name]
            derived, exact = node_labels(s)
            beta_r, r = s.axis("beta_r"), s.axis("r")
            idx = np.unravel_index(np.arange(s.size), s.shape)
            cond = {d: s.axis(d)[i] for d, i in zip(s.dims, idx)}
            cond.update({f: cond[lead] for f, lead in s.ties.items()})
            B, R = np.meshgrid(beta_r, r, indexing="ij")
            out = atlas.classify(B[None], R[None], group=name,
                                 **{k: v[:, None, None] for k, v in cond.items()})
            label = np.asarray(out.label)
            assert exact.mean() > 0.5
            np.testing.assert_array_equal(label[exact], derived[exact])
            assert np.all((np.asarray(out.margin) >= 0) == (label == Label.STABLE))
