"""Every use pendjax makes of JAX's internals, each behind a probe that switches off the feature
built on it, with one warning line, when a JAX release moves or drops the internal.

- `trace_context()`: JAX's trace-affecting configuration (`jax._src.config.trace_context`), the
  part of a stored trace's key (`pendjax.tracestore`) that no public API gives. Without it the
  trace store is off: every program traces as plain `jax.jit` (same answers, slower warm runs).
- `cache_layout()`: the file names of JAX's persistent compilation cache (`<key>-cache` entries,
  `<key>-atime` access times: `jax._src.lru_cache`), which `pendjax.cache` reads to give entries
  of a cache filled unbounded the access times JAX's bound needs. Without it the compilation
  cache stays on but unbounded (and so unlocked).
- `jit_cache_size(fn)`: the compiled variants a `jax.jit` function holds (its private
  `_cache_size()`), which `pendjax.region.programs.grid_variants` counts for the tests and tools
  that check a program compiles once. Without it that counter is off (it returns None).

Nothing else in pendjax imports `jax._src` or reads JAX's private attributes or files (a test
greps for it). `switched_off()` says which features are off and why.
"""

from __future__ import annotations

import logging

TRACE_STORE = "the trace store (pendjax.tracestore)"
CACHE_BOUND = "the compilation cache's bound (PENDJAX_CACHE_MAX_MB)"
VARIANT_COUNTER = "the compiled-variant counter (pendjax.region.programs.grid_variants)"

_off: dict[str, str] = {}  # feature → the error that switched it off
_log = logging.getLogger(__name__)

_ADDRESS = " at 0x"
"""How the repr of an object without a value repr shows its address (it differs per process)."""


def switched_off() -> dict[str, str]:
    """Feature → why it is off (the error of the internal it lacked), for features switched off."""
    return dict(_off)


def _switch_off(feature: str, err: Exception) -> None:
    """Switch `feature` off for this process, saying so once (one warning line)."""
    if feature not in _off:
        import jax

        _off[feature] = f"{type(err).__name__}: {err}"
        _log.warning("pendjax: %s is off: JAX %s lacks the internal it uses (%s)", feature,
                     jax.__version__, _off[feature])


def trace_context() -> tuple | None:
    """JAX's trace-affecting configuration (what `jax.jit` keys its own traces by), an object that
    prints with its address given as its type's name (outside transformations only the axis
    environment does, and it is empty); None, with the trace store switched off, where this JAX
    has no `jax._src.config.trace_context`."""
    if TRACE_STORE in _off:
        return None
    try:
        from jax._src import config

        context = config.trace_context()
    except (ImportError, AttributeError, TypeError) as err:
        _switch_off(TRACE_STORE, err)
        return None
    return tuple(type(v).__name__ if _ADDRESS in repr(v) else v for v in context)


def cache_layout() -> tuple[str, str] | None:
    """The suffixes (entry, access time) of the files of JAX's persistent compilation cache;
    None, with the cache's bound switched off, where this JAX does not name them."""
    if CACHE_BOUND in _off:
        return None
    try:
        from jax._src import lru_cache

        layout = lru_cache._CACHE_SUFFIX, lru_cache._ATIME_SUFFIX
    except (ImportError, AttributeError) as err:
        _switch_off(CACHE_BOUND, err)
        return None
    if not all(isinstance(s, str) and s for s in layout):
        _switch_off(CACHE_BOUND, TypeError(f"unexpected suffixes {layout!r}"))
        return None
    return layout


def jit_cache_size(fn) -> int | None:
    """The compiled variants in the cache of `fn`, a `jax.jit` function; None, with the variant
    counter switched off, where this JAX's jit functions do not say."""
    if VARIANT_COUNTER in _off:
        return None
    try:
        size = fn._cache_size()
    except (AttributeError, TypeError) as err:
        _switch_off(VARIANT_COUNTER, err)
        return None
    if not isinstance(size, int) or size < 0:
        _switch_off(VARIANT_COUNTER, TypeError(f"unexpected cache size {size!r}"))
        return None
    return size
