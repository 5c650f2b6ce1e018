"""Atlases: precomputed stable regions over a sweep of conditions, in HDF5.

`spec` reads the TOML sweep specification, `build` computes it chunk by chunk (resumable; `cluster`
distributes the chunks over Dask), `store` owns the file format and its reader (numpy + h5py only),
`query` answers classifications from a file in JAX (`pendjax.lookup` in numpy), `plot` draws the
paper's Fig. 6 stability surfaces. Names are re-exported lazily, so the numpy-only readers
(`store`, `pendjax.lookup`) never import JAX.
"""

import importlib

_EXPORTS = {
    "BuildReport": "build", "build_atlas": "build", "is_current": "build",
    "AtlasSpec": "spec", "SpecError": "spec", "load_spec": "spec", "parse_spec": "spec",
    "AtlasError": "store", "AtlasFile": "store", "open_atlas": "store",
    "Atlas": "query",
    "Label": "_interp", "Classification": "_interp", "OutOfRange": "_interp",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name):
    if name not in _EXPORTS:
        raise AttributeError(f"module 'pendjax.atlas' has no attribute {name!r}")
    module = _EXPORTS[name]
    package = "pendjax" if module == "_interp" else __name__
    value = getattr(importlib.import_module(f".{module}", package), name)
    globals()[name] = value
    return value


def __dir__():
    return __all__
