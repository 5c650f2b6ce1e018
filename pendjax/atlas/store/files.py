"""How the store names and opens its files (h5py only): the `.part`, `.tmp` and `.lock` paths
beside an output, and the three ways HDF5 opens an atlas (create, write in SWMR mode, read without
a lock).
"""

from __future__ import annotations

import os
import pathlib

import h5py

from .schema import LIBVER

PART_SUFFIX = ".part"
"""`<out>.part`: an atlas being built (renamed to `<out>` when complete)."""
LOCK_SUFFIX = ".lock"
"""`<out>.lock`: the lock file of the output (`lock.OutputLock`)."""
TEMP_SUFFIX = ".tmp"
"""`<part>.tmp`: a `.part` file being made, renamed into place once whole."""


def final_path(part) -> pathlib.Path:
    """The output a `.part` file becomes (the path itself if it has no `PART_SUFFIX`)."""
    part = pathlib.Path(part)
    return part.with_name(part.name.removesuffix(PART_SUFFIX))


def temporary_path(part) -> pathlib.Path:
    """`<part>.tmp`: where a `.part` file is written before it is renamed into place."""
    part = pathlib.Path(part)
    return part.with_name(part.name + TEMP_SUFFIX)


class Closing:
    """Context-manager protocol for objects with a `close()`."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def h5open(path, mode):
    """Open without an HDF5 file lock (the build's `OutputLock` is the writer's lock), objects in
    the `LIBVER` formats: `mode` "w" creates a file, "r" reads one."""
    return h5py.File(path, mode, locking=False, libver=LIBVER)


def h5write(path) -> h5py.File:
    """Open a `.part` file for writing in SWMR (single-writer/multiple-reader) mode: HDF5 then
    orders its writes so that the file on disk is consistent at every moment, so a reader may
    watch it (`h5read`) and a writer killed with the file open leaves its last consistent state
    (`AtlasWriter.resume` copies it into a fresh file, `writer.salvage`)."""
    fapl = h5py.h5p.create(h5py.h5p.FILE_ACCESS)
    fapl.set_libver_bounds(h5py.h5f.LIBVER_V110, h5py.h5f.LIBVER_V110)
    fapl.set_file_locking(False, True)
    fapl.set_fclose_degree(h5py.h5f.CLOSE_STRONG)
    flags = h5py.h5f.ACC_RDWR | h5py.h5f.ACC_SWMR_WRITE
    return h5py.File(h5py.h5f.open(os.fsencode(path), flags, fapl))


def h5read(path):
    """Open read-only without taking a lock (a reader must never block a build). A file a
    writer has open, or had open when it was killed, is read as an SWMR reader (its last
    consistent state); one this process already has open with HDF5's default locking is opened
    that way (HDF5 refuses mixed flags, e.g. after `xarray.open_dataset`)."""
    try:
        return h5open(path, "r")
    except OSError as err:
        text = str(err).lower()
        if "already open for" in text:
            return h5py.File(path, "r", locking=False, libver=LIBVER, swmr=True)
        if "lock" not in text:
            raise
        return h5py.File(path, "r")
