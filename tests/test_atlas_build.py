"""Building atlases with the real region engine: the file holds the in-memory `stable_region`
results, a build killed with SIGKILL resumes to the same contents, a Dask build equals the local
one, and the CLI plots the Fig. 6 surfaces."""

import os
import pathlib
import signal
import subprocess
import sys
import threading

import numpy as np
import pytest
import xarray as xr

import pendjax as pj
from pendjax.atlas import build as atlas_build
from pendjax.atlas import store
from pendjax.atlas.executors import InProcessExecutor
from pendjax.atlas.spec import load_spec, parse_spec
from pendjax.cli import main
from atlas_files import assert_same_contents

ROOT = pathlib.Path(__file__).resolve().parents[1]
TINY = ROOT / "atlas" / "tiny.toml"

# A steering sweep of 8 conditions in chunks of 1, no δ_c: long enough to be killed mid-way.
SMALL = TINY.read_text().replace("chunk = 2", "chunk = 1").replace("critical = true", "critical = false")
SMALL = SMALL.replace("delta = [0.0, 0.04]", "delta = { start = -0.06, stop = 0.06, num = 8 }")


@pytest.fixture(scope="session", autouse=True)
def jax_cache(tmp_path_factory):
    """One persistent JAX compilation cache for the build subprocesses (and their Dask workers)."""
    return {**os.environ, "JAX_COMPILATION_CACHE_DIR": str(tmp_path_factory.mktemp("jax-cache")),
            "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0"}


def cli(env, *args):
    """Run `python -m pendjax.cli` in a fresh process (one CPU device, as a user would)."""
    return subprocess.run([sys.executable, "-m", "pendjax.cli", *map(str, args)], capture_output=True,
                          text=True, cwd=ROOT, env=env)


@pytest.fixture(scope="module")
def tiny(tiny_build, tiny_copy):
    report, built = tiny_build  # atlas/tiny.toml built in this process (tests/conftest.py)
    assert report.path == built and report.conditions == 4 + 3
    return tiny_copy


@pytest.fixture(scope="module")
def small(tmp_path_factory, jax_cache):
    """(spec path, an uninterrupted CLI build of SMALL)."""
    d = tmp_path_factory.mktemp("small")
    spec = d / "small.toml"
    spec.write_text(SMALL)
    proc = cli(jax_cache, "atlas", "build", spec, "-o", d / "ref.h5", "-q")
    assert proc.returncode == 0, proc.stderr
    return spec, d / "ref.h5"


def test_atlas_holds_the_in_memory_stable_region_results(tiny):
    spec = load_spec(TINY)
    model = spec.model()
    with store.open_atlas(tiny) as atlas:
        for sweep in spec.sweeps:
            values = sweep.conditions()
            cond = pj.Condition(**{k: v.reshape(sweep.shape) for k, v in values.items()})
            region = pj.stable_region(model, cond, options=spec.numerics.region)
            s = atlas[sweep.name]
            np.testing.assert_array_equal(s.read("labels"), np.asarray(region.labels))
            for var, want in [("r_lo", region.summary.r_lo), ("r_hi", region.summary.r_hi), ("area", region.summary.area),
                              ("eq_beta_r", region.equilibria.points[..., 0]),
                              ("eq_r", region.equilibria.points[..., 1]),
                              ("eq_eig_re", region.equilibria.eigvals.real)]:
                np.testing.assert_allclose(s.read(var), np.asarray(want), rtol=1e-12, atol=1e-12,
                                           err_msg=var)
            np.testing.assert_array_equal(s.read("eq_kind"), np.asarray(region.equilibria.kind))
            np.testing.assert_array_equal(s.read("n_undecided"), np.asarray(region.summary.counts[..., 2]))
            np.testing.assert_array_equal(s.read("primary"), np.asarray(region.primary))
            stable = np.asarray(region.equilibria.valid & (region.equilibria.kind == pj.STABLE))
            np.testing.assert_array_equal(s.read("exists"), stable.any(-1))
            # δ_c over (v_x, s_f, s_r, ΔF); batches of the chunk size reuse the build's compilation
            red = {k: np.take(v.reshape(sweep.shape), 0, axis=0).ravel() for k, v in values.items()}
            red = {k: np.resize(v, spec.numerics.chunk) for k, v in red.items()}
            red["delta"] = np.zeros_like(red["delta"])
            options = pj.ContinuationOptions(window=spec.grid.window)
            n = s.read("delta_c").size
            for var, side in (("delta_c", 1), ("delta_c_neg", -1)):
                dc = pj.critical_steering(model, pj.Condition(**red), options, side=side)
                np.testing.assert_allclose(s.read(var).ravel(), np.asarray(dc)[:n], rtol=1e-12,
                                           equal_nan=True, err_msg=var)


def test_xarray_reads_the_built_atlas(tiny):
    ds = xr.open_dataset(tiny, engine="h5netcdf", group="delta")
    assert ds.labels.dims == ("delta", "vx", "slip_f", "slip_r", "load_shift", "beta_r", "r")
    with store.open_atlas(tiny) as atlas:
        np.testing.assert_array_equal(ds.labels.values, atlas["delta"].read("labels"))
        np.testing.assert_array_equal(ds.area.values, atlas["delta"].read("area"))
    np.testing.assert_array_equal(ds.delta.values, [0.0, 0.04])
    assert int(ds.labels.min()) >= pj.Outcome.UNDECIDED


def test_existing_output_or_part_file_is_not_overwritten_silently(tiny, tmp_path):
    with pytest.raises(store.AtlasError, match=r"tiny\.h5: exists; pass --overwrite"):
        atlas_build.build_atlas(TINY, tiny, progress=False)
    part = tmp_path / "x.h5.part"
    part.write_bytes(b"")  # not an atlas: neither resumed nor silently replaced
    for resume in (False, True):
        with pytest.raises(store.AtlasError, match=r"x\.h5\.part: not a readable HDF5 file .*it "
                           r"cannot be resumed: pass --overwrite to start again"):
            atlas_build.build_atlas(TINY, tmp_path / "x.h5", resume=resume, progress=False)
    assert part.read_bytes() == b""
    report = atlas_build.build_atlas(TINY, tiny, resume=True, progress=False)
    assert report.conditions == 0  # already complete
    # a complete atlas of another spec is never passed off as this one's
    other = parse_spec(TINY.read_text().replace('title = "tiny test atlas"', 'title = "edited"'), "edited.toml")
    assert atlas_build.is_current(TINY, tiny) and not atlas_build.is_current(other, tiny)
    assert not atlas_build.is_current(TINY, tmp_path / "missing.h5")
    with pytest.raises(store.AtlasError, match=r"tiny\.h5: complete, but built from another spec than edited\.toml"):
        atlas_build.build_atlas(other, tiny, resume=True, progress=False)


@pytest.mark.slow
def test_killed_build_resumes_to_the_same_file(small, tmp_path, jax_cache):
    spec, ref = small
    out = tmp_path / "killed.h5"
    part = atlas_build.part_path(out)
    # the build SIGKILLs itself right after its second chunk is written (tests/faults.py), so the
    # kill lands mid-build however fast this machine is
    killed = subprocess.run([sys.executable, str(ROOT / "tests" / "faults.py"), "chunk:2", "atlas",
                             "build", str(spec), "-o", str(out), "-q"], cwd=ROOT, env=jax_cache,
                            capture_output=True, text=True)
    assert killed.returncode == -signal.SIGKILL, killed.stderr
    done, total = store.progress(part)
    assert 2 <= done < total and not out.exists()
    # the interrupted file is refused, by the reader and by `atlas info`
    with pytest.raises(store.AtlasError, match=r"incomplete atlas \(\d of 10 conditions written"):
        store.open_atlas(part)
    info = cli(jax_cache, "atlas", "info", part)
    assert info.returncode == 2 and "incomplete atlas" in info.stderr and "Traceback" not in info.stderr
    # without --resume the build refuses to touch it; with --resume it finishes the job
    again = cli(jax_cache, "atlas", "build", spec, "-o", out, "-q")
    assert again.returncode == 2 and "--resume" in again.stderr
    resumed = cli(jax_cache, "atlas", "build", spec, "-o", out, "-q", "--resume")
    assert resumed.returncode == 0, resumed.stderr
    assert int(resumed.stdout.split(": ")[1].split()[0]) <= total - done + 1  # at most one chunk redone
    assert out.exists() and not part.exists()
    assert_same_contents(out, ref)


@pytest.mark.slow
def test_dask_build_equals_local_build(small, tmp_path, jax_cache):
    pytest.importorskip("distributed")
    spec, ref = small
    out = tmp_path / "dask.h5"
    proc = cli(jax_cache, "atlas", "build", spec, "-o", out, "-q", "--workers", 2)
    assert proc.returncode == 0, proc.stderr
    assert_same_contents(out, ref)


def test_cli_plots_fig6_surfaces_as_png(tiny, tmp_path, capsys):
    for style in ("surface", "lines", "map"):
        png = tmp_path / f"delta_{style}.png"
        assert main(["atlas", "plot", str(tiny), "--sweep", "delta", "--style", style, "-o", str(png)]) == 0
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["atlas", "plot", str(tiny), "--sweep", "nope"]) == 2
    assert "no sweep 'nope'; it has delta, slip" in capsys.readouterr().err


class Recording:
    """An executor that runs its tasks here and records each task (and the calling thread) as
    its function starts, with what `look()` says then."""

    def __init__(self, look=lambda: None):
        self.calls, self.look = [], look

    def imap(self, fn, bundle, tasks):
        def recorded(bundle, task):
            self.calls.append((task, threading.get_ident(), self.look()))
            return fn(bundle, task)

        return InProcessExecutor().imap(recorded, bundle, tasks)


def test_the_build_routes_each_job_to_its_executor_and_lays_the_file_out_first(tiny, tmp_path):
    """A job the routes name runs on its executor, the others in this process; the `.part` file
    is laid out (nothing done) before the first chunk computes; the in-process work runs on the
    caller's thread (no thread left computing when a build stops); the file is the same."""
    out = tmp_path / "routed.h5"
    part = atlas_build.part_path(out)
    critical = Recording()
    report = atlas_build.build_atlas(TINY, out, executor={"critical": critical}, progress=False)
    assert [task.job for task, _, _ in critical.calls] == ["critical"] * 2   # 3 points, chunks of 2
    assert sum(task.size for task, _, _ in critical.calls) == report.delta_c == 3
    assert_same_contents(out, tiny)
    everything = Recording(look=lambda: store.progress(part) if part.exists() else None)
    atlas_build.build_atlas(TINY, out, executor=everything, overwrite=True, progress=False)
    assert sorted(task.job for task, _, _ in everything.calls) == ["critical"] * 2 + ["region"] * 2
    assert everything.calls[0][2] == (0, 7)   # laid out, 0 of 7 conditions written
    assert {thread for _, thread, _ in everything.calls} == {threading.get_ident()}
    assert_same_contents(out, tiny)


def test_check_build_spares_every_input_from_python_too(tmp_path):
    """`build_atlas`'s own check (not only the CLI's): an output whose file, `.part` or lock is
    the spec or one of its .tir files, by any name, is refused before any work."""
    tir = pathlib.Path(__file__).parent / "data" / "tir" / "externdata_sample.tir"
    (tmp_path / "front.tir").write_bytes(tir.read_bytes())
    (tmp_path / "car.toml").write_text('[vehicle]\nm = 2000.0\nIz = 3500.0\nlf = 1.3\nlr = 1.5\n\n'
                                       '[tires.front]\ntir = "front.tir"\n\n[sweep.d]\ndelta = [0.0, 0.02]\n')
    spec = load_spec(tmp_path / "car.toml")
    (tmp_path / "link.h5").hardlink_to(tmp_path / "front.tir")
    (tmp_path / "locked.h5.lock").hardlink_to(tmp_path / "car.toml")
    for out, given in (("front.tir", "front.tir"), ("link.h5", "front.tir"), ("locked.h5", "car.toml")):
        with pytest.raises(store.AtlasError, match=f"is the input .*{given}"):
            atlas_build.check_build(spec, tmp_path / out)
    assert atlas_build.check_build(spec, tmp_path / "car.h5") == tmp_path / "car.h5"
