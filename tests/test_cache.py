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
    for off in ("", "0", "off", "OFF", "none", "false", "No"):
        monkeypatch.setenv("PENDJAX_CACHE_DIR", off)
        assert cache.cache_dir() is None
        assert cache.enable_compilation_cache() is None       # and nothing is switched on


@pytest.mark.slow
def test_second_build_compiles_nothing(tmp_path):
    # as a user builds, with a cache of its own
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
    for off in ("0", "off", "none", "false", "NO"):
        monkeypatch.setenv("PENDJAX_TRACE_STORE", off)
        assert cache.trace_store_dir() is None
    monkeypatch.setenv("PENDJAX_TRACE_STORE", "sometimes")
    with pytest.raises(ValueError, match="PENDJAX_TRACE_STORE='sometimes' is not a switch"):
        cache.trace_store_dir()
    monkeypatch.setenv("PENDJAX_TRACE_STORE", "on")
    monkeypatch.setenv("PENDJAX_CACHE_DIR", "off")
    assert cache.trace_store_dir() is None      # no cache, no store


def test_cache_bound_reads_megabytes_and_names_a_bad_value(monkeypatch):
    monkeypatch.delenv("PENDJAX_CACHE_MAX_MB", raising=False)
    assert cache.max_bytes() == cache.DEFAULT_MAX_MB * 2**20
    monkeypatch.setenv("PENDJAX_CACHE_MAX_MB", "0.5")
    assert cache.max_bytes() == 2**19
    for bad in ("", "lots", "0", "-3", "nan", "inf"):
        monkeypatch.setenv("PENDJAX_CACHE_MAX_MB", bad)
        with pytest.raises(ValueError, match=f"PENDJAX_CACHE_MAX_MB .*got {bad!r}"):
            cache.max_bytes()


def test_cli_names_a_bad_cache_bound_without_a_traceback(tmp_path):
    env = {**os.environ, "PENDJAX_CACHE_DIR": str(tmp_path / "cache"), "PENDJAX_CACHE_MAX_MB": "big"}
    run = subprocess.run([sys.executable, "-m", "pendjax.cli", "atlas", "build", str(TINY)], env=env,
                         cwd=ROOT, capture_output=True, text=True)
    assert run.returncode == 2
    assert run.stderr.strip() == ("pendjax: error: PENDJAX_CACHE_MAX_MB must be a positive number of "
                                  "megabytes, got 'big'")
    assert not (tmp_path / "cache").exists()    # nothing was switched on


def test_reading_an_atlas_never_touches_the_cache(tmp_path, monkeypatch, capsys):
    """`atlas info` and `atlas query` need no compile cache: they neither make it nor wait for
    its lock (a held lock used to hang them with no output)."""
    from pendjax import cli

    monkeypatch.setenv("PENDJAX_CACHE_DIR", str(tmp_path / "cache"))
    missing = str(tmp_path / "missing.h5")
    assert cli.main(["atlas", "info", missing]) == 2
    assert cli.main(["atlas", "query", missing, "--beta-r", "0", "--r", "0"]) == 2
    assert "Traceback" not in capsys.readouterr().err
    assert not (tmp_path / "cache").exists()


def _refused(caplog, fragment: str) -> None:
    lines = [r.getMessage() for r in caplog.records if r.name == "pendjax.cache"]
    assert any("not using the cache directory" in m and fragment in m for m in lines), lines


def test_a_cache_others_may_write_to_is_not_used(tmp_path, monkeypatch, caplog):
    """A cache holds files that run when loaded: one that other users may write is refused with
    one warning, and nothing is switched on."""
    if not hasattr(os, "getuid"):
        pytest.skip("no POSIX owners and modes")
    import jax

    folder = tmp_path / "shared"
    folder.mkdir()
    folder.chmod(0o777)
    monkeypatch.setenv("PENDJAX_CACHE_DIR", str(folder))
    before = jax.config.jax_compilation_cache_dir
    assert cache.enable_compilation_cache() is None
    _refused(caplog, "other users may write to it (mode 777")
    assert jax.config.jax_compilation_cache_dir == before
    assert list(folder.iterdir()) == []


def test_a_cache_path_that_is_a_file_or_unwritable_is_named_not_raised(tmp_path, monkeypatch, caplog):
    (tmp_path / "file").write_text("not a directory")
    monkeypatch.setenv("PENDJAX_CACHE_DIR", str(tmp_path / "file"))
    assert cache.enable_compilation_cache() is None
    _refused(caplog, "it is not a directory")
    monkeypatch.setenv("PENDJAX_CACHE_DIR", str(tmp_path / "file" / "below"))
    assert cache.enable_compilation_cache() is None
    _refused(caplog, "below")
    if hasattr(os, "getuid") and os.getuid() != 0:          # root writes anywhere
        (tmp_path / "ro").mkdir(mode=0o500)
        monkeypatch.setenv("PENDJAX_CACHE_DIR", str(tmp_path / "ro"))
        assert cache.enable_compilation_cache() is None
        _refused(caplog, "not writable")


HOLD_LOCK = """
import sys, time, filelock
lock = filelock.FileLock(sys.argv[1])
lock.acquire()
print("held", flush=True)
time.sleep(120)
"""


def test_a_held_cache_lock_is_waited_for_with_a_message_and_a_bound(tmp_path, monkeypatch, caplog):
    folder = tmp_path / "cache"
    folder.mkdir(mode=0o700)
    holder = subprocess.Popen([sys.executable, "-c", HOLD_LOCK, str(folder / ".lockfile")],
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        monkeypatch.setenv("PENDJAX_CACHE_DIR", str(folder))
        monkeypatch.setattr(cache, "LOCK_NOTICE_S", 0.2)
        monkeypatch.setattr(cache, "LOCK_TIMEOUT_S", 1.0)
        assert cache.enable_compilation_cache() is None
    finally:
        holder.kill()
        holder.wait()
    messages = [r.getMessage() for r in caplog.records if r.name == "pendjax.cache"]
    assert any("waiting for the cache lock" in m for m in messages), messages
    _refused(caplog, "its lock stayed held by another process")


BOUNDED_COMPILE = """
import warnings; warnings.simplefilter("error")   # a failed cache read or write warns: fail instead
import jax, jax.numpy as jnp
from pendjax.cache import enable_compilation_cache
enable_compilation_cache()
for n in range(1, 4):                             # three programs, each its own entry
    jax.jit(lambda x: jnp.sin(x) * n).lower(jax.ShapeDtypeStruct((n,), jnp.float32)).compile()
"""


def test_a_bounded_cache_evicts_the_least_recently_used_and_locks(tmp_path):
    """An entry left by an unbounded cache (no access time) is dated and evicted first, every
    program compiled is still cached while the bound holds them, and JAX takes its file lock."""
    folder = tmp_path / "cache"
    folder.mkdir()
    stale = folder / "jit_old-0123abcd-cache"
    stale.write_bytes(b"x" * 300_000)           # bigger than the bound leaves room for
    os.utime(stale, ns=(10**18, 10**18))        # and written long ago (2001)
    env = {**os.environ, "PENDJAX_CACHE_DIR": str(folder), "PENDJAX_CACHE_MAX_MB": "0.25"}
    subprocess.run([sys.executable, "-c", BOUNDED_COMPILE], env=env, cwd=ROOT, check=True)
    entries = sorted(p.name for p in folder.glob("*-cache"))
    assert stale.name not in entries            # the oldest went first
    assert len(entries) == 3                    # the three new programs fit in 0.25 MB
    assert all((folder / e.replace("-cache", "-atime")).exists() for e in entries)
    assert (folder / ".lockfile").exists()      # JAX's lock: readers never meet a half-written entry
    assert sum(p.stat().st_size for p in folder.glob("*-cache")) <= 2**18
