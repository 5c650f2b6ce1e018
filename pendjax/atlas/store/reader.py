"""The reader of an atlas (numpy and h5py only): `open_atlas` opens a file without a lock, checks
that it is an atlas of a version it reads and that its layout is sound (`check.check_layout`),
and gives each sweep as a `SweepData` in the codes and layout of the current format version.
"""

from __future__ import annotations

import json
import math
import pathlib

import h5py
import numpy as np

from ...conventions import NO_SLOT, Outcome
from ..errors import AtlasError
from . import integrity
from .files import PART_SUFFIX, Closing, h5read
from .check import RAW_ERRORS, check_codes, check_layout
from .schema import (DERIVED, FORMAT, FORMAT_VERSION, JOBS, ROOT_TEXT, SLOT_CODED, V1_NO_SLOT, VARIABLES,
                     as_text, edge_variables, limit_cycle_columns, sensitivity_record,
                     undecided_per_column)


def count_done(f: h5py.File) -> tuple[int, int]:
    """(conditions written, conditions in all) of an open atlas, both jobs (their done masks)."""
    done = total = 0
    for name in str(f.attrs.get("sweeps", "")).split():
        g = f[name]
        for mask in JOBS.values():
            if mask in g:
                m = g[mask][...]
                done, total = done + int(np.count_nonzero(m)), total + m.size
    return done, total


def _root_attributes(f: h5py.File, version: int) -> tuple[dict, bool]:
    """(the root attributes, type-checked: text as `str`, `format_version` and `complete` as
    `int`; whether their checksum was verified, which every version 4 file has)."""
    checked = integrity.verify(f, required=version >= 4)
    attrs = {k: (as_text(v) if isinstance(v, bytes) else v) for k, v in f.attrs.items()}
    for key in attrs:
        if key in ROOT_TEXT or key.startswith("version_"):
            attrs[key] = integrity.text(f.attrs, key)
    attrs["format_version"] = version
    attrs["complete"] = integrity.integer(f.attrs, "complete", 0, allowed=(0, 1))
    return attrs, checked


def open_checked(path, attributes: list | None = None) -> h5py.File:
    """Open `path` read-only and check that it is a pendjax atlas (complete or not) whose layout
    is sound (`check_layout`); `attributes`, if given, receives `_root_attributes`."""
    path = pathlib.Path(path)
    if not path.exists():
        raise AtlasError(f"{path}: no such file")
    try:
        f = h5read(path)
    except OSError as err:
        raise AtlasError(f"{path}: not a readable HDF5 file (truncated, damaged or not HDF5: "
                         f"{err})") from None
    try:
        fmt = f.attrs.get("format")
        if isinstance(fmt, bytes):
            fmt = fmt.decode(errors="replace")
        if fmt != FORMAT:
            raise AtlasError(f"{path}: not a pendjax atlas (root attribute 'format' is "
                             f"{integrity.shown(fmt)}, expected {FORMAT!r})")
        try:
            version = integrity.integer(f.attrs, "format_version", -1)
        except integrity.Invalid as err:
            raise AtlasError(f"{path}: damaged atlas, root: {err}") from None
        if not 1 <= version <= FORMAT_VERSION:
            raise AtlasError(f"{path}: atlas format version {version} is not supported by this "
                             f"pendjax (reads versions 1 to {FORMAT_VERSION})")
        try:
            attrs = _root_attributes(f, version)
        except integrity.Invalid as err:
            raise AtlasError(f"{path}: damaged atlas, root: {err}") from None
        check_layout(f, path, version, complete=attrs[0]["complete"] == 1)
        if attributes is not None:
            attributes[:] = attrs
    except AtlasError:
        f.close()
        raise
    except RAW_ERRORS as err:
        f.close()
        raise AtlasError(f"{path}: damaged atlas ({err})") from None
    return f



def progress(path) -> tuple[int, int]:
    """(conditions written, conditions in all) of an atlas file, complete or not (both jobs)."""
    with open_checked(path) as f:
        try:
            return count_done(f)
        except (OSError, KeyError, RuntimeError, ValueError) as err:
            raise AtlasError(f"{path}: damaged atlas ({err})") from None


class SweepData:
    """One sweep group of an open, checked atlas (read with `AtlasFile[name]`); `read` gives every
    variable in the codes and layout of the current format version, whatever the file's."""

    def __init__(self, group: h5py.Group, path, format_version: int):
        self._g, self._path, self._version = group, path, format_version
        self.format_version = format_version
        self.name = group.name.lstrip("/")
        self.dims: tuple[str, ...] = tuple(as_text(group.attrs["dims"]).split())
        self.ties: dict[str, str] = dict(t.split("=") for t in as_text(group.attrs["ties"]).split())
        self.description: str = as_text(group.attrs.get("description", ""))

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(self._g[d].shape[0] for d in self.dims)

    @property
    def refinement(self) -> dict | None:
        """The record of an adaptive sweep (format version 6, the group attribute `refinement`:
        `pendjax.atlas.rounds.record`), None for a sweep built on the spec's nodes only."""
        if "refinement" not in self._g.attrs:
            return None
        try:
            record = json.loads(integrity.text(self._g.attrs, "refinement"))
            ok = all(len(record["node_round"][a]) == self._g[a].shape[0] for a in record["axes"])
        except (integrity.Invalid, ValueError, KeyError, TypeError) as err:
            raise AtlasError(f"{self._path}: damaged atlas, {self.name}: attribute "
                             f"'refinement' is not a refinement record ({err})") from None
        if not ok:
            raise AtlasError(f"{self._path}: damaged atlas, {self.name}: attribute 'refinement' "
                             "does not match the sweep's axes")
        return record

    @property
    def sensitivity(self) -> list[dict] | None:
        """The parameters of the sweep's sensitivity datasets (format version 7, the group
        attribute `sensitivity`), one dict {path, value, units, symbol, long_name} per index of
        the `wrt` axis; None for a sweep without them."""
        if self._version < 7 or "sensitivity" not in self._g.attrs:
            return None
        return sensitivity_record(integrity.text(self._g.attrs, "sensitivity"))

    @property
    def size(self) -> int:
        return math.prod(self.shape)

    @property
    def varying(self) -> tuple[str, ...]:
        """Condition dimensions with more than one value."""
        return tuple(d for d, n in zip(self.dims, self.shape) if n > 1)

    @property
    def variables(self) -> tuple[str, ...]:
        """The variables `read` gives: those stored, and those derived for an older file."""
        return tuple(k for k, v in VARIABLES.items()
                     if k in self._g or (v.since > self._version and k in DERIVED))

    @property
    def intervals(self) -> int:
        """K, the stable r-intervals stored per column (1 in a file older than version 3)."""
        return self._g["interval"].shape[0] if self._version >= 3 else 1

    def axis(self, name: str) -> np.ndarray:
        """Values of a condition axis (tied ones included), `beta_r`, `r`, `slot`, `eig`,
        `interval`, `side` or (a sweep with sensitivity datasets) `wrt`."""
        if name not in self._g or name in VARIABLES:
            raise AtlasError(f"{self._path}: sweep {self.name!r} has no axis {name!r}")
        return self._read(name, ())

    def units(self, name: str) -> str:
        return as_text(self._g[name].attrs.get("units", ""))

    def long_name(self, name: str) -> str:
        return as_text(self._g[name].attrs.get("long_name", ""))

    def read(self, name: str, index=()) -> np.ndarray:
        """Variable `name` (optionally a slice `index` of it) as a numpy array: version 1's
        `V1_NO_SLOT` codes translated to `NO_SLOT`, the variables of version 3 derived for an
        older file (`_derived`); the grid `labels`, which the open did not read, checked for
        their codes."""
        if name not in self.variables:
            raise AtlasError(f"{self._path}: sweep {self.name!r} has no variable {name!r}; "
                             f"it has {', '.join(self.variables)}")
        if name not in self._g:
            data = self._derived(name)
            return data[index] if index != () else data
        data = self._read(name, index)
        if name == "labels":
            try:
                check_codes(name, data, self._g["slot"].size, self._version)
            except integrity.Invalid as err:
                raise AtlasError(f"{self._path}: damaged atlas, {self.name}/{name}: {err}") from None
        if self._version == 1 and name in SLOT_CODED:
            data = np.where(data == V1_NO_SLOT, NO_SLOT, data).astype(data.dtype)[()]
        return data

    def _derived(self, name: str) -> np.ndarray:
        """A version 3 or 5 variable of an older file: the cycle counts and runs from `labels` (none:
        it was built without cycle detection); its column envelope [r_lo, r_hi] as the one
        interval of each column with a stable point (a gap of a `multi_interval` column is not
        known there), the UNDECIDED points per column and the window's clipping
        (`edge_variables`) from `labels`, which every version stores."""
        if name == "n_undecided_column":
            return undecided_per_column(self.read("labels"))
        if name in ("edge_points", "edge_fraction"):
            return edge_variables(self.read("labels"))[name]
        if name in ("n_limit_cycle_column", "limit_cycle_lo", "limit_cycle_hi"):
            return limit_cycle_columns(self.read("labels"), self.axis("r"))[name]
        if name == "n_limit_cycle":
            return np.sum(self.read("labels") == Outcome.LIMIT_CYCLE, axis=(-2, -1), dtype=np.int32)
        if name == "n_intervals":
            return np.isfinite(self._read("r_lo", ())).astype(np.int16)
        return self._read({"interval_lo": "r_lo", "interval_hi": "r_hi"}[name], ())[..., None]

    def _read(self, name, index):
        try:
            return self._g[name][index] if index != () else self._g[name][...]
        except RAW_ERRORS as err:
            raise AtlasError(f"{self._path}: damaged atlas, cannot read {self.name}/{name} "
                             f"({err})") from None


class AtlasFile(Closing):
    """A validated atlas file, open for reading (use as a context manager or call `close`).

    - `path`, `attrs` (root attributes as a dict, type-checked), `spec_text`, `complete`,
      `format_version`, `sweeps` (names), `attributes_checked` (whether the attributes carry
      checksums, verified: format version 4; an older file opens unchecked).
    - `atlas[name]` → `SweepData` of that sweep.
    """

    def __init__(self, path, *, allow_incomplete: bool = False):
        self.path = pathlib.Path(path)
        root = []
        self._f = open_checked(self.path, root)
        self.attrs, self.attributes_checked = root
        self.complete = self.attrs["complete"] == 1
        self.format_version = self.attrs["format_version"]
        self.sweeps: tuple[str, ...] = tuple(str(self.attrs.get("sweeps", "")).split())
        if not self.complete and not allow_incomplete:
            done, total = count_done(self._f)
            self.close()
            final = self.path.name.removesuffix(PART_SUFFIX)
            raise AtlasError(f"{self.path}: incomplete atlas ({done} of {total} conditions written, "
                             f"no completion marker); continue the build with `pendjax atlas build "
                             f"SPEC -o {final} --resume`")

    @property
    def spec_text(self) -> str:
        return str(self.attrs.get("spec", ""))

    @property
    def versions(self) -> dict[str, str]:
        return {k.removeprefix("version_"): str(v) for k, v in self.attrs.items()
                if k.startswith("version_")}

    def progress(self) -> tuple[int, int]:
        return count_done(self._f)

    def __getitem__(self, name: str) -> SweepData:
        if name not in self.sweeps:
            raise AtlasError(f"{self.path}: no sweep {name!r}; it has {', '.join(self.sweeps)}")
        return SweepData(self._f[name], self.path, self.format_version)

    def close(self) -> None:
        if self._f is not None:
            self._f.close()
            self._f = None


def open_atlas(path, *, allow_incomplete: bool = False) -> AtlasFile:
    """Open and validate an atlas; raises `AtlasError` for a missing, foreign, truncated,
    damaged (a layout `check_layout` refuses, a failed checksum when data are read) or (unless
    `allow_incomplete`) incomplete file."""
    return AtlasFile(path, allow_incomplete=allow_incomplete)

