"""The atlas HDF5 format with synthetic arrays: the reader and xarray see what the writer wrote,
and missing, foreign, truncated and incomplete files are refused with one clear message."""

import pathlib
import re
import subprocess
import sys

import h5py
import numpy as np
import pytest
import xarray as xr

from pendjax.atlas import build as atlas_build
from pendjax.atlas import store
from pendjax.atlas.spec import load_spec
from pendjax.cli import main

ROOT = pathlib.Path(__file__).resolve().parents[1]
SLOTS = 3


def fake(task, spec, rng):
    """Arrays of the right shapes and dtypes for one chunk (values drawn from `rng`)."""
    nb, nr = spec.grid.beta_r[2], spec.grid.r[2]
    n = task.size
    if task.job == "critical":
        return {"delta_c": rng.uniform(0, 0.1, n), "delta_c_neg": rng.uniform(-0.1, 0, n)}
    r_lo = rng.uniform(-1, 0, (n, nb))
    r_lo[:, 0] = np.nan
    return {
        "labels": rng.integers(-2, SLOTS, (n, nb, nr)).astype(np.int8),
        "r_lo": r_lo, "r_hi": rng.uniform(0, 1, (n, nb)),
        "multi_interval": rng.integers(0, 2, (n, nb)).astype(np.int8),
        "area": rng.uniform(0, 3, n), "exists": rng.integers(0, 2, n).astype(np.int8),
        "primary": rng.integers(-1, SLOTS, n).astype(np.int8),
        "n_stable": rng.integers(0, 99, n), "n_diverged": rng.integers(0, 99, n),
        "n_undecided": rng.integers(0, 9, n),
        "eq_beta_r": rng.normal(size=(n, SLOTS)), "eq_r": rng.normal(size=(n, SLOTS)),
        "eq_kind": rng.integers(-1, 3, (n, SLOTS)).astype(np.int8),
        "eq_eig_re": rng.normal(size=(n, SLOTS, 2)), "eq_eig_im": rng.normal(size=(n, SLOTS, 2)),
    }


def write_fake(path, *, stop_after=None):
    """A synthetic atlas of atlas/tiny.toml at `path` (.part left unfinished after `stop_after`
    chunks); returns (spec, {(sweep, job): {var: full array}})."""
    spec = load_spec(ROOT / "atlas" / "tiny.toml")
    part = atlas_build.part_path(path)
    rng = np.random.default_rng(0)
    expected = {}
    with store.AtlasWriter.create(part, atlas_build.layouts(spec, SLOTS), spec_text=spec.text,
                                  spec_sha256=spec.sha256) as writer:
        for i, task in enumerate(atlas_build.chunk_tasks(spec)):
            if stop_after is not None and i == stop_after:
                return spec, expected
            arrays = fake(task, spec, rng)
            writer.write(task.sweep, task.job, task.index[: task.size], arrays)
            for k, v in arrays.items():
                expected.setdefault((task.sweep, task.job), {}).setdefault(k, []).append(v)
        writer.finish(path)
    return spec, {key: {k: np.concatenate(v) for k, v in d.items()} for key, d in expected.items()}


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
            for (name, job), arrays in expected.items():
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
    root = xr.open_dataset(path, engine="h5netcdf")
    assert root.attrs["format"] == store.FORMAT and root.attrs["complete"] == 1


def test_labels_are_chunked_per_condition_and_compressed(fake_atlas):
    path, _, _ = fake_atlas
    with h5py.File(path, "r") as f:
        labels = f["delta/labels"]
        assert labels.chunks == (1, 1, 1, 1, 1, 32, 32) and labels.compression == "gzip"


def test_incomplete_file_is_refused_but_its_progress_is_readable(tmp_path):
    path = tmp_path / "tiny.h5"
    write_fake(path, stop_after=2)
    part = atlas_build.part_path(path)
    assert part.exists() and not path.exists()
    assert store.progress(part) == (4, 4 + 3)  # the region chunks of both sweeps; 4 regions + 3 delta_c
    with pytest.raises(store.AtlasError, match=r"incomplete atlas \(4 of 7 conditions written, no "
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
                                  spec_sha256=spec.sha256) as writer:
        with pytest.raises(store.AtlasError, match="another build is writing this file"):
            store.AtlasWriter.resume(part, spec_sha256=spec.sha256)
        with pytest.raises(store.AtlasError, match=r"cannot finish, 0 of 7 conditions written"):
            writer.finish(tmp_path / "x.h5")
    with pytest.raises(store.AtlasError, match="was started from a different spec"):
        store.AtlasWriter.resume(part, spec_sha256="0" * 64)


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
