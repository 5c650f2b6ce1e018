"""The atlas HDF5 format with synthetic arrays: the reader and xarray see what the writer wrote,
and missing, foreign, truncated and incomplete files are refused with one clear message."""

import dataclasses
import json
import pathlib
import re
import subprocess
import sys

import equinox as eqx
import h5py
import numpy as np
import pytest
import xarray as xr
from hypothesis import given, settings
from hypothesis import strategies as st

import pendjax as pj
from pendjax.atlas import build as atlas_build
from pendjax.atlas import provenance, store
from pendjax.atlas.spec import load_spec
from pendjax.atlas.store.writer import hyperslab_runs
from pendjax.atlas.lookup import Lookup
from pendjax.atlas.report import steering_closure
from pendjax.cli import main
from pendjax.conventions import NO_SLOT
from atlas_files import INTERVALS, SLOTS, as_older, write_fake
from helpers import random_full_queries, write_synthetic

ROOT = pathlib.Path(__file__).resolve().parents[1]
@pytest.fixture(scope="module")
def fake_atlas(tmp_path_factory):
    path = tmp_path_factory.mktemp("store") / "tiny.h5"
    spec, expected = write_fake(path)
    return path, spec, expected


def test_reader_returns_what_was_written(fake_atlas):
    path, spec, expected = fake_atlas
    assert not atlas_build.part_path(path).exists()
    with store.open_atlas(path) as atlas:
        assert atlas.complete and atlas.sweeps == ("delta", "slip")
        assert atlas.spec_text == spec.text and atlas.progress()[0] == atlas.progress()[1]
        assert "jax" in atlas.versions and "h5py" in atlas.versions
        for sweep in spec.sweeps:
            s = atlas[sweep.name]
            assert s.dims == sweep.dims and s.shape == sweep.shape
            for axis in ("delta", "vx", "slip_f", "slip_r", "load_shift"):
                np.testing.assert_array_equal(s.axis(axis), sweep.values[axis])
            for (name, _job), arrays in expected.items():
                if name != sweep.name:
                    continue
                for var, want in arrays.items():
                    got = s.read(var)
                    np.testing.assert_array_equal(got.reshape(want.shape), want, err_msg=var)
                    assert got.dtype == want.dtype or var not in ("labels", "eq_kind"), var
            assert np.all(s.read("done") == 1) and np.all(s.read("critical_done") == 1)


def test_xarray_opens_each_sweep_with_named_dimensions_and_units(fake_atlas):
    path, spec, expected = fake_atlas
    ds = xr.open_dataset(path, engine="h5netcdf", group="slip")
    assert ds.labels.dims == ("delta", "vx", "slip_f", "load_shift", "beta_r", "r")
    assert ds.delta_c.dims == ("vx", "slip_f", "load_shift")
    assert ds.eq_eig_re.dims == ("delta", "vx", "slip_f", "load_shift", "slot", "eig")
    assert "slip_r" in ds.coords and ds.slip_r.dims == ("slip_f",)
    np.testing.assert_array_equal(ds.slip_r.values, [0.0, 0.1])
    assert ds.vx.attrs["units"] == "m/s" and ds.r.attrs["units"] == "rad/s"
    assert ds.beta_r.attrs["long_name"] == "rear-axle side slip angle"
    np.testing.assert_array_equal(ds.labels.values.reshape(2, 32, 32),
                                  expected[("slip", "region")]["labels"])
    sel = ds.r_hi.sel(slip_f=0.1).squeeze()
    np.testing.assert_array_equal(sel.values, expected[("slip", "region")]["r_hi"][1])
    assert ds.eq_kind.attrs["flag_meanings"] == "stable saddle unstable none"
    np.testing.assert_array_equal(ds.eq_kind.attrs["flag_values"], [0, 1, 2, NO_SLOT])
    root = xr.open_dataset(path, engine="h5netcdf")
    assert root.attrs["format"] == store.FORMAT and root.attrs["complete"] == 1
    assert root.attrs["format_version"] == store.FORMAT_VERSION == 7


def test_xarray_datatree_shows_documented_decoded_variables_and_the_model(fake_atlas):
    path, spec, _ = fake_atlas
    tree = xr.open_datatree(path, engine="h5netcdf")
    root = tree.attrs
    assert root["Conventions"] == "CF-1.10" and root["title"] == "tiny test atlas"
    assert root["source"] == f"pendjax {root['pendjax_version']}"
    assert "Pendulum-Turn Maneuver" in root["references"] and "Yi" in root["references"]
    assert spec.sha256[:12] in root["history"]
    for name in ("delta", "slip"):
        ds = tree[name].to_dataset()
        for var, schema in store.VARIABLES.items():
            if var in ds:
                assert ds[var].attrs["units"] == schema.units and ds[var].attrs["long_name"], var
                assert ("flag_values" in ds[var].attrs) == (schema.flags is not None), var
        assert ds.r_hi.dtype == np.float64 and ds.labels.dtype == np.int8  # codes stay codes
        assert ds.interval_lo.dims[-2:] == ("beta_r", "interval") and ds.interval.size == INTERVALS
        assert ds.labels.attrs["flag_meanings"] == ("diverged undecided not_computed limit_cycle "
                                                    "slot_0 slot_1 slot_2")
        np.testing.assert_array_equal(ds.labels.attrs["flag_values"], [-1, -2, -3, -6, 0, 1, 2])
        assert ds.primary.attrs["flag_meanings"].split()[0] == "none"
        assert ds.exists.attrs["flag_meanings"] == "no yes"
    # the resolved model, every number with its unit, rebuilds the spec's model
    model = spec.model()
    vehicle = json.loads(root["vehicle"])
    assert vehicle["class"] == "pendjax.params.Vehicle"
    assert vehicle["parameters"]["Iz"] == {"value": 3500.0, "units": "kg m2"}
    assert pj.Vehicle(**provenance.parameters(vehicle)) == model.vehicle
    for attr, tire in (("tire_front", model.front), ("tire_rear", model.rear)):
        record = json.loads(root[attr])
        assert record["class"] == "pendjax.tires.magic.MagicFormula"
        assert all(p["units"] for p in record["parameters"].values())
        assert pj.tires.MagicFormula(**provenance.parameters(record)) == tire


def test_every_tire_and_vehicle_field_has_a_unit():
    modules = [c for c in vars(pj.tires).values() if isinstance(c, type) and issubclass(c, eqx.Module)
               and dataclasses.fields(c)]
    assert len(modules) >= 5
    for cls in (pj.Vehicle, *modules):
        assert {f.name for f in dataclasses.fields(cls)} <= provenance.UNITS[cls.__name__].keys(), cls


def test_labels_are_chunked_per_condition_and_compressed(fake_atlas):
    path, _, _ = fake_atlas
    with h5py.File(path, "r") as f:
        labels = f["delta/labels"]
        assert labels.chunks == (1, 1, 1, 1, 1, 32, 32) and labels.compression == "gzip"
        assert f["delta/interval_lo"].chunks == (1, 1, 1, 1, 1, 32, INTERVALS)


def test_every_dataset_carries_a_checksum(fake_atlas):
    with h5py.File(fake_atlas[0], "r") as f:
        datasets = []
        f.visititems(lambda name, obj: datasets.append(obj) if isinstance(obj, h5py.Dataset) else None)
        assert len(datasets) > 40 and all(d.fletcher32 for d in datasets)


def test_incomplete_file_is_refused_but_its_progress_is_readable(tmp_path):
    path = tmp_path / "tiny.h5"
    write_fake(path, stop_after=2)
    part = atlas_build.part_path(path)
    assert part.exists() and not path.exists()
    # the first region chunk (2 conditions) and the first delta_c chunk (1) come first
    # (`chunk_tasks`: their programs compile side by side); 4 regions + 3 delta_c in all
    assert store.progress(part) == (3, 4 + 3)
    with pytest.raises(store.AtlasError, match=r"incomplete atlas \(3 of 7 conditions written, no "
                       r"completion marker\); continue the build with .*--resume"):
        store.open_atlas(part)
    with store.open_atlas(part, allow_incomplete=True) as atlas:
        assert not atlas.complete
    # renaming does not make it complete: the marker decides
    part.rename(path)
    with pytest.raises(store.AtlasError, match="incomplete atlas"):
        store.open_atlas(path)


def test_second_writer_is_locked_out(tmp_path):
    spec = load_spec(ROOT / "atlas" / "tiny.toml")
    part = tmp_path / "x.h5.part"
    with store.AtlasWriter.create(part, atlas_build.layouts(spec, SLOTS), spec_text=spec.text,
                                  spec_sha256=spec.sha256, intervals=INTERVALS) as writer:
        with pytest.raises(store.AtlasError, match="another build is writing this file"):
            store.AtlasWriter.resume(part, spec_sha256=spec.sha256)
        with pytest.raises(store.AtlasError, match=r"cannot finish, 0 of 7 conditions written"):
            writer.finish(tmp_path / "x.h5")
    with pytest.raises(store.AtlasError, match="was started from a different spec"):
        store.AtlasWriter.resume(part, spec_sha256="0" * 64)
    as_older(part, 2)  # a build interrupted before an upgrade of pendjax
    with pytest.raises(store.AtlasError, match=f"format version 2; this one writes {store.FORMAT_VERSION}: rebuild"):
        store.AtlasWriter.resume(part, spec_sha256=spec.sha256)


def test_an_atlas_is_read_where_fcntl_is_missing(fake_atlas):
    """Windows has no `fcntl`: `pendjax.lookup` imports and classifies from a file without it
    (a fresh process in which importing `fcntl` fails), with the answers of this process."""
    path = fake_atlas[0]
    query = dict(beta_r=np.linspace(-0.4, 0.4, 9).tolist(), r=0.1, delta=0.02)
    here = Lookup.open(path).classify(**query)
    code = ("import json, sys\n"
            "sys.modules['fcntl'] = None  # `import fcntl` raises ImportError, as on Windows\n"
            "from pendjax.lookup import Lookup\n"
            f"c = Lookup.open({str(path)!r}).classify(**{query!r})\n"
            "print(json.dumps([c.label.tolist(), c.margin.tolist()]))\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    label, margin = json.loads(proc.stdout)
    np.testing.assert_array_equal(label, here.label)
    np.testing.assert_array_equal(margin, here.margin)  # NaN where UNDECIDED, as here


def test_a_lock_is_refused_in_a_missing_folder_and_creates_none(tmp_path):
    out = tmp_path / "missing" / "x.h5"
    with pytest.raises(store.AtlasError, match=r"x\.h5: cannot create the lock file .* the folder "
                       r".*missing does not exist"):
        store.OutputLock(out)
    assert not out.parent.exists()


def bad_files(tmp_path, good):
    """(path, expected message) for a missing, a text, a foreign HDF5 and a truncated file."""
    text = tmp_path / "notes.h5"
    text.write_text("not an atlas\n")
    foreign = tmp_path / "foreign.h5"
    with h5py.File(foreign, "w") as f:
        f["x"] = np.arange(3)
    truncated = tmp_path / "truncated.h5"
    truncated.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    return [
        (tmp_path / "missing.h5", r"missing\.h5: no such file"),
        (text, r"notes\.h5: not a readable HDF5 file"),
        (foreign, r"foreign\.h5: not a pendjax atlas \(root attribute 'format' is None"),
        (truncated, r"truncated\.h5: not a readable HDF5 file \(truncated"),
    ]


def test_missing_foreign_and_truncated_files_give_clear_errors(tmp_path, fake_atlas):
    for path, match in bad_files(tmp_path, fake_atlas[0]):
        with pytest.raises(store.AtlasError, match=match):
            store.open_atlas(path)


def test_cli_info_reports_bad_files_in_one_line_without_traceback(tmp_path, fake_atlas, capsys):
    part = tmp_path / "part.h5"
    write_fake(part, stop_after=1)
    cases = bad_files(tmp_path, fake_atlas[0]) + [(atlas_build.part_path(part), "incomplete atlas")]
    for path, match in cases:
        assert main(["atlas", "info", str(path)]) == 2
        err = capsys.readouterr().err
        assert err.startswith("pendjax: error: ") and len(err.strip().splitlines()) == 1, err
        assert re.search(match, err), err
    # the installed command behaves the same in a fresh process
    proc = subprocess.run([sys.executable, "-m", "pendjax.cli", "atlas", "info", str(cases[-2][0])],
                          capture_output=True, text=True)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert re.search(cases[-2][1], proc.stderr), proc.stderr


def test_cli_info_describes_axes_completeness_and_area_table(fake_atlas, capsys):
    path, spec, _ = fake_atlas
    assert main(["atlas", "info", str(path), "--spec"]) == 0
    out = capsys.readouterr().out
    assert "complete" in out and "sweep delta: 2 conditions" in out and "sweep slip: 2 conditions" in out
    assert "delta (2) 0…0.04 rad" in out and "slip_r (2)" in out
    assert "area [rad^2/s]" in out and "exists" in out and "delta_c [rad]" in out
    assert spec.text.strip().splitlines()[-1] in out
    assert "nodes shown" not in out  # every row fits
    assert main(["atlas", "info", str(path), "--rows", "1"]) == 0
    assert "(1 of the 2 delta nodes shown, spread over the axis; --rows 2 shows all)" in capsys.readouterr().out


# -- older format versions -------------------------------------------------------------------------


V1_LONG_NAMES = {"eq_kind": "equilibrium type: 0 stable, 1 saddle, 2 unstable, -1 empty slot",
                 "primary": "slot of the primary stable equilibrium (-1: none)"}
"""The long names version 1 wrote for the variables whose codes changed."""


def as_format_v1(path) -> None:
    """Rewrite a version 4 atlas in place into what version 1 wrote: format_version 1, no
    version 3 variables (intervals, UNDECIDED per column), −1 for an empty slot in `eq_kind` and
    for no primary equilibrium, version 1's attributes."""
    as_older(path, 1)
    with h5py.File(path, "r+") as f:
        for name in str(f.attrs["sweeps"]).split():
            for var in [k for k, v in store.VARIABLES.items() if v.since == 3] + ["interval"]:
                del f[name][var]
            for var, long_name in V1_LONG_NAMES.items():
                d = f[name][var]
                d[...] = np.where(d[...] == NO_SLOT, -1, d[...])
                d.attrs["long_name"] = long_name
                for key in ("flag_values", "flag_meanings"):
                    d.attrs.pop(key, None)


def test_format_v1_file_reads_and_prints_as_v2(tmp_path, fake_atlas, capsys):
    v1 = tmp_path / "v1.h5"
    v1.write_bytes(fake_atlas[0].read_bytes())
    as_format_v1(v1)
    with h5py.File(v1, "r") as raw:  # the fixture holds empty slots and conditions without primary
        for name in ("delta", "slip"):
            assert np.any(raw[name]["eq_kind"][...] == -1)
            assert np.any(raw[name]["primary"][...] == -1)
    with store.open_atlas(fake_atlas[0]) as new, store.open_atlas(v1) as old:
        assert (new.format_version, old.format_version) == (store.FORMAT_VERSION, 1)
        for name in new.sweeps:
            for var in set(new[name].variables) - {k for k, v in store.VARIABLES.items() if v.since > 1}:
                np.testing.assert_array_equal(old[name].read(var), new[name].read(var), err_msg=var)
                assert old[name].read(var).dtype == new[name].read(var).dtype
            first = (0,) * len(old[name].dims)  # a condition without primary (see `fake`)
            assert old[name].read("primary", first) == NO_SLOT
            assert old[name].read("primary", first).dtype == np.int8
    printed = []
    for path in (fake_atlas[0], v1):
        assert main(["atlas", "info", str(path)]) == 0
        printed.append(capsys.readouterr().out.splitlines())
    assert "pendjax-atlas v1, complete" in printed[1][0] and "not checksummed" in printed[1][0]
    reasons = lambda line: re.sub(r" \(.*\)$", "", line) if "delta_c" in line else line
    assert any(line.endswith("0 on a limit cycle (built without cycle detection)") for line in printed[1])
    printed[1] = [line.replace(" (built without cycle detection)", "") for line in printed[1]]
    assert list(map(reasons, printed[1][1:])) == list(map(reasons, printed[0][1:]))
    assert "  delta_c(-) = nan rad (reason not stored)" in printed[1]
    # the version 3 variables are derived: the envelope as one interval, UNDECIDED per column
    with store.open_atlas(v1) as old:
        s = old["delta"]
        assert s.intervals == 1
        assert s.variables == tuple(k for k, v in store.VARIABLES.items()
                                    if v.since < 4 or k in ("edge_points", "edge_fraction",
                                                            "n_limit_cycle", "n_limit_cycle_column",
                                                            "limit_cycle_lo", "limit_cycle_hi"))
        np.testing.assert_array_equal(s.read("interval_lo")[..., 0], s.read("r_lo"))
        np.testing.assert_array_equal(s.read("n_intervals"), np.isfinite(s.read("r_lo")))
        np.testing.assert_array_equal(s.read("n_undecided_column"),
                                      (s.read("labels") == -2).sum(-1))
        # the version 5 variables too: no cycle was detected in an older file
        assert not s.read("n_limit_cycle").any() and not s.read("n_limit_cycle_column").any()
        assert np.isnan(s.read("limit_cycle_lo")).all()


def test_format_v1_file_classifies_identically(tmp_path):
    new = write_synthetic(tmp_path / "v4.h5")
    v1 = tmp_path / "v1.h5"
    v1.write_bytes(new.read_bytes())
    as_format_v1(v1)
    q = random_full_queries(np.random.default_rng(7), 400)
    q["beta_r"] = np.random.default_rng(8).uniform(-0.55, 0.55, 400)
    a, b = Lookup.open(new), Lookup.open(v1)
    for got, want in zip(b.classify(**q, out_of_range="nan"), a.classify(**q, out_of_range="nan")):
        np.testing.assert_array_equal(got, want)
    assert b.classify(0.1, 0.2, vx=17.0) == a.classify(0.1, 0.2, vx=17.0)


def test_newer_format_version_is_refused(tmp_path, fake_atlas):
    newer = tmp_path / "v8.h5"
    newer.write_bytes(fake_atlas[0].read_bytes())
    with h5py.File(newer, "r+") as f:
        f.attrs["format_version"] = 8
    with pytest.raises(store.AtlasError, match=r"format version 8 is not supported by this pendjax "
                       r"\(reads versions 1 to 7\)"):
        store.open_atlas(newer)


def test_steering_closure_reads_the_delta_sweep_and_judges_the_closure(fake_atlas):
    """Fig. 6(a)'s reading (the main job and notebook 03): the δ nodes, the areas and δ_c as
    written; "closes" is true exactly when the area is 0 beyond ±δ_c and positive inside."""
    path, spec, expected = fake_atlas
    with store.open_atlas(path) as atlas:
        got = steering_closure(atlas["delta"])
        with pytest.raises(ValueError, match="'slip' varies slip_f"):
            steering_closure(atlas["slip"])
    np.testing.assert_array_equal(got.delta, spec.sweep("delta").values["delta"])
    np.testing.assert_array_equal(got.area, expected[("delta", "region")]["area"].reshape(-1))
    assert got.delta_c == expected[("delta", "critical")]["delta_c"].reshape(-1)[0]

    class Sweep:  # a δ sweep with chosen areas and δ_c
        name, varying, variables = "delta", ("delta",), ("area", "delta_c")

        def __init__(self, area, dc):
            self.values = {"area": np.asarray(area, float), "delta_c": np.asarray([dc])}

        def axis(self, name):
            return np.array([-0.1, -0.02, 0.0, 0.02, 0.1])

        def read(self, name):
            return self.values[name]

    assert steering_closure(Sweep([0, 1, 2, 1, 0], 0.05)).closes
    assert not steering_closure(Sweep([0, 1, 2, 1, 0.1], 0.05)).closes     # area beyond δ_c
    assert not steering_closure(Sweep([0, 0, 2, 1, 0], 0.05)).closes       # none inside
    assert not steering_closure(Sweep([0, 1, 2, 1, 0], np.nan)).closes     # no δ_c


@settings(max_examples=200, deadline=None)
@given(st.lists(st.integers(1, 5), min_size=1, max_size=4), st.data())
def test_a_chunk_is_written_as_runs_that_cover_exactly_its_entries(shape, data):
    """`AtlasWriter.write` writes a chunk as runs along the last axis (one hyperslab each):
    assigning each run's rows puts every entry where element-wise assignment would, nothing else,
    with as few runs as the entries allow."""
    size = int(np.prod(shape))
    flat = np.array(sorted(data.draw(st.sets(st.integers(0, size - 1), min_size=1))))
    values = np.arange(1, flat.size + 1)[:, None] * np.array([1, -1])   # an entry has 2 numbers
    idx = np.unravel_index(flat, shape)
    want = np.zeros((*shape, 2), int)
    want[idx] = values
    got = np.zeros_like(want)
    runs = hyperslab_runs(idx)
    for where, rows in runs:
        got[where] = values[rows]
    np.testing.assert_array_equal(got, want)
    # one run per stretch of consecutive entries within a row of the last axis
    starts = 1 + np.sum((np.diff(flat) != 1) | (flat[1:] % shape[-1] == 0))
    assert len(runs) == starts
