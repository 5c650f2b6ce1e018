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
workers, two builds) never read an entry another is still writing.

Beside the compiled programs, `traces/` in that directory keeps the traced ones
(`pendjax.tracestore`), so a second run does not trace the Python again either;
`PENDJAX_TRACE_STORE=off` (or `0`, `none`) keeps the compilation cache and turns only that off.
Traces of earlier pendjax sources are not removed (a few MB): delete `traces/` to reclaim them.

What the caches key on, and so what they can never serve for other code: JAX's compiled programs
are keyed by the program itself (its StableHLO), the compile options, the JAX/jaxlib versions and
the devices, so an edit of any code that changes the program misses them; traced programs are
keyed as `pendjax.tracestore` says, and only for code whose source that key hashes (pendjax's
own), so a user-defined tire or model is traced afresh in every process.

A cache directory holds files that run as code when loaded (compiled programs), so it must be
private: one that belongs to another user, or that others may write to, is not used (one warning
line; the run goes on without persistent caches), nor is one that cannot be made or written.
Waiting for the cache lock held by another process says so after `LOCK_NOTICE_S` and gives up
after `LOCK_TIMEOUT_S`, running without the cache.

Nothing happens at import: `enable_compilation_cache()` is called by the CLI's commands that
compile (`pendjax atlas build`, `atlas explore --live`), `scripts/main_job.py` and the
benchmarks; reading or querying an atlas needs no cache and never waits for its lock.
`use_host_cores()` gives JAX one CPU device per core (the work queue is sharded over local
devices), for entry points that start JAX.
"""

from __future__ import annotations

import logging
import math
import os
import pathlib

from . import _env

OFF = _env.FALSE
"""Values of `PENDJAX_CACHE_DIR` that disable the cache (any case): the off spellings of every
switch (`pendjax._env.FALSE`)."""

DEFAULT_MAX_MB = 2048
"""Default bound of the compiled programs, MB (a default atlas's programs take about 35 MB)."""

LOCK_NOTICE_S = 5.0
"""Seconds of waiting for the cache lock before saying so (one line)."""
LOCK_TIMEOUT_S = 120.0
"""Seconds of waiting for the cache lock before running without the cache."""

_log = logging.getLogger(__name__)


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


def date_unread_entries(path: pathlib.Path, timeout: float | None = None) -> None:
    """Give every entry of the cache in `path` (created if missing) that has no access time its
    modification time, under JAX's lock: JAX's eviction reads one per entry, and a cache filled
    while unbounded has them only for entries read since it was bounded. Waits at most `timeout`
    seconds (default `LOCK_TIMEOUT_S`) for the lock, saying so after `LOCK_NOTICE_S`, then raises
    `filelock.Timeout`."""
    import filelock

    from ._jaxinternals import cache_layout

    timeout = LOCK_TIMEOUT_S if timeout is None else timeout
    path.mkdir(parents=True, exist_ok=True)
    layout = cache_layout()
    if layout is None:  # this JAX names its files otherwise: the bound is off (said once)
        return
    entry_suffix, atime_suffix = layout
    lock = filelock.FileLock(path / ".lockfile")
    try:
        lock.acquire(timeout=min(LOCK_NOTICE_S, timeout))
    except filelock.Timeout:
        _log.warning("pendjax: waiting for the cache lock %s, held by another process (at most "
                     "%.0f s more)", lock.lock_file, max(0.0, timeout - LOCK_NOTICE_S))
        lock.acquire(timeout=max(0.0, timeout - LOCK_NOTICE_S))
    try:
        for entry in path.glob(f"*{entry_suffix}"):
            stamp = entry.with_name(entry.name.removesuffix(entry_suffix) + atime_suffix)
            if not stamp.exists():
                stamp.write_bytes(entry.stat().st_mtime_ns.to_bytes(8, "little"))
    finally:
        lock.release()


def unsafe_reason(path: pathlib.Path) -> str | None:
    """Why the existing directory `path` may not hold a cache (it belongs to another user, or
    others may write to it, so a file planted there would run as your code), or None. Group
    write is allowed only for the user's own private group (a umask of 002 with one group per
    user)."""
    info = path.stat()
    if hasattr(os, "getuid"):
        if info.st_uid != os.getuid():
            return f"it belongs to another user (uid {info.st_uid})"
        if info.st_mode & 0o002 or info.st_mode & 0o020 and not _private_group(info.st_gid):
            return f"other users may write to it (mode {info.st_mode & 0o777:o}; chmod go-w)"
    if not os.access(path, os.W_OK | os.X_OK):
        return "it is not writable"
    return None


def _private_group(gid: int) -> bool:
    """Whether group `gid` is the user's primary group with no other listed members."""
    import grp

    try:
        return gid == os.getgid() and not grp.getgrgid(gid).gr_mem
    except KeyError:
        return False


def trace_store_dir() -> pathlib.Path | None:
    """Where `enable_compilation_cache` keeps traced programs (`pendjax.tracestore`):
    `traces/` in `cache_dir()`; None where the cache is off or the switch `PENDJAX_TRACE_STORE`
    is off (`pendjax._env.flag`: a value that is no switch raises ValueError naming it)."""
    path = cache_dir()
    if path is None or not _env.flag("PENDJAX_TRACE_STORE", default=True):
        return None
    return path / "traces"


def enable_compilation_cache() -> pathlib.Path | None:
    """Switch JAX's persistent compilation cache on in `cache_dir()` (created if missing),
    caching every program however fast it compiled, bounded (and so locked) at `max_bytes()`,
    and keep traced programs in `trace_store_dir()`. Returns the directory, or None when the
    environment disables the cache, or (with one warning line) when the directory cannot be
    made, is not private (`unsafe_reason`) or stays locked past `LOCK_TIMEOUT_S`; then nothing
    is changed. A bound that is not a size raises ValueError (`max_bytes`)."""
    import filelock
    import jax

    path = cache_dir()
    if path is None:
        return None
    bound = max_bytes()
    try:
        path.mkdir(mode=0o700, parents=True, exist_ok=True)
        reason = unsafe_reason(path)
        if reason is None:
            date_unread_entries(path)
    except filelock.Timeout:  # an OSError too: first
        reason = f"its lock stayed held by another process for {LOCK_TIMEOUT_S:.0f} s"
    except OSError as err:
        reason = "it is not a directory" if path.exists() and not path.is_dir() else (
            err.strerror or str(err))
    if reason is not None:
        _log.warning("pendjax: not using the cache directory %s: %s; running without persistent "
                     "caches (set PENDJAX_CACHE_DIR to a private directory, or to off)", path, reason)
        return None
    jax.config.update("jax_compilation_cache_dir", str(path))
    # JAX's bound needs every entry's access time (`date_unread_entries`), so it stays off
    # where this JAX does not name its files as `cache_layout` reads them
    from ._jaxinternals import cache_layout

    jax.config.update("jax_compilation_cache_max_size", -1 if cache_layout() is None else bound)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    from . import tracestore

    traces = trace_store_dir()
    try:
        if traces is None or tracestore.enable(traces) is None:
            tracestore.disable()
    except OSError as err:
        _log.warning("pendjax: traced programs are not stored in %s: %s", traces,
                     err.strerror or err)
        tracestore.disable()
    return path


def use_host_cores() -> int:
    """Ask JAX for one CPU device per core (`os.cpu_count()`), if its backends have not started
    yet and no device count was chosen; returns the number of CPU devices JAX will use."""
    import jax

    if jax.config.jax_num_cpu_devices < 0:
        try:
            jax.config.update("jax_num_cpu_devices", max(1, os.cpu_count() or 1))
        except RuntimeError:  # JAX refuses it once its backends have started: they keep theirs
            pass
    return max(1, jax.config.jax_num_cpu_devices)
