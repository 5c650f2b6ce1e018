"""Test configuration: float64, two host devices and a persistent compilation cache, set before
JAX starts its backend.

The cache (`JAX_COMPILATION_CACHE_DIR`, default `.jax_cache/` in the repository) lets a function
compiled once be reused by later tests and by the notebook kernels the suite starts (they inherit
the environment variable): the hybrid tire's critical-steering continuation, for one, takes
minutes to compile cold and seconds from the cache.
"""

import os
import pathlib

os.environ.setdefault("MPLBACKEND", "Agg")
CACHE = os.environ.setdefault("JAX_COMPILATION_CACHE_DIR",
                              str(pathlib.Path(__file__).resolve().parents[1] / ".jax_cache"))

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_num_cpu_devices", 2)
jax.config.update("jax_compilation_cache_dir", CACHE)
