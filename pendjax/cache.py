"""JAX's persistent compilation cache for pendjax's entry points, so a second run compiles nothing.

The stable-region and δ_c programs of a hybrid-tire model take tens of seconds each to compile;
with the cache on, a later process (a second atlas build, the next benchmark) loads them from disk.
The cache directory, in order of precedence:

- `PENDJAX_CACHE_DIR`: a directory to use; empty, `0`, `off` or `none` disables the cache;
- `JAX_COMPILATION_CACHE_DIR` (JAX's own variable; the test suite sets it to `.jax_cache/`);
- `$XDG_CACHE_HOME/pendjax/jax`, by default `~/.cache/pendjax/jax` (per user).

The compiled programs are bounded: past `PENDJAX_CACHE_MAX_MB` megabytes (default 2048) the least
recently used are deleted. Bounding the cache also makes JAX lock it (a `.lockfile` in the
directory, through `filelock`) around every read and write, so processes sharing it (Dask
workers, two builds, the δ_c side process) never read an entry another is still writing.

Beside the compiled programs, `traces/` in that directory keeps the traced ones
(`pendjax.tracestore`), so a second run does not trace the Python again either;
`PENDJAX_TRACE_STORE=off` (or `0`, `none`) keeps the compilation cache and turns only that off.
Traces of earlier pendjax sources are not removed (a few MB): delete `traces/` to reclaim them.

Nothing happens at import: `enable_compilation_cache()` is called by `pendjax atlas build` (the
CLI's `main`), `scripts/main_job.py` and the benchmarks. `use_host_cores()` gives JAX one CPU
device per core (the work queue is sharded over local devices), for entry points that start JAX.
"""

from __future__ import annotations

import math
import os
import pathlib

OFF = ("", "0", "off", "none")
"""Values of `PENDJAX_CACHE_DIR` that disable the cache."""

DEFAULT_MAX_MB = 2048
"""Default bound of the compiled programs, MB (a default atlas's programs take about 35 MB)."""


def cache_dir() -> pathlib.Path | None:
    """The cache directory the environment asks for (see the module docstring), None if off."""
    own = os.environ.get("PENDJAX_CACHE_DIR")
    if own is not None:
        return None if own.strip().lower() in OFF else pathlib.Path(own).expanduser()
    jax_dir = os.environ.get("JAX_COMPILATION_CACHE_DIR")
    if jax_dir:
        return pathlib.Path(jax_dir).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or pathlib.Path.home() / ".cache"
    return pathlib.Path(base) / "pendjax" / "jax"


def max_bytes() -> int:
    """The bound on the compiled programs, bytes: `PENDJAX_CACHE_MAX_MB` megabytes (default
    `DEFAULT_MAX_MB`); a value that is not a positive number raises ValueError naming it."""
    raw = os.environ.get("PENDJAX_CACHE_MAX_MB", str(DEFAULT_MAX_MB))
    try:
        megabytes = float(raw)
    except ValueError:
        megabytes = math.nan
    if not (math.isfinite(megabytes) and megabytes > 0):
        raise ValueError(f"PENDJAX_CACHE_MAX_MB must be a positive number of megabytes, got {raw!r}")
    return int(megabytes * 2**20)


def date_unread_entries(path: pathlib.Path) -> None:
    """Give every entry of the cache in `path` (created if missing) that has no access time its
    modification time, under JAX's lock: JAX's eviction reads one per entry, and a cache filled
    while unbounded has them only for entries read since it was bounded."""
    import filelock

    path.mkdir(parents=True, exist_ok=True)
    with filelock.FileLock(path / ".lockfile"):
        for entry in path.glob("*-cache"):
            stamp = entry.with_name(entry.name.removesuffix("-cache") + "-atime")
            if not stamp.exists():
                stamp.write_bytes(entry.stat().st_mtime_ns.to_bytes(8, "little"))


def trace_store_dir() -> pathlib.Path | None:
    """Where `enable_compilation_cache` keeps traced programs (`pendjax.tracestore`):
    `traces/` in `cache_dir()`; None where the cache is off or `PENDJAX_TRACE_STORE` is one of
    the `OFF` values."""
    path = cache_dir()
    if path is None or os.environ.get("PENDJAX_TRACE_STORE", "on").strip().lower() in OFF:
        return None
    return path / "traces"


def enable_compilation_cache() -> pathlib.Path | None:
    """Switch JAX's persistent compilation cache on in `cache_dir()` (created if missing),
    caching every program however fast it compiled, bounded (and so locked) at `max_bytes()`,
    and keep traced programs in `trace_store_dir()`. Returns the directory, or None when the
    environment disables the cache (then nothing is changed)."""
    import jax

    path = cache_dir()
    if path is None:
        return None
    bound = max_bytes()
    date_unread_entries(path)
    jax.config.update("jax_compilation_cache_dir", str(path))
    jax.config.update("jax_compilation_cache_max_size", bound)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    from . import tracestore

    traces = trace_store_dir()
    if traces is None:
        tracestore.disable()
    else:
        tracestore.enable(traces)
    return path


def use_host_cores() -> int:
    """Ask JAX for one CPU device per core (`os.cpu_count()`), if its backends have not started
    yet and no device count was chosen; returns the number of CPU devices JAX will use."""
    import jax
    from jax._src import xla_bridge

    if not xla_bridge.backends_are_initialized() and jax.config.jax_num_cpu_devices < 0:
        jax.config.update("jax_num_cpu_devices", max(1, os.cpu_count() or 1))
    return max(1, jax.config.jax_num_cpu_devices)
