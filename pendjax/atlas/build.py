"""The atlas build job: chunked over conditions, resumable, one writer, any executor.

Each sweep has two jobs: `region` (the stable region of every condition of the sweep, by
`stable_region`'s default path unless the spec says otherwise) and `critical` (δ_c of every
(v_x, s_f, s_r, ΔF) of the sweep, δ aside, on both sides). A job's conditions, in C order, are
cut into chunks of `numerics.chunk` at fixed boundaries; the last chunk is padded by repeating its
last condition, so every chunk has one shape and each job's programs compile once for the whole
build (both δ_c sides share one program: the side is traced), and a chunk computes the same bits
whether it runs first, after a resume or on a Dask worker. The build routes each job's chunks
to an executor (`pendjax.atlas.executors`: in this process, or on Dask workers), which only runs
them and hands back their arrays; this process alone writes them to `<out>.part`, chunk by chunk
as they come, laid out up front from the sizes the options fix (`sizes`); the file is renamed to
`<out>` when every chunk is written.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import pathlib
import sys
import time
from collections.abc import Mapping

import numpy as np

from . import derivatives, paxes, rounds, store
from .. import budget
from .. import conventions as cv
from .._outputs import same_file
from .executors import Executor, InProcessExecutor, Results, merged
from .spec import AtlasSpec, Sweep, load_spec, spec_from_bundle
from ..parampath import parameter_axis, set_parameters


@dataclasses.dataclass(frozen=True, eq=False)
class Task:
    """One chunk of work: `index` are flat indices into the job's condition grid (`size` of them
    are real, the rest repeat the last one as padding); `axes`, for a stage group of an adaptive
    sweep (`pendjax.atlas.rounds`), its (dim, nodes) pairs (None: the spec's sweep `sweep`)."""

    sweep: str
    job: str
    index: np.ndarray
    size: int
    axes: tuple | None = None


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


def _axis(name: str, values, along=None, model=None) -> store.Axis:
    """The stored axis `name`: a condition axis, `beta_r`, `r`, or a parameter path of `model`
    (its units and long name from `parampath.parameter_axis`)."""
    axis = cv.AXES[name] if name in cv.AXES else parameter_axis(model, name)
    return store.Axis(name, np.asarray(values), axis.units, axis.long_name, along)


def layouts(spec: AtlasSpec, slots: int) -> list[store.GroupLayout]:
    """The HDF5 group layout of every sweep (`slots`: equilibrium slots per condition)."""
    beta_r, r = spec.grid.axes()
    model = spec.model() if any(s.sensitivity or s.paths for s in spec.sweeps) else None
    return [
        store.GroupLayout(
            name=s.name,
            dims=tuple(_axis(d, s.values[d], model=model) for d in s.dims),
            tied=tuple(_axis(f, s.values[f], lead, model) for f, lead in s.ties.items()),
            beta_r=_axis("beta_r", beta_r), r=_axis("r", r), slots=slots,
            dtype=np.dtype(spec.numerics.dtype).str, critical=spec.numerics.critical,
            description=s.description,
            sensitivity=derivatives.record(model, s.sensitivity) if s.sensitivity else "",
        )
        for s in spec.sweeps
    ]


def job_dims(sweep: Sweep, job: str) -> tuple[str, ...]:
    """The dimensions of a job's conditions: the sweep's, less `delta` for the δ_c job."""
    return sweep.dims if job == "region" else tuple(d for d in sweep.dims if d != "delta")


def job_shape(sweep: Sweep, job: str) -> tuple[int, ...]:
    return tuple(n for d, n in zip(sweep.dims, sweep.shape) if d in job_dims(sweep, job))


def job_chunks(sweep: Sweep, job: str, chunk: int) -> tuple[int, int]:
    """(conditions per parameter value, conditions per chunk) of a job (`paxes.chunks`)."""
    block = paxes.block(sweep, job_dims(sweep, job), job_shape(sweep, job))
    return block, paxes.chunk_size(sweep, chunk, block)


def jobs(spec: AtlasSpec) -> tuple[str, ...]:
    return ("region", "critical") if spec.numerics.critical else ("region",)


def chunk_tasks(spec: AtlasSpec, pending=None, sweeps=None, only=None) -> list[Task]:
    """All chunks, or those holding a pending index (`pending(sweep, job)` → flat indices): the
    first chunk of every job first (on Dask workers their programs compile side by side), then
    the others job by job, sweep by sweep. `sweeps`: the groups (default: the spec's sweeps; a
    stage group's tasks carry its nodes); `only`: the jobs (default all).
    A sweep with parameter axes has its chunks cut inside each parameter value (`job_chunks`)."""
    own = {id(s) for s in spec.sweeps}
    out = []
    for job in only or jobs(spec):
        for s in spec.sweeps if sweeps is None else sweeps:
            axes = None if id(s) in own else tuple((d, s.values[d]) for d in s.dims)
            n = int(np.prod(job_shape(s, job)))
            block, size = job_chunks(s, job, spec.numerics.chunk)
            todo = None if pending is None else np.unique(
                paxes.chunk_of(pending(s.name, job), block, size))
            for k, index in enumerate(paxes.chunks(n, block, size)):
                if todo is not None and k not in todo:
                    continue
                padded = np.concatenate([index, np.full(size - index.size, index[-1])])
                out.append(Task(s.name, job, padded, index.size, axes))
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
    """(the chunk's `Condition`, {parameter path: its one value in the chunk, as a 0-d array})."""
    from ..params import Condition

    import jax.numpy as jnp

    sweep = spec.sweep(task.sweep) if task.axes is None else rounds.stage_sweep(
        spec.sweep(task.sweep.split(".")[0]), task.sweep, dict(task.axes))
    if task.job == "region":
        flat = task.index
    else:  # the reduced grid: every dim but delta
        idx = np.unravel_index(task.index, job_shape(sweep, task.job))
        full = np.zeros((len(sweep.dims), task.index.size), dtype=int)
        for d, i in zip(job_dims(sweep, task.job), idx):
            full[sweep.dims.index(d)] = i
        flat = np.ravel_multi_index(tuple(full), sweep.shape)
    values = sweep.conditions(flat)
    if task.job != "region":
        values["delta"] = np.zeros_like(values["delta"])
    dtype = jnp.dtype(spec.numerics.dtype)
    params = {p: jnp.asarray(v[0], dtype=dtype) for p, v in sweep.parameters(flat).items()}
    return Condition(**{k: jnp.asarray(v, dtype=dtype) for k, v in values.items()}), params


def _region_arrays(spec: AtlasSpec, model, cond, paths=()) -> dict[str, np.ndarray]:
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
    sens = {} if not paths else derivatives.region_derivatives(
        model, cond, spec.numerics.region, np.asarray(reg.labels) >= 0, paths)
    return {
        **sens,
        "labels": np.asarray(reg.labels, np.int8),
        "r_lo": np.asarray(summary.r_lo), "r_hi": np.asarray(summary.r_hi),
        "interval_lo": intervals[..., 0], "interval_hi": intervals[..., 1],
        "n_intervals": np.asarray(summary.n_intervals, np.int16),
        "n_undecided_column": store.undecided_per_column(reg.labels),
        **store.limit_cycle_columns(reg.labels, np.asarray(reg.grid.axes()[1])),
        "multi_interval": np.asarray(summary.multi_interval, np.int8),
        "area": np.asarray(summary.area),
        "edge_points": np.asarray(summary.edge_points, np.int16),
        "edge_fraction": np.asarray(summary.edge_fraction),
        "exists": np.any(stable, axis=-1).astype(np.int8),
        "primary": np.asarray(reg.primary, np.int8),
        "n_stable": counts[..., 0], "n_diverged": counts[..., 1], "n_undecided": counts[..., 2],
        "n_limit_cycle": counts[..., 3],
        "eq_beta_r": points[..., 0], "eq_r": points[..., 1], "eq_kind": kind,
        "eq_eig_re": eig.real, "eq_eig_im": eig.imag,
        # for the build's report (not stored)
        "integrated": np.asarray(reg.stats.integrated), "reasons": np.asarray(reg.stats.reasons),
    }


def _critical_arrays(spec: AtlasSpec, model, cond, paths=()) -> dict[str, np.ndarray]:
    """δ_c on both sides (rad) and how each continuation ended (`ContinuationEvent` codes); with
    sensitivity `paths`, their derivatives (`pendjax.atlas.derivatives`)."""
    from ..critical import critical_steering_info
    from ..options import ContinuationOptions
    from ..region import traced_once

    options = ContinuationOptions(window=spec.grid.window)
    dtype, traced = spec.numerics.dtype, traced_once(model)
    out = {}
    for name, side in (("delta_c", 1), ("delta_c_neg", -1)):
        info = critical_steering_info(traced, cond, options, side=side, dtype=dtype)
        out[name], out[f"{name}_reason"] = np.asarray(info.delta_c), np.asarray(info.event, np.int8)
        if paths:
            out.update(derivatives.critical_derivatives(model, cond, name, info.delta_c,
                                                        info.point, paths))
    return out


def tire_files(spec: AtlasSpec) -> dict[str, str]:
    """The .tir files a spec's tires come from: name (as the spec writes it) → SHA-256 of its
    bytes (stored as the atlas's `tire_files` attribute, JSON)."""
    return {f.name: f.sha256 for f in spec.tire_files.values()}


def run_task(bundle: str, task: Task) -> dict[str, np.ndarray]:
    """Compute one chunk of the spec `bundle` (`AtlasSpec.bundle()`): variable name → array with
    one leading entry per real condition."""
    spec, model = prepared(bundle)
    cond, params = _conditions(spec, task)
    model = set_parameters(model, params)  # traced leaves: every value runs the same programs
    fn = _region_arrays if task.job == "region" else _critical_arrays
    paths = spec.sweep(task.sweep.split(".")[0]).sensitivity   # a stage group: its sweep's
    return {k: np.asarray(v)[: task.size] for k, v in fn(spec, model, cond, paths).items()}


def _streams(executor, bundle: str, tasks: list[Task]) -> list[Results]:
    """One result stream per executor of `executor` (an `Executor` for every job, or job →
    `Executor`; a job it does not name runs in this process), over its tasks in their order,
    the executors in the order their first task comes."""
    if executor is None or isinstance(executor, Mapping):
        route = executor or {}
    else:
        route = {t.job: executor for t in tasks}
    here = InProcessExecutor()
    batches: dict[int, tuple[Executor, list[Task]]] = {}
    for task in tasks:
        runner = route.get(task.job, here)
        batches.setdefault(id(runner), (runner, []))[1].append(task)
    return [runner.imap(run_task, bundle, batch) for runner, batch in batches.values()]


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

    Raises `AtlasError` for an output that is a folder, lies in a missing folder, or whose file,
    `.part` or lock (deleted at the end) is one of the build's inputs by any name (the spec, its
    .tir files; a symbolic or hard link counts), and `budget.BudgetError` where the spec's
    estimate (`AtlasSpec.estimate`) exceeds the memory or job limits (`pendjax.budget`).
    """
    out = pathlib.Path(out)
    if out.is_dir():
        raise store.AtlasError(f"{out}: is a folder; give the atlas file to write, e.g. "
                               f"-o {out / 'atlas.h5'}")
    if not out.parent.is_dir():
        raise store.AtlasError(f"{out}: the folder {out.parent} does not exist; create it first or "
                               "choose another output")
    source = pathlib.Path(spec.source)
    inputs = [(source, "it is the spec file")] + [
        (source.parent / name, "a tire file the spec names") for name in spec.tire_files]
    for path in (out, part_path(out), out.with_name(out.name + store.LOCK_SUFFIX)):
        for given, what in inputs:
            if given.is_file() and same_file(path, given):
                raise store.AtlasError(f"{path}: is the input {given} ({what}); the build would "
                                       "replace or delete it: choose another output (default: "
                                       "the spec with the suffix .h5)")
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
    - `executor`: where chunks run: an `Executor` (`pendjax.atlas.executors`) for every job, or
      a mapping job ("region", "critical") → `Executor`; a job it does not
      name, and every job by default, runs in this process (`InProcessExecutor`).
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
            if writer is None:
                tasks = chunk_tasks(spec)
            else:  # every group the file holds; the blocks' δ_c come after their rounds
                tasks = [t for t in chunk_tasks(spec, writer.pending, rounds.groups(spec, part))
                         if t.axes is None or t.job == "region"]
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


def sizes(spec: AtlasSpec) -> tuple[int, int]:
    """(equilibrium slots, stored r-intervals per β_r column) of every region result of `spec`,
    as its options fix them (the search's `EquilibriumOptions.max_points`,
    `SummaryOptions.max_intervals`): the file is laid out before any chunk is computed."""
    from ..options import EquilibriumOptions

    return EquilibriumOptions().max_points, spec.numerics.region.summary.max_intervals


def _run(spec, out, part, writer, tasks, executor, progress) -> BuildReport:
    from .._progress import compile_note
    from ..region import REASON_ORDER

    tally = {"total": 0, "delta_c": 0, "points": 0, "integrated": 0,
             "reasons": np.zeros(len(REASON_ORDER), np.int64)}
    start = time.perf_counter()
    bundle = spec.bundle()
    slots, intervals = sizes(spec)
    base = {lay.name: lay for lay in layouts(spec, slots)}
    if writer is None:
        writer = store.AtlasWriter.create(part, list(base.values()), spec_text=spec.text,
                                          spec_sha256=spec.sha256, intervals=intervals,
                                          title=spec.title, model=prepared(bundle)[1],
                                          attrs={"spec_source": spec.source,
                                                 "tire_files": json.dumps(tire_files(spec))})
    if progress and tasks:  # the first chunks compile: minutes without a word otherwise
        print(f"pendjax: {compile_note()}", file=sys.stderr, flush=True)
    try:
        _compute(spec, out, writer, bundle, tasks, executor, progress, tally)
        if any(s.refine is not None for s in spec.sweeps):
            _refine(spec, out, part, writer, bundle, base, executor, progress, tally)
        path = writer.finish(out)
    finally:
        writer.close()
    return BuildReport(path, tally["total"], time.perf_counter() - start, tally["points"],
                       tally["integrated"], dict(zip(REASON_ORDER, tally["reasons"].tolist())),
                       tally["delta_c"])


def _refine(spec, out, part, writer, bundle, base, executor, progress, tally) -> None:
    """The rounds of the adaptive sweeps (`pendjax.atlas.rounds`): while one gets nodes, lay out
    its next round's blocks and compute their stable regions; then the δ_c of every block, in
    one batch, and each adaptive sweep merged into one group in sorted node order. Each step
    depends on the stored data alone, so a resume goes on from where the file stands."""
    while new := rounds.next_round(spec, part, base):
        store.add_stages(part, new)
        tasks = chunk_tasks(spec, writer.pending, rounds.groups(spec, part), only=("region",))
        _compute(spec, out, writer, bundle, tasks, executor, progress, tally)
    if spec.numerics.critical:
        tasks = chunk_tasks(spec, writer.pending, rounds.groups(spec, part), only=("critical",))
        _compute(spec, out, writer, bundle, tasks, executor, progress, tally)
    finals = rounds.final_layouts(spec, part, base)
    if finals:
        store.merge_stages(part, finals)


def _compute(spec, out, writer, bundle, tasks, executor, progress, tally) -> None:
    """Compute `tasks` and write each chunk as it comes (a tqdm bar over them); add to `tally`."""
    from .._progress import progress_bar

    tally["total"] += sum(t.size for t in tasks)
    tally["delta_c"] += sum(t.size for t in tasks if t.job == "critical")
    with progress_bar(len(tasks), progress and bool(tasks), f"atlas {out.name}",
                      unit="chunk") as bar:
        for task, arrays in merged(_streams(executor, bundle, tasks)):
            if task.job == "region":
                tally["points"] += task.size * spec.grid.size
                tally["integrated"] += int(arrays["integrated"].sum())
                tally["reasons"] += arrays["reasons"].sum(0)
            writer.write(task.sweep, task.job, task.index[: task.size], arrays)
            bar.set_postfix_str(f"{task.sweep}/{task.job}", refresh=False)
            bar.update(1)
