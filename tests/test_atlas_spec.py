"""Atlas sweep specs: the shipped files parse, and every malformed spec is refused by an error that
names the key, the offending value and what is allowed."""

import pathlib

import numpy as np
import pytest

from pendjax.atlas.spec import AXES, SpecError, load_spec, parse_spec
from pendjax.conventions import NOMINAL
from helpers import BASE, SWEEP, tir_car_spec

ROOT = pathlib.Path(__file__).resolve().parents[1]


def spec_with(extra: str, base: str = BASE):
    return parse_spec(base + extra, "test.toml")


def test_tiny_spec_has_two_sweeps_with_a_tied_slip_axis():
    spec = load_spec(ROOT / "atlas" / "tiny.toml")
    delta, slip = spec.sweeps
    assert delta.dims == AXES and delta.shape == (2, 1, 1, 1, 1) and delta.varying == ("delta",)
    assert slip.dims == ("delta", "vx", "slip_f", "load_shift") and dict(slip.ties) == {"slip_r": "slip_f"}
    cond = slip.conditions()
    np.testing.assert_array_equal(cond["slip_r"], cond["slip_f"])
    np.testing.assert_array_equal(cond["slip_f"], [0.0, 0.1])
    assert spec.grid.beta_r == (-0.5, 0.5, 32) and spec.numerics.chunk == 2
    assert spec.model().rear.B == 10.0  # rear tire defaults to the front one


def test_paper_spec_holds_the_four_fig6_sweeps_around_the_nominal_point():
    spec = load_spec(ROOT / "atlas" / "paper.toml")
    names = [s.name for s in spec.sweeps]
    for name, axis in [("delta", "delta"), ("vx", "vx"), ("slip", "slip_f"), ("load_shift", "load_shift")]:
        sweep = spec.sweep(name)
        assert sweep.varying == (axis,), name
        for other in set(AXES) - {axis} - set(sweep.ties):
            assert sweep.values[other].tolist() == [NOMINAL[other]], (name, other)
    assert spec.sweep("slip").ties == {"slip_r": "slip_f"}
    assert "full" in names and len(spec.sweep("full").varying) == 5


def test_paper_specs_5d_sweep_refines_load_shift_to_405_conditions():
    """The default 5-D sweep: 3^5 nodes as written, adaptive along ΔF with a budget of two
    nodes (docs/atlas-format.md §1.1 measures its cold build against the plain one's)."""
    full = load_spec(ROOT / "atlas" / "paper.toml").sweep("full")
    assert full.size == 3**5 and full.refine.axes == ("load_shift",)
    assert full.refine.tolerance == 0.25 and full.refine.budget("load_shift") == 2
    assert full.most == 3**4 * 5


def test_range_table_and_single_value_axes():
    spec = spec_with("[sweep.a]\nvx = {start = 10, stop = 30, num = 5}\ndelta = 0.01\n")
    s = spec.sweep("a")
    np.testing.assert_allclose(s.values["vx"], [10, 15, 20, 25, 30])
    assert s.values["delta"].tolist() == [0.01] and s.size == 5


def test_explicit_vehicle_with_separate_rear_tire_and_nominal_override():
    spec = spec_with('[tires.rear]\nmodel = "linear"\nC_alpha = 12.0\n[nominal]\nvx = 20\n[sweep.a]\ndelta = [0.0]\n')
    model = spec.model()
    assert type(model.rear).__name__ == "Linear" and model.rear.C_alpha == 12.0
    assert spec.sweep("a").values["vx"].tolist() == [20.0]


@pytest.mark.parametrize(
    "extra, match",
    [
        ("[sweep.a]\nvz = 3\n", r"unknown key 'sweep\.a\.vz'; allowed here: delta, vx"),
        ("[numerics]\nchunk = 'big'\n[sweep.a]\n", r"numerics\.chunk: expected an integer, got 'big' \(str\)"),
        ("[numerics]\ndtype = 'float16'\n[sweep.a]\n", r"numerics\.dtype: must be one of 'float64', 'float32', got 'float16'"),
        ("[sweep.a]\nvx = []\n", r"sweep\.a\.vx: axis is empty"),
        ("[sweep.a]\nvx = -5.0\n", r"sweep\.a\.vx: must be in \[0\.1, 1000\] m/s, got -5\.0"),
        ("[sweep.a]\nvx = [10.0, 30.0, 20.0]\n",
         r"sweep\.a\.vx: axis must be strictly increasing, got \[10\.0, 30\.0, 20\.0\] \(value 20\.0 at position 2"),
        ("[sweep.a]\nvx = {start = 30, stop = 10, num = 3}\n", r"sweep\.a\.vx: axis must be strictly increasing: stop"),
        ("[sweep.a]\nslip_f = [0.0, 1.5]\n", r"sweep\.a\.slip_f: must be in \[-1, 1\], got 1\.5"),
        ("[sweep.a]\nvx = true\n", r"sweep\.a\.vx: expected a number, a list of numbers or a \{start, stop, num\} table, got True"),
        ("[sweep.a]\nvx = {start = 10, stop = 30}\n", r"sweep\.a\.vx: a range table needs start, stop and num; 'num' is missing"),
        ("[sweep.a]\nvx = {start = 10, stop = 30, num = 0}\n", r"sweep\.a\.vx\.num: must be an integer >= 1, got 0"),
        ("[sweep.a]\nslip_r = 'slip_x'\n", r"sweep\.a\.slip_r: an axis may be tied .* got slip_r = 'slip_x'"),
        ("[sweep.a]\nvx = [10.0, 20.0]\nslip_r = 'vx'\n",
         r"sweep\.a\.slip_r: tied to vx, so vx's values must also be in \[-1, 1\] \(slip_r\), got 10\.0"),
        ("[sweep.a]\nload_shift = [0.0, 0.6]\n",
         r"sweep\.a\.load_shift: must be in \(-0\.4643, 0\.5357\) for this vehicle.*got 0\.6"),
        ("[grid]\nr = {start = -1, stop = 1, num = 1}\n[sweep.a]\n", r"grid\.r\.num: must be an integer >= 2, got 1"),
        ("[nominal]\nvx = 0\n[sweep.a]\n", r"nominal\.vx: must be in \[0\.1, 1000\] m/s, got 0\.0"),
        ("", r"test\.toml: no sweeps; add at least one \[sweep\.<name>\] table"),
        ("[sweep.a]\ndelta = [0.0\n", r"test\.toml: not valid TOML"),
    ],
)
def test_malformed_spec_names_key_value_and_what_is_allowed(extra, match):
    with pytest.raises(SpecError, match=match):
        spec_with(extra)


@pytest.mark.parametrize(
    "base, match",
    [
        (BASE.replace("B = 10.0", "B = -1.0"), r"tires\.front: MagicFormula\.B must be > 0, got -1\.0"),
        (BASE.replace("B = 10.0", "Q = 1.0"), r"unknown key 'tires\.front\.Q'; allowed here: model, B, C"),
        (BASE.replace('"magic"', '"slick"'), r"tires\.front\.model: must be one of 'linear', 'magic'.*got 'slick'"),
        (BASE.replace("m = 2000.0", "m = -3.0"), r"vehicle: Vehicle\.m must be > 0, got -3\.0"),
        (BASE.replace("m = 2000.0", "m = '2t'"), r"vehicle\.m: expected a number, got '2t' \(str\)"),
        (BASE.replace("Iz = 3500.0\n", ""), r"vehicle: an explicit vehicle needs m, Iz, lf, lr.*'Iz' is missing"),
        ('[vehicle]\npreset = "beetle"\n', r"vehicle\.preset: must be one of 'ford_explorer'.*got 'beetle'"),
    ],
)
def test_bad_vehicle_or_tire_names_the_key(base, match):
    with pytest.raises(SpecError, match=match):
        spec_with("[sweep.a]\n", base)


def test_unknown_top_level_key_lists_the_allowed_tables():
    with pytest.raises(SpecError, match=r"unknown key 'colour'; allowed here: title, description, vehicle"):
        parse_spec("colour = 1\n" + BASE + "[sweep.a]\n")


def test_missing_spec_file_is_a_spec_error(tmp_path):
    with pytest.raises(SpecError, match=r"cannot read spec .*nothing\.toml"):
        load_spec(tmp_path / "nothing.toml")


# -- tires from .tir files ---------------------------------------------------------------------------

TIR = ROOT / "tests" / "data" / "tir" / "externdata_sample.tir"
TIR_SPEC = """
[vehicle]
m = 1600.0
Iz = 2600.0
lf = 1.2
lr = 1.4

[tires.front]
tir = "front.tir"
side = "left"

[sweep.a]
vx = [20.0, 30.0]
"""


def _tir_spec(tmp_path, text=TIR_SPEC):
    (tmp_path / "front.tir").write_bytes(TIR.read_bytes())
    path = tmp_path / "car.toml"
    path.write_text(text)
    return path


def test_a_spec_names_a_tir_file_relative_to_itself(tmp_path):
    import hashlib

    from pendjax.tires import MagicFormula

    spec = load_spec(_tir_spec(tmp_path))
    model = spec.model()
    expected = MagicFormula.from_tir(TIR, "left")
    assert isinstance(model.front, MagicFormula) and model.rear == model.front
    for a, b in zip(jax_leaves(model.front), jax_leaves(expected)):
        assert float(a) == float(b)
    (f,) = spec.tire_files.values()
    assert f.sha256 == hashlib.sha256(TIR.read_bytes()).hexdigest()


def test_the_spec_identity_covers_its_tir_files_and_a_bundle_rebuilds_the_model(tmp_path):
    from pendjax.atlas.spec import spec_from_bundle

    path = _tir_spec(tmp_path)
    spec = load_spec(path)
    again = spec_from_bundle(spec.bundle())
    assert again.sha256 == spec.sha256
    assert [float(x) for x in jax_leaves(again.model())] == [float(x) for x in jax_leaves(spec.model())]
    (tmp_path / "front.tir").write_bytes(TIR.read_bytes() + b"\n$ a comment added later\n")
    assert load_spec(path).sha256 != spec.sha256   # same spec text, another tire file


@pytest.mark.parametrize(
    "edit, match",
    [
        (('tir = "front.tir"', 'tir = "missing.tir"'), r"tires\.front\.tir: cannot read .*missing\.tir.*spec's folder"),
        (('side = "left"', 'side = "up"'), r"tires\.front\.side: must be one of 'left', 'right', 'symmetric'"),
        (('side = "left"', 'model = "fiala"'), r"tires\.front\.model: a \.tir file describes a Magic Formula"),
        (('side = "left"', 'B = 3.0'), r"unknown key 'tires\.front\.B'; allowed here: tir, side, model"),
        (('tir = "front.tir"', 'tir = 3'), r"tires\.front\.tir: expected a string, got 3"),
    ],
)
def test_a_bad_tir_table_is_refused_naming_the_key(tmp_path, edit, match):
    with pytest.raises(SpecError, match=match):
        load_spec(_tir_spec(tmp_path, TIR_SPEC.replace(*edit)))


def jax_leaves(tree):
    import jax

    return jax.tree.leaves(tree)


def test_an_atlas_builds_from_a_tir_spec_and_records_its_tire_file(tmp_path, monkeypatch):
    """The build's workers get the spec with its .tir texts (`AtlasSpec.bundle()`), so a spec
    whose tire lives beside it builds from any working directory; the atlas names the file and
    its SHA-256."""
    import hashlib
    import json

    import h5py

    from pendjax.atlas import build_atlas

    path = _tir_spec(tmp_path, tir_car_spec())  # test_explore_hostile's build: compiled once
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    build_atlas(path, tmp_path / "car.h5", progress=False)
    with h5py.File(tmp_path / "car.h5") as f:
        assert f.attrs["complete"] == 1
        files = json.loads(f.attrs["tire_files"])
    assert files == {"front.tir": hashlib.sha256(TIR.read_bytes()).hexdigest()}


def test_a_commonroad_car_on_a_tir_tire_opens_in_xarray_with_names_and_its_parameters(tmp_path):
    """The issue's round trip: a spec naming CommonRoad's BMW 320i (`commonroad-vehicle-models`)
    and a public .tir file for the front axle builds; xarray shows its labels by name and the
    file's root attributes hold the resolved vehicle and tires."""
    pytest.importorskip("vehiclemodels")
    import json

    import pendjax as pj
    from pendjax.atlas import provenance
    from pendjax.tires import MagicFormula

    text = """
[vehicle]
preset = "commonroad"
vehicle_id = 2

[tires.front]
tir = "front.tir"
side = "left"

[grid]
beta_r = { start = -0.5, stop = 0.5, num = 8 }
r = { start = -1.5, stop = 1.5, num = 8 }

[numerics]
critical = false

[sweep.a]
vx = [25.0]
"""
    path = _tir_spec(tmp_path, text)
    pj.atlas.build_atlas(path, tmp_path / "car.h5", progress=False)
    atlas = pj.Atlas.open(tmp_path / "car.h5")
    ds = atlas.to_xarray("a")
    assert set(np.unique(ds.label.values)) <= {"STABLE", "UNSTABLE_REGION_EXISTS", "NO_STABLE_REGION"}
    assert (ds.label.values == "STABLE").any()
    import h5py

    with h5py.File(tmp_path / "car.h5") as f:
        vehicle = provenance.parameters(f.attrs["vehicle"])
        front = provenance.parameters(f.attrs["tire_front"])
        rear = json.loads(f.attrs["tire_rear"])
    assert pj.Vehicle(**vehicle) == pj.presets.commonroad(2).vehicle
    expected = MagicFormula.from_tir(TIR, "left")
    for name, value in front.items():   # the load dependence is a nested record: field → value
        want = getattr(expected, name)
        if isinstance(value, dict):
            assert value == {k: getattr(want, k) for k in value}, name
        else:
            assert value == want, name
    assert rear["class"].endswith("MagicFormula")   # CommonRoad's own tire stays on the rear axle


# -- files the TOML reader cannot take: one line from the CLI, never a traceback -------------------

UNREADABLE = {  # file name → (bytes, fragment of the one-line error)
    "deep_arrays.toml": (("x = " + "[" * 100_000 + "]" * 100_000 + "\n").encode(),
                         "nested too deeply"),
    "deep_tables.toml": (("x = " + "{a = " * 5_000 + "1" + "}" * 5_000 + "\n").encode(),
                         "nested too deeply"),
    "latin1.toml": (("# a comment\n# another\ntitle = \"Caf\xe9\"\n" + BASE + SWEEP).encode("latin-1"),
                    "latin1.toml: line 3: byte 0xe9 is not UTF-8"),
    "digits.toml": ((BASE.replace("m = 2000.0", "m = " + "1" * 5_000) + SWEEP).encode(),
                    "integer string conversion"),
}


@pytest.mark.parametrize("name", sorted(UNREADABLE))
def test_a_spec_the_toml_reader_cannot_take_is_one_cli_line(tmp_path, capsys, name):
    from pendjax.cli import main

    content, fragment = UNREADABLE[name]
    (tmp_path / name).write_bytes(content)
    code = main(["atlas", "build", str(tmp_path / name), "-o", str(tmp_path / "out.h5")])
    out, err = capsys.readouterr()
    assert code == 2 and out == "" and "Traceback" not in err, err[-2000:]
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("pendjax: error: ") and fragment in lines[0], err
    assert not (tmp_path / "out.h5").exists()


def test_a_spec_text_nested_too_deeply_is_a_spec_error():
    """The text of a spec stored in an atlas is parsed too: too deep is a SpecError there also."""
    with pytest.raises(SpecError, match=r"stored\.toml: .*nested too deeply"):
        parse_spec("x = " + "[" * 100_000 + "]" * 100_000, "stored.toml")
