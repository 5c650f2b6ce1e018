"""Crafted and forged atlas files (issue 29): a file that declares more data than it stores, an
attribute changed or damaged, values forged with valid checksums, attributes of the wrong type,
are each refused with one `AtlasError` naming the file, the object and the problem (one line
from the CLI, no traceback), before any large allocation; and δ_c's reason is stored and shown."""

import json
import re
import tracemalloc
import zlib

import h5py
import numpy as np
import pytest

from pendjax import budget
from pendjax.atlas import build as atlas_build
from pendjax.atlas import store
from pendjax.atlas.store import integrity
from pendjax.atlas.errors import AtlasError
from pendjax.atlas.spec import load_spec
from pendjax.cli import main
from pendjax.conventions import ContinuationEvent, EquilibriumKind
from atlas_files import as_older, copy, edit, write_fake
from helpers import ROOT

MiB = 2**20


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    """A small complete atlas of atlas/tiny.toml (synthetic values, consistent as a build's):
    sweeps `delta` (2 conditions, one δ_c) and `slip` (2 tied conditions, two δ_c)."""
    path = tmp_path_factory.mktemp("forgery") / "good.h5"
    write_fake(path)
    return path


def refused(path, match: str, capsys, **kwargs) -> None:
    """`open_atlas` raises `AtlasError` naming the file and matching `match`; so does
    `pendjax atlas info`, in one line without a traceback."""
    pattern = re.escape(str(path)) + ".*" + match
    with pytest.raises(AtlasError, match=pattern):
        store.open_atlas(path, **kwargs).close()
    if kwargs:
        return
    assert main(["atlas", "info", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("pendjax: error: ") and len(err.strip().splitlines()) == 1, err
    assert re.search(pattern, err), err


def set_attribute(path, obj: str, name: str, value, reseal: bool = True) -> None:
    """Set an attribute of the object `obj` ("/" the root) and, as a forger would, recompute
    the object's attribute checksum (`reseal`)."""
    with h5py.File(path, "r+") as f:
        f[obj].attrs[name] = value
        if reseal:
            integrity.seal(f[obj])


def peak_bytes(fn) -> int:
    """Peak Python/numpy memory allocated while `fn()` runs (tracemalloc)."""
    tracemalloc.start()
    try:
        fn()
    finally:
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    return peak


def open_quietly(path, **kwargs) -> None:
    try:
        store.open_atlas(path, **kwargs).close()
    except AtlasError:
        pass


def test_the_good_file_reads_with_its_attributes_checked(good, capsys):
    with store.open_atlas(good) as atlas:
        assert atlas.complete and atlas.format_version == 7 and atlas.attributes_checked
    assert main(["atlas", "info", str(good)]) == 0
    assert "pendjax-atlas v7, complete" in capsys.readouterr().out


# -- memory from a crafted file (declared sizes against what is stored) ------------------------------


def crafted_axis(path, compressed: bool) -> None:
    """Replace the axis `delta/vx` by one declaring 256 MiB: no chunk stored, or (`compressed`)
    one deflate chunk of a few bytes claiming to hold all of it (checksums and attributes
    resealed, so only the sizes lie)."""
    n = 256 * MiB // 8
    with h5py.File(path, "r+") as f:
        attrs = {k: v for k, v in f["delta/vx"].attrs.items() if k not in integrity.UNSEALED}
        del f["delta/vx"]
        d = f["delta"].create_dataset("vx", shape=(n,), dtype="f8", chunks=(n,), fletcher32=True,
                                      compression="gzip" if compressed else None)
        if compressed:
            d.id.write_direct_chunk((0,), zlib.compress(bytes(4096)))
        d.attrs.update(attrs)
        integrity.seal(d)


@pytest.mark.parametrize("compressed, match", [
    (False, r"delta/vx: declares \(33554432,\) \(256 MiB\) but stores 0 of its 1 chunks"),
    (True, r"delta/vx: declares \(33554432,\) \(256 MiB\) but its \d+ bytes of stored data "
           r"cannot hold it"),
])
def test_a_dataset_declaring_more_than_it_stores_is_refused_before_it_is_read(
        good, tmp_path, capsys, compressed, match):
    bad = copy(good, tmp_path)
    crafted_axis(bad, compressed)
    assert bad.stat().st_size < 1 * MiB
    refused(bad, match, capsys)
    assert peak_bytes(lambda: open_quietly(bad)) < 16 * MiB  # was 256 MiB: the axis was read
    set_attribute(bad, "/", "complete", 0, reseal=False)  # an incomplete file's axes are stored too
    refused(bad, match, capsys, allow_incomplete=True)
    assert peak_bytes(lambda: open_quietly(bad, allow_incomplete=True)) < 16 * MiB


def test_an_incomplete_file_reads_no_more_unwritten_data_than_the_memory_limit(tmp_path, capsys):
    path = tmp_path / "tiny.h5"
    write_fake(path, stop_after=1)
    part = atlas_build.part_path(path)
    store.open_atlas(part, allow_incomplete=True).close()  # its unwritten chunks are fill values
    with budget.override(memory=1000):
        refused(part, r"damaged atlas, /: declares \d+ bytes of data it does not store, above the "
                r"memory limit 1000 bytes \(PENDJAX_MAX_MEMORY\)", capsys, allow_incomplete=True)


def test_a_dataset_that_is_not_part_of_the_format_is_refused_unread(good, tmp_path, capsys):
    bad = copy(good, tmp_path)
    with h5py.File(bad, "r+") as f:
        f["slip"].create_dataset("junk", shape=(256 * MiB,), dtype="i1", chunks=(MiB,), fletcher32=True)
    refused(bad, r"slip/junk: not a variable or axis of the format", capsys)
    assert peak_bytes(lambda: open_quietly(bad)) < 16 * MiB


# -- attribute checksums ---------------------------------------------------------------------------


@pytest.mark.parametrize("obj, name, value, where", [
    ("/", "vehicle", None, "root"),
    ("/", "spec_sha256", "0" * 64, "root"),
    ("delta", "description", "steering, others NOMINAL", "delta"),
    ("slip/r_hi", "long_name", "upper bound of nothing", "slip/r_hi"),
    ("delta/delta_c_reason", "flag_meanings", "no_fold saddle_node other_event failed not_computed",
     "delta/delta_c_reason"),
])
def test_a_changed_attribute_fails_its_checksum(good, tmp_path, capsys, obj, name, value, where):
    bad = copy(good, tmp_path)
    if value is None:  # the recorded car, one number changed
        with h5py.File(bad, "r") as f:
            value = f.attrs[name].replace('"value": 2000.0', '"value": 2001.0')
        assert value != h5py.File(good, "r").attrs[name]
    set_attribute(bad, obj, name, value, reseal=False)
    refused(bad, re.escape(f"damaged atlas, {where}: its attributes do not match their checksum"),
            capsys)


def test_single_byte_flips_in_attributes_are_refused(good, tmp_path):
    """A flipped byte inside the stored text of attributes the readers use (at the first place
    the file stores it: every string of the file is an attribute)."""
    data = good.read_bytes()
    with h5py.File(good, "r") as f:
        texts = [f.attrs["title"], f.attrs["spec_sha256"], f["delta"].attrs["description"],
                 f["slip"].attrs["ties"], f["slip/r_hi"].attrs["long_name"],
                 f["delta/delta_c_reason"].attrs["flag_meanings"], f.attrs["vehicle"]]
    for k, value in enumerate(texts):
        at = data.find(value.encode())
        assert at > 0, value
        flipped = bytearray(data)
        flipped[at + len(value) // 2] ^= 0x04
        bad = tmp_path / f"flip{k}.h5"
        bad.write_bytes(bytes(flipped))
        with pytest.raises(AtlasError, match=re.escape(str(bad))):
            store.open_atlas(bad).close()


def test_a_removed_checksum_is_refused_and_an_older_file_opens_unchecked(good, tmp_path, capsys):
    bad = copy(good, tmp_path)
    with h5py.File(bad, "r+") as f:
        del f["slip/area"].attrs[integrity.ATTRIBUTES_SHA256]
    refused(bad, r"slip/area: no attribute checksum \(every object of a version 4 file has one\)",
            capsys)
    older = copy(good, tmp_path, "v3.h5")
    as_older(older, 3)
    with store.open_atlas(older) as atlas:
        assert atlas.format_version == 3 and not atlas.attributes_checked
    assert main(["atlas", "info", str(older), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["attributes_checked"] is False
    assert main(["atlas", "info", str(older)]) == 0
    assert "(attributes not checksummed: written before format version 4)" in capsys.readouterr().out


# -- forged values with valid checksums: the invariants --------------------------------------------


def swap(lo: str, hi: str):
    """A forgery swapping the stored values of `lo` and `hi` of one sweep group."""
    def damage(path):
        with h5py.File(path, "r+") as f:
            a, b = f[lo][...], f[hi][...]
            f[lo][...], f[hi][...] = b, a
    return damage


def first_stable_column(v):
    """`v` with its first finite column entry negated (a sign forged where the data hold one)."""
    out = v.copy()
    out.flat[np.flatnonzero(np.isfinite(v))[0]] *= -1
    return out


@pytest.mark.parametrize("damage, match", [
    (lambda p: edit(p, "delta/n_intervals", lambda v: np.where(v > 0, -v, v)),
     r"delta/n_intervals: interval counts outside \[0, 32\]"),
    (lambda p: edit(p, "slip/n_intervals", lambda v: v + 40), r"slip/n_intervals: interval counts "
     r"outside \[0, 32\]"),
    (swap("delta/interval_lo", "delta/interval_hi"),
     r"delta/interval_hi: interval_lo > interval_hi \(swapped bounds\)"),
    (swap("slip/r_lo", "slip/r_hi"), r"slip/r_hi: r_lo > r_hi \(swapped bounds\)"),
    (lambda p: [edit(p, f"slip/interval_{end}", lambda v: v[..., ::-1]) for end in ("lo", "hi")],
     r"slip/interval_lo: the stored intervals are not the first min\(n_intervals, M\)"),
    (lambda p: edit(p, "delta/n_stable", lambda v: v - 5000), r"delta/n_stable: counts outside "
     r"\[0, 1024\] \(the grid points of a condition\)"),
    (lambda p: edit(p, "delta/n_diverged", lambda v: np.full_like(v, 1024)),
     r"delta/n_stable: n_stable \+ n_diverged \+ n_undecided \+ n_limit_cycle exceed the 1024 grid "
     r"points"),
    (lambda p: edit(p, "slip/n_undecided_column", lambda v: v[..., ::-1] * 0),
     r"slip/n_undecided_column: the columns' counts do not add up to n_undecided"),
    (lambda p: edit(p, "delta/exists", lambda v: np.ones_like(v)),
     r"delta/exists: not 1 exactly where an equilibrium is stable"),
    (lambda p: edit(p, "slip/eq_kind", lambda v: np.where(v == EquilibriumKind.STABLE,
                                                          EquilibriumKind.SADDLE, v)),
     r"slip/exists: not 1 exactly where an equilibrium is stable"),
    (lambda p: edit(p, "delta/delta_c", first_stable_column), r"delta/delta_c: values outside "
     r"\(0, pi/2\) rad: -0\.0"),
    (lambda p: edit(p, "slip/delta_c_neg_reason", lambda v: np.zeros_like(v)),
     r"slip/delta_c_neg_reason: not saddle_node exactly where delta_c_neg is finite"),
    (lambda p: edit(p, "slip/done", lambda v: np.zeros_like(v)),
     r"slip/done: the file is marked complete, but 2 conditions are not written"),
    (lambda p: edit(p, "delta/delta", lambda v: v[::-1].copy()),
     r"delta/delta: values are not strictly increasing"),
])
def test_forged_values_with_valid_checksums_break_an_invariant(good, tmp_path, capsys, damage,
                                                               match):
    bad = copy(good, tmp_path)
    damage(bad)
    refused(bad, match, capsys)


def test_forged_grid_labels_are_refused_when_read(good, tmp_path):
    bad = copy(good, tmp_path)
    edit(bad, "delta/labels", lambda v: np.where(v == 0, 7, v))
    with store.open_atlas(bad) as atlas:  # the open does not read the grid labels
        with pytest.raises(AtlasError, match=re.escape(str(bad)) + r".*delta/labels: holds codes "
                           r"outside \[-1, -2, -3, -6, 0, 1, 2\]"):
            atlas["delta"].read("labels")


# -- attributes of the wrong type --------------------------------------------------------------------


@pytest.mark.parametrize("obj, name, value, match", [
    ("/", "complete", "yes", r"root: attribute 'complete' is str 'yes', expected one of 0, 1"),
    ("/", "complete", np.array([1, 1]), r"root: attribute 'complete' is an array of int64 \(2,\)"),
    ("/", "complete", 2, r"root: attribute 'complete' is int64 2, expected one of 0, 1"),
    ("/", "complete", 1.0, r"root: attribute 'complete' is float64 1.0, expected one of 0, 1"),
    ("/", "format_version", "4", r"root: attribute 'format_version' is str '4', expected an "
                                 r"integer"),
    ("/", "created", np.arange(3.0), r"root: attribute 'created' is an array of float64 \(3,\), "
                                     r"expected a string"),
    ("/", "sweeps", 7, r"root: attribute 'sweeps' is int64 7, expected a string"),
    ("delta", "dims", np.array([b"delta", b"vx"]), r"delta: attribute 'dims' is an array"),
    ("slip", "ties", "slip_r", r"slip: attributes dims='delta vx slip_f load_shift' ties='slip_r='"),
    ("slip/r_hi", "units", 3, r"slip/r_hi: attribute 'units' is int64 3, expected a string"),
])
def test_an_attribute_of_the_wrong_type_is_one_clear_error(good, tmp_path, capsys, obj, name, value,
                                                           match):
    bad = copy(good, tmp_path)
    set_attribute(bad, obj, name, value)
    refused(bad, match, capsys)
    assert main(["atlas", "info", str(bad), "--json"]) == 2
    assert "Traceback" not in capsys.readouterr().err


# -- δ_c's reason ------------------------------------------------------------------------------------


def test_info_says_why_each_delta_c_is_nan(good, capsys):
    with store.open_atlas(good) as atlas:
        reasons = {name: atlas[name].read("delta_c_neg_reason").ravel() for name in atlas.sweeps}
        assert reasons["delta"].tolist() == [ContinuationEvent.NO_FOLD]  # see `write_fake`
        reason = atlas["delta"]._g["delta_c_reason"].attrs
        assert reason["flag_meanings"] == "saddle_node no_fold other_event failed not_computed"
        np.testing.assert_array_equal(reason["flag_values"], [0, 1, 2, 3, -3])
    assert main(["atlas", "info", str(good)]) == 0
    out = capsys.readouterr().out
    assert "  delta_c(-) = nan rad (no fold up to delta_max or the window's edge)" in out
    slip = [int(np.count_nonzero(reasons["slip"] == e)) for e in ContinuationEvent]
    assert main(["atlas", "info", str(good), "--json"]) == 0
    info = {s["name"]: s for s in json.loads(capsys.readouterr().out)["sweeps"]}
    want = {e.name.lower(): n for e, n in zip(ContinuationEvent, slip) if n}
    assert info["slip"]["delta_c_neg"]["reasons"] == want
    assert info["delta"]["delta_c_neg"]["reasons"] == {"no_fold": 1}
    assert info["delta"]["delta_c"]["reasons"] == {"saddle_node": 1}


def test_an_older_atlas_says_the_reason_is_not_stored(good, tmp_path, capsys):
    older = copy(good, tmp_path, "v3.h5")
    as_older(older, 3)
    assert main(["atlas", "info", str(older)]) == 0
    assert "  delta_c(-) = nan rad (reason not stored)" in capsys.readouterr().out
    assert main(["atlas", "info", str(older), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)["sweeps"][0]
    assert info["delta_c_neg"]["count"] == 0 and info["delta_c_neg"]["reasons"] is None


def test_the_build_stores_the_reason_of_each_delta_c():
    """The δ_c job of atlas/tiny.toml returns, beside δ_c, the `ContinuationEvent` that
    `critical_steering_info` reports for the same conditions."""
    import pendjax as pj
    from pendjax.critical import critical_steering_info

    spec = load_spec(ROOT / "atlas" / "tiny.toml")
    task = next(t for t in atlas_build.chunk_tasks(spec) if t.job == "critical")
    arrays = atlas_build.run_task(spec.bundle(), task)
    assert set(arrays) == set(store.job_variables("critical"))
    options = pj.ContinuationOptions(window=spec.grid.window)
    sweep = spec.sweep(task.sweep)  # the job's conditions: the sweep's at its first δ, δ = 0
    first = {k: np.take(np.reshape(v, sweep.shape), 0, axis=sweep.dims.index("delta")).reshape(-1)
             for k, v in sweep.conditions().items()}
    cond = pj.Condition(**{**{k: v[task.index] for k, v in first.items()},
                           "delta": np.zeros(task.index.size)})
    for name, side in (("delta_c", 1), ("delta_c_neg", -1)):
        info = critical_steering_info(spec.model(), cond, options, side=side)
        np.testing.assert_array_equal(arrays[f"{name}_reason"], np.asarray(info.event)[: task.size])
        assert arrays[f"{name}_reason"].dtype == np.int8
        np.testing.assert_array_equal(np.isfinite(arrays[name]),
                                      arrays[f"{name}_reason"] == ContinuationEvent.SADDLE_NODE)
