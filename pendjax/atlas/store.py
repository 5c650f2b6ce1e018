"""The atlas HDF5 format: the one module that writes and reads it (numpy and h5py only).

An atlas file holds one group per sweep; each group is a netCDF-4-compatible set of h5py dimension
scales (the condition axes, `beta_r`, `r`, `slot`, `eig`, `interval`) and the variables of
`VARIABLES`, so `xarray.open_dataset(path, engine="h5netcdf", group=NAME)` opens a sweep with named
dimensions.
A file is complete only when its root attribute `complete` is 1; a build writes `<name>.part` and
renames it when done. Every dataset of a version 3 file carries a Fletcher-32 checksum, which HDF5
verifies whenever it is read, and every object of a version 4 file a SHA-256 of its attributes;
`open_atlas` checks the whole layout (`check_layout`: first the declared sizes against what the
file stores, then the values and their invariants, `integrity`) before any reader uses it: a
damaged or forged file is an `AtlasError` naming the file and the dataset, never a raw h5py error,
a large allocation or a silent wrong answer. The format is described in docs/atlas-format.md.
"""

from __future__ import annotations

import dataclasses
import datetime
import enum
import fcntl
import importlib.metadata
import math
import os
import pathlib
import platform
import signal
from collections.abc import Mapping

import h5py
import numpy as np

from .. import conventions as cv
from ..conventions import NO_SLOT, EquilibriumKind, Outcome
from . import integrity, provenance
from .errors import AtlasError

FORMAT = "pendjax-atlas"
FORMAT_VERSION = 4
"""Root attributes `format` and `format_version`: readers refuse other names and newer versions.
Version 2 marks an empty slot (`eq_kind`) and no primary equilibrium (`primary`) with `NO_SLOT`
(−4); version 1 marked both with −1 (`V1_NO_SLOT`). Version 3 adds the stable intervals of each
column (`interval_lo`, `interval_hi`, `n_intervals`), its UNDECIDED count (`n_undecided_column`),
Fletcher-32 checksums on every dataset and the CF and provenance attributes; `SweepData.read`
derives the new variables of an older file (`_derived`). Version 4 adds a checksum of the
attributes of every object (`integrity.ATTRIBUTES_SHA256`) and why each δ_c is NaN
(`delta_c_reason`, `delta_c_neg_reason`; not derivable: an older file has no reason)."""

LIBVER = ("v110", "v110")
"""HDF5 object formats of the files written (HDF5 ≥ 1.10 reads them): their object headers and
chunk indexes carry checksums too, so a damaged header is an error rather than a silent change."""

CONVENTIONS = "CF-1.10"
REFERENCES = ("J. Yi, J. Li, J. Lu, Z. Liu, \"On the Stability and Agility of Aggressive Vehicle "
              "Maneuvers: A Pendulum-Turn Maneuver Example\", IEEE Transactions on Control Systems "
              "Technology 20(3), 663 ff., May 2012")
"""The root attribute `references`: the paper whose model and stability notions the atlas maps
(its DOI is left out: it could not be checked against a source)."""

V1_NO_SLOT = -1
"""Format version 1's code of an empty slot in `eq_kind` and of no primary equilibrium in
`primary`; `SweepData.read` translates it to `NO_SLOT`, so a version 1 file reads as version 2."""

_DERIVED = ("interval_lo", "interval_hi", "n_intervals", "n_undecided_column")
"""The version 3 variables `SweepData.read` derives for an older file (`SweepData._derived`)."""

_SLOT_CODED = ("eq_kind", "primary")
"""The variables whose "no slot" code changed from `V1_NO_SLOT` (version 1) to `NO_SLOT`."""

PART_SUFFIX = ".part"

DEPENDENCIES = ("jax", "jaxlib", "numpy", "h5py", "equinox", "scipy")


# -- the schema ------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Var:
    """One stored variable: `dims` is a shape kind ("cond", "cond+beta_r", "cond+beta_r+interval",
    "cond+grid", "cond+slot", "cond+slot+eig", "reduced" = the condition dims without `delta`).

    - `flags`: the codes of the variable, written as CF `flag_values`/`flag_meanings`: a code
      enumeration, or (value, meaning) pairs; `slots`: the slot indices 0..K−1 are codes too.
    - `since`: the format version that introduced the variable (older files: `SweepData.read`
      derives those of `_DERIVED`; the others an older file does not have).
    """

    dims: str
    dtype: str
    fill: float | int
    units: str
    long_name: str
    job: str = "region"
    flags: type[enum.IntEnum] | tuple[tuple[int, str], ...] | None = None
    slots: bool = False
    since: int = 1


def _codes(*members) -> str:
    """`members` of a code enumeration in words, e.g. "-1 diverged, -2 undecided"."""
    return ", ".join(f"{int(m)} {m.name.lower()}" for m in members)


_MASK = ((0, "no"), (1, "yes"))
"""The codes of a 0/1 variable."""

_REASON_FLAGS = (*((int(e), e.name.lower()) for e in cv.ContinuationEvent),
                 (int(Outcome.NOT_COMPUTED), "not_computed"))
"""The codes of `delta_c_reason`: a `ContinuationEvent`, or not computed (the fill value)."""
_REASONS = ("0 saddle_node (delta_c found), 1 no_fold (none up to delta_max or the window's "
            "edge), 2 other_event (the branch lost stability another way first, e.g. Hopf, or is "
            "not stable at delta = 0), 3 failed (the continuation did not converge)")

VARIABLES: Mapping[str, Var] = {
    "labels": Var("cond+grid", "i1", Outcome.NOT_COMPUTED, "1",
                  "attractor slot of each grid point (index into eq_*), "
                  + _codes(Outcome.DIVERGED, Outcome.UNDECIDED), flags=Outcome, slots=True),
    "r_lo": Var("cond+beta_r", "f", np.nan, cv.R.units,
                "lower bound of the stable region in each beta_r column (NaN: no stable point)"),
    "r_hi": Var("cond+beta_r", "f", np.nan, cv.R.units,
                "upper bound of the stable region in each beta_r column (NaN: no stable point)"),
    "interval_lo": Var("cond+beta_r+interval", "f", np.nan, cv.R.units,
                       "lower bound of each stable r-interval of a beta_r column, ascending "
                       "(NaN: no such interval)", since=3),
    "interval_hi": Var("cond+beta_r+interval", "f", np.nan, cv.R.units,
                       "upper bound of each stable r-interval of a beta_r column (NaN: no such "
                       "interval)", since=3),
    "n_intervals": Var("cond+beta_r", "i2", -1, "1",
                       "stable r-intervals in each beta_r column (beyond the interval dimension "
                       "only the first are stored)", since=3),
    "n_undecided_column": Var("cond+beta_r", "i2", -1, "1",
                              "grid points of each beta_r column left UNDECIDED at the horizon",
                              since=3),
    "multi_interval": Var("cond+beta_r", "i1", 0, "1",
                          "1 where a column's stable points form more than one interval", flags=_MASK),
    "area": Var("cond", "f", np.nan, "rad^2/s", "area of the stable region inside the window"),
    "exists": Var("cond", "i1", 0, "1", "1 where a stable equilibrium exists (in the escape box)",
                  flags=_MASK),
    "primary": Var("cond", "i1", NO_SLOT, "1",
                   f"slot of the primary stable equilibrium ({NO_SLOT}: none)",
                   flags=((NO_SLOT, "none"),), slots=True),
    "n_stable": Var("cond", "i4", -1, "1", "grid points in the stable region"),
    "n_diverged": Var("cond", "i4", -1, "1", "grid points whose trajectory diverged"),
    "n_undecided": Var("cond", "i4", -1, "1", "grid points left UNDECIDED at the horizon"),
    "eq_beta_r": Var("cond+slot", "f", np.nan, cv.BETA_R.units,
                     "equilibrium beta_r, searched over the escape box (NaN: empty slot)"),
    "eq_r": Var("cond+slot", "f", np.nan, cv.R.units, "equilibrium yaw rate (NaN: empty slot)"),
    "eq_kind": Var("cond+slot", "i1", EquilibriumKind.NONE, "1",
                   f"equilibrium type: {_codes(*EquilibriumKind)} (empty slot)",
                   flags=EquilibriumKind),
    "eq_eig_re": Var("cond+slot+eig", "f", np.nan, "1/s", "real part of the Jacobian eigenvalues"),
    "eq_eig_im": Var("cond+slot+eig", "f", np.nan, "1/s", "imaginary part of the Jacobian eigenvalues"),
    "done": Var("cond", "i1", 0, "1", "1 where the region of the condition has been written",
                flags=_MASK),
    "delta_c": Var("reduced", "f", np.nan, cv.DELTA.units,
                   "critical steering angle delta_c > 0 (saddle-node of the primary branch; NaN: none)",
                   "critical"),
    "delta_c_neg": Var("reduced", "f", np.nan, cv.DELTA.units,
                       "critical steering angle delta_c(-) < 0 (NaN: none)", "critical"),
    "delta_c_reason": Var("reduced", "i1", Outcome.NOT_COMPUTED, "1",
                          f"how the continuation towards delta_c > 0 ended: {_REASONS}",
                          "critical", flags=_REASON_FLAGS, since=4),
    "delta_c_neg_reason": Var("reduced", "i1", Outcome.NOT_COMPUTED, "1",
                              f"how the continuation towards delta_c(-) < 0 ended: {_REASONS}",
                              "critical", flags=_REASON_FLAGS, since=4),
    "critical_done": Var("reduced", "i1", 0, "1", "1 where delta_c has been written", "critical",
                         flags=_MASK),
}
"""Every variable of a sweep group; `done`/`critical_done` are the resume masks of the two jobs."""


def _flags(var: Var, slots: int) -> dict:
    """The CF `flag_values`/`flag_meanings` of a coded variable (`slots`: the group's K)."""
    if isinstance(var.flags, type):  # a code enumeration: the vocabulary's attributes
        codes = cv.flag_attributes(var.flags, var.dtype)
        pairs = list(zip(codes["flag_values"].tolist(), codes["flag_meanings"].split()))
    else:
        pairs = list(var.flags)
    pairs += [(k, f"slot_{k}") for k in range(slots)] if var.slots else []
    return {"flag_values": np.array([v for v, _ in pairs], dtype=var.dtype),
            "flag_meanings": " ".join(m for _, m in pairs)}


JOBS = {"region": "done", "critical": "critical_done"}
"""Job name → its done mask. A job writes the variables whose `Var.job` is its name."""


def job_variables(job: str) -> tuple[str, ...]:
    return tuple(k for k, v in VARIABLES.items() if v.job == job and k != JOBS[job])


def undecided_per_column(labels) -> np.ndarray:
    """`n_undecided_column` of grid labels (..., nβ, nr): UNDECIDED points per β_r column (int16)."""
    return np.sum(np.asarray(labels) == Outcome.UNDECIDED, axis=-1, dtype=np.int16)


@dataclasses.dataclass(frozen=True, eq=False)
class Axis:
    """A coordinate axis: values, units and a long name; `along` names the leader dimension of a
    tied axis (stored as a coordinate along that dimension instead of as a dimension)."""

    name: str
    values: np.ndarray
    units: str
    long_name: str
    along: str | None = None


@dataclasses.dataclass(frozen=True, eq=False)
class GroupLayout:
    """What `AtlasWriter.create` needs to lay out one sweep group.

    - `dims`: the condition dimensions (in order); `tied`: tied axes (`Axis.along` set).
    - `beta_r`, `r`: the grid axes; `slots`: equilibrium slots K; `dtype`: float dtype of the data.
    - `critical`: whether the group stores delta_c (the "critical" job).
    """

    name: str
    dims: tuple[Axis, ...]
    tied: tuple[Axis, ...]
    beta_r: Axis
    r: Axis
    slots: int
    dtype: str = "f8"
    critical: bool = True
    description: str = ""

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(a.values.size for a in self.dims)


def _var_dims(kind: str, cond_dims: tuple[str, ...]) -> tuple[str, ...]:
    if kind == "reduced":
        return tuple(d for d in cond_dims if d != "delta")
    extra = {"cond": (), "cond+beta_r": ("beta_r",), "cond+beta_r+interval": ("beta_r", "interval"),
             "cond+grid": ("beta_r", "r"), "cond+slot": ("slot",),
             "cond+slot+eig": ("slot", "eig")}[kind]
    return tuple(cond_dims) + extra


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


def _h5open(path, mode):
    """Open without an HDF5 file lock (the build's `OutputLock` is the writer's lock), objects in
    the `LIBVER` formats: `mode` "w" creates a file, "r" reads one."""
    return h5py.File(path, mode, locking=False, libver=LIBVER)


def _h5write(path) -> h5py.File:
    """Open a `.part` file for writing in SWMR (single-writer/multiple-reader) mode: HDF5 then
    orders its writes so that the file on disk is consistent at every moment, so a reader may
    watch it (`_h5read`) and a writer killed with the file open leaves its last consistent state
    (`AtlasWriter.resume` copies it into a fresh file, `_salvage`)."""
    fapl = h5py.h5p.create(h5py.h5p.FILE_ACCESS)
    fapl.set_libver_bounds(h5py.h5f.LIBVER_V110, h5py.h5f.LIBVER_V110)
    fapl.set_file_locking(False, True)
    fapl.set_fclose_degree(h5py.h5f.CLOSE_STRONG)
    flags = h5py.h5f.ACC_RDWR | h5py.h5f.ACC_SWMR_WRITE
    return h5py.File(h5py.h5f.open(os.fsencode(path), flags, fapl))


def _h5read(path):
    """Open read-only without taking a lock (a reader must never block a build). A file a
    writer has open, or had open when it was killed, is read as an SWMR reader (its last
    consistent state); one this process already has open with HDF5's default locking is opened
    that way (HDF5 refuses mixed flags, e.g. after `xarray.open_dataset`)."""
    try:
        return _h5open(path, "r")
    except OSError as err:
        text = str(err).lower()
        if "already open for" in text:
            return h5py.File(path, "r", locking=False, libver=LIBVER, swmr=True)
        if "lock" not in text:
            raise
        return h5py.File(path, "r")


INDEX_AXES = {"slot": "equilibrium slot (sorted by beta_r)",
              "eig": "eigenvalue index (larger real part first)",
              "interval": "stable r-interval of a column (ascending r)"}
"""The integer index dimensions (values 0..n−1) and their long names; `interval` from version 3."""


def _create_group(f: h5py.File, layout: GroupLayout, intervals: int) -> None:
    """Lay out the group of one sweep: every dataset chunked with a Fletcher-32 checksum."""
    g = f.create_group(layout.name)
    g.attrs["description"] = layout.description
    g.attrs["dims"] = " ".join(a.name for a in layout.dims)
    g.attrs["ties"] = " ".join(f"{a.name}={a.along}" for a in layout.tied)
    g.attrs["n_conditions"] = math.prod(layout.shape)
    sizes = {"slot": layout.slots, "eig": 2, "interval": intervals}
    scales = [*layout.dims, layout.beta_r, layout.r,
              *(Axis(k, np.arange(n, dtype="i4"), "1", INDEX_AXES[k]) for k, n in sizes.items())]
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
        if var.job == "critical" and not layout.critical:
            continue
        dims = _var_dims(var.dims, cond_dims)
        shape = tuple(sizes[d] for d in dims)
        dtype = np.dtype(layout.dtype if var.dtype == "f" else var.dtype)
        ncond = len(dims) - len(_var_dims(var.dims, ()))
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
            d.attrs.update(_flags(var, layout.slots))
        coords = [a.name for a in layout.tied if a.along in dims]
        if coords:
            d.attrs["coordinates"] = " ".join(coords)
    for obj in (g, *g.values()):  # every attribute written, scales attached
        integrity.seal(obj)


# -- writing ---------------------------------------------------------------------------------------


class _Closing:
    """Context-manager protocol for objects with a `close()`."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


LOCK_SUFFIX = ".lock"
TEMP_SUFFIX = ".tmp"


def final_path(part) -> pathlib.Path:
    """The output a `.part` file becomes (the path itself if it has no `PART_SUFFIX`)."""
    part = pathlib.Path(part)
    return part.with_name(part.name.removesuffix(PART_SUFFIX))


def temporary_path(part) -> pathlib.Path:
    """`<part>.tmp`: where a `.part` file is written before it is renamed into place."""
    part = pathlib.Path(part)
    return part.with_name(part.name + TEMP_SUFFIX)


_KILL_NAME, _, _KILL_COUNT = os.environ.get("PENDJAX_TEST_KILL_AT", "").partition(":")
_kill_passes: dict[str, int] = {}


def kill_point(name: str) -> None:
    """A test hook of the fault suite (tests/test_faults.py), inert unless the environment
    variable `PENDJAX_TEST_KILL_AT=NAME:K` was set when this module was imported: then this
    process SIGKILLs itself the K-th time (default 1) it passes the point `name`. Unset, a point
    costs one string comparison. The points, in the order a build passes them: `locked` (lock
    taken), `created` (temporary file open, header partly written), `header` (temporary file
    complete), `part` (renamed to `.part`, no chunk), `data` (a chunk's data written, its done
    entries not, file open), `chunk` (a chunk written, file closed), `complete` (completion
    marker set, file open), `finish` (file closed, not renamed), `renamed` (renamed to the
    output, lock still held); `salvage` (a killed writer's file half copied)."""
    if name == _KILL_NAME:
        _kill_passes[name] = _kill_passes.get(name, 0) + 1
        if _kill_passes[name] == int(_KILL_COUNT or 1):
            os.kill(os.getpid(), signal.SIGKILL)


class OutputLock(_Closing):
    """The exclusive lock of an output path `out`: an `flock` on `<out>.lock`, which one open
    file of one process holds at a time (the kernel releases it when the process dies, however
    it dies).

    `build_atlas` takes it before it creates, truncates or deletes anything and holds it until
    the final rename is done, so a second build of the same output (or an `--overwrite` of it)
    is refused while the first runs. An `AtlasWriter` of `<out>.part` uses the lock this
    process holds, or takes its own. Releasing the lock removes the lock file (while still
    holding it; a process that locks a file checks that it is still the one at the path, else
    locks the new one); one left by a killed process is an empty, unlocked file and is reused.

    Raises `AtlasError` when another process holds the lock or the lock file cannot be created.
    """

    _held: dict[str, OutputLock] = {}

    def __init__(self, out):
        self.out = pathlib.Path(out)
        self.path = self.out.with_name(self.out.name + LOCK_SUFFIX)
        self._fd = _flock(self.path, self.out)
        self.writer: AtlasWriter | None = None
        """The open `AtlasWriter` of this output (one at a time)."""
        OutputLock._held[os.path.abspath(self.path)] = self

    @classmethod
    def held(cls, out) -> OutputLock | None:
        """The lock of `out` if this process holds it."""
        out = pathlib.Path(out)
        return cls._held.get(os.path.abspath(out.with_name(out.name + LOCK_SUFFIX)))

    def close(self) -> None:
        if self._fd is None:
            return
        OutputLock._held.pop(os.path.abspath(self.path), None)
        self.path.unlink(missing_ok=True)
        os.close(self._fd)
        self._fd = None


def _flock(path: pathlib.Path, out: pathlib.Path) -> int:
    """The descriptor of `path` (created if missing) under an exclusive `flock`."""
    while True:
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as err:
            raise AtlasError(f"{out}: cannot create the lock file {path}: "
                             f"{err.strerror or err}") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise AtlasError(f"{out}: another build is writing it (it holds the lock {path}); "
                             "wait for it to finish, or stop it, and try again") from None
        try:
            here = os.stat(path)
        except FileNotFoundError:
            here = None
        mine = os.fstat(fd)
        if here is not None and (here.st_dev, here.st_ino) == (mine.st_dev, mine.st_ino):
            return fd
        os.close(fd)  # its holder removed it as it released it: lock the file now at the path


def _writer_lock(part: pathlib.Path) -> tuple[OutputLock, bool]:
    """(the lock of the output of `part`, whether the writer owns it): the one this process
    holds (a build's), or a new one. Raises `AtlasError` where a writer of this process has
    the file open, or another process holds the lock."""
    final = final_path(part)
    held = OutputLock.held(final)
    if held is None:
        return OutputLock(final), True
    if held.writer is not None:
        raise AtlasError(f"{part}: another build is writing this file (a writer of this process "
                         "has it open)")
    return held, False


class AtlasWriter(_Closing):
    """The single writer of a `.part` file: create or resume it, write chunks, finish and rename.

    The writer holds the output's `OutputLock` (the one this process holds, or its own, released
    by `close`); one writer at a time per output. A new file is written under `<part>.tmp` and
    renamed to `<part>` once its header is complete, so `<part>` never exists half made. The
    file is opened for each chunk and closed after it, in SWMR mode (`_h5write`): data first,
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
          stored per column (the `interval` dimension, `RegionOptions.max_intervals` of the build).
        - `spec_text`, `spec_sha256`: the spec, stored verbatim with its hash (resume checks it).
        - `title`: the CF `title` (default: a generic one); `model`: the resolved `RearSlipModel`,
          recorded as the JSON attributes of `provenance.model_attributes` (every number with its
          unit); `attrs`: further root attributes.
        """
        part = pathlib.Path(part)
        lock, owned = _writer_lock(part)
        tmp = temporary_path(part)
        try:
            versions = dependency_versions()
            pendjax_version = versions.get("pendjax", "unknown")
            with _h5open(tmp, "w") as f:
                kill_point("created")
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
            kill_point("header")
            os.replace(tmp, part)
            kill_point("part")
        except BaseException:
            tmp.unlink(missing_ok=True)
            if owned:
                lock.close()
            raise
        return cls(part, lock, owned)

    @classmethod
    def resume(cls, part, *, spec_sha256: str):
        """Reopen an interrupted `.part` file built from the same spec text; one whose writer
        was killed while it had the file open is first copied into a fresh file (`_salvage`)."""
        part = pathlib.Path(part)
        lock, owned = _writer_lock(part)
        try:
            with _open_checked(part) as f:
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
                _salvage(part)
        except BaseException:
            if owned:
                lock.close()
            raise
        return cls(part, lock, owned)

    def pending(self, group: str, job: str) -> np.ndarray:
        """Flat (C-order) indices of the conditions of `job` in `group` not yet written."""
        with _h5open(self.part, "r") as f:
            g = f[group]
            if JOBS[job] not in g:
                return np.zeros(0, dtype=int)
            return np.flatnonzero(g[JOBS[job]][...] == 0)

    def write(self, group: str, job: str, flat_index, arrays: Mapping[str, np.ndarray]) -> None:
        """Write one chunk: `arrays[name][i]` is the value of variable `name` at `flat_index[i]`."""
        flat_index = np.asarray(flat_index)
        with _h5write(self.part) as f:
            g = f[group]
            mask = g[JOBS[job]]
            runs = _runs(np.unravel_index(flat_index, mask.shape))
            for name in job_variables(job):
                ds, data = g[name], np.asarray(arrays[name])
                for where, rows in runs:
                    ds[where] = data[rows]
            f.flush()  # the data on disk before the done entries that vouch for it
            kill_point("data")
            for where, _ in runs:
                mask[where] = 1
        kill_point("chunk")

    def finish(self, final) -> pathlib.Path:
        """Check that every job is done, mark the file complete and rename it to `final`."""
        with _h5write(self.part) as f:
            done, total = _progress(f)
            if done < total:
                raise AtlasError(f"{self.part}: cannot finish, {done} of {total} conditions written")
            f.attrs["completed"] = _now()
            f.attrs["complete"] = np.int8(1)
            kill_point("complete")
        kill_point("finish")
        os.replace(self.part, final)
        kill_point("renamed")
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


def _runs(idx: tuple[np.ndarray, ...]) -> list[tuple[tuple, slice]]:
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
        return Axis(name, d[...], _text(d.attrs["units"]), _text(d.attrs["long_name"]), along)

    ties = dict(t.split("=", 1) for t in _text(g.attrs["ties"]).split())
    return GroupLayout(name=g.name.lstrip("/"), dims=tuple(map(axis, _text(g.attrs["dims"]).split())),
                       tied=tuple(axis(f, lead) for f, lead in ties.items()),
                       beta_r=axis("beta_r"), r=axis("r"), slots=g["slot"].size,
                       dtype=g["r_lo"].dtype.str, critical="critical_done" in g,
                       description=_text(g.attrs.get("description", "")))


def _salvage(part: pathlib.Path) -> None:
    """Rewrite a `.part` file whose writer was killed while it had the file open, which HDF5
    refuses to open for writing again (its superblock still says a writer has it), as a fresh
    file: the same root attributes and group layouts, and every stored chunk of every variable
    copied byte for byte (checksums included). Written in SWMR mode, the file held its last
    consistent state: every condition its done masks mark has its data (the chunk in flight is
    computed again). The copy is made under `<part>.tmp` and renamed over `<part>`."""
    tmp = temporary_path(part)
    try:
        with _h5read(part) as old, _h5open(tmp, "w") as new:
            for key in old.attrs:
                new.attrs.create(key, old.attrs[key], dtype=old.attrs.get_id(key).dtype)
            sweeps = _text(old.attrs["sweeps"]).split()
            intervals = old[sweeps[0]]["interval"].size
            for name in sweeps:
                _create_group(new, _layout_of(old[name]), intervals)
                kill_point("salvage")
                for var in VARIABLES:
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


# -- reading ---------------------------------------------------------------------------------------


def _progress(f: h5py.File) -> tuple[int, int]:
    done = total = 0
    for name in str(f.attrs.get("sweeps", "")).split():
        g = f[name]
        for mask in JOBS.values():
            if mask in g:
                m = g[mask][...]
                done, total = done + int(np.count_nonzero(m)), total + m.size
    return done, total


_RAW_ERRORS = (OSError, KeyError, RuntimeError, ValueError, TypeError)
"""What h5py and numpy raise on a damaged or forged file; readers turn them into `AtlasError`."""


def _text(value) -> str:
    """An HDF5 string attribute as `str` (h5py gives `bytes` for fixed-length strings)."""
    return value.decode(errors="replace") if isinstance(value, bytes) else str(value)


ROOT_TEXT = ("Conventions", "title", "source", "references", "history", "created", "completed",
             "spec", "spec_sha256", "spec_source", "tire_files", "sweeps", "pendjax_version",
             *provenance.PARTS)
"""The root attributes that are text (and every `version_<package>`); `complete` is 0 or 1."""


def _root_attributes(f: h5py.File, version: int) -> tuple[dict, bool]:
    """(the root attributes, type-checked: text as `str`, `format_version` and `complete` as
    `int`; whether their checksum was verified, which every version 4 file has)."""
    checked = integrity.verify(f, required=version >= 4)
    attrs = {k: (_text(v) if isinstance(v, bytes) else v) for k, v in f.attrs.items()}
    for key in attrs:
        if key in ROOT_TEXT or key.startswith("version_"):
            attrs[key] = integrity.text(f.attrs, key)
    attrs["format_version"] = version
    attrs["complete"] = integrity.integer(f.attrs, "complete", 0, allowed=(0, 1))
    return attrs, checked


def _open_checked(path, attributes: list | None = None) -> h5py.File:
    """Open `path` read-only and check that it is a pendjax atlas (complete or not) whose layout
    is sound (`check_layout`); `attributes`, if given, receives `_root_attributes`."""
    path = pathlib.Path(path)
    if not path.exists():
        raise AtlasError(f"{path}: no such file")
    try:
        f = _h5read(path)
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
    except _RAW_ERRORS as err:
        f.close()
        raise AtlasError(f"{path}: damaged atlas ({err})") from None
    return f


# -- the layout check ------------------------------------------------------------------------------


def check_layout(f: h5py.File, path, version: int, complete: bool = True) -> None:
    """Check every sweep group of an open atlas of format `version` against the schema, first
    from metadata alone (nothing is read before every group passes): each object a dataset of
    the format, its data stored (`integrity.check_stored`; `complete`: the file is marked
    complete), its attributes' checksum (version 4), the condition and grid axes 1-D, every
    variable present with its shape, dtype and units, and in version 3 on every dataset's
    Fletcher-32 checksum. Then the values: the axes (float, finite, strictly increasing, their
    units), the tied and index axes, the codes of the coded variables and the invariants of
    `integrity.check_invariants`. Every dataset but the grid `labels` is read, so HDF5 verifies
    its checksum now (`labels`, which no classifier reads, when it is read). Raises `AtlasError`
    naming the file and the dataset (`path: damaged atlas, GROUP/DATASET: problem`)."""
    try:
        sweeps = integrity.text(f.attrs, "sweeps", "").split()
    except integrity.Invalid as err:
        raise AtlasError(f"{path}: damaged atlas, root: {err}") from None
    if not sweeps:
        raise AtlasError(f"{path}: damaged atlas, the root attribute 'sweeps' names no sweep group")
    where = [""]  # the object being checked, for the message of a raw h5py error
    try:
        layouts, unstored = {}, 0
        for name in sweeps:
            where[0] = name
            layouts[name] = _group_layout(f, name, version, complete, where)
            unstored += layouts[name][-1]
        where[0] = "/"
        integrity.check_unstored(unstored)
        for name, (dims, sizes, _) in layouts.items():
            where[0] = name
            _group_values(f[name], dims, sizes, version, complete, where)
    except integrity.Invalid as err:
        group = where[0].split("/")[0]
        at = f"{group}/{err.dataset}" if err.dataset else where[0]
        raise AtlasError(f"{path}: damaged atlas, {at}: {err}") from None
    except _RAW_ERRORS as err:
        raise AtlasError(f"{path}: damaged atlas, {where[0]}: unreadable ({err})") from None


_require = integrity.require


def _dataset(g: h5py.Group, name: str) -> h5py.Dataset:
    d = g.get(name)
    _require(isinstance(d, h5py.Dataset), "missing")
    return d


def _units(d: h5py.Dataset, units: str) -> None:
    got = integrity.text(d.attrs, "units", "")
    _require(got == units, f"units {got!r}, expected {units!r}")


def _group_layout(f: h5py.File, name: str, version: int, complete: bool, where: list):
    """The metadata check of one sweep group (nothing read but attributes): (its condition
    dims, the sizes of its axes, the bytes its unwritten chunks read as fill values)."""
    g = f.get(name)
    _require(isinstance(g, h5py.Group), "the sweep group is missing")
    integrity.verify(g, required=version >= 4)
    dims = integrity.text(g.attrs, "dims", "").split()
    ties = dict(t.partition("=")[::2] for t in integrity.text(g.attrs, "ties", "").split())
    integrity.text(g.attrs, "description", "")
    _require(dims == [d for d in cv.CONDITION_NAMES if d in dims] and set(dims).isdisjoint(ties)
             and set(dims) | set(ties) == set(cv.CONDITION_NAMES)
             and all(lead in dims for lead in ties.values()),
             f"attributes dims={' '.join(dims)!r} ties={' '.join(map('='.join, ties.items()))!r} "
             f"do not name each condition axis once, in the order {', '.join(cv.CONDITION_NAMES)}")
    index_axes = tuple(INDEX_AXES) if version >= 3 else ("slot", "eig")
    known = {*cv.CONDITION_NAMES, "beta_r", "r", *INDEX_AXES, *VARIABLES}
    unstored = 0
    for key, d in g.items():
        where[0] = f"{name}/{key}"
        _require(isinstance(d, h5py.Dataset), "not a dataset")
        _require(key in known, "not a variable or axis of the format")
        _require(version < 3 or d.fletcher32,
                 "no Fletcher-32 checksum (every dataset of a version 3 file has one)")
        integrity.verify(d, required=version >= 4)
        integrity.text(d.attrs, "long_name", "")
        unstored += integrity.check_stored(d, complete or key not in VARIABLES)  # axes: always
    sizes = {}
    for axis, min_size in [*((d, 1) for d in dims), ("beta_r", 2), ("r", 2)]:
        where[0] = f"{name}/{axis}"
        d = _dataset(g, axis)
        _require(d.ndim == 1 and d.size >= min_size, f"shape {d.shape}, expected 1-D of at least "
                 f"{min_size} values")
        _require(d.dtype.kind == "f", f"dtype {d.dtype}, expected floats")
        _units(d, cv.AXES[axis].units)
        sizes[axis] = d.size
    for follower, lead in ties.items():
        where[0] = f"{name}/{follower}"
        d = _dataset(g, follower)
        _require(d.shape == (sizes[lead],) and d.dtype.kind == "f",
                 f"a tied axis must be {sizes[lead]} finite floats along {lead}; got {d.dtype} "
                 f"{d.shape}")
    for axis in index_axes:
        where[0] = f"{name}/{axis}"
        d = _dataset(g, axis)
        _require(d.ndim == 1 and d.dtype.kind in "iu",
                 "an index axis must hold the integers 0, 1, ..., n-1")
        sizes[axis] = d.size
    _require(sizes["eig"] == 2 and sizes["slot"] >= 1 and sizes.get("interval", 1) >= 1,
             f"index axes slot ({sizes['slot']}), eig ({sizes['eig']}), interval "
             f"({sizes.get('interval', '-')}): expected >= 1, 2, >= 1 values")
    critical = "critical_done" in g
    for var_name, var in VARIABLES.items():
        if var.since > version or (var.job == "critical" and not critical):
            continue
        where[0] = f"{name}/{var_name}"
        d = _dataset(g, var_name)
        shape = tuple(sizes[k] for k in _var_dims(var.dims, tuple(dims)))
        _require(d.shape == shape, f"shape {d.shape}, expected {shape}")
        ok = d.dtype.kind == "f" if var.dtype == "f" else d.dtype == np.dtype(var.dtype)
        _require(ok, f"dtype {d.dtype}, expected {'floats' if var.dtype == 'f' else var.dtype}")
        _units(d, var.units)
    return tuple(dims), sizes, unstored


def _group_values(g: h5py.Group, dims, sizes: dict, version: int, complete: bool,
                  where: list) -> None:
    """The value check of one sweep group whose layout `_group_layout` passed."""
    name = g.name.lstrip("/")
    for axis in (*dims, "beta_r", "r"):
        where[0] = f"{name}/{axis}"
        values = g[axis][...]
        _require(np.all(np.isfinite(values)), "holds NaN or infinite values")
        _require(np.all(np.diff(values) > 0), "values are not strictly increasing")
    values = {}
    for key, d in g.items():
        where[0] = f"{name}/{key}"
        if key == "labels":  # the grid labels are verified when read (no classifier needs them)
            continue
        data = values[key] = d[...]  # reading verifies the checksum
        if key in INDEX_AXES:
            _require(np.array_equal(data, np.arange(data.size)),
                     "an index axis must hold the integers 0, 1, ..., n-1")
        elif key not in VARIABLES:
            _require(np.all(np.isfinite(data)), "a tied axis must hold finite floats")
        _check_codes(key, data, sizes["slot"], version)
        if version == 1 and key in _SLOT_CODED:
            values[key] = np.where(data == V1_NO_SLOT, NO_SLOT, data)
    where[0] = name
    integrity.check_invariants(values, (sizes["beta_r"], sizes["r"]), complete)


def _check_codes(name: str, data: np.ndarray, slots: int, version: int) -> None:
    """That a coded variable holds its codes only (`integrity.Invalid` else)."""
    var = VARIABLES.get(name)
    if var is not None and var.flags is not None:
        allowed = _flags(var, slots)["flag_values"].tolist()
        allowed += [V1_NO_SLOT] if version == 1 and name in _SLOT_CODED else []
        _require(np.isin(data, allowed).all(), f"holds codes outside {allowed}")


def progress(path) -> tuple[int, int]:
    """(conditions written, conditions in all) of an atlas file, complete or not (both jobs)."""
    with _open_checked(path) as f:
        try:
            return _progress(f)
        except (OSError, KeyError, RuntimeError, ValueError) as err:
            raise AtlasError(f"{path}: damaged atlas ({err})") from None


class SweepData:
    """One sweep group of an open, checked atlas (read with `AtlasFile[name]`); `read` gives every
    variable in the codes and layout of the current format version, whatever the file's."""

    def __init__(self, group: h5py.Group, path, format_version: int):
        self._g, self._path, self._version = group, path, format_version
        self.name = group.name.lstrip("/")
        self.dims: tuple[str, ...] = tuple(_text(group.attrs["dims"]).split())
        self.ties: dict[str, str] = dict(t.split("=") for t in _text(group.attrs["ties"]).split())
        self.description: str = _text(group.attrs.get("description", ""))

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(self._g[d].shape[0] for d in self.dims)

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
                     if k in self._g or (v.since > self._version and k in _DERIVED))

    @property
    def intervals(self) -> int:
        """K, the stable r-intervals stored per column (1 in a file older than version 3)."""
        return self._g["interval"].shape[0] if self._version >= 3 else 1

    def axis(self, name: str) -> np.ndarray:
        """Values of a condition axis (tied ones included), `beta_r`, `r`, `slot`, `eig` or
        `interval`."""
        if name not in self._g or name in VARIABLES:
            raise AtlasError(f"{self._path}: sweep {self.name!r} has no axis {name!r}")
        return self._read(name, ())

    def units(self, name: str) -> str:
        return _text(self._g[name].attrs.get("units", ""))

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
                _check_codes(name, data, self._g["slot"].size, self._version)
            except integrity.Invalid as err:
                raise AtlasError(f"{self._path}: damaged atlas, {self.name}/{name}: {err}") from None
        if self._version == 1 and name in _SLOT_CODED:
            data = np.where(data == V1_NO_SLOT, NO_SLOT, data).astype(data.dtype)[()]
        return data

    def _derived(self, name: str) -> np.ndarray:
        """A version 3 variable of an older file: its column envelope [r_lo, r_hi] as the one
        interval of each column with a stable point (a gap of a `multi_interval` column is not
        known there), and the UNDECIDED points per column counted from `labels`."""
        if name == "n_undecided_column":
            return undecided_per_column(self.read("labels"))
        if name == "n_intervals":
            return np.isfinite(self._read("r_lo", ())).astype(np.int16)
        return self._read({"interval_lo": "r_lo", "interval_hi": "r_hi"}[name], ())[..., None]

    def _read(self, name, index):
        try:
            return self._g[name][index] if index != () else self._g[name][...]
        except _RAW_ERRORS as err:
            raise AtlasError(f"{self._path}: damaged atlas, cannot read {self.name}/{name} "
                             f"({err})") from None


class AtlasFile(_Closing):
    """A validated atlas file, open for reading (use as a context manager or call `close`).

    - `path`, `attrs` (root attributes as a dict, type-checked), `spec_text`, `complete`,
      `format_version`, `sweeps` (names), `attributes_checked` (whether the attributes carry
      checksums, verified: format version 4; an older file opens unchecked).
    - `atlas[name]` → `SweepData` of that sweep.
    """

    def __init__(self, path, *, allow_incomplete: bool = False):
        self.path = pathlib.Path(path)
        root = []
        self._f = _open_checked(self.path, root)
        self.attrs, self.attributes_checked = root
        self.complete = self.attrs["complete"] == 1
        self.format_version = self.attrs["format_version"]
        self.sweeps: tuple[str, ...] = tuple(str(self.attrs.get("sweeps", "")).split())
        if not self.complete and not allow_incomplete:
            done, total = _progress(self._f)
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
        return _progress(self._f)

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
