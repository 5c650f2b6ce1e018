"""Test configuration: float64 and two host devices, set before JAX starts its backend.

The test processes themselves compile everything afresh: JAX's persistent compilation cache is
not turned on here, because a CI run crashed (SIGSEGV inside the cache's executable load) in a
pytest process that both wrote and read the cache; `PENDJAX_CACHE_DIR=off` keeps the CLI called
in-process (`pendjax.cli.main`) from turning it on. The processes the suite starts (notebook
kernels, CLI subprocesses) share one cache, `JAX_COMPILATION_CACHE_DIR` (default `.jax_cache/`
in the repository), set in the environment only after this process's JAX has read its own, and
bounded as `pendjax.cache` bounds its caches, so JAX locks it against torn reads between them.
"""

import os
import pathlib
import shutil

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")
os.environ["PENDJAX_CACHE_DIR"] = "off"
_INHERITED_CACHE = os.environ.pop("JAX_COMPILATION_CACHE_DIR", None)

import jax  # noqa: E402

from pendjax import cache  # noqa: E402

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_num_cpu_devices", 2)

ROOT = pathlib.Path(__file__).resolve().parents[1]
os.environ["JAX_COMPILATION_CACHE_DIR"] = _INHERITED_CACHE or str(ROOT / ".jax_cache")
os.environ["JAX_COMPILATION_CACHE_MAX_SIZE"] = str(cache.max_bytes())
cache.date_unread_entries(pathlib.Path(os.environ["JAX_COMPILATION_CACHE_DIR"]))


@pytest.hookimpl(optionalhook=True)  # a hook of pytest-xdist, where it is installed
def pytest_xdist_make_scheduler(config, log):
    """`--dist loadfile` with the heaviest work units first (`suite_order.heavy_first`); None in
    another mode (xdist's own scheduler)."""
    if config.getvalue("dist") != "loadfile":
        return None
    import suite_order

    return suite_order.heavy_first(config, log)


@pytest.fixture(scope="session")
def tiny_build(tmp_path_factory):
    """atlas/tiny.toml built once per worker, in this process: (its build report, the file).
    Never written to; a test module takes its own copy (`tiny_copy`). `suite_order` keeps the
    modules that use it on one worker."""
    from pendjax.atlas import build as atlas_build

    out = tmp_path_factory.mktemp("tiny-session") / "tiny.h5"
    return atlas_build.build_atlas(ROOT / "atlas" / "tiny.toml", out, progress=False), out


@pytest.fixture(scope="module")
def tiny_copy(tiny_build, tmp_path_factory):
    """A copy of `tiny_build`'s file for one test module, in a folder of its own."""
    out = tmp_path_factory.mktemp("tiny") / "tiny.h5"
    shutil.copyfile(tiny_build[1], out)
    return out
