"""The stable-region pipelines: `stable_region` (a grid per condition) and `classify_states`.

`stable_region` = one prepare program (equilibria, primary branch, certificates, separatrices of
the whole batch, `prepare`) → the labeller → one summary program, with the model's field traced
once per program (`traced`); the arrays stay on the device
from the first program to the last. The labeller integrates the grid with the work queue
(`queue`), by the coarse-to-fine descent (`refine`, method "refine" and "both") or every point
(method "grid"), in the working precision, then re-checks at the certifying precision what the
working precision or a fill could have got wrong (`recheck`, `RegionOptions.passes`); every pass
integrates a point up to its extended horizon (`LabelOptions.extend`). The points still UNDECIDED
are then watched for a closed orbit (`cycles`: LIMIT_CYCLE where one is found). The options are
cast to the table dtype once, where a call enters (`stable_region`, `classify_states`), and each program takes
only its part of them (`RegionOptions.preparation`, `passes`). Its passes loop on the
host; each needs one sync, for the number of points it integrates. `classify_states` labels
individual states, each under its own condition, with the same certificates and queue (at the
certifying precision: scattered states have no neighbours to re-check against).
"""

from __future__ import annotations

import functools
import threading

import jax
import jax.numpy as jnp

from .._batch import (batched, bucket, cast_floats, first, pad_batch, prepare_batch,
                      unflatten_leading)
from .. import budget
from .._types import Labels, State
from .._validate import is_traced
from ..conventions import EquilibriumKind, Label, Outcome, outcome_labels
from ..grid import StateGrid, Window
from ..options import RegionOptions, Summarising
from ..params import Condition
from ..tracestore import stored
from .cycles import cycle_outcomes, label_cycles
from .points import How, LabelGrid, integrate
from .prepare import Certified, Prepared, certify_one, prepare_one
from .queue import points_geometry, run_jobs, table_dtype
from .recheck import verify
from .refine import descend, seed_points
from .separatrix import dense_points
from .summary import Region, label_stats, summarise_one
from .traced import traced_once

_prepare = batched(prepare_one)
_certify = batched(certify_one)

_ONE_AT_A_TIME = threading.RLock()
"""Held by each `stable_region` / `classify_states` call while JAX has several local devices: their
work-queue programs are sharded over the devices and rendezvous across them, and two such programs
started from two threads at once can occupy every thread of XLA:CPU's pool while each waits for
its other half (a deadlock, seen on a 2-core machine with two atlas chunks in flight)."""


def _one_at_a_time(fn):
    """Run `fn` under `_ONE_AT_A_TIME` when there are several local devices, its result finished
    before the lock is released (a caller running two at once should take results to the host,
    `jax.device_get`, as the atlas build does, before operating on them)."""

    @functools.wraps(fn)
    def run(*args, **kwargs):
        if jax.local_device_count() == 1:
            return fn(*args, **kwargs)
        with _ONE_AT_A_TIME:
            out = fn(*args, **kwargs)
            if is_traced(out):
                return out  # traced inside a caller's jit or grad: nothing ran here
            return jax.block_until_ready(out)

    return run


def prepare(model, cond: Condition, options: RegionOptions) -> Prepared:
    """`prepare_one` for one condition or a batch (leading axes `cond.shape`), in the table dtype
    (float64 with x64): equilibria, primary slot, certificates, separatrices."""
    return _prepare(model, cond, options.preparation(), table_dtype())


def certify(model, cond: Condition, options: RegionOptions) -> Certified:
    """`certify_one` for one condition or a batch: equilibria and the work queue's certificates."""
    return _certify(model, cond, options.preparation(separatrices=False), table_dtype())


@stored()
def _summarise(labels, notes, how, prepared, options: Summarising):
    """`summarise_one` and `label_stats` over a padded batch (B, nβ, nr), 16 conditions at a
    time (memory); `options` the `RegionOptions.summarising` part."""

    def one(a):
        labels, notes, how, prepared = a
        return summarise_one(labels, prepared, options), label_stats(labels, notes, how)

    return jax.lax.map(one, (labels, notes, how, prepared), batch_size=16)


@functools.partial(jax.jit, static_argnames="grid")
def _seeds(prepared: Prepared, *, grid: StateGrid):
    """Refinement seeds of a batch: its equilibria and, where traced, its separatrices."""
    curves = None
    if prepared.separatrix is not None:
        pts, ok = dense_points(prepared.separatrix, grid)
        lead = pts.shape[:-3]
        curves = jnp.where(ok[..., None], pts, jnp.nan).reshape(lead + (-1, 2))
    return seed_points(prepared.equilibria.points, curves, grid=grid)


def label_grid(model, padded: Condition, prepared: Prepared, n: int, options: RegionOptions):
    """The `LabelGrid` of the first n conditions of a padded batch (see the module docstring).

    `padded`, `prepared`: the batch padded to a power of two (the queue's shapes), `options` the
    `RegionOptions` cast to the table dtype (`cast_floats`). Returns the `LabelGrid` (B = n)."""
    working, certifying = options.passes()
    how = How.WORKING if options.precision == "mixed" else How.CERTIFIED
    geometry = points_geometry(options.grid, table_dtype())
    cert, label = prepared.certificates, options.label

    def certify_points(grid, points, count):
        return integrate(model, padded, cert, grid, points, count, geometry, certifying, label,
                         how=How.CERTIFIED)

    shape = options.grid.shape
    if options.method == "grid":
        labels, notes, _ = run_jobs(model, first(padded, n), first(cert, n), working,
                                    grid=options.grid, max_jobs=label.max_jobs, scale=label.extend)
        grid = LabelGrid(labels=labels, notes=notes, how=jnp.full(labels.shape, int(how), jnp.int8))
        redescend = None
    else:
        seeds = first(_seeds(prepared, grid=options.grid), n)

        def redescend(grid):
            return descend(model, padded, cert, grid, seeds, geometry, working, label, shape=shape,
                           how=how)

        grid = redescend(LabelGrid.empty(n, shape))
    grid = verify(grid, certify_points, redescend, guard=label.guard)
    return label_cycles(model, padded, cert, grid, geometry, certifying, scale=label.extend,
                        chunk=label.point_jobs)


def region_options(options: RegionOptions | None = None, grid=None, method: str | None = None,
                   fast: bool | None = None) -> RegionOptions:
    """`options` (default `RegionOptions()`) with the shorthands applied: `grid`, `method`, and
    `fast` (True: precision "float32"; False: "float64")."""
    options = RegionOptions() if options is None else options
    changes = {}
    if grid is not None:
        changes["grid"] = StateGrid.make(grid)
    if method is not None:
        changes["method"] = method
    if fast is not None:
        changes["precision"] = "float32" if fast else "float64"
    return options.replace(**changes) if changes else options


@_one_at_a_time
def stable_region(model, cond: Condition, grid: StateGrid | None = None, *,
                  method: str | None = None, options: RegionOptions | None = None,
                  fast: bool | None = None) -> Region:
    """The stable region of `model` at `cond` (one condition or a batch) on `grid`.

    **Arguments:**
    - `model`: an `AbstractModel` (e.g. a `RearSlipModel`).
    - `cond`: a `Condition`; array fields broadcast into a batch, whose shape leads every field.
    - `grid`: a `StateGrid` (default: `options.grid`, 256 × 256 over β_r ∈ [−0.5, 0.5] rad,
      r ∈ [−1.5, 1.5] rad/s).
    - `method`: "refine" (the default: coarse-to-fine labels, `pendjax.region.refine`; the
      same labels as "grid" at a cost that grows with the boundary), "grid" (work-queue RK4
      classification of every grid point: the reference), "separatrix" (the saddles' stable
      manifolds only; no labels) or "both" (coarse-to-fine labels steered also by the curves,
      the curves, sub-cell area and the cross-check count `unexplained`).
    - `options`: `RegionOptions` (step, horizon and its extension, escape box, precision, queue
      sizes, ...).
    - `fast`: shorthand for `precision="float32"` (float32 grid integration with the
      polynomial functions, no float64 re-check); `fast=False` is `precision="float64"`. The
      default precision, "mixed", gives the float64 labels (`pendjax.region.recheck`).

    **Returns:** a `Region` with leading axes `cond.shape`.

    Example: `pj.stable_region(model, pj.Condition(vx=25.0), pj.StateGrid(beta_r=(-0.5, 0.5, 512),
    r=(-1.5, 1.5, 512)))`.
    """
    tdt = table_dtype()
    options = cast_floats(region_options(options, grid, method, fast), tdt)
    model = traced_once(model)
    shape, n, model, padded, prepare_t = prepare_batch(model, cond, options.preparation(), tdt)
    budget.check(budget.region_estimate(n, options))  # before any compile: too big is refused
    prepared = _prepare.program(model, padded, prepare_t)
    labels = summary = stats = None
    if options.method != "separatrix":
        grid = label_grid(model, padded, prepared, n, options)
        labels, notes, how = (pad_batch(a, bucket(n)) for a in (grid.labels, grid.notes, grid.how))
        summary, stats = _summarise(labels, notes, how, prepared, options.summarising())
    out = Region(labels=labels, equilibria=prepared.equilibria, primary=prepared.primary,
                 grid=options.grid, summary=summary, stats=stats, separatrix=prepared.separatrix)
    return unflatten_leading(first(out, n), shape)


@_one_at_a_time
def classify_states(model, x: State, cond: Condition, *, window=None,
                    options: RegionOptions | None = None, fast: bool | None = None) -> Labels:
    """Label states x (..., 2) = (β_r, r), each under its own condition (docs/model.md §5).

    `cond` broadcasts against `x.shape[:-1]`. Labels (int8 `Label` codes, shape
    `x.shape[:-1]`): STABLE (x lies in the stable region: its trajectory converges to a stable
    equilibrium, and x is inside `window`); UNSTABLE_REGION_EXISTS (it does not, while a stable
    equilibrium exists at its condition); NO_STABLE_REGION (no stable equilibrium exists in the
    escape box); LIMIT_CYCLE (neither converged nor diverged, and found on a closed orbit,
    `pendjax.region.cycles`; only where a stable equilibrium exists, else NO_STABLE_REGION);
    UNDECIDED (neither converged nor diverged within the extended horizon,
    `LabelOptions.extend`, or the field is not finite at x or along the equilibrium curve:
    its arithmetic overflowed); INVALID (x is NaN: no label). The states are integrated at the
    certifying precision of `options.precision` (float64 under "mixed" and "float64").

    **Arguments:** `window` ((β_r lo, hi), (r lo, hi); default `options.window`);
    `options`, `fast` as for `stable_region`.
    """
    tdt = table_dtype()
    options = region_options(options, fast=fast)
    if window is not None:
        options = options.replace(window=window)
    options = cast_floats(options, tdt)
    window = options.window
    x = jnp.asarray(x, tdt)
    shape = jnp.broadcast_shapes(cond.shape, x.shape[:-1])
    cond = jax.tree.map(lambda f: jnp.broadcast_to(jnp.asarray(f, tdt), shape), cond)
    xs = jnp.broadcast_to(x, shape + (2,)).reshape(-1, 2)
    model = traced_once(model)
    _, n, model, padded, prepare_t = prepare_batch(
        model, cond, options.preparation(separatrices=False), tdt)
    certified = _certify.program(model, padded, prepare_t)
    eq = first(certified.equilibria, n)
    cert, conds = first(certified.certificates, n), first(padded, n)
    certifying = options.passes()[1]
    raw, _, _ = run_jobs(model, conds, cert, certifying, states=xs, window=window,
                         max_jobs=options.label.max_jobs, scale=options.label.extend)
    raw = cycle_outcomes(model, conds, cert, raw, xs, window, certifying, options.label.extend)
    inside = window.contains(xs[:, 0], xs[:, 1])
    has_stable = jnp.any(eq.valid & (eq.kind == int(EquilibriumKind.STABLE)), axis=-1)
    raw = jnp.where((raw >= 0) & ~inside, int(Outcome.DIVERGED), raw)  # converged outside
    out = outcome_labels(raw, has_stable, xp=jnp)
    out = jnp.where(_overflowed(model, xs, conds, window), int(Label.UNDECIDED), out)
    out = jnp.where(jnp.any(jnp.isnan(xs), axis=-1), int(Label.INVALID), out)
    return out.astype(jnp.int8).reshape(shape)


_OVERFLOW_SAMPLES = 33
"""β_r samples of the equilibrium curve at which `_overflowed` evaluates the field."""


def _overflowed(model, xs, conds, window: Window):
    """Per state: True where the field at the state, or the equilibrium curve and the field along
    it (`_OVERFLOW_SAMPLES` β_r over `window`), is not finite under its condition: the
    arithmetic overflowed (parameters no validation saw, e.g. traced ones), so no label holds."""
    beta_r = jnp.linspace(*window.beta_r, _OVERFLOW_SAMPLES, dtype=xs.dtype)

    def one(x, cond):
        curve = model.equilibrium_curve(beta_r, cond)
        values = (model.rhs(x, cond), curve, model.rhs(curve, cond))
        return ~jnp.all(jnp.stack([jnp.all(jnp.isfinite(v)) for v in values]))

    return jax.vmap(one)(xs, conds)
