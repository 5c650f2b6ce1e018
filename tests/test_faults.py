"""The fault suite of the atlas writer: builds killed (SIGKILL) at every named point of their life
resume to a file identical to an uninterrupted build; concurrent and overwriting builds give one
complete file and clean refusals.

The kills are deterministic: `python tests/faults.py NAME:K ...` runs the CLI with a build that
kills itself the K-th time it passes the point NAME (the store's seam `pendjax.atlas.store.points`,
which only tests/faults.py sets). The killed builds run as the user runs them (`pendjax.cli.main`
in a fresh process with two CPU devices, as the test process has); the resumes run here, on the
programs this process compiled for the reference build."""

import concurrent.futures
import os
import shutil
import signal
import subprocess
import sys
import time

import faults
import h5py
import pytest

from pendjax.atlas import build as atlas_build
from pendjax.atlas import store
from pendjax.atlas.store import integrity, points
from atlas_files import assert_same_contents, write_fake
from helpers import FAULT, ROOT

FAULTS = ROOT / "tests" / "faults.py"


@pytest.fixture(scope="module")
def env():
    """The environment of the build processes: this process's two CPU devices (so they compute
    the same bits) and the subprocesses' shared persistent compilation cache (tests/conftest.py),
    every program cached."""
    return {**os.environ, "JAX_NUM_CPU_DEVICES": "2", "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0"}


@pytest.fixture(scope="module")
def ref(tmp_path_factory):
    """(spec path, an uninterrupted build of it)."""
    d = tmp_path_factory.mktemp("faults")
    spec = d / "fault.toml"
    spec.write_text(FAULT)
    report = atlas_build.build_atlas(spec, d / "ref.h5", progress=False)
    assert report.conditions == 5
    return spec, d / "ref.h5"


def build_args(spec, out, *flags) -> list[str]:
    return ["atlas", "build", str(spec), "-o", str(out), "-q", *flags]


def command(spec, out, *flags):
    return [sys.executable, "-m", "pendjax.cli", *build_args(spec, out, *flags)]


def killed_at(env, spec, out, point, *flags):
    """Run a build that kills itself at `point` ("NAME:K", tests/faults.py); check that it did."""
    proc = subprocess.run([sys.executable, str(FAULTS), point, *build_args(spec, out, *flags)],
                          cwd=ROOT, capture_output=True, text=True, env=env)
    assert proc.returncode == -signal.SIGKILL, (point, proc.returncode, proc.stderr)


def left(folder) -> set[str]:
    return set(os.listdir(folder))


def opens_for_writing(part) -> bool:
    """Whether HDF5 would open `part` for writing (False: its writer was killed with it open)."""
    try:
        h5py.File(part, "r", locking=False).close()
    except OSError as err:
        assert "already open for" in str(err), err
        return False
    return True


# point, files the kill leaves, whether a plain build (no --resume) may continue, conditions the
# resume computes
KILLS = [
    ("locked:1", {"a.h5.lock"}, True, 5),                   # nothing made yet
    ("created:1", {"a.h5.lock", "a.h5.part.tmp"}, True, 5),  # header half written
    ("header:1", {"a.h5.lock", "a.h5.part.tmp"}, True, 5),   # header complete, not in place
    ("part:1", {"a.h5.lock", "a.h5.part"}, True, 5),         # in place, no chunk: started afresh
    ("data:2", {"a.h5.lock", "a.h5.part"}, False, 4),        # killed writing chunk 2, file open
    ("chunk:3", {"a.h5.lock", "a.h5.part"}, False, 2),       # three chunks written
    ("data:5", {"a.h5.lock", "a.h5.part"}, False, 1),        # killed writing the last chunk
    ("complete:1", {"a.h5.lock", "a.h5.part"}, False, 0),    # marked complete, file open
    ("finish:1", {"a.h5.lock", "a.h5.part"}, False, 0),      # complete, not renamed
    ("renamed:1", {"a.h5.lock", "a.h5"}, False, 0),          # renamed, lock not yet released
]


@pytest.fixture(scope="module")
def killed(ref, env, tmp_path_factory):
    """Point → the folder of a build of `ref` killed there. The one killed once its file is
    complete runs first, alone: it compiles every program of the build into the processes'
    shared cache, from which the others, three at a time, load them."""
    folders = {point: tmp_path_factory.mktemp(point.replace(":", "-")) for point, *_ in KILLS}
    killed_at(env, ref[0], folders["complete:1"] / "a.h5", "complete:1")
    with concurrent.futures.ThreadPoolExecutor(3) as pool:
        list(pool.map(lambda p: killed_at(env, ref[0], folders[p] / "a.h5", p),
                      [p for p in folders if p != "complete:1"]))
    return folders


@pytest.mark.slow
@pytest.mark.parametrize("point, files, plain, computed", KILLS, ids=[k[0] for k in KILLS])
def test_a_build_killed_at_any_point_resumes_to_the_same_file(ref, killed, point, files, plain,
                                                              computed):
    spec, reference = ref
    folder = killed[point]
    out, part = folder / "a.h5", folder / "a.h5.part"
    assert left(folder) == files
    name = point.split(":")[0]
    if part.exists():
        if name not in ("complete", "finish"):  # no reader takes it for a complete atlas
            with pytest.raises(store.AtlasError, match="incomplete atlas"):
                store.open_atlas(part)
        assert opens_for_writing(part) == (name not in ("data", "complete"))
    if not plain:  # without --resume a build refuses to touch the work done
        match = "exists; pass --overwrite" if out.exists() else r"pass --resume to continue it"
        with pytest.raises(store.AtlasError, match=match):
            atlas_build.build_atlas(spec, out, progress=False)
    report = atlas_build.build_atlas(spec, out, resume=not plain, progress=False)
    assert report.conditions == computed
    assert left(folder) == {"a.h5"}  # no lock, no temporary file, no .part
    assert_same_contents(out, reference)


@pytest.mark.slow
def test_a_resume_killed_while_it_salvages_a_killed_writers_file(ref, env, tmp_path):
    spec, reference = ref
    out, part = tmp_path / "a.h5", tmp_path / "a.h5.part"
    killed_at(env, spec, out, "data:3")
    assert not opens_for_writing(part)
    killed_at(env, spec, out, "salvage:2", "--resume")  # the copy half made
    assert left(tmp_path) == {"a.h5.lock", "a.h5.part", "a.h5.part.tmp"}
    assert atlas_build.build_atlas(spec, out, resume=True, progress=False).conditions == 3
    assert left(tmp_path) == {"a.h5"}
    assert_same_contents(out, reference)


@pytest.mark.slow
def test_a_killed_overwrite_keeps_the_old_file_until_the_new_one_is_complete(ref, env, tmp_path):
    spec, reference = ref
    out = tmp_path / "a.h5"
    shutil.copyfile(reference, out)
    with h5py.File(out, "r+") as f:  # as if built from another spec
        f.attrs["spec_sha256"] = "0" * 64
        integrity.seal(f)
    old = out.read_bytes()
    killed_at(env, spec, out, "chunk:2", "--overwrite")
    assert out.read_bytes() == old and left(tmp_path) == {"a.h5", "a.h5.lock", "a.h5.part"}
    assert atlas_build.build_atlas(spec, out, resume=True, progress=False).conditions == 3
    assert_same_contents(out, reference)


def one_line_error(proc, match: str) -> None:
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("pendjax: error: ") and match in lines[0], lines


@pytest.mark.slow
def test_two_builds_started_together_give_one_file_and_one_refusal(ref, env, tmp_path):
    spec, reference = ref
    out = tmp_path / "a.h5"
    procs = [subprocess.Popen(command(spec, out), cwd=ROOT, env=env, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for _ in range(2)]
    results = [(p.communicate(), p.returncode) for p in procs]
    results = [(code, out, err) for (out, err), code in results]
    codes = sorted(code for code, _, _ in results)
    assert codes == [0, 2], results
    loser = next(err for code, _, err in results if code == 2).strip()
    assert loser.startswith("pendjax: error: ") and len(loser.splitlines()) == 1, loser
    assert "another build is writing it" in loser or "exists; pass --overwrite" in loser, loser
    assert left(tmp_path) == {"a.h5"}
    assert_same_contents(out, reference)


@pytest.mark.slow
def test_a_running_build_refuses_overwrite_resume_and_a_second_build(ref, env, tmp_path):
    spec, reference = ref
    out, part = tmp_path / "a.h5", tmp_path / "a.h5.part"
    first = subprocess.Popen(command(spec, out), cwd=ROOT, env=env, stdout=subprocess.DEVNULL,
                             stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while not part.exists() and first.poll() is None and time.monotonic() < deadline:
            time.sleep(0.01)
        first.send_signal(signal.SIGSTOP)  # held mid-build, its lock with it
        assert part.exists(), "the first build ended before it could be held"
        before = part.stat()
        proc = subprocess.run(command(spec, out, "--overwrite"), cwd=ROOT, env=env,
                              capture_output=True, text=True)
        one_line_error(proc, "another build is writing it")
        for flags in (dict(overwrite=True), dict(resume=True), {}):
            with pytest.raises(store.AtlasError, match="another build is writing it"):
                atlas_build.build_atlas(spec, out, progress=False, **flags)
        after = part.stat()
        assert (after.st_ino, after.st_size) == (before.st_ino, before.st_size)
    finally:
        first.send_signal(signal.SIGCONT)
    assert first.wait() == 0, first.stderr.read()
    assert left(tmp_path) == {"a.h5"}
    assert_same_contents(out, reference)


def test_a_build_passes_every_fault_point_in_order_and_none_without_the_seam(tmp_path,
                                                                            monkeypatch):
    """The points tests/faults.py kills at are the store's, in its order: a writer taking its own
    lock passes `locked` to `renamed` (`data` and `chunk` once per chunk); `salvage` is the
    resume's (test above), `stages` an adaptive build's (tests/test_adaptive.py). With the seam
    unset a build passes them with no effect."""
    write_fake(tmp_path / "plain.h5")  # the seam unset: nothing happens at the points
    passed = []
    monkeypatch.setattr(points, "on_point", passed.append)
    write_fake(tmp_path / "a.h5")
    chunks = passed.count("chunk")
    assert chunks > 1 and passed == ["locked", "created", "header", "part",
                                     *["data", "chunk"] * chunks, "complete", "finish", "renamed"]
    assert faults.POINTS == (*dict.fromkeys(passed), "salvage", "stages")
    with pytest.raises(ValueError, match="no fault point 'renaming'"):
        faults.kill_at("renaming:1")


def test_the_lock_is_the_processs_own_and_released_with_it(tmp_path):
    out = tmp_path / "x.h5"
    with store.OutputLock(out) as lock:
        assert lock.path.exists() and store.OutputLock.held(out) is lock
        with pytest.raises(store.AtlasError, match=r"x\.h5: another build is writing it"):
            store.OutputLock(out)  # a second open file of the same process is refused too
    assert not lock.path.exists() and store.OutputLock.held(out) is None
    lock.path.write_bytes(b"")  # a stale lock file (its process was killed) is no lock
    store.OutputLock(out).close()
    assert not lock.path.exists()


def test_a_writer_joins_its_builds_lock_and_a_second_writer_is_refused(tmp_path):
    from pendjax.atlas.spec import parse_spec

    spec = parse_spec(FAULT, check_model=False)
    out = tmp_path / "x.h5"
    part = atlas_build.part_path(out)
    make = lambda: store.AtlasWriter.create(part, atlas_build.layouts(spec, 2), spec_text=spec.text,
                                            spec_sha256=spec.sha256, intervals=4)
    with store.OutputLock(out) as lock:  # as build_atlas holds it
        writer = make()
        with pytest.raises(store.AtlasError, match="a writer of this process has it open"):
            store.AtlasWriter.resume(part, spec_sha256=spec.sha256)
        writer.close()
        assert lock.path.exists() and lock.writer is None  # the build's lock outlives its writer
        store.AtlasWriter.resume(part, spec_sha256=spec.sha256).close()
    with make() as writer:  # a writer on its own takes the lock itself
        assert store.OutputLock.held(out).writer is writer
    assert store.OutputLock.held(out) is None and left(tmp_path) == {"x.h5.part"}
