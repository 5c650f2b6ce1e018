"""The layout check of an atlas (numpy and h5py only): every sweep group against the schema, from
metadata first, then the values and their invariants (`check_layout`); `check_codes` is also what
the reader applies to the grid labels it did not check on open.
"""

from __future__ import annotations

import h5py
import numpy as np

from ... import conventions as cv
from ...conventions import NO_SLOT, Outcome
from ..errors import AtlasError
from . import integrity
from .schema import (INDEX_AXES, PARAMETER_SINCE, SIDE_COUNT, SLOT_CODED, V1_NO_SLOT, VARIABLES,
                     WRT, index_axes, is_parameter, sensitivity_record)

RAW_ERRORS = (OSError, KeyError, RuntimeError, ValueError, TypeError)
"""What h5py and numpy raise on a damaged or forged file; readers turn them into `AtlasError`."""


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
    except RAW_ERRORS as err:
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
    params = [d for d in (*dims, *ties) if is_parameter(d)]
    conditions = [d for d in dims if not is_parameter(d)]
    _require(conditions == [d for d in cv.CONDITION_NAMES if d in dims]
             and dims[:len(dims) - len(conditions)] == [d for d in dims if is_parameter(d)]
             and set(dims).isdisjoint(ties)
             and set(dims) | set(ties) == set(cv.CONDITION_NAMES) | set(params)
             and all(lead in dims and is_parameter(lead) == is_parameter(f)
                     for f, lead in ties.items())
             and (version >= PARAMETER_SINCE or not params),
             f"attributes dims={' '.join(dims)!r} ties={' '.join(map('='.join, ties.items()))!r} "
             f"do not name each condition axis once, in the order {', '.join(cv.CONDITION_NAMES)}"
             f", after the parameter axes (format version {PARAMETER_SINCE} or later)")
    known = {*cv.CONDITION_NAMES, *params, "beta_r", "r", *INDEX_AXES, WRT, *VARIABLES}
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
        if not is_parameter(axis):  # a parameter's units: those its owner records
            _units(d, cv.AXES[axis].units)
        sizes[axis] = d.size
    for follower, lead in ties.items():
        where[0] = f"{name}/{follower}"
        d = _dataset(g, follower)
        _require(d.shape == (sizes[lead],) and d.dtype.kind == "f",
                 f"a tied axis must be {sizes[lead]} finite floats along {lead}; got {d.dtype} "
                 f"{d.shape}")
    for axis in index_axes(version):
        where[0] = f"{name}/{axis}"
        d = _dataset(g, axis)
        _require(d.ndim == 1 and d.dtype.kind in "iu",
                 "an index axis must hold the integers 0, 1, ..., n-1")
        sizes[axis] = d.size
    _require(sizes["eig"] == 2 and sizes["slot"] >= 1 and sizes.get("interval", 1) >= 1
             and sizes.get("side", SIDE_COUNT) == SIDE_COUNT,
             f"index axes slot ({sizes['slot']}), eig ({sizes['eig']}), interval "
             f"({sizes.get('interval', '-')}), side ({sizes.get('side', '-')}): expected >= 1, 2, "
             f">= 1, {SIDE_COUNT} values")
    critical = "critical_done" in g
    sensitive = version >= 7 and "sensitivity" in g.attrs
    if sensitive:
        where[0] = f"{name}/{WRT}"
        d = _dataset(g, WRT)
        _require(d.ndim == 1 and d.dtype.kind in "iu",
                 "an index axis must hold the integers 0, 1, ..., n-1")
        sizes[WRT] = d.size
        where[0] = name
        try:
            sensitivity_record(integrity.text(g.attrs, "sensitivity"), d.size)
        except ValueError as err:
            raise integrity.Invalid(str(err)) from None
    for var_name, var in VARIABLES.items():
        if (var.since > version or (var.job == "critical" and not critical)
                or (var.sensitivity and not sensitive)):
            continue
        where[0] = f"{name}/{var_name}"
        d = _dataset(g, var_name)
        shape = tuple(sizes[k] for k in var.dimensions(tuple(dims)))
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
        if key in INDEX_AXES or key == WRT:
            _require(np.array_equal(data, np.arange(data.size)),
                     "an index axis must hold the integers 0, 1, ..., n-1")
        elif key not in VARIABLES:
            _require(np.all(np.isfinite(data)), "a tied axis must hold finite floats")
        check_codes(key, data, sizes["slot"], version)
        if version == 1 and key in SLOT_CODED:
            values[key] = np.where(data == V1_NO_SLOT, NO_SLOT, data)
    where[0] = name
    integrity.check_invariants(values, (sizes["beta_r"], sizes["r"]), complete)


def check_codes(name: str, data: np.ndarray, slots: int, version: int) -> None:
    """That a coded variable holds its codes only (`integrity.Invalid` else)."""
    var = VARIABLES.get(name)
    if var is not None and var.flags is not None:
        allowed = var.flag_attributes(slots)["flag_values"].tolist()
        allowed += [V1_NO_SLOT] if version == 1 and name in SLOT_CODED else []
        if version < 5:  # LIMIT_CYCLE is a code of version 5
            allowed = [a for a in allowed if a != int(Outcome.LIMIT_CYCLE)]
        _require(np.isin(data, allowed).all(), f"holds codes outside {allowed}")

