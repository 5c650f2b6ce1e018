"""The atlas build job: chunked over conditions, resumable, one writer, any executor.

Each sweep has two jobs: `region` (the stable region of every condition of the sweep, by
`stable_region`'s default path unless the spec says otherwise) and `critical` (δ_c of every
(v_x, s_f, s_r, ΔF) of the sweep, δ aside, on both sides). A job's conditions, in C order, are
cut into chunks of `numerics.chunk` at fixed boundaries; the last chunk is padded by repeating its
last condition, so every chunk has one shape and each job's programs compile once for the whole
build (both δ_c sides share one program: the side is traced), and a chunk computes the same bits
whether it runs first, after a resume or on a Dask worker. Results go to `<out>.part` chunk by
chunk; the file is renamed to `<out>` when every chunk is written.
"""

from __future__ import annotations

import collections
import dataclasses
import functools
import json
import pathlib
import sys
import time
from collections.abc import Iterable, Iterator

import numpy as np

from . import store
from .. import budget
from .. import conventions as cv
from .spec import AtlasSpec, Sweep, load_spec, spec_from_bundle


@dataclasses.dataclass(frozen=True, eq=False)
class Task:
    """One chunk of work: `index` are flat indices into the job's condition grid (`size` of them
    are real, the rest repeat the last one as padding)."""

    sweep: str
    job: str
    index: np.ndarray
    size: int


@dataclasses.dataclass(frozen=True)
class BuildReport:
    """What a build did: the file, the conditions computed (region and δ_c jobs together, of them
    `delta_c` the δ_c job's (v_x, s_f, s_r, ΔF) points), the wall seconds, and over the region
    jobs' grid points: how many (`points`), how many the refinement integrated (`integrated`),
    and the UNDECIDED ones by `UndecidedReason` (`undecided`, name → count)."""

    path: pathlib.Path
    conditions: int
    seconds: float
    points: int = 0
    integrated: int = 0
    undecided: dict = dataclasses.field(default_factory=dict)
    delta_c: int = 0

    @property
    def rate(self) -> float:
        """Conditions (region and δ_c jobs together) per second."""
        return self.conditions / self.seconds if self.seconds > 0 else float("nan")


# -- layout and chunking -----------------------------------------------------------------------------


def _axis(name: str, values, along=None) -> store.Axis:
    axis = cv.AXES[name]
    return store.Axis(name, np.asarray(values), axis.units, axis.long_name, along)


def layouts(spec: AtlasSpec, slots: int) -> list[store.GroupLayout]:
    """The HDF5 group layout of every sweep (`slots`: equilibrium slots per condition)."""
    beta_r, r = spec.grid.axes()
    return [
        store.GroupLayout(
            name=s.name,
            dims=tuple(_axis(d, s.values[d]) for d in s.dims),
            tied=tuple(_axis(f, s.values[f], along=lead) for f, lead in s.ties.items()),
            beta_r=_axis("beta_r", beta_r), r=_axis("r", r), slots=slots,
            dtype=np.dtype(spec.numerics.dtype).str, critical=spec.numerics.critical,
            description=s.description,
        )
        for s in spec.sweeps
    ]


def job_shape(sweep: Sweep, job: str) -> tuple[int, ...]:
    if job == "region":
        return sweep.shape
    return tuple(n for d, n in zip(sweep.dims, sweep.shape) if d != "delta")


def jobs(spec: AtlasSpec) -> tuple[str, ...]:
    return ("region", "critical") if spec.numerics.critical else ("region",)


def chunk_tasks(spec: AtlasSpec, pending=None) -> list[Task]:
    """All chunks, or those holding a pending index (`pending(sweep, job)` → flat indices): the
    first chunk of every job first (with a side process or `LocalExecutor(threads=2)` their
    programs compile side by side), then the others job by job, sweep by sweep."""
    size = spec.numerics.chunk
    out = []
    for job in jobs(spec):
        for s in spec.sweeps:
            n = int(np.prod(job_shape(s, job)))
            todo = None if pending is None else np.unique(pending(s.name, job) // size)
            for k in range(-(-n // size)):
                if todo is not None and k not in todo:
                    continue
                index = np.arange(k * size, min(n, (k + 1) * size))
                padded = np.concatenate([index, np.full(size - index.size, index[-1])])
                out.append(Task(s.name, job, padded, index.size))
    firsts = [next(i for i, t in enumerate(out) if t.job == job) for job in jobs(spec)
              if any(t.job == job for t in out)]
    return [out[i] for i in firsts] + [t for i, t in enumerate(out) if i not in firsts]


# -- computing one chunk ---------------------------------------------------------------------------


@functools.lru_cache(maxsize=4)
def prepared(bundle: str):
    """(spec, model) of an `AtlasSpec.bundle()` text (the spec and its .tir files), parsed once per
    process (workers reuse it across chunks)."""
    spec = spec_from_bundle(bundle)
    return spec, spec.model()


def _conditions(spec: AtlasSpec, task: Task):
    from ..params import Condition

    import jax.numpy as jnp

    sweep = spec.sweep(task.sweep)
    if task.job == "region":
        values = sweep.conditions(task.index)
    else:  # the reduced grid: every dim but delta
        dims = [d for d in sweep.dims if d != "delta"]
        idx = np.unravel_index(task.index, job_shape(sweep, task.job))
        full = np.zeros((len(sweep.dims), task.index.size), dtype=int)
        for d, i in zip(dims, idx):
            full[sweep.dims.index(d)] = i
        values = sweep.conditions(np.ravel_multi_index(tuple(full), sweep.shape))
        values["delta"] = np.zeros_like(values["delta"])
    dtype = jnp.dtype(spec.numerics.dtype)
    return Condition(**{k: jnp.asarray(v, dtype=dtype) for k, v in values.items()})


def _region_arrays(spec: AtlasSpec, model, cond) -> dict[str, np.ndarray]:
    from ..conventions import EquilibriumKind
    from ..region import stable_region

    import jax

    # on the host at once: no cross-device program runs beside another chunk in flight
    reg = jax.device_get(stable_region(model, cond, options=spec.numerics.region))
    eq, summary = reg.equilibria, reg.summary
    kind = np.asarray(eq.kind, np.int8)
    points, eig = np.asarray(eq.points), np.asarray(eq.eigvals)
    counts, intervals = np.asarray(summary.counts), np.asarray(summary.intervals)
    stable = np.asarray(eq.valid) & (kind == EquilibriumKind.STABLE)
    return {
        "labels": np.asarray(reg.labels, np.int8),
        "r_lo": np.asarray(summary.r_lo), "r_hi": np.asarray(summary.r_hi),
        "interval_lo": intervals[..., 0], "interval_hi": intervals[..., 1],
        "n_intervals": np.asarray(summary.n_intervals, np.int16),
        "n_undecided_column": store.undecided_per_column(reg.labels),
        "multi_interval": np.asarray(summary.multi_interval, np.int8),
        "area": np.asarray(summary.area),
        "exists": np.any(stable, axis=-1).astype(np.int8),
        "primary": np.asarray(reg.primary, np.int8),
        "n_stable": counts[..., 0], "n_diverged": counts[..., 1], "n_undecided": counts[..., 2],
        "eq_beta_r": points[..., 0], "eq_r": points[..., 1], "eq_kind": kind,
        "eq_eig_re": eig.real, "eq_eig_im": eig.imag,
        # for the build's report (not stored)
        "integrated": np.asarray(reg.stats.integrated), "reasons": np.asarray(reg.stats.reasons),
    }


def _critical_arrays(spec: AtlasSpec, model, cond) -> dict[str, np.ndarray]:
    """δ_c on both sides (rad) and how each continuation ended (`ContinuationEvent` codes)."""
    from ..critical import critical_steering_info
    from ..options import ContinuationOptions
    from ..region import traced_once

    options = ContinuationOptions(window=spec.grid.window)
    dtype, model = spec.numerics.dtype, traced_once(model)
    out = {}
    for name, side in (("delta_c", 1), ("delta_c_neg", -1)):
        info = critical_steering_info(model, cond, options, side=side, dtype=dtype)
        out[name], out[f"{name}_reason"] = np.asarray(info.delta_c), np.asarray(info.event, np.int8)
    return out


def tire_files(spec: AtlasSpec) -> dict[str, str]:
    """The .tir files a spec's tires come from: name (as the spec writes it) → SHA-256 of its
    bytes (stored as the atlas's `tire_files` attribute, JSON)."""
    return {f.name: f.sha256 for f in spec.tire_files.values()}


def run_task(bundle: str, task: Task) -> dict[str, np.ndarray]:
    """Compute one chunk of the spec `bundle` (`AtlasSpec.bundle()`): variable name → array with
    one leading entry per real condition."""
    spec, model = prepared(bundle)
    cond = _conditions(spec, task)
    fn = _region_arrays if task.job == "region" else _critical_arrays
    return {k: np.asarray(v)[: task.size] for k, v in fn(spec, model, cond).items()}


@functools.cache
def _worker_cache() -> None:
    """Switch the persistent compilation cache on in a worker process, once: each call scans the
    cache directory under its lock (10 ms per call with 1 000 files)."""
    from ..cache import enable_compilation_cache

    enable_compilation_cache()


def worker_run(bundle: str, task: Task) -> dict[str, np.ndarray]:
    """`run_task` in a worker process (a Dask worker, or `LocalExecutor`'s side process): enables
    the persistent compilation cache there (`pendjax.cache`, so workers share compiled programs)
    at its first task, and x64 if the spec asks for float64."""
    import jax

    _worker_cache()
    if spec_from_bundle(bundle).numerics.dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    return run_task(bundle, task)


PARENT_POLL_S = 0.2
"""How often a side process looks whether its parent still lives, seconds (where no parent-death
signal is available, or it was set after the parent died)."""


def _side_process_init(parent: int) -> None:
    """Set up a side process of the process `parent` (its pid): Ctrl-C is left to the parent,
    which stops it (no second traceback), and it dies with its parent however the parent ends
    (SIGKILL included), so it never holds the build's stdout/stderr or memory as an orphan.

    On Linux the kernel sends it SIGKILL when the thread that started it ends (`PR_SET_PDEATHSIG`;
    `LocalExecutor.imap`'s caller, for the whole build); everywhere, a daemon thread ends it once
    its parent pid changes (it was reparented: the parent is gone), which also covers a parent
    that died before the signal was set."""
    import signal
    import threading

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _die_with_parent()
    threading.Thread(target=_watch_parent, args=(parent,), name="pendjax-watch-parent",
                     daemon=True).start()


def _die_with_parent() -> None:
    """Ask Linux to SIGKILL this process when its parent thread ends (a no-op elsewhere)."""
    import ctypes
    import signal

    if not sys.platform.startswith("linux"):
        return
    pr_set_pdeathsig = 1  # <linux/prctl.h>
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(pr_set_pdeathsig, int(signal.SIGKILL), 0, 0, 0)
    except (OSError, AttributeError):  # no prctl: the watching thread still ends it
        pass


def _watch_parent(parent: int) -> None:
    """End this process as soon as its parent is no longer `parent` (polled every
    `PARENT_POLL_S`)."""
    import os

    while os.getppid() == parent:
        time.sleep(PARENT_POLL_S)
    os._exit(1)


def side_process_wanted() -> bool:
    """Whether `pendjax atlas build` runs the δ_c job in a side process
    (`LocalExecutor(side_process=True)`): yes unless `PENDJAX_SIDE_PROCESS` is off (`off`,
    `false`, `no`, `0`, `none`, empty; `on`, `true`, `yes`, `1` keep it). Raises `AtlasError`
    for any other value, naming it."""
    from .._env import flag

    try:
        return flag("PENDJAX_SIDE_PROCESS", default=True)
    except ValueError as err:
        raise store.AtlasError(str(err)) from None


class LocalExecutor:
    """Runs the chunks on this machine, yielding each result as it is ready.

    - `threads`: the region chunks (and δ_c chunks without a side process) run in this process,
      `threads` at a time, in order; one more chunk is queued than there are threads, so the
      next chunk computes while the caller writes the one yielded. The default is one thread: with
      two, programs compile side by side in one process, and a CI run crashed with SIGSEGV while
      one thread lowered the δ_c program and the other compiled a region program (JAX 0.10.2,
      XLA:CPU), so it is opt-in until that is understood.
    - `side_process`: the δ_c chunks run in one spawned worker process (`worker_run`, as on a
      Dask worker: one CPU device, the same bits), all queued at the start, so the two jobs
      compile and compute side by side in separate processes from the first chunk. The caller
      stays the single writer. A caller that stops early stops the process, and it dies with
      this process however that ends (`_side_process_init`).
    """

    def __init__(self, threads: int = 1, side_process: bool = False):
        self.threads = max(1, threads)
        self.side_process = side_process

    def imap(self, bundle: str, tasks: Iterable[Task]) -> Iterator[tuple[Task, dict]]:
        import multiprocessing
        import os
        from concurrent.futures import ProcessPoolExecutor
        from concurrent.futures.process import BrokenProcessPool

        tasks = list(tasks)
        aside = [t for t in tasks if self.side_process and t.job == "critical"]
        if not aside:
            yield from self._in_process(bundle, tasks)
            return
        here = [t for t in tasks if t.job != "critical"]
        # not multiprocessing.Pool: it waits forever for the task of a worker that died
        pool = ProcessPoolExecutor(1, multiprocessing.get_context("spawn"), _side_process_init,
                                   (os.getpid(),))
        waiting = collections.deque()
        try:
            waiting.extend((t, pool.submit(worker_run, bundle, t)) for t in aside)

            def side_results(wait: bool):
                while waiting and (wait or waiting[0][1].done()):
                    task, pending = waiting.popleft()
                    try:
                        result = pending.result()
                    except BrokenProcessPool:
                        raise store.AtlasError(
                            "the δ_c side process ended abruptly (killed, or crashed); the chunks "
                            "written so far are kept: continue with --resume (PENDJAX_SIDE_PROCESS"
                            "=off builds in one process)") from None
                    yield task, result

            for result in self._in_process(bundle, here):
                yield result
                yield from side_results(wait=False)
            yield from side_results(wait=True)
        finally:
            if waiting:  # stopped early: do not wait for the running chunk (no public call stops
                # a running task before Python 3.14's terminate_workers)
                for process in list((pool._processes or {}).values()):
                    process.terminate()
            pool.shutdown(wait=True, cancel_futures=True)

    def _in_process(self, bundle: str, tasks: list[Task]) -> Iterator[tuple[Task, dict]]:
        from concurrent.futures import ThreadPoolExecutor

        pool = ThreadPoolExecutor(self.threads)
        try:
            running = collections.deque()
            for task in tasks:
                running.append((task, pool.submit(run_task, bundle, task)))
                if len(running) > self.threads:
                    done, fut = running.popleft()
                    yield done, fut.result()
            while running:
                done, fut = running.popleft()
                yield done, fut.result()
        finally:  # a caller that stops early does not wait for the queued chunk
            pool.shutdown(cancel_futures=True)


# -- the job ---------------------------------------------------------------------------------------


def _check_dtype(spec: AtlasSpec) -> None:
    import jax

    if spec.numerics.dtype == "float64" and not jax.config.jax_enable_x64:
        raise store.AtlasError("the spec asks for numerics.dtype = 'float64' but JAX runs without "
                               "x64: call jax.config.update('jax_enable_x64', True) first (the "
                               "`pendjax atlas build` command does this)")


def part_path(out) -> pathlib.Path:
    """`<out>.part`: the file a build writes before it is complete."""
    out = pathlib.Path(out)
    return out.with_name(out.name + store.PART_SUFFIX)


def is_current(spec, out) -> bool:
    """True if `out` is a complete atlas built from exactly this spec text (an `AtlasSpec` or a
    path); False if it is missing or was built from another spec. Raises `AtlasError` for a file
    that is not a complete atlas."""
    spec = spec if isinstance(spec, AtlasSpec) else load_spec(spec)
    if not pathlib.Path(out).exists():
        return False
    with store.open_atlas(out) as done:
        return done.attrs.get("spec_sha256") == spec.sha256


def check_build(spec: AtlasSpec, out) -> pathlib.Path:
    """Refuse, before any work, a build that cannot succeed; returns `out` as a `Path`.

    Raises `AtlasError` for an output that is a folder, lies in a missing folder or is the spec
    file itself (or whose `.part` would be), and `budget.BudgetError` where the spec's estimate
    (`AtlasSpec.estimate`) exceeds the memory or job limits (`pendjax.budget`).
    """
    out = pathlib.Path(out)
    if out.is_dir():
        raise store.AtlasError(f"{out}: is a folder; give the atlas file to write, e.g. "
                               f"-o {out / 'atlas.h5'}")
    if not out.parent.is_dir():
        raise store.AtlasError(f"{out}: the folder {out.parent} does not exist; create it first or "
                               "choose another output")
    source = pathlib.Path(spec.source)
    for path in (out, part_path(out)):
        if source.is_file() and path.exists() and path.samefile(source):
            raise store.AtlasError(f"{path}: is the spec file {spec.source}; the build would "
                                   "replace it: choose another output (default: the spec with "
                                   "the suffix .h5)")
    budget.check(spec.estimate())
    return out


def build_atlas(spec, out, *, resume: bool = False, overwrite: bool = False, executor=None,
          progress: bool = True) -> BuildReport:
    """Build the atlas of `spec` (an `AtlasSpec` or a path to a TOML file) into `out`.

    **Arguments:**
    - `out`: the final file; the build writes `<out>.part` and renames it when complete.
    - `resume`: continue an interrupted `<out>.part` (same spec text) instead of refusing it; a
      complete `<out>` of the same spec is kept as it is (one of another spec is refused). A
      `.part` that holds no chunk yet is started afresh, with or without `resume`.
    - `overwrite`: start afresh, discarding `<out>.part`; an existing `<out>` is replaced when
      the new file is complete (until then it stays as it was).
    - `executor`: where chunks run (`LocalExecutor()` by default; see `cluster.DaskExecutor`).
    - `progress`: say on stderr that the programs compile (once, before the first chunk), then
      show a tqdm bar (chunks written of those to compute, rate, ETA).

    Before anything is created, truncated or deleted the build takes the output's
    `store.OutputLock` (a second build of `out` is refused while this one runs) and
    `check_build` refuses outputs and specs that cannot succeed.

    **Returns:** a `BuildReport` (path, conditions computed, seconds).
    """
    spec = spec if isinstance(spec, AtlasSpec) else load_spec(spec)
    _check_dtype(spec)
    out = check_build(spec, out)
    part = part_path(out)
    executor = executor or LocalExecutor()
    with store.OutputLock(out):
        store.temporary_path(part).unlink(missing_ok=True)  # left by a build killed making it
        if overwrite:
            part.unlink(missing_ok=True)
        elif resume and is_current(spec, out):
            return BuildReport(out, 0, 0.0)  # a complete file of this spec: nothing to do
        writer = _resumed_writer(spec, out, part, resume) if part.exists() else None
        if writer is None and out.exists() and not overwrite:
            if not resume:
                raise store.AtlasError(f"{out}: exists; pass --overwrite to rebuild it")
            raise store.AtlasError(f"{out}: complete, but built from another spec than "
                                   f"{spec.source}; pass --overwrite to rebuild it")
        try:
            tasks = chunk_tasks(spec, writer.pending if writer else None)
            return _run(spec, out, part, writer, tasks, executor, progress)
        finally:
            if writer is not None:
                writer.close()


def _resumed_writer(spec: AtlasSpec, out, part: pathlib.Path, resume: bool):
    """The writer of an interrupted `part`, or None where it holds no chunk (it is removed: a
    fresh build loses nothing). Raises `AtlasError` where it holds chunks and `resume` is
    false, or it cannot be resumed."""
    try:
        done, total = store.progress(part)
    except store.AtlasError as err:
        raise store.AtlasError(f"{err}; it cannot be resumed: pass --overwrite to start "
                               "again") from None
    if done == 0:
        part.unlink()
        return None
    if not resume:
        raise store.AtlasError(f"{part}: an interrupted build exists ({done} of {total} "
                               "conditions written); pass --resume to continue it or "
                               "--overwrite to start again")
    return store.AtlasWriter.resume(part, spec_sha256=spec.sha256)


def _run(spec, out, part, writer, tasks, executor, progress) -> BuildReport:
    from .._progress import compile_note, progress_bar
    from ..region import REASON_ORDER

    total = sum(t.size for t in tasks)
    delta_c = sum(t.size for t in tasks if t.job == "critical")
    points = integrated = 0
    reasons = np.zeros(len(REASON_ORDER), np.int64)
    start = time.perf_counter()
    if progress and tasks:  # the first chunks compile: minutes without a word otherwise
        print(f"pendjax: {compile_note()}", file=sys.stderr, flush=True)
    bar = progress_bar(len(tasks), progress, f"atlas {out.name}", unit="chunk")
    bundle = spec.bundle()
    try:
        held = []  # results that arrive before the file exists (it needs a region result's slots)
        with bar:
            for task, arrays in executor.imap(bundle, tasks):
                held.append((task, arrays))
                if task.job == "region":
                    points += task.size * spec.grid.size
                    integrated += int(arrays["integrated"].sum())
                    reasons += arrays["reasons"].sum(0)
                if writer is None and "eq_kind" in arrays:
                    slots = arrays["eq_kind"].shape[-1]
                    writer = store.AtlasWriter.create(part, layouts(spec, slots), spec_text=spec.text,
                                                      spec_sha256=spec.sha256,
                                                      intervals=arrays["interval_lo"].shape[-1],
                                                      title=spec.title, model=prepared(bundle)[1],
                                                      attrs={"spec_source": spec.source,
                                                             "tire_files": json.dumps(tire_files(spec))})
                while writer is not None and held:
                    done, result = held.pop(0)
                    writer.write(done.sweep, done.job, done.index[: done.size], result)
                    bar.set_postfix_str(f"{done.sweep}/{done.job}", refresh=False)
                    bar.update(1)
        if writer is None:  # nothing was pending and no file exists: an empty spec cannot happen
            raise store.AtlasError(f"{part}: no chunk was computed")
        path = writer.finish(out)
    finally:
        if writer is not None:
            writer.close()
    return BuildReport(path, total, time.perf_counter() - start, points, integrated,
                       dict(zip(REASON_ORDER, reasons.tolist())), delta_c)
