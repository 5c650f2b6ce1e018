"""pendjax's uses of JAX internals (pendjax._jaxinternals): all in one module, and each one's
feature switched off with one warning line, answers unchanged, when JAX no longer has it."""

import logging
import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax._src import config as jax_config
from jax._src import lru_cache

from pendjax import _jaxinternals, cache, tracestore
from pendjax.region import programs

ROOT = pathlib.Path(__file__).resolve().parents[1] / "pendjax"


@pytest.fixture
def fresh(monkeypatch):
    """No feature switched off yet in this test (the switch is per process)."""
    monkeypatch.setattr(_jaxinternals, "_off", {})
    return monkeypatch


def _cubic(x, c):
    """c0 + c1 x + c2 x² + c3 x³ (Horner)."""
    return ((c[3] * x + c[2]) * x + c[1]) * x + c[0]


def _warnings(caplog):
    return [r for r in caplog.records if r.name == _jaxinternals.__name__
            and r.levelno == logging.WARNING]


def test_only_one_module_touches_jax_internals():
    users = sorted(str(p.relative_to(ROOT)) for p in ROOT.rglob("*.py")
                   if any(s in p.read_text() for s in ("jax._src", "jax.api_util", "._cache_size")))
    assert users == ["_jaxinternals.py"]


def test_trace_store_switches_off_without_trace_context(fresh, tmp_path, caplog):
    fresh.setenv("XDG_STATE_HOME", str(tmp_path / "state"))
    store = tracestore.enable(tmp_path / "traces")
    try:
        program = tracestore.StoredProgram(_cubic, "tests.cubic", sources=(__file__,))
        x, c = jnp.linspace(-2.0, 2.0, 9), jnp.array([1.0, -3.0, 0.5, 2.0])
        expect = np.polynomial.polynomial.polyval(np.asarray(x), np.asarray(c))  # independent
        assert _jaxinternals.trace_context() is not None
        fresh.delattr(jax_config, "trace_context")           # a JAX that moved it
        caplog.set_level(logging.WARNING, logger=_jaxinternals.__name__)
        for _ in range(3):
            np.testing.assert_allclose(program(x, c), expect, rtol=1e-14)
        lines = _warnings(caplog)
        assert len(lines) == 1                               # said once, not per call
        assert "trace store" in lines[0].getMessage() and "trace_context" in lines[0].getMessage()
        assert not any(store.iterdir())                      # nothing stored: plain jax.jit
        assert _jaxinternals.TRACE_STORE in _jaxinternals.switched_off()
    finally:
        tracestore.disable()


def test_cache_bound_switches_off_without_the_file_layout(fresh, tmp_path, caplog):
    folder = tmp_path / "cache"
    folder.mkdir()
    entry = folder / "jit_f-0123abcd-cache"
    entry.write_bytes(b"x")                                  # an entry filled while unbounded
    fresh.delattr(lru_cache, "_ATIME_SUFFIX")
    caplog.set_level(logging.WARNING, logger=_jaxinternals.__name__)
    cache.date_unread_entries(folder)
    cache.date_unread_entries(folder)
    assert sorted(p.name for p in folder.iterdir() if not p.name.startswith(".")) == [entry.name]
    lines = _warnings(caplog)
    assert len(lines) == 1 and "bound" in lines[0].getMessage()

    fresh.setenv("PENDJAX_CACHE_DIR", str(folder))
    fresh.setenv("PENDJAX_TRACE_STORE", "off")
    before = {k: getattr(jax.config, k) for k in (
        "jax_compilation_cache_dir", "jax_compilation_cache_max_size",
        "jax_persistent_cache_min_compile_time_secs", "jax_persistent_cache_min_entry_size_bytes")}
    try:
        assert cache.enable_compilation_cache() == folder
        assert jax.config.jax_compilation_cache_max_size == -1   # on, unbounded
        assert len(_warnings(caplog)) == 1
    finally:
        for k, v in before.items():
            jax.config.update(k, v)
        tracestore.disable()


def test_cache_layout_is_what_jax_writes():
    assert _jaxinternals.cache_layout() == ("-cache", "-atime")


def test_variant_counter_counts_compiles_and_switches_off_without_the_cache_size(fresh, caplog):
    """`grid_variants` counts one variant per new input shape, and is None (one warning line,
    however often asked) where JAX's jit functions no longer say."""
    f = jax.jit(lambda x: 2.0 * x)
    fresh.setattr(programs, "LABEL_GRID", {"f": f})
    assert programs.grid_variants() == 0
    for n in (3, 4, 3):                                      # two shapes: two compiles
        f(jnp.ones(n))
    assert programs.grid_variants() == 2
    fresh.setattr(programs, "LABEL_GRID", {"f": f, "g": lambda x: x})   # a jit without the count
    caplog.set_level(logging.WARNING, logger=_jaxinternals.__name__)
    assert programs.grid_variants() is None
    assert programs.grid_variants() is None
    lines = _warnings(caplog)
    assert len(lines) == 1 and "variant counter" in lines[0].getMessage()
    assert _jaxinternals.VARIANT_COUNTER in _jaxinternals.switched_off()
