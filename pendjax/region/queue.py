"""Classification of initial states by a per-lane work queue of RK4 integrations.

Every job (an initial state under one condition) is integrated with fixed-step RK4 until it enters
the certified neighbourhood of a stable equilibrium (label: that equilibrium's slot index k ≥ 0),
leaves the escape box (`DIVERGED`) or runs out of its condition's horizon (`UNDECIDED`). A fixed
pool of lanes runs inside one `lax.while_loop`: each iteration advances the live lanes a few RK4
steps, writes the labels of the lanes that are decided, hands those lanes the next jobs (ranks by a
cumulative sum over the finished lanes) and moves the live lanes to the front. Lanes are stepped in
groups, and only the groups holding a live lane are stepped, so decided points stop costing work
and a queue running dry (its last, slowest jobs) costs what is left of it, not the whole pool:
once no job is left to hand out and one group holds every live lane, that group is stepped and
checked alone (the same steps and checks, without the pool's bookkeeping).

Each job also gets a `note`: for a decided job `MARGINAL` when it was decided close to a threshold
(its certified level, the escape box's edge or the last two checks before the horizon), for an
UNDECIDED job an `UndecidedReason` read from where it stopped and how it moved over the last check:
near a saddle; near a stable equilibrium, approaching one or creeping (a slow manifold); or still
moving, not towards a stable equilibrium (a limit cycle). Jobs are the points of a grid
(`GridSource`), listed points of a grid (`PointSource`) or states each under its own condition
(`StateSource`); they are dealt to the local devices in turn (job g to device g mod D) by
`jax.shard_map`, and each device runs its own queue. Conditions, window, model and tire
parameters are traced, so a sweep over any of them reuses one compiled kernel.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
from jax.sharding import PartitionSpec as P

from .._batch import bucket, cast_floats, pad_batch
from ..conventions import Outcome, UndecidedReason
from ..fastmath import MathOps
from ..grid import StateGrid, Window, escape_box
from ..options import QueuePass
from ..params import Condition
from ..tracestore import StoredProgram
from .certificates import Certificates
from .integrate import rk4_step

_DIVERGED, _UNDECIDED = int(Outcome.DIVERGED), int(Outcome.UNDECIDED)
MARGINAL = 1
"""Note of a decided job that was decided within `QueueOptions.margin` of a threshold."""
NEAR = 0.1
"""Window-scaled distance from a saddle or a stable equilibrium within which an UNDECIDED job is
said to have stopped near it (`UndecidedReason.SADDLE`, `SLOW`)."""


def table_dtype():
    """Dtype of equilibria and certificates: float64 when x64 is enabled, else float32."""
    return jnp.float64 if jax.config.jax_enable_x64 else jnp.float32


def integration_dtype(work: QueuePass):
    """Dtype of a queue pass of precision "float32" or "float64" (float64 needs x64)."""
    return jnp.float32 if work.precision == "float32" else table_dtype()


def grid_point(p, nr, origin, spacing, dtype):
    """(β_r, r) of flat grid indices p = i·nr + j, in `dtype`, computed one way for every source
    (so a point integrated twice starts from the same bits)."""
    (b0, r0), (db, dr) = origin, spacing
    return b0 + (p // nr).astype(dtype) * db, r0 + (p % nr).astype(dtype) * dr


# -- job sources ----------------------------------------------------------------------------------


class GridSource(eqx.Module):
    """Jobs g = c·nβ·nr + i·nr + j: every point of `grid` under each condition c (static grid)."""

    shape: tuple = eqx.field(static=True)
    origin: tuple = eqx.field(static=True)
    spacing: tuple = eqx.field(static=True)
    window: Window

    def __call__(self, g, dtype):
        n_points = self.shape[0] * self.shape[1]
        b, r = grid_point(g % n_points, self.shape[1], self.origin, self.spacing, dtype)
        return (g // n_points).astype(jnp.int32), b, r


class PointSource(eqx.Module):
    """Job g is the grid point `points[g]` (a flat index c·npts + i·nr + j into a batch of grids
    whose geometry, `origin`, `spacing`, `nr`, `npts`, is traced)."""

    points: jax.Array
    origin: tuple
    spacing: tuple
    nr: jax.Array
    npts: jax.Array
    window: Window

    def __call__(self, g, dtype):
        q = self.points[g]
        b, r = grid_point(q % self.npts, self.nr, self.origin, self.spacing, dtype)
        return (q // self.npts).astype(jnp.int32), b, r


class StateSource(eqx.Module):
    """Job c is the state `states[c]` under condition c."""

    states: jax.Array
    window: Window

    def __call__(self, g, dtype):
        return g.astype(jnp.int32), self.states[g, 0].astype(dtype), self.states[g, 1].astype(dtype)


# -- the queue ----------------------------------------------------------------------------------


class _Lanes(eqx.Module):
    b: jax.Array
    r: jax.Array
    cid: jax.Array
    job: jax.Array
    steps: jax.Array
    live: jax.Array
    labels: jax.Array
    notes: jax.Array
    next: jax.Array
    work: jax.Array
    iters: jax.Array


def _take(tree, idx):
    return jax.tree.map(lambda a: a[idx], tree)


def _decide(cert: Certificates, cid, x, x_prev, steps, limit, box, widths, margin, spi):
    """(done, label, note) of each lane at a check: certified convergence, divergence or the end
    of its horizon (`limit` steps), with the note of the module docstring.

    `x`, `x_prev` are (β_r, r) now and at the previous check (`spi` steps before), `box` the
    escape box, `widths` the window widths (the scale of "near" and of a lane's speed)."""
    b, r = x
    center, Pm, level = cert.center[cid], cert.P[cid], cert.level[cid]
    e0 = b[:, None] - center[..., 0]
    e1 = r[:, None] - center[..., 1]
    V = Pm[..., 0] * e0 * e0 + 2.0 * Pm[..., 1] * e0 * e1 + Pm[..., 2] * e1 * e1
    inside = V < level
    conv = jnp.any(inside, axis=-1)
    k = jnp.argmax(inside, axis=-1)
    (b0, b1), (r0, r1) = box
    div = ~((b > b0) & (b < b1) & (r > r0) & (r < r1))  # also true for NaN
    # a lane back where it was a check ago would repeat itself up to its horizon (the RK4 map
    # is autonomous): it is undecided now, as it would be then, with the same note
    stuck = (b == x_prev[0]) & (r == x_prev[1])
    timeout = (steps >= limit) | stuck
    label = jnp.where(conv, k, jnp.where(div, _DIVERGED, _UNDECIDED))
    # decided close to a threshold: just inside the certified level, just past the box's edge
    # (NaN: blown up, not close), or in the last two checks before the horizon
    pick = lambda a: jnp.take_along_axis(a, k[:, None], axis=-1)[:, 0]
    past = jnp.maximum(jnp.maximum(b0 - b, b - b1) / (b1 - b0), jnp.maximum(r0 - r, r - r1) / (r1 - r0))
    marginal = jnp.where(conv, pick(V) >= (1.0 - margin) * pick(level), past < margin)
    marginal = marginal | (steps + 2 * spi > limit)
    # where an undecided job stopped: near a saddle; near a stable equilibrium, on its way to one
    # or creeping (less than a window width per horizon): a slow manifold; else still moving,
    # not towards a stable equilibrium: a limit cycle or a long excursion
    W0, W1 = widths

    def dist(b, r, c):
        d = jnp.sqrt(((b[:, None] - c[..., 0]) / W0) ** 2 + ((r[:, None] - c[..., 1]) / W1) ** 2)
        return jnp.min(jnp.where(jnp.isfinite(d), d, jnp.inf), axis=-1)

    stables = jnp.where((level > 0)[..., None], center, jnp.nan)
    d_stable = dist(b, r, stables)
    approaching = d_stable < dist(x_prev[0], x_prev[1], stables)
    moved = jnp.sqrt(((b - x_prev[0]) / W0) ** 2 + ((r - x_prev[1]) / W1) ** 2)
    creeping = moved * cert.max_steps[cid] < spi
    reason = jnp.where(dist(b, r, cert.saddle[cid]) < NEAR, int(UndecidedReason.SADDLE), jnp.where(
        (d_stable < NEAR) | approaching | creeping, int(UndecidedReason.SLOW),
        int(UndecidedReason.CYCLE)))
    note = jnp.where(conv | div, jnp.where(marginal, MARGINAL, 0), reason)
    return conv | div | timeout, label.astype(jnp.int8), note.astype(jnp.int8)


def run_queue(model, cond: Condition, cert: Certificates, source, n_mine, n_local: int, *, box,
              widths, scale, margin, math: MathOps, lanes: int, group: int, steps_per_iter: int):
    """Run the work queue over local jobs 0..n_mine−1 (n_mine traced, ≤ n_local static).

    `cond` and `cert` hold one entry per condition of the chunk; `source(j)` maps local job
    indices (P,) to (condition index, β_r0, r0); the horizon is `scale` times each condition's.
    Returns (labels (n_local,) int8 — jobs ≥ n_mine stay UNDECIDED —, notes (n_local,) int8,
    RK4 state-steps done, iterations).
    """
    group = int(min(group, lanes, n_local))
    lanes = -(-int(min(lanes, n_local)) // group) * group
    lane = jnp.arange(lanes, dtype=jnp.int32)
    job = jnp.where(lane < n_mine, lane, n_local)
    cid, b, r = source(jnp.minimum(job, n_local - 1))
    state = _Lanes(b=b, r=r, cid=cid, job=job, steps=jnp.zeros(lanes, jnp.int32),
                   live=jnp.minimum(jnp.int32(lanes), n_mine),
                   labels=jnp.full((n_local,), _UNDECIDED, jnp.int8),
                   notes=jnp.zeros((n_local,), jnp.int8),
                   next=jnp.minimum(jnp.int32(lanes), n_mine), work=jnp.zeros((), jnp.float32),
                   iters=jnp.zeros((), jnp.int32))
    spi = steps_per_iter

    def advance(g, y):
        """`steps_per_iter` RK4 steps of lane group g of (β_r, r) `y`."""
        b, r, cids = y
        sl = lambda a: jax.lax.dynamic_slice_in_dim(a, g * group, group)
        cid = sl(cids)
        c = _take(cond, cid)
        dt = cert.dt[cid]

        def f(z):
            out = model.rhs(jnp.stack(z, axis=-1), c, math)
            return out[..., 0], out[..., 1]

        z = jax.lax.fori_loop(0, spi, lambda _, z: rk4_step(f, z, dt), (sl(b), sl(r)))
        return (*(jax.lax.dynamic_update_slice_in_dim(a, u, g * group, 0) for a, u in zip((b, r), z)),
                cids)

    def checked(x, x_prev, cid, job, steps, s: _Lanes):
        """(done, labels, notes, work) after a check of the lanes now at x: the decided lanes'
        labels and notes written at their jobs, their steps added to the work."""
        done, label, note = _decide(cert, cid, x, x_prev, steps, cert.max_steps[cid] * scale, box,
                                    widths, margin, spi)
        done = done & (job < n_local)
        at = jnp.where(done, job, n_local)
        return (done, s.labels.at[at].set(label, mode="drop"), s.notes.at[at].set(note, mode="drop"),
                s.work + jnp.sum(jnp.where(done, steps, 0)).astype(jnp.float32))

    def pool(s: _Lanes, b, r) -> _Lanes:
        """The check of every lane: decided lanes take the next jobs, live lanes move to the
        front (in order), so the groups stepped next are the first ones."""
        steps = s.steps + spi
        done, labels, notes, work = checked((b, r), (s.b, s.r), s.cid, s.job, steps, s)
        free = done | (s.job >= n_local)
        new = s.next + jnp.cumsum(free, dtype=jnp.int32) - 1
        take = free & (new < n_mine)
        job = jnp.where(take, new, jnp.where(free, n_local, s.job))
        cid0, b0, r0 = source(jnp.minimum(new, n_local - 1))
        moved = (jnp.where(take, b0, b), jnp.where(take, r0, r), jnp.where(take, cid0, s.cid),
                 job, jnp.where(take, 0, steps))
        keep = job < n_local
        live = jnp.sum(keep, dtype=jnp.int32)
        pos = jnp.where(keep, jnp.cumsum(keep, dtype=jnp.int32) - 1,
                        live + jnp.cumsum(~keep, dtype=jnp.int32) - 1)
        b, r, cid, job, steps = (jnp.zeros_like(a).at[pos].set(a) for a in moved)
        return _Lanes(b=b, r=r, cid=cid, job=job, steps=steps, live=live, labels=labels,
                      notes=notes, next=jnp.minimum(s.next + jnp.sum(free, dtype=jnp.int32), n_mine),
                      work=work, iters=s.iters + 1)

    def last_group(s: _Lanes, b, r) -> _Lanes:
        """The check of the first group alone, once it holds every live lane and no job is left
        to hand out: the same checks as `pool`, without its bookkeeping over all the lanes (a
        queue's slowest jobs, run to the extended horizon, cost what their group costs)."""
        first = lambda a: a[:group]
        put = lambda a, v: a.at[:group].set(v)
        steps = first(s.steps) + spi
        done, labels, notes, work = checked((first(b), first(r)), (first(s.b), first(s.r)),
                                            first(s.cid), first(s.job), steps, s)
        job = jnp.where(done, n_local, first(s.job))
        return _Lanes(b=b, r=r, cid=s.cid, job=put(s.job, job), steps=put(s.steps, steps),
                      live=jnp.sum(job < n_local, dtype=jnp.int32), labels=labels, notes=notes,
                      next=s.next, work=work, iters=s.iters + 1)

    def body(s: _Lanes) -> _Lanes:
        b, r, _ = jax.lax.fori_loop(0, (s.live + group - 1) // group, advance, (s.b, s.r, s.cid))
        alone = (s.next >= n_mine) & (s.live <= group)
        return jax.lax.cond(alone, last_group, pool, s, b, r)

    out = jax.lax.while_loop(lambda s: s.live > 0, body, state)
    return out.labels, out.notes, out.work, out.iters


def _mesh(n_devices: int):
    """The queue's mesh: axis "d" over the first `n_devices` local devices."""
    return jax.make_mesh((n_devices,), ("d",), axis_types=(jax.sharding.AxisType.Auto,),
                         devices=jax.local_devices()[:n_devices])


def _sharded(kernel, n_devices: int):
    """Run `kernel(device_index, *replicated)` on each local device; outputs stacked on axis 0."""
    if n_devices == 1:
        return lambda *args: jax.tree.map(lambda a: a[None], kernel(jnp.int32(0), *args))
    mesh = _mesh(n_devices)

    def per_device(*args):
        dev = jax.lax.axis_index("d").astype(jnp.int32)
        return jax.tree.map(lambda a: a[None], kernel(dev, *args))

    def call(*args):
        fn = jax.shard_map(per_device, mesh=mesh, in_specs=(P(),) * len(args), out_specs=P("d"),
                           check_vma=False)
        return fn(*args)

    return call


def _replicated(a, n_devices: int):
    """`a` on every one of the first `n_devices` local devices. The refinement's point lists
    come from programs fed by the sharded queue (sharded like its outputs) or not (on one
    device): `jax.jit` would compile the queue for each of those layouts."""
    if n_devices == 1:
        return a
    return jax.device_put(a, jax.sharding.NamedSharding(_mesh(n_devices), P()))


def _interleave(stacked, n_total: int):
    """(D, L) per-device results of jobs g = l·D + d back to job order (first n_total)."""
    return jnp.swapaxes(stacked, 0, 1).reshape(-1)[:n_total]


def _device_share(n_jobs, dev, n_devices, n_local):
    return jnp.clip((n_jobs - dev + n_devices - 1) // n_devices, 0, n_local)


def _chunk_program(model, cond, cert, source, n_jobs, scale, work: QueuePass, *,
                   n_total: int, n_devices: int):
    """(labels, notes, state-steps, iterations) of jobs 0..n_jobs−1 of `source` (n_jobs traced,
    ≤ `n_total` static), the horizon `scale` times each condition's, by the pass `work`."""
    dtype = integration_dtype(work)
    model, cond, cert, source = cast_floats((model, cond, cert, source), dtype)
    box = jax.tree.map(lambda v: jnp.asarray(v, dtype), escape_box(source.window, work.escape, xp=jnp))
    queue = work.queue
    n_local = -(-n_total // n_devices)

    def kernel(dev, model, cond, cert, source, n_jobs, scale, box):
        def take(j):
            g = jnp.minimum(j * n_devices + dev, n_total - 1)
            return source(g, dtype)

        return run_queue(model, cond, cert, take, _device_share(n_jobs, dev, n_devices, n_local),
                         n_local, box=box, widths=source.window.widths, scale=scale,
                         margin=queue.margin, math=work.math, lanes=queue.lanes,
                         group=queue.group, steps_per_iter=queue.steps_per_iter)

    labels, notes, work, iters = _sharded(kernel, n_devices)(model, cond, cert, source, n_jobs,
                                                             scale, box)
    return _interleave(labels, n_total), _interleave(notes, n_total), jnp.sum(work), jnp.max(iters)


chunk_traces = eqx.debug.assert_max_traces(_chunk_program, max_traces=None)
"""The chunk program as traced (`eqx.debug.get_num_traces(chunk_traces)` counts compilations)."""
_chunk = StoredProgram(chunk_traces, "pendjax.region.queue.chunk",
                       static_argnames=("n_total", "n_devices"))


class QueueStats(eqx.Module):
    """Work of a queue run (device scalars: reading them waits for the run)."""

    state_steps: jax.Array
    """RK4 state-steps done for decided jobs."""
    iterations: jax.Array
    """Queue iterations of the longest chunk."""


def _stats(parts):
    work = sum((w for w, _ in parts), jnp.zeros((), jnp.float32))
    iters = jnp.max(jnp.stack([i for _, i in parts])) if parts else jnp.zeros((), jnp.int32)
    return QueueStats(state_steps=work, iterations=iters)


def run_jobs(model, cond: Condition, cert: Certificates, work: QueuePass, *, max_jobs: int,
             grid: StateGrid | None = None, states=None, window: Window | None = None, scale=1):
    """Labels and notes of all jobs of a flat batch of B conditions by the queue pass `work`
    (`RegionOptions.passes`), in chunks.

    With `grid`: every point of the `StateGrid` (brute force), (B, nβ, nr) each, in chunks of
    ≤ `max_jobs` points (`LabelOptions.max_jobs`). With `states` (B, 2) and the `Window` whose
    escape box they diverge from: state b under condition b, (B,) each. `cert` are the batch's
    `Certificates`, `scale` multiplies every horizon. Every chunk has the same shapes (conditions
    padded to a power of two, or to the chunk size), so one compiled program serves all chunks and
    all batches of similar size. Nothing is copied to the host. Returns (labels, notes,
    `QueueStats`).
    """
    n_total = int(cond.vx.shape[0])
    if states is None:
        shape = grid.shape
        n_points = shape[0] * shape[1]
        (b0, _), (r0, _) = grid.window
        source = GridSource(shape=shape, origin=(b0, r0), spacing=grid.spacing, window=grid.window)
    else:
        n_points = 1
        source = StateSource(states=states, window=window)
    per_chunk = max(1, min(bucket(n_total), max_jobs // n_points))
    n_devices = jax.local_device_count()
    labels, notes, parts = [], [], []
    for start in range(0, n_total, per_chunk):
        stop = min(n_total, start + per_chunk)
        size = (stop - start) * n_points
        part = slice(start, stop)
        c, ce = pad_batch(jax.tree.map(lambda a, part=part: a[part], (cond, cert)), per_chunk)
        src = source if states is None else eqx.tree_at(
            lambda s: s.states, source, pad_batch(states[part], per_chunk))
        lab, note, w, it = _chunk(model, c, ce, src, jnp.int32(size),
                                  jnp.int32(scale), work, n_total=per_chunk * n_points,
                                  n_devices=n_devices)
        labels.append(lab[:size])
        notes.append(note[:size])
        parts.append((w, it))
    shape = (n_total,) + (() if states is not None else tuple(grid.shape))
    return (jnp.concatenate(labels).reshape(shape), jnp.concatenate(notes).reshape(shape),
            _stats(parts))


def run_points(model, cond: Condition, cert: Certificates, points, n_points: int, geometry,
               work: QueuePass, *, scale=1):
    """Labels and notes of the first `n_points` (a host integer, ≤ P) listed grid points `points`
    ((P,) int32 flat indices c·nβ·nr + i·nr + j into the batch's grids), one queue call of the
    pass `work`.

    `geometry` = (origin, spacing, nr, npts, window) of the grid (`points_geometry`). The
    compiled queue depends on none of the grid's sizes, only on P, so it serves every level of
    the refinement and the re-checks. Returns (labels, notes — entries past `n_points` are
    UNDECIDED and 0 —, `QueueStats`).
    """
    n_devices = jax.local_device_count()
    origin, spacing, nr, npts, window = geometry
    src = PointSource(points=_replicated(points, n_devices), origin=origin, spacing=spacing,
                      nr=nr, npts=npts, window=window)
    lab, note, w, it = _chunk(model, cond, cert, src, jnp.int32(n_points), jnp.int32(scale),
                              work, n_total=int(points.shape[0]), n_devices=n_devices)
    return lab, note, QueueStats(state_steps=w, iterations=it)


def points_geometry(grid, dtype):
    """(origin, spacing, nr, npts, window) of `grid` as traced values for `run_points`."""
    (b0, _), (r0, _) = grid.window
    f = lambda v: jnp.asarray(v, dtype)
    return ((f(b0), f(r0)), tuple(map(f, grid.spacing)), jnp.int32(grid.shape[1]),
            jnp.int32(grid.size), Window(*(tuple(map(f, w)) for w in grid.window)))
