"""Executors: they run a function over atlas chunks and hand back each result, nothing else.

An executor's `imap(fn, bundle, tasks)` runs `fn(bundle, task)` for each task and returns a
`Results` stream: iterating it yields `(task, result)` as results complete, `ready()` says
whether one is waiting to be taken (so a caller can serve several streams at once, `merged`),
and `close()` stops whatever still runs. Executors know no job, no file and no build: the build
(`build.build_atlas`) chooses which executor runs which job and stays the single writer.

- `InProcessExecutor`: each chunk computed in this process, on the caller's thread, when the
  caller asks for the next result (a stop, Ctrl-C or SIGTERM, ends it between two of JAX's calls;
  a thread left computing would hold up, or crash, the interpreter's exit).
- `cluster.DaskExecutor`: the workers of a Dask cluster (`worker.call`: each set up once).
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterable, Iterator
from typing import Protocol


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
