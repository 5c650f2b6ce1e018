"""The persistent compilation cache of the entry points: where it lives, how it is moved or turned
off, and that a second `pendjax atlas build` compiles nothing."""

import os
import pathlib
import subprocess
import sys

import h5py
import numpy as np
import pytest

from pendjax import cache

ROOT = pathlib.Path(__file__).resolve().parents[1]
TINY = ROOT / "atlas" / "tiny.toml"


def test_cache_directory_precedence(monkeypatch, tmp_path):
    for var in ("PENDJAX_CACHE_DIR", "JAX_COMPILATION_CACHE_DIR", "XDG_CACHE_HOME"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert cache.cache_dir() == tmp_path / "home" / ".cache" / "pendjax" / "jax"
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache.cache_dir() == tmp_path / "xdg" / "pendjax" / "jax"
    monkeypatch.setenv("JAX_COMPILATION_CACHE_DIR", str(tmp_path / "jax"))
    assert cache.cache_dir() == tmp_path / "jax"
    monkeypatch.setenv("PENDJAX_CACHE_DIR", str(tmp_path / "own"))
    assert cache.cache_dir() == tmp_path / "own"
    for off in ("", "0", "off", "OFF", "none"):
        monkeypatch.setenv("PENDJAX_CACHE_DIR", off)
        assert cache.cache_dir() is None
        assert cache.enable_compilation_cache() is None       # and nothing is switched on


@pytest.mark.slow
def test_second_build_compiles_nothing(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "JAX_COMPILATION_CACHE_DIR"}
    env["PENDJAX_CACHE_DIR"] = str(tmp_path / "cache")
    entries, traces = [], []
    for run in range(2):
        out = tmp_path / f"tiny{run}.h5"
        subprocess.run([sys.executable, "-m", "pendjax.cli", "atlas", "build", str(TINY), "-o",
                        str(out), "-q"], check=True, env=env, cwd=ROOT, capture_output=True)
        entries.append(sorted(p.name for p in (tmp_path / "cache").iterdir()))
        traces.append(sorted(p.name for p in (tmp_path / "cache" / "traces").iterdir()))
    assert len(entries[0]) > 10                 # every program of the build was cached
    assert entries[1] == entries[0]             # and the second build added none: it compiled nothing
    assert len(traces[0]) >= 4                  # the model's programs were stored traced
    assert traces[1] == traces[0]               # and the second build found them all
    with h5py.File(tmp_path / "tiny0.h5") as a, h5py.File(tmp_path / "tiny1.h5") as b:
        names = []
        a.visititems(lambda name, obj: names.append(name) if isinstance(obj, h5py.Dataset) else None)
        assert len(names) > 20
        for name in names:                      # the stored programs' results: the same bits
            assert np.array_equal(a[name][()], b[name][()], equal_nan=a[name].dtype.kind in "fc"), name


def test_trace_store_follows_the_cache(monkeypatch, tmp_path):
    monkeypatch.setenv("PENDJAX_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.delenv("PENDJAX_TRACE_STORE", raising=False)
    assert cache.trace_store_dir() == tmp_path / "cache" / "traces"
    for off in ("0", "off", "none"):
        monkeypatch.setenv("PENDJAX_TRACE_STORE", off)
        assert cache.trace_store_dir() is None
    monkeypatch.setenv("PENDJAX_TRACE_STORE", "on")
    monkeypatch.setenv("PENDJAX_CACHE_DIR", "off")
    assert cache.trace_store_dir() is None      # no cache, no store
