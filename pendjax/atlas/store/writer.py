"""The writer of an atlas (numpy and h5py only): `AtlasWriter` creates a `.part` file with every
sweep group laid out, writes it chunk by chunk in SWMR mode, salvages one whose writer was killed
with it open (`salvage`), and renames it into place when complete. It holds the output's
`OutputLock` throughout (`lock`).
"""

from __future__ import annotations

import datetime
import importlib.metadata
import json
import math
import os
import pathlib
import platform
from collections.abc import Mapping

import h5py
import numpy as np

from .. import bound, provenance
from ..errors import AtlasError
from . import integrity, points
from .files import Closing, h5open, h5read, h5write, temporary_path
from .lock import OutputLock, writer_lock
from .reader import count_done, open_checked
from .schema import (CONVENTIONS, DEPENDENCIES, FORMAT, FORMAT_VERSION, GROUP_EXTRA, INDEX_AXES,
                     JOBS, REFERENCES, SIDE_COUNT, VARIABLES, WRT, WRT_LONG_NAME, Axis,
                     GroupLayout, as_text, job_variables)


def dependency_versions() -> dict[str, str]:
    """Versions of Python, HDF5 and the packages that shape the results (from package metadata)."""
    out = {"python": platform.python_version(), "hdf5": h5py.version.hdf5_version}
    for name in DEPENDENCIES + ("pendjax",):
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            pass
    return out


def _now() -> str:
    return datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")


def _create_group(f: h5py.File, layout: GroupLayout, intervals: int) -> None:
    """Lay out the group of one sweep: every dataset chunked with a Fletcher-32 checksum."""
    g = f.create_group(layout.name)
    g.attrs["description"] = layout.description
    g.attrs["dims"] = " ".join(a.name for a in layout.dims)
    g.attrs["ties"] = " ".join(f"{a.name}={a.along}" for a in layout.tied)
    g.attrs["n_conditions"] = math.prod(layout.shape)
    g.attrs.update(dict(layout.attrs))
    sizes = {"slot": layout.slots, "eig": 2, "interval": intervals, "side": SIDE_COUNT}
    scales = [*layout.dims, layout.beta_r, layout.r,
              *(Axis(k, np.arange(n, dtype="i4"), "1", INDEX_AXES[k]) for k, n in sizes.items())]
    if layout.sensitivity:
        g.attrs["sensitivity"] = layout.sensitivity
        n = len(json.loads(layout.sensitivity))
        scales.append(Axis(WRT, np.arange(n, dtype="i4"), "1", WRT_LONG_NAME))
        sizes[WRT] = n
    for ax in scales:
        d = g.create_dataset(ax.name, data=np.asarray(ax.values), fletcher32=True)
        d.make_scale(ax.name)
        d.attrs["units"], d.attrs["long_name"] = ax.units, ax.long_name
    for ax in layout.tied:
        d = g.create_dataset(ax.name, data=np.asarray(ax.values), fletcher32=True)
        d.dims[0].attach_scale(g[ax.along])
        d.attrs["units"], d.attrs["long_name"] = ax.units, ax.long_name
    cond_dims = tuple(a.name for a in layout.dims)
    sizes.update({a.name: a.values.size for a in scales})
    for name, var in VARIABLES.items():
        if (var.job == "critical" and not layout.critical
                or var.sensitivity and not layout.sensitivity):
            continue
        dims = var.dimensions(cond_dims)
        shape = tuple(sizes[d] for d in dims)
        dtype = np.dtype(layout.dtype if var.dtype == "f" else var.dtype)
        ncond = len(dims) - len(var.dimensions(()))
        if shape[ncond:]:  # one chunk per condition, compressed
            opts = dict(chunks=(1,) * ncond + shape[ncond:], compression="gzip", compression_opts=4,
                        shuffle=True)
        else:
            opts = dict(chunks=True)
        d = g.create_dataset(name, shape=shape, dtype=dtype, fillvalue=dtype.type(var.fill),
                             fletcher32=True, **opts)
        for i, dim in enumerate(dims):
            d.dims[i].attach_scale(g[dim])
        d.attrs["units"], d.attrs["long_name"] = var.units, var.long_name
        if var.flags is not None:
            d.attrs.update(var.flag_attributes(layout.slots))
        coords = [a.name for a in layout.tied if a.along in dims]
        if coords:
            d.attrs["coordinates"] = " ".join(coords)
    for obj in (g, *g.values()):  # every attribute written, scales attached
        integrity.seal(obj)



class AtlasWriter(Closing):
    """The single writer of a `.part` file: create or resume it, write chunks, finish and rename.

    The writer holds the output's `OutputLock` (the one this process holds, or its own, released
    by `close`); one writer at a time per output. A new file is written under `<part>.tmp` and
    renamed to `<part>` once its header is complete, so `<part>` never exists half made. The
    file is opened for each chunk and closed after it, in SWMR mode (`files.h5write`): data first,
    then the chunk's done entries, so at every moment the file on disk holds whole chunks, and
    a kill loses at most the chunk being written.
    """

    def __init__(self, part: pathlib.Path, lock: OutputLock, owned: bool):
        self.part = pathlib.Path(part)
        self._lock, self._owned = lock, owned
        lock.writer = self

    @classmethod
    def create(cls, part, layouts, *, spec_text: str, spec_sha256: str, intervals: int,
               title: str = "", model=None, attrs: Mapping = {}):
        """A new `.part` file with every group laid out and nothing done (an existing one is
        replaced).

        **Arguments:**
        - `layouts`: the `GroupLayout` of each sweep; `intervals`: K, the stable r-intervals
          stored per column (the `interval` dimension, `SummaryOptions.max_intervals` of the build).
        - `spec_text`, `spec_sha256`: the spec, stored verbatim with its hash (resume checks it).
        - `title`: the CF `title` (default: a generic one); `model`: the resolved `RearSlipModel`,
          recorded as the JSON attributes of `provenance.model_attributes` (every number with its
          unit); `attrs`: further root attributes.
        """
        part = pathlib.Path(part)
        lock, owned = writer_lock(part)
        tmp = temporary_path(part)
        try:
            versions = dependency_versions()
            pendjax_version = versions.get("pendjax", "unknown")
            with h5open(tmp, "w") as f:
                points.passed("created")
                f.attrs["format"] = FORMAT
                f.attrs["format_version"] = FORMAT_VERSION
                f.attrs["Conventions"] = CONVENTIONS
                f.attrs["title"] = title or "pendjax stability atlas"
                f.attrs["source"] = f"pendjax {pendjax_version}"
                f.attrs["references"] = REFERENCES
                f.attrs["history"] = (f"pendjax {pendjax_version}: atlas build from the spec in the "
                                      f"attribute 'spec' (sha256 {spec_sha256[:12]}); UTC times in "
                                      "'created' and 'completed'")
                f.attrs["complete"] = np.int8(0)
                f.attrs["created"] = _now()
                f.attrs["completed"] = ""
                f.attrs["spec"] = spec_text
                f.attrs["spec_sha256"] = spec_sha256
                f.attrs["sweeps"] = " ".join(lay.name for lay in layouts)
                f.attrs["pendjax_version"] = pendjax_version
                for k, v in versions.items():
                    f.attrs[f"version_{k}"] = v
                if model is not None:
                    f.attrs.update(provenance.model_attributes(model))
                for k, v in attrs.items():
                    f.attrs[k] = v
                integrity.seal(f)
                for layout in layouts:
                    _create_group(f, layout, intervals)
            points.passed("header")
            os.replace(tmp, part)
            points.passed("part")
        except BaseException:
            tmp.unlink(missing_ok=True)
            if owned:
                lock.close()
            raise
        return cls(part, lock, owned)

    @classmethod
    def resume(cls, part, *, spec_sha256: str):
        """Reopen an interrupted `.part` file built from the same spec text; one whose writer
        was killed while it had the file open is first copied into a fresh file (`salvage`)."""
        part = pathlib.Path(part)
        lock, owned = writer_lock(part)
        try:
            with open_checked(part) as f:
                version = int(f.attrs["format_version"])
                if version != FORMAT_VERSION:
                    raise AtlasError(f"{part}: was started by a pendjax writing format version "
                                     f"{version}; this one writes {FORMAT_VERSION}: rebuild with "
                                     "--overwrite")
                if f.attrs.get("spec_sha256") != spec_sha256:
                    raise AtlasError(f"{part}: was started from a different spec; rebuild with "
                                     "--overwrite, or resume with the spec it was started from")
                killed = f.swmr_mode  # only readable as an SWMR reader: its writer was killed
            if killed:
                salvage(part)
        except BaseException:
            if owned:
                lock.close()
            raise
        return cls(part, lock, owned)

    def pending(self, group: str, job: str) -> np.ndarray:
        """Flat (C-order) indices of the conditions of `job` in `group` not yet written."""
        with h5open(self.part, "r") as f:
            g = f[group]
            if JOBS[job] not in g:
                return np.zeros(0, dtype=int)
            return np.flatnonzero(g[JOBS[job]][...] == 0)

    def write(self, group: str, job: str, flat_index, arrays: Mapping[str, np.ndarray]) -> None:
        """Write one chunk: `arrays[name][i]` is the value of variable `name` at `flat_index[i]`."""
        flat_index = np.asarray(flat_index)
        with h5write(self.part) as f:
            g = f[group]
            mask = g[JOBS[job]]
            runs = hyperslab_runs(np.unravel_index(flat_index, mask.shape))
            for name in job_variables(job):
                if name not in g:  # a sensitivity dataset of a sweep without them
                    continue
                ds, data = g[name], np.asarray(arrays[name])
                for where, rows in runs:
                    ds[where] = data[rows]
            f.flush()  # the data on disk before the done entries that vouch for it
            points.passed("data")
            for where, _ in runs:
                mask[where] = 1
        points.passed("chunk")

    def finish(self, final) -> pathlib.Path:
        """Check that every job is done, write each sweep's `margin_error` (from its stored
        intervals: the same values however the build was interrupted), mark the file complete
        and rename it to `final`."""
        with h5write(self.part) as f:
            done, total = count_done(f)
            if done < total:
                raise AtlasError(f"{self.part}: cannot finish, {done} of {total} conditions written")
            for g in f.values():
                _write_margin_error(g)
            f.flush()
            f.attrs["completed"] = _now()
            f.attrs["complete"] = np.int8(1)
            points.passed("complete")
        points.passed("finish")
        os.replace(self.part, final)
        points.passed("renamed")
        self.close()
        return pathlib.Path(final)

    def close(self) -> None:
        """Leave the output to another writer: release the writer's own lock, or hand back the
        one of the build that holds it."""
        if self._lock is None:
            return
        self._lock.writer = None
        if self._owned:
            self._lock.close()
        self._lock = None


def _write_margin_error(g: h5py.Group) -> None:
    """Store `bound.node_error` of a sweep group's stable intervals as its `margin_error`."""
    dims = as_text(g.attrs["dims"]).split()
    r = g["r"][...]
    error = bound.node_error(g["interval_lo"][...], g["interval_hi"][...],
                             [g[d][...] for d in (*dims, "beta_r")],
                             float((r[-1] - r[0]) / (r.size - 1)))
    g["margin_error"][...] = error.astype(g["margin_error"].dtype)


def hyperslab_runs(idx: tuple[np.ndarray, ...]) -> list[tuple[tuple, slice]]:
    """The entries at grid indices `idx` (one array per axis, as `np.unravel_index` gives) cut
    into runs of consecutive positions along the last axis: (selection of the run in the grid,
    slice of its entries), so a chunk is written with one hyperslab per run."""
    last = idx[-1]
    lead = np.stack(idx[:-1], axis=-1) if len(idx) > 1 else np.zeros((last.size, 0), np.intp)
    new = np.ones(last.size, bool)
    new[1:] = np.any(lead[1:] != lead[:-1], axis=-1) | (np.diff(last) != 1)
    starts = np.flatnonzero(new).tolist()
    return [(tuple(int(v) for v in lead[a]) + (slice(int(last[a]), int(last[a]) + b - a),),
             slice(a, b)) for a, b in zip(starts, starts[1:] + [last.size])]


def _layout_of(g: h5py.Group) -> GroupLayout:
    """The `GroupLayout` a sweep group of a (checked) file was created from."""

    def axis(name: str, along=None) -> Axis:
        d = g[name]
        return Axis(name, d[...], as_text(d.attrs["units"]), as_text(d.attrs["long_name"]), along)

    ties = dict(t.split("=", 1) for t in as_text(g.attrs["ties"]).split())
    return GroupLayout(name=g.name.lstrip("/"), dims=tuple(map(axis, as_text(g.attrs["dims"]).split())),
                       tied=tuple(axis(f, lead) for f, lead in ties.items()),
                       beta_r=axis("beta_r"), r=axis("r"), slots=g["slot"].size,
                       dtype=g["r_lo"].dtype.str, critical="critical_done" in g,
                       description=as_text(g.attrs.get("description", "")),
                       attrs={k: g.attrs[k] for k in GROUP_EXTRA if k in g.attrs},
                       sensitivity=as_text(g.attrs.get("sensitivity", "")))


def salvage(part: pathlib.Path) -> None:
    """Rewrite a `.part` file whose writer was killed while it had the file open, which HDF5
    refuses to open for writing again (its superblock still says a writer has it), as a fresh
    file: the same root attributes and group layouts, and every stored chunk of every variable
    copied byte for byte (checksums included). Written in SWMR mode, the file held its last
    consistent state: every condition its done masks mark has its data (the chunk in flight is
    computed again). The copy is made under `<part>.tmp` and renamed over `<part>`."""
    with h5read(part) as old:
        sweeps = as_text(old.attrs["sweeps"]).split()
    rewrite(part, sweeps, point="salvage")


def rewrite(part: pathlib.Path, sweeps: list[str], made: Mapping = {}, point: str = "") -> None:
    """Rewrite `part` as a fresh file under `<part>.tmp`, renamed over `part` when whole (so a
    kill leaves `part` as it was): the root attributes (with `sweeps` as given, sealed again
    where that changes them), then each group of `sweeps` in order: made by `made[name](old,
    new, intervals)` (the two open files, K) where given, else copied from `part` (its layout,
    every stored chunk byte for byte); `point` (a `points` name) is passed after each group's
    layout is made."""
    tmp = temporary_path(part)
    try:
        with h5read(part) as old, h5open(tmp, "w") as new:
            for key in old.attrs:
                new.attrs.create(key, old.attrs[key], dtype=old.attrs.get_id(key).dtype)
            if as_text(old.attrs["sweeps"]).split() != list(sweeps):
                new.attrs["sweeps"] = " ".join(sweeps)
                integrity.seal(new)
            intervals = old[as_text(old.attrs["sweeps"]).split()[0]]["interval"].size
            for name in sweeps:
                if name in made:
                    made[name](old, new, intervals)
                else:
                    _create_group(new, _layout_of(old[name]), intervals)
                if point:
                    points.passed(point)
                for var in VARIABLES if name not in made else ():
                    if var in old[name]:
                        _copy_chunks(old[name][var], new[name][var])
        os.replace(tmp, part)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _copy_chunks(src: h5py.Dataset, dst: h5py.Dataset) -> None:
    """Copy the stored (filtered) chunks of `src` into `dst`, a dataset of the same layout."""
    for i in range(src.id.get_num_chunks()):
        offset = src.id.get_chunk_info(i).chunk_offset
        filter_mask, data = src.id.read_direct_chunk(offset)
        dst.id.write_direct_chunk(offset, data, filter_mask)


