"""The bootstrap of a process that computes atlas chunks (a Dask worker).

`call(fn, bundle, task)` is what such a process runs for each chunk: at its first chunk it
switches the persistent compilation cache on (`pendjax.cache`, so processes share compiled
programs) and x64 if the spec asks for float64 (`use_spec_dtype`), each once per process, then
returns `fn(bundle, task)`. `use_spec_dtype` is also how the `pendjax atlas build` process
itself decides x64: one rule, in one place. The library never flips JAX's configuration at
import; only these processes, which exist to build an atlas, do.
"""

from __future__ import annotations

import functools

from .spec import AtlasSpec, spec_from_bundle


def use_spec_dtype(spec: AtlasSpec) -> None:
    """Enable JAX's x64 in this process where `spec.numerics.dtype` is float64 (a process that
    builds this spec; left as it is otherwise)."""
    import jax

    if spec.numerics.dtype == "float64":
        jax.config.update("jax_enable_x64", True)


@functools.cache
def _cache_on() -> None:
    """Switch the compilation cache on, once per process (each switch scans the cache directory
    under its lock: 10 ms with 1 000 files)."""
    from ..cache import enable_compilation_cache

    enable_compilation_cache()


@functools.lru_cache(maxsize=4)
def _use_dtype_of(bundle: str) -> None:
    """`use_spec_dtype` for the spec `bundle`, once per bundle (it parses the spec)."""
    use_spec_dtype(spec_from_bundle(bundle))


def call(fn, bundle: str, task):
    """`fn(bundle, task)` in a worker process, set up for `bundle` (`AtlasSpec.bundle()`) first."""
    _cache_on()
    _use_dtype_of(bundle)
    return fn(bundle, task)
