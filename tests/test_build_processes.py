"""The processes and messages of `pendjax atlas build`: SIGTERM stops a build in one line (no
process it started is left holding its output pipes), the environment switches read every usual
boolean spelling and refuse any other in one line, a local Dask cluster opens no dashboard, and
the progress bar counts chunks after a line saying that the programs compile.

The waits below poll; their bounds (`LIVENESS_S`) are liveness bounds only, so a broken build
fails instead of hanging the suite: nothing here is timed."""

import os
import re
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request

import pytest

from pendjax import _env, _progress
from pendjax.cli import main
from helpers import ROOT, TINY

psutil = pytest.importorskip("psutil")

LIVENESS_S = 600.0
"""The longest any wait below polls (a loaded machine imports JAX and compiles for minutes)."""

DEATH_S = 60.0
"""How long a process the build started may outlive the build; a bound on liveness, not a
timing."""

SMALL_TINY = TINY.replace("num = 32", "num = 16")
"""atlas/tiny.toml on a 16 x 16 grid: in chunks of 2, the sweep `delta` (δ = 0, 0.04) is one
region chunk and one δ_c chunk (one (v_x, s_f, s_r, ΔF) point), the sweep `slip` (two tied slip
values) one region chunk and one δ_c chunk (two points): 4 chunks, 4 conditions, 3 δ_c points."""


def poll(condition, bound: float, what: str):
    """Poll `condition()` every 0.05 s until it is truthy (its value is returned); fail naming
    `what` after `bound` seconds (a liveness bound)."""
    deadline = time.monotonic() + bound
    while not (value := condition()):
        assert time.monotonic() < deadline, f"still waiting after {bound:.0f} s for {what}"
        time.sleep(0.05)
    return value


def living(procs):
    """Those of `procs` that still run (a zombie holds neither memory nor files)."""
    out = []
    for p in procs:
        try:
            if p.status() != psutil.STATUS_ZOMBIE:
                out.append(p)
        except psutil.NoSuchProcess:
            pass
    return out


def read_to_end(stream, into: list) -> threading.Thread:
    """A thread that reads `stream` to its end (when no process holds its write end) into
    `into`."""
    thread = threading.Thread(target=lambda: into.append(stream.read()), daemon=True)
    thread.start()
    return thread


@pytest.fixture
def computing_build(tmp_path):
    """`pendjax atlas build` of SMALL_TINY, its stdout and stderr read through pipes (as
    `pendjax atlas build ... | tee log` would), once its `.part` file is laid out (its SIGTERM
    handler is set: the chunks compile now): (process, the processes it started by then,
    [stdout reader, stderr reader], [[stdout], [stderr]] as the readers fill them). Whatever a
    failed test leaves is killed."""
    spec = tmp_path / "tiny.toml"
    spec.write_text(SMALL_TINY)
    build = subprocess.Popen([sys.executable, "-m", "pendjax.cli", "atlas", "build", str(spec), "-o",
                              str(tmp_path / "tiny.h5"), "-q"], cwd=ROOT, text=True,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    texts = [[], []]
    readers = [read_to_end(build.stdout, texts[0]), read_to_end(build.stderr, texts[1])]
    started = []
    try:
        poll(lambda: build.poll() is not None or (tmp_path / "tiny.h5.part").exists(),
             LIVENESS_S, "the build to lay its file out")
        assert build.poll() is None, f"the build ended first: {build.communicate()}"
        started = psutil.Process(build.pid).children(recursive=True)
        yield build, started, readers, texts
    finally:
        build.kill()
        build.wait()
        for orphan in living(started):
            orphan.kill()


def assert_all_gone(started, readers):
    """Every process the build started ends, and so do the pipes of its output."""
    poll(lambda: not living(started), DEATH_S, f"the build's children to die: {living(started)}")
    for reader in readers:
        reader.join(DEATH_S)
        assert not reader.is_alive(), "a process still holds the build's output pipe"


def test_sigterm_stops_the_build_in_one_line(computing_build):
    build, started, readers, (stdout, stderr) = computing_build
    build.terminate()
    poll(lambda: build.poll() is not None, LIVENESS_S, "the build to stop")
    assert_all_gone(started, readers)
    assert build.returncode == 130, (build.returncode, stderr)  # it stopped itself, not killed
    assert "Traceback" not in stderr[0]
    assert stderr[0].strip().splitlines() == ["pendjax: interrupted; continue with --resume"]
    assert stdout == [""]


def test_a_stop_inside_a_gc_callback_is_sent_again():
    """Python ignores an exception raised in a garbage-collector callback (JAX has one): the
    handler raises nothing there and sends the signal again; elsewhere it raises."""
    import gc
    import signal

    from pendjax._interrupt import stop_as_ctrl_c

    got = threading.Event()
    outcome = []

    def callback(phase, info):
        if phase == "start" and not outcome:
            try:
                stop_as_ctrl_c(signal.SIGUSR1, sys._getframe())
                outcome.append("returned")
            except KeyboardInterrupt:
                outcome.append("raised")

    old = signal.signal(signal.SIGUSR1, lambda signum, frame: got.set())
    gc.callbacks.append(callback)
    try:
        gc.collect()
        assert outcome == ["returned"]
        poll(got.is_set, LIVENESS_S, "the signal sent again")
    finally:
        gc.callbacks.remove(callback)
        signal.signal(signal.SIGUSR1, old)
    with pytest.raises(KeyboardInterrupt):
        stop_as_ctrl_c(signal.SIGTERM, sys._getframe())


# -- environment switches --------------------------------------------------------------------------


@pytest.mark.parametrize("text, wanted", [
    ("on", True), ("ON", True), ("true", True), ("True", True), ("yes", True), ("1", True),
    (" true ", True), ("off", False), ("Off", False), ("false", False), ("FALSE", False),
    ("no", False), ("0", False), ("none", False), ("", False)])
def test_a_switch_reads_every_boolean_spelling(monkeypatch, text, wanted):
    monkeypatch.setenv("PENDJAX_TRACE_STORE", text)
    assert _env.flag("PENDJAX_TRACE_STORE", default=not wanted) is wanted


def test_an_unset_switch_is_its_default(monkeypatch):
    monkeypatch.delenv("PENDJAX_TRACE_STORE", raising=False)
    assert _env.flag("PENDJAX_TRACE_STORE", default=True) is True
    assert _env.flag("PENDJAX_TRACE_STORE", default=False) is False


def test_a_switch_that_is_no_boolean_is_refused_in_one_line(tmp_path):
    """A build with a trace store switch that is no boolean (read as the cache is switched on:
    in a process of its own) stops in one line naming it, before any work."""
    spec = tmp_path / "tiny.toml"
    spec.write_text(SMALL_TINY)
    env = {**os.environ, "PENDJAX_CACHE_DIR": str(tmp_path / "cache"),
           "PENDJAX_TRACE_STORE": "sometimes"}
    done = subprocess.run([sys.executable, "-m", "pendjax.cli", "atlas", "build", str(spec), "-q"],
                          cwd=ROOT, env=env, capture_output=True, text=True)
    assert done.returncode == 2, done.stderr
    assert done.stderr.count("\n") == 1 and "PENDJAX_TRACE_STORE='sometimes'" in done.stderr
    assert "off" in done.stderr
    assert not (tmp_path / "tiny.h5.part").exists()


# -- the local Dask cluster ------------------------------------------------------------------------


def test_a_local_dask_cluster_opens_no_dashboard():
    pytest.importorskip("distributed")
    from pendjax.atlas.cluster import dask_executor

    with dask_executor(None, 1) as executor:
        cluster = psutil.Process()
        ports = [c.laddr for p in [cluster, *cluster.children(recursive=True)]
                 for c in p.net_connections(kind="inet") if c.status == psutil.CONN_LISTEN]
        assert ports and all(a.ip == "127.0.0.1" for a in ports), ports
        assert 8787 not in [a.port for a in ports]
        # the scheduler's HTTP server (Dask always starts one) serves no page
        base = executor.client.dashboard_link.rsplit("/", 1)[0]
        for page in ("/status", "/info/main/workers.html", "/json/identity.json", "/metrics"):
            with pytest.raises(urllib.error.HTTPError) as refused:
                urllib.request.urlopen(base + page)
            assert refused.value.code == 404, page


# -- what the build prints -------------------------------------------------------------------------


def test_the_build_says_it_compiles_then_counts_chunks(tmp_path, capsys):
    spec = tmp_path / "tiny.toml"
    spec.write_text(SMALL_TINY)
    status = main(["atlas", "build", str(spec)])
    out, err = capsys.readouterr()
    assert status == 0, err
    lines = re.split(r"[\r\n]+", err.strip())
    # the suite turns the compilation cache off (tests/conftest.py)
    assert lines[0] == "pendjax: compiling (the compilation cache is off: this takes a minute or more every run)"
    assert err.count("compiling") == 1
    bars = [line for line in lines[1:] if "tiny.h5" in line]
    assert bars and "4/4" in bars[-1] and "chunk" in bars[-1], bars[-1]  # chunk/s or s/chunk
    assert all(re.search(r"\b\d/4\b", bar) for bar in bars)
    assert not any("cond" in bar for bar in bars)     # not "cond": a δ_c point is no condition
    assert out.startswith(f"{tmp_path / 'tiny.h5'}: 4 conditions and 3 δ_c points in ")


def test_the_compile_line_says_whether_the_cache_is_cold(monkeypatch, tmp_path):
    monkeypatch.setenv("PENDJAX_CACHE_DIR", str(tmp_path / "cache"))    # missing: cold
    assert "a first run with a cold cache takes a minute or more" in _progress.compile_note()
    (tmp_path / "cache").mkdir()
    (tmp_path / "cache" / ".lockfile").write_bytes(b"")                 # no program yet: cold
    assert "cold cache" in _progress.compile_note()
    (tmp_path / "cache" / "jit_step-0123abcd-cache").write_bytes(b"x")  # a program, as JAX names it
    assert _progress.compile_note() == "compiling, or loading from the compilation cache"
