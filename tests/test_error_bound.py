"""The error bound of the classifier's margin (`pendjax.atlas.bound`; `Classification.error`,
`confident`): on atlases whose surfaces are known analytically (curved along a condition axis, a
cross term between two, a sine along β_r), no confident answer is mislabelled and the stored
bound covers the true error of the interpolated margin at random off-node queries; the estimator
against hand-made surfaces of known curvature; all paths agree; an atlas older than version 5
opens with every answer flagged."""

import h5py
import numpy as np
import pytest

from pendjax.atlas import bound
from pendjax.atlas.store import integrity
from pendjax.atlas.lookup import Label, Lookup
from pendjax.cli import main
from pendjax.conventions import Outcome
from helpers import TINY, write_atlas, write_synthetic

DR = 0.1
"""The r step of `CURVED_SPEC`'s grid (rad/s)."""

CURVED_SPEC = TINY[: TINY.index("[grid]")] + """
[grid]
beta_r = { start = -0.5, stop = 0.5, num = 9 }
r = { start = -3.5, stop = 3.5, num = 71 }
[numerics]
critical = false
[sweep.vx]
vx = [10.0, 14.0, 19.0, 25.0, 32.0, 40.0]
[sweep.plane]
delta = [-0.04, -0.01, 0.02, 0.04]
slip_f = [-0.1, -0.05, 0.0, 0.05, 0.1]
"""
"""Two sweeps: `vx` alone (non-uniform), and the (δ, s_f) plane (δ non-uniform)."""


def curved(beta_r, delta, vx, slip_f):
    """The true (r_lo, r_hi) in rad/s: r_lo curved along v_x (0.01 (v_x − 25)²: linear
    interpolation misses it by up to 0.16 rad/s in the widest cell of the "vx" sweep, more than
    Δr) and a sine along β_r; r_hi a cross term 400 δ s_f (in the "plane" sweep the Kuhn
    simplices miss it by up to 0.15 rad/s, a leave-one-out along one axis not at all)."""
    lo = -2.9 + 0.01 * (vx - 25.0) ** 2 + 0.5 * np.sin(4.0 * beta_r)
    hi = 1.7 + 0.3 * beta_r + 400.0 * delta * slip_f
    return lo, hi


def curved_columns(c, beta_r, r):
    """The columns of `curved` (one interval each; grid labels consistent with them)."""
    lo, hi = curved(beta_r[None, :], c["delta"][:, None], c["vx"][:, None], c["slip_f"][:, None])
    inside = (r[None, None, :] >= lo[..., None]) & (r[None, None, :] <= hi[..., None])
    return {"interval_lo": lo[..., None], "interval_hi": hi[..., None],
            "exists": np.ones(c["vx"].size, np.int8),
            "labels": np.where(inside, 0, Outcome.DIVERGED).astype(np.int8)}


@pytest.fixture(scope="module")
def curved_atlas(tmp_path_factory):
    return write_atlas(tmp_path_factory.mktemp("bound") / "curved.h5", CURVED_SPEC, curved_columns)


def queries(meta, n: int, rng) -> dict:
    q = {"beta_r": rng.uniform(meta.beta_r[0], meta.beta_r[-1], n),
         "r": rng.uniform(*meta.r_window, n)}
    q.update({d: rng.uniform(a[0], a[-1], n) for d, a in zip(meta.varying, meta.axes)})
    return q


def truth(q):
    """(label, margin) of the analytic surfaces at queries `q` (rad/s)."""
    lo, hi = curved(q["beta_r"], q.get("delta", 0.0), q.get("vx", 25.0), q.get("slip_f", 0.0))
    margin = np.minimum(q["r"] - lo, hi - q["r"])
    return np.where(margin >= 0, Label.STABLE, Label.UNSTABLE_REGION_EXISTS), margin


@pytest.mark.parametrize("group", ["vx", "plane"])
def test_no_confident_mislabel_and_the_bound_covers_the_true_error(curved_atlas, group):
    """At random off-node queries no confident answer disagrees with the analytic truth, most
    answers are confident, and where the margin is finite the interpolation part of the bound
    (error − Δr: the stored edges here are exact) covers the true error of the margin."""
    lookup = Lookup.open(curved_atlas)
    meta = lookup.metas[group]
    q = queries(meta, 20000, np.random.default_rng(5))
    answer = lookup.classify(**q, group=group)
    label, margin = truth(q)
    assert answer.error.shape == answer.confident.shape == label.shape
    wrong = answer.label != label
    assert wrong.any()  # the interpolation does mislabel some states near the edges ...
    assert not np.any(wrong & answer.confident)  # ... never confidently
    assert answer.confident.mean() > 0.5
    assert np.all(answer.error >= DR)
    finite = np.isfinite(answer.margin)
    miss = np.abs(answer.margin - margin)[finite]
    assert miss.max() > 0.1  # more than Δr: a bound of the resolution alone would not do
    assert np.all(miss <= (answer.error - DR)[finite] + 1e-12)


def test_leave_one_out_of_a_known_curvature():
    """A surface quadratic along a uniform axis, r_hi = k x²: the leave-one-out residual k h²
    at every node (the ends take their neighbour's) is 4× the largest error k h²/4 of linear
    interpolation inside a cell, found here by dense sampling; a linear surface gives Δr only;
    a bilinear one c x y adds |D|/2 = c hx hy/2 at every node of its plane."""
    x, beta, h, k = np.linspace(0.0, 4.0, 5), np.linspace(-0.5, 0.5, 3), 1.0, 0.05
    hi = np.broadcast_to((k * x ** 2)[:, None, None], (5, 3, 1))
    lo = np.full_like(hi, -1.0)
    error = bound.node_error(lo, hi, [x, beta], 0.01)
    np.testing.assert_allclose(error, 0.01 + k * h ** 2, rtol=1e-12)
    dense = np.linspace(0.0, 4.0, 4001)
    worst = np.max(np.abs(np.interp(dense, x, k * x ** 2) - k * dense ** 2))
    np.testing.assert_allclose(worst, k * h ** 2 / 4, rtol=1e-5)
    linear = bound.node_error(lo, np.broadcast_to((0.3 * x)[:, None, None], (5, 3, 1)),
                              [x, beta], 0.01)
    np.testing.assert_allclose(linear, 0.01, rtol=1e-12)
    c, y = 0.2, np.linspace(0.0, 2.0, 3)
    bilinear = np.broadcast_to((c * x[:, None] * y[None, :])[:, :, None, None], (5, 3, 3, 1))
    error = bound.node_error(np.full_like(bilinear, -1.0), bilinear, [x, y, beta], 0.01)
    np.testing.assert_allclose(error, 0.01 + c * 1.0 * 1.0 / 2, rtol=1e-12)


def test_an_interval_that_vanishes_between_nodes_is_never_confidently_stable(tmp_path):
    """Where a column's interval is held by some vertices of a query's simplex only (the
    synthetic atlas has no stable equilibrium at v_x = 40, and no stable column above β_r = 0.3),
    the bound has nothing to measure: a STABLE answer there is flagged, however deep inside; the
    same states in cells whose vertices all hold the interval are confident."""
    lookup = Lookup.open(write_synthetic(tmp_path / "synthetic.h5"))
    rng = np.random.default_rng(2)
    vx, beta_r = rng.uniform(10.0, 40.0, 4000), rng.uniform(-0.5, 0.5, 4000)
    answer = lookup.classify(beta_r, np.zeros(4000), vx=vx, group="vx")  # r = 0: mid-interval
    partial = (vx > 30.0) | (beta_r > 0.25)
    stable = answer.label == Label.STABLE
    assert stable[partial].sum() > 100 and not answer.confident[partial & stable].any()
    assert answer.confident[~partial & (beta_r < 0.1)].all()


def test_all_paths_agree_on_error_and_confident(curved_atlas):
    """numpy batches, single queries (the scalar path) and JAX give the same errors and flags."""
    from pendjax.atlas.query import Atlas

    lookup, atlas = Lookup.open(curved_atlas), Atlas.open(curved_atlas)
    meta = lookup.metas["plane"]
    q = queries(meta, 300, np.random.default_rng(9))
    a = lookup.classify(**q, group="plane")
    b = atlas.classify(**q, group="plane")
    np.testing.assert_array_equal(np.asarray(b.confident), a.confident)
    np.testing.assert_allclose(np.asarray(b.error), a.error, rtol=1e-6)
    for i in range(0, 300, 23):
        one = lookup.classify(**{k: float(v[i]) for k, v in q.items()}, group="plane")
        assert one.error == a.error[i] and one.confident == a.confident[i]
        assert ("confident" if one.confident else "flagged") in repr(one)


def as_version_4(path) -> None:
    """Rewrite a version 5 atlas in place as version 4 wrote it: no `margin_error`."""
    with h5py.File(path, "r+") as f:
        f.attrs["format_version"] = 4
        for name in str(f.attrs["sweeps"]).split():
            del f[name]["margin_error"]
        integrity.seal(f)


def test_older_atlases_open_with_every_answer_flagged(tmp_path, capsys):
    """A version 4 file has no stored bound: the same labels and margins, error NaN and
    confident False everywhere, in the API, its repr and the CLI's text, JSON and CSV."""
    new = write_synthetic(tmp_path / "v5.h5")
    old = tmp_path / "v4.h5"
    old.write_bytes(new.read_bytes())
    as_version_4(old)
    q = {"beta_r": np.array([0.05, -0.2]), "r": np.array([0.2, -0.1]), "vx": np.array([22.0, 25.0])}
    a, b = Lookup.open(new).classify(**q), Lookup.open(old).classify(**q)
    np.testing.assert_array_equal(a.label, b.label)
    np.testing.assert_array_equal(a.margin, b.margin)
    assert a.confident.all() and np.isfinite(a.error).all()
    assert not b.confident.any() and np.isnan(b.error).all()
    errors = [Lookup.open(path).to_xarray("vx").margin_error.values for path in (new, old)]
    assert np.isfinite(errors[0]).all() and np.isnan(errors[1]).all()
    one = Lookup.open(old).classify(0.05, 0.2, vx=22.0)
    assert one.label is Label.STABLE and not one.confident and np.isnan(one.error)
    assert "no error bound, flagged" in repr(one)
    assert main(["atlas", "query", str(old), "--beta-r", "0.05", "--r", "0.2", "--vx", "22"]) == 0
    assert "STABLE margin" in (text := capsys.readouterr().out) and "flagged" in text
    assert main(["atlas", "query", str(old), "--beta-r", "0.05", "--r", "0.2", "--vx", "22",
                 "--json"]) == 0
    assert '"error": null' in (text := capsys.readouterr().out) and '"confident": false' in text
    samples = tmp_path / "samples.csv"
    samples.write_text("beta_r,r,vx\n0.05,0.2,22\n")
    assert main(["atlas", "query", str(old), "--csv", str(samples)]) == 0
    header, row = capsys.readouterr().out.splitlines()
    values = dict(zip(header.split(","), row.split(",")))
    assert values["label"] == "STABLE" and values["error"] == "nan" and values["confident"] == "false"
