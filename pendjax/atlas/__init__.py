"""Atlases: precomputed stable regions over a sweep of conditions, in HDF5.

`spec` reads the TOML sweep specification, `build` computes it chunk by chunk (resumable; `cluster`
distributes the chunks over Dask), `store` owns the file format and its reader (numpy + h5py only),
`interp` is the one interpolation algorithm of the classifiers, `lookup` answers classifications
from a file with numpy (`pendjax.lookup` re-exports it), `query` in JAX, `plot` draws the paper's
Fig. 6 stability surfaces. Names are re-exported lazily, so the numpy-only readers (`store`,
`interp`, `lookup`) never import JAX.

Imports go one way: `query` → `lookup` → `interp`, `store` → `pendjax.conventions` (the labels,
codes and axes); `interp` reads a sweep through the `SweepData` it is given and imports no other
atlas module. `Label` is `pendjax.conventions.Label`.
"""

import importlib

_EXPORTS = {
    "BuildReport": "build", "build_atlas": "build", "is_current": "build",
    "AtlasSpec": "spec", "SpecError": "errors", "load_spec": "spec", "parse_spec": "spec",
    "AtlasError": "errors", "AtlasFile": "store", "open_atlas": "store",
    "Atlas": "query", "Lookup": "lookup",
    "Label": "lookup", "Classification": "answers", "OutOfRange": "interp",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name):
    if name not in _EXPORTS:
        raise AttributeError(f"module 'pendjax.atlas' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return __all__
