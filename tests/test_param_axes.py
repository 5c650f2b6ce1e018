"""Parameter axes: a model parameter swept in an atlas spec, built with traced leaves, stored with
its unit and long name, read by xarray, plotted and queried like a condition."""

import dataclasses
import json
import pathlib

import h5py
import numpy as np
import pytest

import pendjax as pj
from pendjax import cli
from pendjax.atlas import build as atlas_build
from pendjax.atlas import paxes, store
from pendjax.atlas.errors import SpecError
from pendjax.atlas.lookup import Lookup
from pendjax.atlas.plot import plot_sweep
from pendjax.atlas.query import Atlas
from pendjax.atlas.spec import parse_spec
from pendjax.conventions import CONDITION_NAMES
from pendjax.parampath import set_parameter

from atlas_files import as_older, write_fake, write_fake_sensitivity
from helpers import compiled

TINY = (pathlib.Path(__file__).resolve().parents[1] / "atlas" / "tiny.toml").read_text()
HEAD = TINY[: TINY.index("[sweep.")].replace("num = 32", "num = 12")
"""atlas/tiny.toml's car, tires and numerics (chunks of 2), on a 12 x 12 grid, no sweep."""

MU = HEAD + """
[sweep.mu]
"tires.rear.mu" = [0.6, 0.8, 1.0]

[sweep.road]
tires.rear.mu = [0.7, 0.9]
"tires.front.mu" = "tires.rear.mu"
"""


@pytest.fixture(scope="module")
def mu_atlas(tmp_path_factory):
    path = tmp_path_factory.mktemp("paxes") / "mu.h5"
    atlas_build.build_atlas(parse_spec(MU), path, progress=False)
    return path


# -- the spec -----------------------------------------------------------------------------------


def test_a_sweep_reads_quoted_and_dotted_parameter_paths_and_ties():
    spec = parse_spec(MU)
    mu, road = spec.sweeps
    assert mu.paths == ("tires.rear.mu",) and mu.dims[0] == "tires.rear.mu"
    assert mu.dims[1:] == ("delta", "vx", "slip_f", "slip_r", "load_shift")
    np.testing.assert_array_equal(mu.values["tires.rear.mu"], [0.6, 0.8, 1.0])
    assert road.paths == ("tires.rear.mu", "tires.front.mu")
    assert dict(road.ties) == {"tires.front.mu": "tires.rear.mu"}
    assert road.dims[0] == "tires.rear.mu" and "tires.front.mu" not in road.dims
    assert road.parameters([1]) == {"tires.rear.mu": [0.9], "tires.front.mu": [0.9]}
    alias = parse_spec(HEAD + '[sweep.s]\n"rear.mu" = [0.5, 0.9]\n')
    assert alias.sweeps[0].paths == ("tires.rear.mu",)  # the attribute path, stored canonical


@pytest.mark.parametrize("sweep,message", [
    ('"tires.rear.nu" = [0.5, 0.9]', r"sweep\.s\.tires\.rear\.nu: unknown model parameter "
     r"'tires\.rear\.nu'.*tires\.rear\.mu"),
    ('"tires.rear.mu" = [-0.5, 0.9]', r"sweep\.s\.tires\.rear\.mu: rear tire: friction "
     r"coefficient \(mu\) must be .*got -0\.5"),
    ('"tires.rear.mu" = [0.9, 0.5]', r"sweep\.s\.tires\.rear\.mu: axis must be strictly increasing"),
    ('"tires.front.mu" = "tires.rear.mu"', r"sweep\.s\.tires\.front\.mu: a parameter axis may be "
     r"tied only to another parameter axis"),
    ('mu = [0.5]', r"unknown key 'sweep\.s\.mu'.*model parameter path such as \"tires\.rear\.mu\""),
    ('"tires.rear.mu" = [0.5, 0.9]\n[sweep.s.refine]\naxes = ["delta"]\ntolerance = 0.1\n'
     'max_nodes = 1', r"sweep\.s\.refine: an adaptive sweep cannot have parameter axes"),
])
def test_bad_parameter_axes_are_refused_naming_the_key(sweep, message):
    with pytest.raises(SpecError, match=message):
        parse_spec(HEAD + "[sweep.s]\ndelta = [0.0, 0.02]\n" + sweep + "\n")


def test_chunks_never_span_two_parameter_values():
    # 3 parameter values x 5 conditions, chunks of 2: [0,1] [2,3] [4] | [5,6] [7,8] [9] | ...
    parts = paxes.chunks(15, 5, 2)
    assert [p.tolist() for p in parts[:3]] == [[0, 1], [2, 3], [4]] and len(parts) == 9
    assert np.array_equal(np.concatenate(parts), np.arange(15))
    for k, part in enumerate(parts):
        assert np.all(paxes.chunk_of(part, 5, 2) == k)
        assert len(set(part // 5)) == 1
    # without parameter axes: the plain chunking (one block)
    assert [p.tolist() for p in paxes.chunks(5, 5, 2)] == [[0, 1], [2, 3], [4]]


# -- the build and the file ---------------------------------------------------------------------


def test_each_parameter_value_is_the_region_of_the_model_with_that_value(mu_atlas):
    spec = parse_spec(MU)
    model = spec.model()
    with store.open_atlas(mu_atlas) as f:
        sweep = f["mu"]
        labels = sweep.read("labels")
        area = sweep.read("area")
    for k, mu in enumerate([0.6, 0.8, 1.0]):
        direct = pj.stable_region(set_parameter(model, "tires.rear.mu", mu),
                                  pj.Condition(delta=0.0, vx=25.0, slip_f=0.0, slip_r=0.0,
                                               load_shift=0.0), options=spec.numerics.region)
        np.testing.assert_array_equal(labels[k, 0, 0, 0, 0, 0], np.asarray(direct.labels))
        assert area[k].item() == float(direct.summary.area)
    assert area[0].item() < area[2].item()  # more rear grip: a larger stable region


def test_the_robust_answer_is_stable_only_where_every_mu_region_is(mu_atlas):
    """Containment in the regions of a real build: a grid point `classify_robust` calls STABLE
    is a stable grid point of the region at each μ of the sweep."""
    atlas = Lookup.open(mu_atlas)
    with store.open_atlas(mu_atlas) as f:
        labels = np.asarray(f["mu"].read("labels"))
        beta_r, r = f["mu"].axis("beta_r"), f["mu"].axis("r")
    stable = labels.reshape(3, beta_r.size, r.size) >= 0
    b, rr = np.meshgrid(beta_r, r, indexing="ij")
    robust = atlas.classify_robust(b, rr, group="mu").label == int(pj.Label.STABLE)
    assert robust.any() and np.all(stable[:, robust])
    assert robust.sum() <= stable.sum((1, 2)).min()


def test_the_parameter_axis_is_stored_with_units_and_long_name(mu_atlas):
    with h5py.File(mu_atlas) as f:
        assert f.attrs["format_version"] == 7
        g = f["mu"]
        assert g.attrs["dims"].split()[0] == "tires.rear.mu"
        axis = g["tires.rear.mu"]
        assert axis.attrs["units"] == "1"
        assert axis.attrs["long_name"] == "rear tire: friction coefficient (mu)"
        np.testing.assert_array_equal(axis[...], [0.6, 0.8, 1.0])
        assert "tires.front.mu=tires.rear.mu" in f["road"].attrs["ties"]
        assert json.loads(f.attrs["tire_rear"])["class"].endswith("MagicFormula")


def test_a_version_6_file_still_opens_and_a_parameter_axis_needs_version_7(mu_atlas, tmp_path):
    older = tmp_path / "v6.h5"
    write_fake(older)
    as_older(older, 6)
    with store.open_atlas(older) as f:
        assert f.format_version == 6 and f["delta"].dims[0] == "delta"
    assert Lookup.open(older).classify(0.0, 0.1, delta=0.0, group="delta").label is not None
    forged = tmp_path / "mu_as_v6.h5"
    forged.write_bytes(mu_atlas.read_bytes())
    as_older(forged, 6)
    with pytest.raises(store.AtlasError, match=r"parameter axes \(format version 7 or later\)"):
        store.open_atlas(forged).close()


def test_to_xarray_has_the_parameter_as_a_coordinate(mu_atlas):
    ds = Lookup.open(mu_atlas).to_xarray("mu")
    assert ds["area"].dims[0] == "tires.rear.mu"
    assert ds["tires.rear.mu"].attrs == {"units": "1",
                                         "long_name": "rear tire: friction coefficient (mu)"}
    road = Lookup.open(mu_atlas).to_xarray("road")
    assert road["tires.front.mu"].dims == ("tires.rear.mu",)   # the tied axis along its leader


def test_a_parameter_sweep_plots_with_its_path_and_unit(mu_atlas):
    with store.open_atlas(mu_atlas) as f:
        fig = plot_sweep(f["mu"])
    labels = [ax.get_ylabel() for ax in fig.axes] + [ax.get_xlabel() for ax in fig.axes]
    assert any("tires.rear.mu [1]" in text for text in labels), labels


def test_the_explorer_shows_a_parameter_axis_as_a_slider(mu_atlas, tmp_path):
    from pendjax.explore import page
    from pendjax.explore.nodes import SweepNodes

    with store.open_atlas(mu_atlas) as f:
        shown = SweepNodes(f["mu"], Lookup.open(mu_atlas))
        (slider,) = shown.sliders
        assert slider.name == "tires.rear.mu" and slider.title == "tires.rear.mu [1]"
        assert shown.condition(1)["tires.rear.mu"] == 0.8
        assert "tires.rear.mu = 0.8" in shown.columns(1)["readout"]
        labels = shown.classified(1)[0]
    b, r = np.meshgrid(shown.beta_r, shown.r, indexing="ij")
    direct = Lookup.open(mu_atlas).classify(b, r, group="mu", params={"tires.rear.mu": 0.8})
    np.testing.assert_array_equal(np.asarray(labels).reshape(direct.label.shape), direct.label)
    out = page.write_explorer(mu_atlas, tmp_path / "mu.html")
    text = out.read_text(encoding="utf-8")
    assert "tires.rear.mu [1]" in text
    # the slider's CSS class names the path without its dots (a selector would split it there)
    assert "pendjax-slider-mu-tires--rear--mu" in text and "pendjax-slider-mu-tires.rear" not in text


# -- queries ------------------------------------------------------------------------------------


def test_a_query_between_parameter_nodes_interpolates_the_edges_linearly(mu_atlas):
    lookup, atlas = Lookup.open(mu_atlas), Atlas.open(mu_atlas)
    nodes = np.array([0.6, 0.8, 1.0])
    with store.open_atlas(mu_atlas) as f:
        lo = f["mu"].read("r_lo")[:, 0, 0, 0, 0, 0]            # (μ, β_r)
        hi = f["mu"].read("r_hi")[:, 0, 0, 0, 0, 0]
        one = (f["mu"].read("n_intervals")[:, 0, 0, 0, 0, 0] == 1).all(axis=0)
        beta = f["mu"].axis("beta_r")
    j = int(np.argmax(one & np.isfinite(lo).all(axis=0)))
    assert one[j]
    b = float(beta[j])
    r = 0.5 * (lo[:, j].max() + hi[:, j].min())                # inside at every node
    for mu in (0.6, 0.65, 0.7, 0.8, 0.93, 1.0):
        expected = min(r - np.interp(mu, nodes, lo[:, j]), np.interp(mu, nodes, hi[:, j]) - r)
        got = lookup.classify(b, r, params={"rear.mu": mu}, group="mu")
        assert got.margin == pytest.approx(expected, abs=1e-12) and got.label == pj.Label.STABLE
        assert got.condition["tires.rear.mu"] == mu
        jax_answer = atlas.classify(b, r, params={"tires.rear.mu": mu}, group="mu")
        assert float(jax_answer.margin) == pytest.approx(got.margin, abs=1e-6)
    batch = lookup.classify(np.full(3, b), r, params={"tires.rear.mu": nodes}, group="mu")
    assert batch.label.shape == (3,)


def test_parameter_queries_refuse_bad_paths_and_omitted_axes(mu_atlas):
    lookup = Lookup.open(mu_atlas)
    with pytest.raises(TypeError, match=r"unknown condition argument\(s\) tires\.rear\.nu"):
        lookup.classify(0.0, 0.1, params={"tires.rear.nu": 0.8}, group="mu")
    with pytest.raises(ValueError, match=r"tires\.rear\.mu is required: it varies"):
        lookup.classify(0.0, 0.1, group="mu")
    with pytest.raises(TypeError, match="params must be a dict"):
        lookup.classify(0.0, 0.1, params=[("tires.rear.mu", 0.8)], group="mu")
    # the road sweep: the tied front μ must equal the rear μ, or be omitted
    ok = lookup.classify(0.0, 0.1, params={"tires.rear.mu": 0.8}, group="road")
    assert ok.condition["tires.front.mu"] == 0.8


def test_the_cli_queries_a_parameter(mu_atlas, capsys):
    assert cli.main(["atlas", "query", str(mu_atlas), "--beta-r", "0", "--r", "0.1",
                     "--group", "mu", "--param", "tires.rear.mu=0.8", "--json"]) == 0
    answer = json.loads(capsys.readouterr().out)
    assert answer["condition"]["tires.rear.mu"] == 0.8
    expected = Lookup.open(mu_atlas).classify(0.0, 0.1, params={"tires.rear.mu": 0.8}, group="mu")
    assert answer["margin"] == expected.margin and answer["label"] == expected.label.name
    assert cli.main(["atlas", "query", str(mu_atlas), "--beta-r", "0", "--r", "0.1",
                     "--group", "mu", "--param", "tires.rear.nu=0.8"]) != 0
    err = capsys.readouterr().err
    assert err.startswith("pendjax: error: ") and "tires.rear.nu" in err and err.count("\n") == 1


# -- compiled once ------------------------------------------------------------------------------


@pytest.mark.slow
def test_a_sweep_of_16_mu_values_compiles_nothing_beyond_its_first_chunk(mu_atlas, tmp_path):
    before = compiled()   # the fixture's build compiled the programs (its first chunk)
    spec = parse_spec(HEAD + '[sweep.mu]\n"tires.rear.mu" = { start = 0.5, stop = 1.0, num = 16 }\n')
    atlas_build.build_atlas(spec, tmp_path / "mu16.h5", progress=False)
    assert compiled() == before
    with store.open_atlas(tmp_path / "mu16.h5") as f:
        assert f["mu"].shape[0] == 16 and np.all(np.isfinite(f["mu"].read("area")))


# -- units of a parameter in the answers, and the load shift of each node's car ------------------

LF_SWEEP = HEAD + '[sweep.lf]\n"vehicle.lf" = [1.1, 1.5]\nvx = [20.0, 30.0]\n'


def test_a_parameter_with_a_unit_is_named_with_it_where_an_answer_was_computed(tmp_path, capsys):
    path = tmp_path / "lf.h5"
    write_fake_sensitivity(path, LF_SWEEP)
    lookup = Lookup.open(path)
    answer = lookup.classify(0.0, 0.1, vx=25.0, params={"vehicle.lf": 1.2}, group="lf")
    assert answer.where().endswith("vx 25 m/s, slip_f 0, slip_r 0, load_shift 0, vehicle.lf 1.2 m")
    clipped = lookup.classify(0.0, 0.1, vx=25.0, params={"vehicle.lf": 1.7}, group="lf",
                              out_of_range="clip")
    assert "clipped onto it: vehicle.lf 1.7 → 1.5 m" in clipped.where()
    assert "vehicle.lf 2 values 1.1…1.5 m" in repr(lookup)   # was a KeyError
    jax_answer = Atlas.open(path).classify(0.0, 0.1, vx=25.0, params={"vehicle.lf": 1.2}, group="lf")
    assert jax_answer.where() == answer.where()
    assert cli.main(["atlas", "query", str(path), "--beta-r", "0", "--r", "0.1", "--vx", "25",
                     "--group", "lf", "--param", "vehicle.lf=1.2"]) == 0
    assert "vehicle.lf 1.2 m)" in capsys.readouterr().out
    assert cli.main(["atlas", "info", str(path)]) == 0
    assert "vehicle.lf (2) 1.1…1.5 m" in capsys.readouterr().out


def test_the_load_shift_is_checked_against_the_car_of_every_lf_node():
    # tiny.toml's car: l_f = 1.3, l_r = 1.5 m, ΔF in (-0.4643, 0.5357); with l_f = 2.5 m the
    # limits are (-2.5/4, 1.5/4) = (-0.625, 0.375), with l_f = 0.6 m (-0.2857, 0.7143)
    with pytest.raises(SpecError, match=r"sweep\.s\.load_shift: must be in \(-0\.625, 0\.375\) "
                       r"for this vehicle .* at vehicle\.lf = 2\.5 m, got 0\.4"):
        parse_spec(HEAD + '[sweep.s]\n"vehicle.lf" = [1.3, 2.5]\nload_shift = 0.4\n')
    with pytest.raises(SpecError, match=r"at vehicle\.lf = 0\.6 m, got -0\.4"):
        parse_spec(HEAD + '[sweep.s]\n"vehicle.lf" = [0.6, 1.3]\nload_shift = -0.4\n')
    # a shift that the base car refuses but every node of the sweep accepts
    with pytest.raises(SpecError, match=r"must be in \(-0\.4643, 0\.5357\).*got -0\.55"):
        parse_spec(HEAD + '[sweep.s]\nload_shift = -0.55\n')
    spec = parse_spec(HEAD + '[sweep.s]\n"vehicle.lf" = [2.5, 3.0]\nload_shift = -0.55\n')
    assert spec.sweeps[0].paths == ("vehicle.lf",)


# -- a .tir scaling factor as a parameter axis ----------------------------------------------------

TIR = pathlib.Path(__file__).resolve().parent / "data" / "tir" / "externdata_sample.tir"
TIR_SWEEP = """
vehicle = { m = 1600.0, Iz = 2600.0, lf = 1.2, lr = 1.4, h = 0.5 }
tires.front = { tir = "tyre.tir", side = "left" }
grid = { beta_r = { start = -0.5, stop = 0.5, num = 12 }, r = { start = -1.5, stop = 1.5, num = 12 } }
numerics = { chunk = 2, critical = false }
[sweep.lmuy]
vx = 25.0
"tires.rear.scaling.LMUY" = VALUES
"""


def _tir_sweep(folder, values, lmuy=None):
    """The spec file of `TIR_SWEEP` in `folder` (its .tir beside it, with LMUY = `lmuy` written
    into the file when given)."""
    text = TIR.read_text(encoding="latin-1")
    if lmuy is not None:
        assert "LMUY                     = 1 " in text
        text = text.replace("LMUY                     = 1 ", f"LMUY = {lmuy!r} ")
    (folder / "tyre.tir").write_text(text, encoding="latin-1")
    path = folder / "car.toml"
    path.write_text(TIR_SWEEP.replace("VALUES", repr(list(values))))
    return path


@pytest.mark.slow
def test_a_sweep_over_a_tir_scaling_factor_is_the_file_with_it_edited_and_compiles_once(tmp_path):
    from pendjax.atlas.spec import load_spec
    from pendjax.tires import MagicFormula

    first = load_spec(_tir_sweep(tmp_path, [1.0]))
    assert first.model().rear.scaling is not None and first.model().front.scaling is None
    atlas_build.build_atlas(first, tmp_path / "first.h5", progress=False)
    before = compiled()
    values = [0.8, 0.9, 1.1]
    spec = load_spec(_tir_sweep(tmp_path, values))
    atlas_build.build_atlas(spec, tmp_path / "lmuy.h5", progress=False)
    assert compiled() == before   # the other factors' values ran the first build's programs
    with store.open_atlas(tmp_path / "lmuy.h5") as f:
        s = f["lmuy"]
        labels, area, r_hi = s.read("labels"), s.read("area"), s.read("r_hi")
        assert s.units("tires.rear.scaling.LMUY") == "1"
        assert s.long_name("tires.rear.scaling.LMUY") == ("rear tire scaling: scale of the F_y "
                                                          "peak friction (LMUY)")
    base = first.model()
    for k, lmuy in enumerate(values):
        d = tmp_path / f"edited{k}"
        d.mkdir()
        _tir_sweep(d, [1.0], lmuy=lmuy)
        rear = MagicFormula.from_tir(d / "tyre.tir", "left")   # the factor folded in when read
        assert float(rear.mu) == pytest.approx(lmuy * float(base.front.mu), rel=1e-14)
        model = dataclasses.replace(base, rear=rear)
        direct = pj.stable_region(model, pj.Condition(delta=0.0, vx=25.0, slip_f=0.0, slip_r=0.0,
                                                      load_shift=0.0), options=spec.numerics.region)
        np.testing.assert_array_equal(labels[k].reshape(direct.labels.shape), direct.labels)
        assert area[k].item() == pytest.approx(float(direct.summary.area), rel=1e-12)
        np.testing.assert_allclose(r_hi[k].reshape(-1), direct.summary.r_hi, rtol=1e-9, atol=1e-12)
    assert area[0].item() < area[2].item()   # more rear grip: a larger stable region


@pytest.mark.slow
def test_the_live_explorer_slides_a_parameter_axis(tmp_path):
    import concurrent.futures

    from bokeh.document import Document
    from bokeh.models import Slider

    from pendjax.explore.live import LiveRegions, LiveSource, Session, initial_condition

    path = tmp_path / "mu.toml"
    path.write_text(MU)
    source = LiveSource(path)
    regions = LiveRegions(source.spec, 12)
    cond = initial_condition(source.spec.sweep("mu"))
    assert cond["tires.rear.mu"] == 0.6 and cond["vx"] == 25.0   # the first value: no nominal
    cond["tires.rear.mu"] = 0.75
    mu = np.asarray(0.75)   # a 0-d array, as the live map sets it: the same compiled program
    direct = pj.stable_region(set_parameter(source.spec.model(), "tires.rear.mu", mu),
                              pj.Condition(**{k: cond[k] for k in CONDITION_NAMES}),
                              regions.grid, options=source.spec.numerics.region)
    np.testing.assert_array_equal(regions.region(cond).labels, direct.labels)
    first = regions.columns(cond, {"sweep": "mu", "seq": 0})
    assert "tires.rear.mu = 0.75" in first["readout"]

    class NoWork(concurrent.futures.Executor):
        def submit(self, fn, *args, **kwargs):
            raise AssertionError("no region is computed here")

    session = Session(Document(), source, regions, NoWork(), "mu", first)
    (slider,) = [m for m in session.sliders.children if isinstance(m, Slider)]
    assert slider.title == "tires.rear.mu [1]"
    assert slider.css_classes == ["pendjax-slider-live-tires--rear--mu"]
    assert session.condition()["tires.rear.mu"] == slider.value
