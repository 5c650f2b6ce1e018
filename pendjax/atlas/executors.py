"""Executors: they run a function over atlas chunks and hand back each result, nothing else.

An executor's `imap(fn, bundle, tasks)` runs `fn(bundle, task)` for each task and returns a
`Results` stream: iterating it yields `(task, result)` as results complete, `ready()` says
whether one is waiting to be taken (so a caller can serve several streams at once, `merged`),
and `close()` stops whatever still runs. Executors know no job, no file and no build: the build
(`build.build_atlas`) chooses which executor runs which job and stays the single writer.

- `InProcessExecutor`: each chunk computed in this process, on the caller's thread, when the
  caller asks for the next result (a stop, Ctrl-C or SIGTERM, ends it between two of JAX's calls;
  a thread left computing would hold up, or crash, the interpreter's exit).
- `ProcessExecutor`: one spawned side process (`worker.call`: one CPU device, the same bits),
  every chunk queued at the start; inside `held()` one process serves every stream (a build's
  rounds). It dies with this process however that ends (`_side_process_init`); one that dies
  first raises `WorkerLost`.
- `cluster.DaskExecutor`: the workers of a Dask cluster (`worker.call` too).
"""

from __future__ import annotations

import contextlib
import itertools
import sys
from collections.abc import Callable, Iterable, Iterator
from typing import Protocol

from . import worker

PARENT_POLL_S = 0.2
"""How often a side process looks whether its parent still lives or stops it, seconds."""


class WorkerLost(Exception):
    """A process computing chunks ended before it returned their results (killed, or crashed)."""


class Results(Protocol):
    """The results of one `imap`: an iterator of `(task, result)`, in the order they complete."""

    def __next__(self) -> tuple: ...

    def ready(self) -> bool:
        """Whether a result waits to be taken (the next one is then returned at once)."""

    def close(self) -> None:
        """Stop what still runs; the results not yet taken are dropped."""


class Executor(Protocol):
    """Runs `fn(bundle, task)` for each of `tasks` and hands the results back."""

    def imap(self, fn: Callable, bundle: str, tasks: Iterable) -> Results: ...


def merged(streams: Iterable[Results]) -> Iterator[tuple]:
    """The results of several streams as one: a waiting result first, else the next result of the
    first stream left (so the stream that computes in this process goes first: it computes while
    the others run elsewhere). Every stream is closed when this ends or is closed."""
    streams = list(streams)
    try:
        while streams:
            stream = next((s for s in streams if s.ready()), streams[0])
            try:
                yield next(stream)
            except StopIteration:
                streams.remove(stream)
    finally:
        for stream in streams:
            stream.close()


class InProcessExecutor:
    """Computes each chunk in this process, on the thread that takes its result."""

    def imap(self, fn: Callable, bundle: str, tasks: Iterable) -> Results:
        return _Computed(fn, bundle, tasks)


class _Computed:
    """Results computed here, in order, one per `next`."""

    def __init__(self, fn: Callable, bundle: str, tasks: Iterable):
        self._fn, self._bundle, self._todo = fn, bundle, iter(tasks)

    def __iter__(self):
        return self

    def __next__(self) -> tuple:
        task = next(self._todo)
        return task, self._fn(self._bundle, task)

    def ready(self) -> bool:
        return False  # nothing is computed before it is asked for

    def close(self) -> None:
        self._todo = iter(())


class Submitted:
    """Results of tasks run elsewhere, `in_flight` of them submitted at a time, taken in the order
    they complete (of those done, the first submitted).

    `submit(task)` returns a future (with `done()`), `wait(futures)` blocks until one of them is
    done, `result(future)` is its value (or raises its error), `stop(futures)` stops those still
    running and releases the workers (called once, with the futures not taken, when the stream
    ends or is closed)."""

    def __init__(self, tasks: Iterable, in_flight: int, submit, wait, result, stop):
        self._todo, self._running = iter(tasks), []
        self._submit, self._wait, self._result, self._stop = submit, wait, result, stop
        self._stopped = False
        try:
            self._fill(in_flight)
        except BaseException:
            self.close()
            raise

    def _fill(self, n: int) -> None:
        for task in itertools.islice(self._todo, n):
            self._running.append((task, self._submit(task)))

    def __iter__(self):
        return self

    def __next__(self) -> tuple:
        if not self._running:
            self.close()
            raise StopIteration
        try:
            if not self.ready():
                self._wait([f for _, f in self._running])
            task, future = self._running.pop(
                next(i for i, (_, f) in enumerate(self._running) if f.done()))
            value = self._result(future)
            self._fill(1)
        except BaseException:
            self.close()
            raise
        return task, value

    def ready(self) -> bool:
        return any(f.done() for _, f in self._running)

    def close(self) -> None:
        if self._stopped:
            return
        self._stopped, self._todo = True, iter(())
        running, self._running = self._running, []
        self._stop([f for _, f in running])


class ProcessExecutor:
    """Runs the chunks in one spawned side process (`worker.call`), all queued at the start; the
    process starts with `imap` and ends with its stream, or, inside `held()`, serves every
    stream opened there and ends when it closes (so its programs compile once). `started`
    counts the side processes it started."""

    def __init__(self):
        self._pool, self._stopping, self._held, self.started = None, None, False, 0

    @contextlib.contextmanager
    def held(self):
        """Keep one side process for every `imap` inside; end it on leaving."""
        self._held = True
        try:
            yield self
        finally:
            self._held = False
            self._end(running=False)

    def _end(self, running: bool) -> None:
        if self._pool is None:
            return
        if running:  # do not wait for the chunk it computes: it ends itself
            self._stopping.set()
        pool, self._pool = self._pool, None
        pool.shutdown(wait=True, cancel_futures=True)

    def imap(self, fn: Callable, bundle: str, tasks: Iterable) -> Results:
        import multiprocessing
        import os
        from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
        from concurrent.futures.process import BrokenProcessPool

        if self._pool is None:
            context = multiprocessing.get_context("spawn")
            self._stopping = context.Event()
            # not multiprocessing.Pool: it waits forever for the task of a worker that died
            self._pool = ProcessPoolExecutor(1, context, _side_process_init,
                                             (os.getpid(), self._stopping))
            self.started += 1
        pool = self._pool
        tasks = list(tasks)

        def result(future):
            try:
                return future.result()
            except BrokenProcessPool:
                self._end(running=False)  # a later stream starts a fresh one
                raise WorkerLost("the side process ended abruptly (killed, or crashed)") from None

        def stop(running):
            if running or not self._held:
                self._end(running)

        return Submitted(tasks, max(1, len(tasks)),
                         lambda task: pool.submit(worker.call, fn, bundle, task),
                         lambda futures: wait(futures, return_when=FIRST_COMPLETED), result, stop)


def _side_process_init(parent: int, stopping) -> None:
    """Set up a side process of the process `parent` (its pid): Ctrl-C is left to the parent,
    which stops it (no second traceback); it ends once `stopping` (a multiprocessing `Event`) is
    set, and dies with its parent however the parent ends (SIGKILL included), so it never holds
    the build's stdout/stderr or memory as an orphan.

    On Linux the kernel sends it SIGKILL when the thread that started it ends (`PR_SET_PDEATHSIG`;
    the thread that called `ProcessExecutor.imap`); everywhere, a daemon thread ends it once its
    parent pid changes (it was reparented: the parent is gone), which also covers a parent that
    died before the signal was set."""
    import signal
    import threading

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _die_with_parent()
    threading.Thread(target=_watch_parent, args=(parent, stopping), name="pendjax-watch-parent",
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


def _watch_parent(parent: int, stopping) -> None:
    """End this process as soon as its parent is no longer `parent` or `stopping` is set (looked
    at every `PARENT_POLL_S`)."""
    import os

    while os.getppid() == parent and not stopping.wait(PARENT_POLL_S):
        pass
    os._exit(1)
