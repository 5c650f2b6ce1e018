"""Budgets: the memory and the work of a computation, estimated before anything is allocated, and
the limits above which it is refused rather than left to fail hours later (or exhaust memory).

`region_estimate(n, options)` estimates one `stable_region` call of `n` conditions; an atlas
spec's `AtlasSpec.estimate()` (the build's peak memory in one process and its total work) uses
`atlas_estimate`. `check(estimate)` raises `BudgetError` with the estimate and how to proceed
where it exceeds `limits()`:

- memory: `MEMORY_LIMIT` (8 GiB) of estimated peak memory in one process (bytes);
- jobs: `JOB_LIMIT` (10^11) grid-point integrations (one initial state integrated under one
  condition is one job): about a day on one CPU core at 10^6 jobs/s;
- index: `INDEX_LIMIT` (2^31 − 1) jobs in one compiled work-queue chunk, which the queue
  counts with int32 indices (a hard limit: no override lifts it).

The memory and job limits are raised (or lowered) for a block of code with
`override(memory=..., jobs=...)`, or for a process and the worker processes it starts with the
environment variables `PENDJAX_MAX_MEMORY` (bytes, with an optional unit: "16GiB", "500MB") and
`PENDJAX_MAX_JOBS` (a count, "1e12"); "none" lifts a limit. The estimates are approximations
of today's engine on XLA:CPU (measured within about a factor of two), not bounds.

numpy-free and JAX-free: the atlas spec, the build and the region engine all call it.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
import re

MEMORY_LIMIT = 8 * 2**30
"""Default limit of the estimated peak memory of one process, bytes."""

JOB_LIMIT = 10**11
"""Default limit of the grid-point integrations of one computation."""

INDEX_LIMIT = 2**31 - 1
"""The most jobs one compiled work-queue chunk can hold (its job indices are int32)."""

ENV_MEMORY, ENV_JOBS = "PENDJAX_MAX_MEMORY", "PENDJAX_MAX_JOBS"

BASE_BYTES = 512 * 2**20
"""Memory of the JAX runtime and the compiled programs of a region computation, bytes."""

POINT_BYTES = 16
"""Bytes per grid point of every condition of a `stable_region` batch (labels of the queue's
chunks, their concatenation, the padded batch, the host copy and the summary's masks)."""

SUMMARY_BYTES = 32
"""Bytes per grid point of each of the `SUMMARY_BATCH` conditions summarised at once."""

SUMMARY_BATCH = 16

COLUMN_BYTES = 8
"""Bytes per stored float of a β_r column (the K intervals' bounds and the column fields)."""

SCAN_BYTES = 64
"""Bytes per sample of the equilibrium scan of one condition."""

TASK_BYTES = 300
"""Bytes of the build's bookkeeping per chunk (its task and index array)."""

CONDITION_BYTES = 32
"""Bytes of the build's bookkeeping per condition (its chunk index, resume masks and pending
indices)."""

_UNITS = {"": 1, "b": 1, "k": 10**3, "kb": 10**3, "m": 10**6, "mb": 10**6, "g": 10**9,
          "gb": 10**9, "t": 10**12, "tb": 10**12, "kib": 2**10, "mib": 2**20, "gib": 2**30,
          "tib": 2**40}


class BudgetError(ValueError):
    """A computation whose estimate exceeds a limit; the message gives the estimate, the limit
    and how to proceed."""


@dataclasses.dataclass(frozen=True)
class Estimate:
    """What a computation will cost, estimated before it starts.

    - `what`: the computation, in words (e.g. "stable_region of 64 conditions").
    - `memory`: estimated peak memory of one process, bytes.
    - `jobs`: grid-point integrations in all.
    - `chunk_jobs`: jobs of the largest compiled work-queue chunk.
    - `advice`: how to make it smaller (a smaller grid, fewer conditions per chunk or call).
    """

    what: str
    memory: int
    jobs: int
    chunk_jobs: int
    advice: str


@dataclasses.dataclass(frozen=True)
class Limits:
    """The limits `check` applies (None: no limit): `memory` bytes, `jobs` integrations."""

    memory: float | None = MEMORY_LIMIT
    jobs: float | None = JOB_LIMIT


_override: list[Limits] = []


def parse_limit(text: str, unit: str = "bytes") -> float | None:
    """A limit from its text: a number with an optional unit ("16GiB", "500 MB", "1e12"); "none"
    gives None (no limit). Raises `ValueError` naming the text."""
    text = text.strip().lower()
    if text == "none":
        return None
    m = re.fullmatch(r"([0-9.]+(?:e[+-]?[0-9]+)?)\s*([a-z]*)", text)
    if m is None or m.group(2) not in (_UNITS if unit == "bytes" else ("",)):
        raise ValueError(f"{text!r} is not a limit in {unit} (e.g. "
                         f"{'16GiB, 500MB' if unit == 'bytes' else '1e12'}, or none)")
    value = float(m.group(1)) * _UNITS[m.group(2)]
    if not math.isfinite(value) or value <= 0:
        raise ValueError(f"{text!r}: a limit must be a finite number > 0, or none")
    return value


def limits() -> Limits:
    """The limits in force: the innermost `override`, else the environment variables, else the
    defaults. Raises `BudgetError` for an environment variable that is not a limit."""
    if _override:
        return _override[-1]
    out = {}
    for field, name, unit in (("memory", ENV_MEMORY, "bytes"), ("jobs", ENV_JOBS, "jobs")):
        text = os.environ.get(name)
        if text is not None:
            try:
                out[field] = parse_limit(text, unit)
            except ValueError as err:
                raise BudgetError(f"environment variable {name}: {err}") from None
    return Limits(**out)


@contextlib.contextmanager
def override(memory: float | None = MEMORY_LIMIT, jobs: float | None = JOB_LIMIT):
    """Apply other limits inside a `with` block (None: no limit), e.g.
    `with budget.override(memory=64 * 2**30): stable_region(...)`."""
    _override.append(Limits(memory, jobs))
    try:
        yield
    finally:
        _override.pop()


def bucket(n: int) -> int:
    """Next power of two ≥ n: the batch size `n` conditions are padded to (`pendjax._batch`), so
    batches of similar size share compiled programs."""
    return 1 << max(0, int(n - 1).bit_length())


def _bytes(x: float) -> str:
    return f"{x / 2**30:.3g} GiB" if x >= 2**28 else f"{x / 2**20:.3g} MiB"


def _region_memory(n: int, options) -> tuple[int, int]:
    """(peak bytes, largest work-queue chunk in jobs) of `stable_region` over `n` conditions."""
    nb, nr = options.grid.shape
    points, batch = nb * nr, bucket(n)
    columns = nb * (2 * options.summary.max_intervals + 8)
    memory = (BASE_BYTES + batch * points * POINT_BYTES
              + min(batch, SUMMARY_BATCH) * points * SUMMARY_BYTES
              + batch * (columns * COLUMN_BYTES + options.prepare.eq_scan * SCAN_BYTES))
    return memory, max(points, min(batch * points, options.label.max_jobs))


def region_estimate(n: int, options) -> Estimate:
    """The `Estimate` of one `stable_region` call over `n` conditions with `RegionOptions`
    `options` (its grid, `summary.max_intervals`, `prepare.eq_scan`, `label.max_jobs`)."""
    nb, nr = options.grid.shape
    memory, chunk_jobs = _region_memory(n, options)
    return Estimate(what=f"stable_region of {n} condition(s) on a {nb} x {nr} grid", memory=memory,
                    jobs=n * nb * nr, chunk_jobs=chunk_jobs,
                    advice=f"pass fewer conditions per call (now {n}) or a smaller grid")


def atlas_estimate(what: str, conditions: int, chunk: int, options) -> Estimate:
    """The `Estimate` of an atlas build of `conditions` region conditions in chunks of `chunk`
    (one `stable_region` call each) with `RegionOptions` `options`: the peak memory of one
    process (a chunk's region computation and the build's bookkeeping) and the jobs of all."""
    nb, nr = options.grid.shape
    memory, chunk_jobs = _region_memory(chunk, options)
    memory += conditions * CONDITION_BYTES + -(-conditions // chunk) * TASK_BYTES
    return Estimate(what=what, memory=memory, jobs=conditions * nb * nr, chunk_jobs=chunk_jobs,
                    advice=f"use a smaller [grid] (now {nb} x {nr}), a smaller numerics.chunk "
                    f"(now {chunk}) or fewer conditions (now {conditions})")


def check(estimate: Estimate) -> None:
    """Raise `BudgetError` where `estimate` exceeds the index limit or `limits()`, with the
    estimate and how to proceed."""
    if estimate.chunk_jobs > INDEX_LIMIT:
        raise BudgetError(f"{estimate.what}: one work-queue chunk would hold {estimate.chunk_jobs:.3g} "
                          f"jobs, more than the {INDEX_LIMIT} its int32 indices can count; use a "
                          "smaller grid")
    lim = limits()
    over = []
    if lim.memory is not None and estimate.memory > lim.memory:
        over.append(f"about {_bytes(estimate.memory)} of memory (limit {_bytes(lim.memory)}, "
                    f"{ENV_MEMORY})")
    if lim.jobs is not None and estimate.jobs > lim.jobs:
        over.append(f"{estimate.jobs:.3g} grid-point integrations (limit {lim.jobs:.3g}, "
                    f"{ENV_JOBS})")
    if over:
        raise BudgetError(f"{estimate.what}: needs {' and '.join(over)}; {estimate.advice}, or "
                          "raise the limit (environment variable, or pendjax.budget.override "
                          "in Python) if this machine can take it")
