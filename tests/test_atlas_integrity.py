"""Damaged and forged atlas files: every reader (`open_atlas`, `Lookup.open`, `Atlas.open`,
`pendjax atlas info`) refuses them with one `AtlasError` naming the file and the dataset, never a
raw h5py/numpy error and never a silently different answer."""

import re

import h5py
import numpy as np
import pytest

from pendjax.atlas.store import integrity
from pendjax.atlas.errors import AtlasError
from pendjax.atlas.lookup import Lookup
from pendjax.atlas.query import Atlas
from pendjax.atlas.store import FORMAT_VERSION, open_atlas
from pendjax.cli import main
from atlas_files import copy, edit
from helpers import random_full_queries, write_synthetic


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    return write_synthetic(tmp_path_factory.mktemp("integrity") / "good.h5")


def zero_bytes(path, dataset: str, offset: int = 0, count: int = 2) -> None:
    """Zero `count` bytes of the stored data of `dataset` (its first chunk), `offset` bytes in."""
    with h5py.File(path, "r") as f:
        start = f[dataset].id.get_chunk_info(0).byte_offset
    with open(path, "r+b") as raw:
        raw.seek(start + offset)
        raw.write(bytes(count))


def replace(path, dataset: str, data) -> None:
    """Put `data` in place of `dataset` with its attributes (with checksums of both, so only the
    layout is wrong)."""
    with h5py.File(path, "r+") as f:
        attrs = {k: v for k, v in f[dataset].attrs.items() if k not in integrity.UNSEALED}
        del f[dataset]
        new = f.create_dataset(dataset, data=data, fletcher32=True)
        new.attrs.update(attrs)
        integrity.seal(new)


def delete(path, dataset: str) -> None:
    with h5py.File(path, "r+") as f:
        del f[dataset]


def assert_refused(path, match: str, capsys) -> None:
    """Every reader raises `AtlasError` with `match` (which names the dataset) and the file."""
    pattern = re.escape(str(path)) + ".*" + match
    for reader in (open_atlas, Lookup.open, Atlas.open):
        with pytest.raises(AtlasError, match=pattern):
            reader(path).close() if reader is open_atlas else reader(path)
    assert main(["atlas", "info", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("pendjax: error: ") and len(err.strip().splitlines()) == 1, err
    assert re.search(pattern, err), err


def test_the_good_file_reads(good, capsys):
    assert main(["atlas", "info", str(good)]) == 0
    assert f"pendjax-atlas v{FORMAT_VERSION}, complete" in capsys.readouterr().out


def test_zeroed_bytes_of_a_dataset_fail_its_checksum(good, tmp_path, capsys):
    # uncompressed, so a silent change of an answer without the checksum
    bad = copy(good, tmp_path)
    zero_bytes(bad, "vx/exists")
    assert_refused(bad, r"vx/exists: unreadable .*filter returned failure", capsys)
    bad = copy(good, tmp_path, "bad2.h5")
    zero_bytes(bad, "full/interval_hi", offset=12)
    assert_refused(bad, r"full/interval_hi: unreadable", capsys)


@pytest.mark.parametrize("damage, match", [
    (lambda p: delete(p, "vx/vx"), r"vx/vx: missing"),
    (lambda p: replace(p, "slip/r_hi", np.zeros((1, 1, 2, 1, 5))), r"slip/r_hi: shape \(1, 1, 2, 1, 5\)"),
    (lambda p: replace(p, "full/beta_r", np.array([np.linspace(-0.5, 0.5, 9).tobytes()])),
     r"full/beta_r: .*expected 1-D of at least 2"),
    (lambda p: replace(p, "full/beta_r", np.frombuffer(np.linspace(-0.5, 0.5, 9).tobytes(), np.uint8)),
     r"full/beta_r: .*expected floats"),
    (lambda p: edit(p, "vx/vx", lambda v: np.where(np.arange(v.size) == 2, np.nan, v)),
     r"vx/vx: holds NaN"),
    (lambda p: edit(p, "vx/vx", lambda v: v[::-1]), r"vx/vx: values are not strictly increasing"),
    (lambda p: edit(p, "vx/exists", lambda v: v + 2), r"vx/exists: holds codes outside \[0, 1\]"),
    (lambda p: replace(p, "vx/n_intervals", np.zeros((1, 4, 1, 1, 1, 9), np.float32)),
     r"vx/n_intervals: dtype float32, expected i2"),
])
def test_a_broken_layout_names_the_dataset(good, tmp_path, capsys, damage, match):
    bad = copy(good, tmp_path)
    damage(bad)
    assert_refused(bad, match, capsys)


def test_a_foreign_layout_with_a_forged_format_attribute(tmp_path, capsys):
    forged = tmp_path / "forged.h5"
    with h5py.File(forged, "w") as f:
        f.attrs.update({"format": "pendjax-atlas", "format_version": 3, "complete": 1})
        f["x"] = np.arange(3.0)
    assert_refused(forged, r"the root attribute 'sweeps' names no sweep group", capsys)
    with h5py.File(forged, "r+") as f:
        f.attrs["sweeps"] = "x"
    assert_refused(forged, r"damaged atlas, x: the sweep group is missing", capsys)
    with h5py.File(forged, "r+") as f:
        del f["x"]
        f.create_group("x").attrs["dims"] = "speed"
    assert_refused(forged, r"damaged atlas, x: attributes dims='speed'", capsys)


def test_random_byte_flips_are_refused_or_change_nothing(good, tmp_path):
    q = random_full_queries(np.random.default_rng(0), 500)
    q["beta_r"] = np.random.default_rng(1).uniform(-0.5, 0.5, 500)
    want = Lookup.open(good).classify(**q, out_of_range="nan")
    data = good.read_bytes()
    rng = np.random.default_rng(2)
    refused = 0
    for trial in range(40):
        flipped = bytearray(data)
        for at in rng.integers(0, len(data), 4):
            flipped[at] ^= 1 << int(rng.integers(0, 8))
        bad = tmp_path / f"flip{trial}.h5"
        bad.write_bytes(bytes(flipped))
        try:
            got = Lookup.open(bad).classify(**q, out_of_range="nan")
        except AtlasError as err:
            assert str(bad) in str(err)
            refused += 1
            with pytest.raises(AtlasError):
                Atlas.open(bad)
            continue
        np.testing.assert_array_equal(got.label, want.label, err_msg=f"trial {trial}")
        np.testing.assert_array_equal(got.margin, want.margin, err_msg=f"trial {trial}")
    assert refused > 10, refused  # most flips land in checksummed data or metadata
