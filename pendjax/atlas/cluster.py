"""Atlas chunks on a Dask distributed cluster: workers compute and return arrays, the client writes.

A worker gets the spec bundle (`AtlasSpec.bundle()`: the spec text and its .tir files) and one
`build.Task`, is set up once (`worker.call`), and returns the chunk's numpy arrays; it runs
exactly the code of a local build on the same padded chunk shape, so the file is bit-identical to
a local build. The client stays the single writer of the `.part` file.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterable

from . import worker
from .executors import Results, Submitted


class DaskExecutor:
    """Runs chunks on the workers of a `distributed.Client` (`worker.call`), keeping `in_flight`
    of them submitted (default: two per worker thread) and yielding results as they complete."""

    def __init__(self, client, in_flight: int | None = None):
        self.client = client
        threads = sum(client.nthreads().values()) or 1
        self.in_flight = in_flight or 2 * threads

    def imap(self, fn: Callable, bundle: str, tasks: Iterable) -> Results:
        from distributed import wait

        def result(future):
            try:
                return future.result()
            finally:
                future.release()

        return Submitted(tasks, self.in_flight,
                         lambda task: self.client.submit(worker.call, fn, bundle, task, pure=False),
                         lambda futures: wait(futures, return_when="FIRST_COMPLETED"), result,
                         lambda running: running and self.client.cancel(running))


@contextlib.contextmanager
def dask_executor(address: str | None = None, workers: int | None = None):
    """A `DaskExecutor` on the scheduler at `address`, or on a new local cluster of `workers`
    single-threaded worker processes; the client (and a local cluster) close on exit.

    A local cluster opens no dashboard: its scheduler serves no page (Dask's scheduler always
    listens for HTTP, by default on 127.0.0.1:8787 even with `dashboard_address=None`; here on a
    free port of 127.0.0.1, with no routes)."""
    import dask
    from distributed import Client, LocalCluster

    if address is not None:
        with Client(address) as client:
            yield DaskExecutor(client)
        return
    with dask.config.set({"distributed.scheduler.http.routes": []}):  # read as the scheduler starts
        cluster = LocalCluster(n_workers=workers, processes=True, threads_per_worker=1,
                               dashboard_address=None,
                               scheduler_kwargs={"dashboard_address": "127.0.0.1:0"})
    with cluster, Client(cluster) as client:
        yield DaskExecutor(client)
