"""The atlas HDF5 format: the one package that writes and reads it (numpy and h5py only).

An atlas file holds one group per sweep; each group is a netCDF-4-compatible set of h5py dimension
scales (the condition axes, `beta_r`, `r`, `slot`, `eig`, `interval`, `side`) and the variables of
`VARIABLES`, so `xarray.open_dataset(path, engine="h5netcdf", group=NAME)` opens a sweep with named
dimensions.
A file is complete only when its root attribute `complete` is 1; a build writes `<name>.part` and
renames it when done. Every dataset of a version 3 file carries a Fletcher-32 checksum, which HDF5
verifies whenever it is read, and every object of a version 4 file a SHA-256 of its attributes;
`open_atlas` checks the whole layout (`check_layout`: first the declared sizes against what the
file stores, then the values and their invariants, `integrity`) before any reader uses it: a
damaged or forged file is an `AtlasError` naming the file and the dataset, never a raw h5py error,
a large allocation or a silent wrong answer. The format is described in docs/atlas-format.md.

Modules, each importing only those before it: `schema` (versions, variables, layouts), `files`
(paths, HDF5 open modes), `integrity` (checksums, declared sizes, invariants), `check` (the
layout check), `reader` (`open_atlas`), `points` (the seam of the fault suite), `lock`
(`OutputLock`, with `filelock`), `writer` (`AtlasWriter`, salvage). The lock is `filelock`'s, so
an atlas is read and written where `fcntl` is missing (Windows).
"""

from ..errors import AtlasError
from .files import LOCK_SUFFIX, PART_SUFFIX, final_path, temporary_path
from .check import check_layout
from .lock import OutputLock
from .reader import AtlasFile, SweepData, open_atlas, progress
from .schema import (FORMAT, FORMAT_VERSION, INDEX_AXES, JOBS, VARIABLES, Axis, GroupLayout, Var,
                     SIDE_COUNT, SURFACES, WRT, WRT_LONG_NAME, edge_variables, job_variables, limit_cycle_columns,
                     undecided_per_column)
from .writer import AtlasWriter
from .stages import add as add_stages, merge as merge_stages

__all__ = ["FORMAT", "FORMAT_VERSION", "INDEX_AXES", "JOBS", "LOCK_SUFFIX", "PART_SUFFIX",
           "VARIABLES", "AtlasError", "AtlasFile", "AtlasWriter", "Axis", "add_stages", "merge_stages", "GroupLayout",
           "OutputLock", "SIDE_COUNT", "SURFACES", "WRT", "WRT_LONG_NAME", "SweepData", "Var",
           "check_layout", "edge_variables",
           "final_path", "job_variables", "limit_cycle_columns", "open_atlas", "progress",
           "temporary_path", "undecided_per_column"]
