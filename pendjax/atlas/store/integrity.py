"""What `pendjax.atlas.store.check_layout` checks beyond the layout (numpy and h5py only): that
the data a file declares are stored in it, the checksums of the attributes, typed attribute reads,
and the invariants of the stored values.

- **Storage** (`check_stored`, before anything is read): a dataset's chunks must be stored (a
  complete file has every chunk, and so have the axes of any file, written with its header; the
  variables of an incomplete one read their unwritten chunks as fill values, at most
  `budget.limits().memory` bytes of them in all) and big enough to hold what they declare
  (uncompressed: at least their size; deflate: at least 1/`DEFLATE_MAX_RATIO` of it), with no
  filter the format does not write. So a small file cannot make a reader allocate gigabytes.
- **Attribute checksums** (`seal`, `verify`, format version 4): each object (the root, each sweep
  group, each dataset) carries `ATTRIBUTES_SHA256`, the SHA-256 of a canonical serialization of
  its other attributes but `UNSEALED` (the completion marker, set later, is vouched for by the
  done masks; the dimension-scale references are HDF5's bookkeeping).
- **Typed reads** (`text`, `integer`): an attribute of the wrong type is an `Invalid` naming it.
- **Invariants** (`check_invariants`): counts within the grid, bounds ordered, intervals
  ascending, existence consistent with the equilibria, δ_c of its sign and consistent with its
  reason, a complete file fully written.

Every problem is an `Invalid`, which the store turns into an `AtlasError` naming file and dataset.
"""

from __future__ import annotations

import hashlib
import math
import struct

import h5py
import numpy as np

from ... import budget
from ...conventions import NO_SLOT, ContinuationEvent, EquilibriumKind

ATTRIBUTES_SHA256 = "attributes_sha256"
"""The attribute holding an object's attribute checksum (hex SHA-256, format version 4)."""

UNSEALED = frozenset({ATTRIBUTES_SHA256, "complete", "completed", "DIMENSION_LIST",
                      "REFERENCE_LIST"})
"""Attributes the checksum leaves out: itself; the completion marker and time, written when the
build finishes (the done masks, which are checksummed data, vouch for `complete`); HDF5's
dimension-scale references (object addresses, rewritten as scales are attached)."""

DEFLATE_MAX_RATIO = 1032
"""The largest compression ratio of deflate (a 258-byte match costs at least 2 bits)."""

_DEFLATE, _SHUFFLE, _FLETCHER32 = h5py.h5z.FILTER_DEFLATE, h5py.h5z.FILTER_SHUFFLE, \
    h5py.h5z.FILTER_FLETCHER32
_FILTERS = {_DEFLATE: "deflate", _SHUFFLE: "shuffle", _FLETCHER32: "fletcher32"}
"""The HDF5 filters an atlas is written with."""


class Invalid(Exception):
    """A problem of the object being checked (or of `dataset`, named relative to its group)."""

    def __init__(self, problem: str, dataset: str | None = None):
        super().__init__(problem)
        self.dataset = dataset


def require(ok, problem: str, dataset: str | None = None) -> None:
    if not ok:
        raise Invalid(problem, dataset)


# -- typed attribute reads -------------------------------------------------------------------------


def text(attrs, name: str, default: str | None = None) -> str:
    """Attribute `name` as `str` (h5py gives `bytes` for fixed-length strings); `default` where
    absent (None: required). Anything else, e.g. a number or an array, is `Invalid`."""
    if name not in attrs:
        require(default is not None, f"attribute {name!r} is missing")
        return default
    value = attrs[name]
    require(isinstance(value, (str, bytes)), f"attribute {name!r} is {shown(value)}, expected "
            "a string")
    return value.decode(errors="replace") if isinstance(value, bytes) else str(value)


def integer(attrs, name: str, default: int | None = None, allowed=None) -> int:
    """Attribute `name` as `int` (a scalar integer or boolean, within `allowed` if given);
    `default` where absent (None: required)."""
    if name not in attrs:
        require(default is not None, f"attribute {name!r} is missing")
        return default
    value = attrs[name]
    ok = isinstance(value, (int, np.integer, np.bool_))
    require(ok and (allowed is None or int(value) in allowed),
            f"attribute {name!r} is {shown(value)}, expected "
            + (f"one of {', '.join(map(str, allowed))}" if allowed is not None else "an integer"))
    return int(value)


def shown(value) -> str:
    """A short description of an attribute value for a message."""
    if isinstance(value, np.ndarray):
        return f"an array of {value.dtype} {value.shape}"
    shown = repr(value.item() if isinstance(value, np.generic) else value)
    return f"{type(value).__name__} {shown[:40] + '…' if len(shown) > 40 else shown}"


# -- attribute checksums ---------------------------------------------------------------------------


def attributes_digest(obj) -> str:
    """Hex SHA-256 of the attributes of an HDF5 object but `UNSEALED`: for each, in name order,
    its name and value (a string as UTF-8; a number or array as little-endian bytes with its
    dtype and shape), each field prefixed with its length."""
    h = hashlib.sha256()

    def field(data: bytes) -> None:
        h.update(struct.pack("<Q", len(data)) + data)

    for name in sorted(k for k in obj.attrs if k not in UNSEALED):
        value = obj.attrs[name]
        field(name.encode())
        if isinstance(value, (str, bytes)):
            field(b"s" + (value.encode() if isinstance(value, str) else bytes(value)))
            continue
        a = np.asarray(value)
        field(repr(a.shape).encode())
        if a.dtype.kind in "OSU":
            for item in a.ravel():
                field(b"s" + (item.encode() if isinstance(item, str) else bytes(item)))
        else:
            little = a.astype(a.dtype.newbyteorder("<"))
            field(little.dtype.str.encode() + little.tobytes())
    return h.hexdigest()


def seal(obj) -> None:
    """Store the checksum of `obj`'s attributes in its attribute `ATTRIBUTES_SHA256`."""
    obj.attrs[ATTRIBUTES_SHA256] = attributes_digest(obj)


def verify(obj, required: bool) -> bool:
    """Check `obj`'s attribute checksum; returns whether it has one (`required`: it must)."""
    if ATTRIBUTES_SHA256 not in obj.attrs:
        require(not required, "no attribute checksum (every object of a version 4 file has one)")
        return False
    require(text(obj.attrs, ATTRIBUTES_SHA256) == attributes_digest(obj),
            "its attributes do not match their checksum (an attribute was changed or damaged)")
    return True


# -- storage ---------------------------------------------------------------------------------------


def check_stored(d: h5py.Dataset, complete: bool) -> int:
    """Check, from metadata alone, that `d`'s data are stored in the file (see the module
    docstring; `complete`: all of them must be); returns the bytes reading it yields from no
    stored data (fill values, 0 where `complete`)."""
    plist = d.id.get_create_plist()
    filters = [plist.get_filter(i)[0] for i in range(plist.get_nfilters())]
    unknown = [f for f in filters if f not in _FILTERS]
    require(not unknown, f"uses HDF5 filter(s) {unknown}, which the format does not write "
            f"(only {', '.join(_FILTERS.values())})")
    stored = d.id.get_storage_size()
    if d.chunks is None:  # contiguous or compact: all of it or nothing
        allocated = d.nbytes if stored else 0
        missing = "none of it"
    else:
        chunks = math.prod(-(-n // c) for n, c in zip(d.shape, d.chunks))
        allocated = d.id.get_num_chunks() * math.prod(d.chunks) * d.dtype.itemsize
        missing = f"{d.id.get_num_chunks()} of its {chunks} chunks"
        chunk_total = chunks * math.prod(d.chunks) * d.dtype.itemsize
    require(not complete or allocated == (d.nbytes if d.chunks is None else chunk_total),
            f"declares {d.shape} ({_size(d.nbytes)}) but stores {missing} (a complete file "
            "stores all its data)")
    capacity = stored * DEFLATE_MAX_RATIO if _DEFLATE in filters else stored
    require(allocated <= capacity, f"declares {d.shape} ({_size(d.nbytes)}) but its "
            f"{_size(stored)} of stored data cannot hold it")
    return max(d.nbytes - allocated, 0)


def check_unstored(nbytes: int) -> None:
    """Refuse an incomplete file whose unwritten data (read as fill values) exceed the memory
    limit of `pendjax.budget` (a file cannot make a reader allocate more than that from nothing)."""
    limit = budget.limits().memory if nbytes else None
    if limit is not None and nbytes > limit:
        raise Invalid(f"declares {_size(nbytes)} of data it does not store, above the memory "
                      f"limit {_size(limit)} ({budget.ENV_MEMORY})")


def _size(nbytes) -> str:
    return f"{nbytes / 2**30:.3g} GiB" if nbytes >= 2**30 else f"{nbytes / 2**20:.3g} MiB" \
        if nbytes >= 2**20 else f"{nbytes} bytes"


# -- invariants of the stored values ---------------------------------------------------------------


def check_invariants(v: dict[str, np.ndarray], grid: tuple[int, int], complete: bool) -> None:
    """Check the invariants of one sweep's values `v` (name → array, as stored; those of a job
    only where its done mask is 1). `grid`: (nβ, nr). Raises `Invalid` naming the dataset."""
    nb, nr = grid
    for mask in ("done", "critical_done"):
        if mask in v:
            missing = int(np.count_nonzero(v[mask] == 0))
            require(not complete or not missing, f"the file is marked complete, but {missing} "
                    "conditions are not written", mask)
    done = v["done"] == 1
    _region(v, done, nb, nr)
    if "critical_done" in v:
        _critical(v, v["critical_done"] == 1)


def _edges(v, done, nb: int, nr: int) -> None:
    """The window's clipping record of the written conditions: points within each side's
    (nr, nr, nβ, nβ), fractions in [0, 1], > 0 exactly where a side holds a stable point, and
    none without a stable point in the grid."""
    points, fraction = v["edge_points"][done], v["edge_fraction"][done]
    of = np.array([nr, nr, nb, nb])
    require(np.all((points >= 0) & (points <= of)), f"counts outside [0, {nr}] ([0, {nb}] on an r "
            "side: the points of a side)", "edge_points")
    require(np.all((fraction >= 0) & (fraction <= 1)), "fractions outside [0, 1] (or NaN)",
            "edge_fraction")
    require(np.array_equal(points > 0, fraction > 0), "not > 0 exactly where edge_points is",
            "edge_fraction")
    require(np.all((points.max(-1, initial=0) == 0) | (v["n_stable"][done] > 0)),
            "stable points on the window's edge of a condition without stable points", "edge_points")


def _region(v, done, nb: int, nr: int) -> None:
    points = nb * nr
    counts = tuple(k for k in ("n_stable", "n_diverged", "n_undecided", "n_limit_cycle") if k in v)
    for name in counts:
        c = v[name][done]
        require(np.all((c >= 0) & (c <= points)), f"counts outside [0, {points}] (the grid points "
                f"of a condition): {_examples(c[(c < 0) | (c > points)])}", name)
    total = sum(v[name][done].astype(np.int64) for name in counts)
    require(np.all(total <= points), f"{' + '.join(counts)} exceed the {points} "
            "grid points of a condition", "n_stable")
    col = done[..., None] & np.ones(nb, bool)
    if "n_undecided_column" in v:
        u = v["n_undecided_column"]
        require(np.all((u[col] >= 0) & (u[col] <= nr)), f"counts outside [0, {nr}] (the points "
                "of a column)", "n_undecided_column")
        require(np.array_equal(u.sum(-1)[done], v["n_undecided"][done]), "the columns' counts do "
                "not add up to n_undecided", "n_undecided_column")
    lo, hi = v["r_lo"][col], v["r_hi"][col]
    require(np.array_equal(np.isnan(lo), np.isnan(hi)), "r_lo and r_hi are not NaN at the same "
            "columns", "r_hi")
    require(not np.any(lo > hi), "r_lo > r_hi (swapped bounds)", "r_hi")
    if "n_intervals" in v:
        n = v["n_intervals"][col]
        require(np.all((n >= 0) & (n <= nr)), f"interval counts outside [0, {nr}] (the points of "
                f"a column): {_examples(n[(n < 0) | (n > nr)])}", "n_intervals")
        require(np.array_equal(n > 0, np.isfinite(lo)), "not > 0 exactly where r_lo is finite "
                "(a column with a stable point)", "n_intervals")
        ilo, ihi = v["interval_lo"][col], v["interval_hi"][col]
        require(np.array_equal(np.isnan(ilo), np.isnan(ihi)), "interval_lo and interval_hi are "
                "not NaN at the same intervals", "interval_hi")
        require(not np.any(ilo > ihi), "interval_lo > interval_hi (swapped bounds)", "interval_hi")
        held = np.isfinite(ilo)
        require(np.array_equal(held.sum(-1), np.minimum(n, ilo.shape[-1])) and
                np.all(held[..., :-1] | ~held[..., 1:]), "the stored intervals are not the first "
                "min(n_intervals, M) of each column", "interval_lo")
        require(not np.any(ihi[..., :-1] > ilo[..., 1:]), "intervals are not ascending and "
                "disjoint", "interval_lo")
    if "edge_points" in v:
        _edges(v, done, nb, nr)
    stable = v["eq_kind"] == EquilibriumKind.STABLE
    require(np.array_equal(v["exists"][done] == 1, stable.any(-1)[done]), "not 1 exactly where "
            "an equilibrium is stable (eq_kind)", "exists")
    primary = v["primary"]
    slot = np.take_along_axis(stable, np.maximum(primary, 0)[..., None].astype(np.intp), -1)[..., 0]
    require(np.all(((primary == NO_SLOT) | slot)[done]), "the primary slot is not a stable "
            "equilibrium (eq_kind)", "primary")


def _critical(v, done) -> None:
    for name, sign in (("delta_c", 1), ("delta_c_neg", -1)):
        dc = v[name][done]
        ok = np.isnan(dc) | ((sign * dc > 0) & (np.abs(dc) < math.pi / 2))
        require(np.all(ok), f"values outside {'(0, pi/2)' if sign > 0 else '(-pi/2, 0)'} rad: "
                f"{_examples(dc[~ok])}", name)
        reason = v.get(f"{name}_reason")
        if reason is not None:
            found = reason[done] == ContinuationEvent.SADDLE_NODE
            require(np.array_equal(found, np.isfinite(dc)), f"not saddle_node exactly where {name} "
                    "is finite", f"{name}_reason")


def _examples(values) -> str:
    shown = ", ".join(f"{x:.6g}" for x in np.ravel(values)[:3])
    return shown + (", …" if np.size(values) > 3 else "")
