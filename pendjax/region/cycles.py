"""Limit cycles, detected: a state that neither converges nor diverges is found on a closed orbit.

`detect_one(model, cond, cert, x0, ...)` (a pure kernel: jit, vmap) integrates a state with the
queue's RK4 step and its certificates, for at most the queue's extended horizon, and watches a
Poincaré section: the line through the trajectory's state at the start of a window of one horizon
T (the condition's, `Certificates.max_steps`), normal to the flow there (window-scaled
coordinates). A section crossed fewer than `CROSSINGS` times in T (a line that misses the orbit,
or a period near T or longer) is moved to the trajectory's state then, any section after 4 T.
Each crossing of the section in the flow's direction is located to O(dt⁴) on the cubic Hermite
interpolant of the step (Newton on the section's equation). A closed orbit is reported
(`Cycle.found`) at the first crossing where the last `CROSSINGS` crossings since the section was
placed satisfy all of

- **the return map agrees**: successive crossing points are within `TOL_RETURN` of each other
  (window-scaled distance), so the crossing point is a fixed point of the return map;
- **the period agrees**: successive return times differ by at most `TOL_PERIOD` of the period,
  and the period is at least `MIN_PERIOD_STEPS` steps;
- **the amplitude agrees and is not a point**: the orbit's extent over each of the last two turns
  (max − min of the steps' states, per coordinate) agree to `TOL_AMPLITUDE` of the larger, and its
  window-scaled extent is at least `MIN_EXTENT` (a state creeping about an equilibrium is no
  cycle);

and all along the trajectory stayed inside the escape box and outside every certified set (a
trajectory that leaves the box or enters a set ends, not found). So a cycle is found only if its
period is below about T/3 and it closes within the extended horizon; what is not found stays
UNDECIDED. A weakly damped focus whose turns shrink by less than the tolerances over two turns
would pass; its turns shrink by e^{2πσ/ω} each, so that takes |σ|/ω below ~1e-4 (`TOL_RETURN` of a
window-wide orbit).

`label_cycles` runs the kernel on the UNDECIDED points of a batch's label grids and writes
`Outcome.LIMIT_CYCLE` where a cycle is found; `cycle_outcomes` does it for listed states
(`classify_states`). Only UNDECIDED points are tried, so no decided label changes.
"""

from __future__ import annotations

import functools

import equinox as eqx
import jax
import jax.numpy as jnp

from .._batch import bucket
from ..conventions import Outcome
from ..fastmath import MathOps
from ..grid import Window, escape_box
from .certificates import Certificates
from .integrate import rk4_step
from .points import LabelGrid, select
from .queue import grid_point

CROSSINGS = 3
"""Section crossings compared (two return times, two full turns)."""
TOL_RETURN = 1e-4
"""Largest window-scaled distance between successive crossing points of a closed orbit."""
TOL_PERIOD = 1e-4
"""Largest relative difference of successive return times."""
TOL_AMPLITUDE = 0.02
"""Largest relative difference of the orbit's extent over two successive turns (the extent is read
at the steps: its sampling error is about (2π dt/period)²/8 of it)."""
MIN_EXTENT = 0.01
"""Smallest window-scaled extent (max over the coordinates) of a cycle."""
MIN_PERIOD_STEPS = 8
"""Smallest period of a cycle, in RK4 steps."""
STEPS_PER_CHECK = 8
"""RK4 steps per iteration of the kernel's loop."""


class Cycle(eqx.Module):
    """What `detect_one` found for one state (NaN where not `found`).

    - `found`: bool, a closed orbit was detected.
    - `period`: s, the mean of the last two return times.
    - `amplitude`: (2,) half the extent (max − min) of (β_r, r) over the last turn, (rad, rad/s).
    - `centre`: (2,) the middle of that extent, (rad, rad/s).
    - `residual`: the largest window-scaled distance between successive crossing points.
    """

    found: jax.Array
    period: jax.Array
    amplitude: jax.Array
    centre: jax.Array
    residual: jax.Array


class _Watch(eqx.Module):
    x: jax.Array
    f: jax.Array
    step: jax.Array
    seat: jax.Array
    normal: jax.Array
    since: jax.Array
    points: jax.Array
    times: jax.Array
    lo: jax.Array
    hi: jax.Array
    extent_lo: jax.Array
    extent_hi: jax.Array
    count: jax.Array
    done: jax.Array
    found: jax.Array


def _hermite(x0, f0, x1, f1, dt, theta):
    """(point, derivative wrt θ) of the cubic Hermite interpolant of one step at θ ∈ [0, 1]."""
    t2, t3 = theta * theta, theta * theta * theta
    h00, h10, h01, h11 = 2 * t3 - 3 * t2 + 1, t3 - 2 * t2 + theta, -2 * t3 + 3 * t2, t3 - t2
    d00, d10, d01, d11 = 6 * t2 - 6 * theta, 3 * t2 - 4 * theta + 1, -6 * t2 + 6 * theta, 3 * t2 - 2 * theta
    return (h00 * x0 + h10 * dt * f0 + h01 * x1 + h11 * dt * f1,
            d00 * x0 + d10 * dt * f0 + d01 * x1 + d11 * dt * f1)


def _crossing(x0, f0, x1, f1, dt, side):
    """(θ, point) where the step x0 → x1 meets the section `side(x) = 0` (Newton from the chord)."""
    s0, s1 = side(x0), side(x1)
    theta = jnp.clip(s0 / jnp.where(s0 != s1, s0 - s1, 1.0), 0.0, 1.0)
    for _ in range(3):
        x, dx = _hermite(x0, f0, x1, f1, dt, theta)
        slope = side(x + dx) - side(x)
        theta = jnp.clip(theta - side(x) / jnp.where(slope != 0, slope, 1.0), 0.0, 1.0)
    return theta, _hermite(x0, f0, x1, f1, dt, theta)[0]


def _closes(w: _Watch, widths, dt):
    """(closed, period, residual) of the last `CROSSINGS` crossings of watch `w`."""
    gaps = jnp.sqrt(jnp.sum(((w.points[1:] - w.points[:-1]) / widths) ** 2, axis=-1))
    periods = w.times[1:] - w.times[:-1]
    extent = w.extent_hi - w.extent_lo                               # (2 turns, 2)
    spread = jnp.max(jnp.abs(extent[1] - extent[0]) / jnp.maximum(extent[1], extent[0]))
    closed = ((w.count >= CROSSINGS) & (jnp.max(gaps) <= TOL_RETURN)
              & (jnp.abs(periods[1] - periods[0]) <= TOL_PERIOD * periods[1])
              & (jnp.min(periods) >= MIN_PERIOD_STEPS * dt)
              & (spread <= TOL_AMPLITUDE) & (jnp.max(extent[1] / widths) >= MIN_EXTENT))
    return closed, jnp.mean(periods), jnp.max(gaps)


def detect_one(model, cond, cert: Certificates, x0, *, box: Window, widths, scale,
               math: MathOps) -> Cycle:
    """The `Cycle` of state `x0` (2,) under one condition (see the module docstring).

    `cert`: the condition's `Certificates` (step, horizon, certified sets); `box`: the escape
    box; `widths`: the window widths (the scale of distances); `scale`: the horizon's extension
    (`LabelOptions.extend`), so at most `scale` × `cert.max_steps` steps are integrated."""
    dtype = x0.dtype
    widths = jnp.asarray(widths, dtype)
    dt, window = cert.dt.astype(dtype), cert.max_steps
    limit = window * scale
    field = lambda x: model.rhs(x, cond, math)
    (b0, b1), (r0, r1) = box

    def certified(x):
        e = x - cert.center
        V = cert.P[:, 0] * e[:, 0] ** 2 + 2 * cert.P[:, 1] * e[:, 0] * e[:, 1] + cert.P[:, 2] * e[:, 1] ** 2
        return jnp.any(V < cert.level)

    def seat(x, f):
        n = f / widths
        return x, n / jnp.maximum(jnp.sqrt(jnp.sum(n * n)), jnp.finfo(dtype).tiny)

    def one_step(w: _Watch) -> _Watch:
        x1 = rk4_step(field, w.x, dt, k1=w.f)
        f1 = field(x1)
        side = lambda x: jnp.sum((x - w.seat) / widths * w.normal)
        cross = (side(w.x) < 0) & (side(x1) >= 0)
        theta, c = _crossing(w.x, w.f, x1, f1, dt, side)
        t = (w.step + theta) * dt
        push = lambda buf, v: jnp.where(cross, jnp.concatenate([buf[1:], v[None]]), buf)
        lo, hi = jnp.minimum(w.lo, c), jnp.maximum(w.hi, c)
        new = _Watch(x=x1, f=f1, step=w.step + 1, seat=w.seat, normal=w.normal, since=w.since + 1,
                     points=push(w.points, c), times=push(w.times, t),
                     lo=jnp.where(cross, jnp.minimum(c, x1), jnp.minimum(w.lo, x1)),
                     hi=jnp.where(cross, jnp.maximum(c, x1), jnp.maximum(w.hi, x1)),
                     extent_lo=push(w.extent_lo, lo), extent_hi=push(w.extent_hi, hi),
                     count=w.count + cross, done=w.done, found=w.found)
        closed = cross & _closes(new, widths, dt)[0]
        left = ~((x1[0] > b0) & (x1[0] < b1) & (x1[1] > r0) & (x1[1] < r1)) | certified(x1)
        over = new.step >= limit
        reseat = ~closed & (new.since >= window) & ((new.count < CROSSINGS) | (new.since >= 4 * window))
        s, n = seat(x1, f1)
        new = eqx.tree_at(lambda v: (v.seat, v.normal, v.since, v.count),
                          new, (jnp.where(reseat, s, new.seat), jnp.where(reseat, n, new.normal),
                                jnp.where(reseat, 0, new.since), jnp.where(reseat, 0, new.count)))
        new = eqx.tree_at(lambda v: (v.done, v.found), new,
                          (closed | left | over, closed & ~left))
        return jax.tree.map(lambda a, b: jnp.where(w.done, a, b), w, new)

    f0 = field(x0)
    s, n = seat(x0, f0)
    nan = jnp.full((CROSSINGS, 2), jnp.nan, dtype)
    start = _Watch(x=x0, f=f0, step=jnp.int32(0), seat=s, normal=n, since=jnp.int32(0),
                   points=nan, times=jnp.full((CROSSINGS,), jnp.nan, dtype), lo=x0, hi=x0,
                   extent_lo=nan[1:], extent_hi=nan[1:], count=jnp.int32(0),
                   done=~jnp.all(jnp.isfinite(x0)), found=jnp.zeros((), bool))
    body = lambda w: jax.lax.fori_loop(0, STEPS_PER_CHECK, lambda _, v: one_step(v), w)
    end = jax.lax.while_loop(lambda w: ~w.done, body, start)
    _, period, residual = _closes(end, widths, dt)
    lo, hi = end.extent_lo[-1], end.extent_hi[-1]
    keep = lambda a: jnp.where(end.found, a, jnp.nan)
    return Cycle(found=end.found, period=keep(period), amplitude=keep(0.5 * (hi - lo)),
                 centre=keep(0.5 * (hi + lo)), residual=keep(residual))


@functools.partial(jax.jit, static_argnames="math")
def detect(model, cond, cert: Certificates, cids, states, box: Window, widths, scale, *,
           math: MathOps) -> Cycle:
    """`detect_one` of states (P, 2), state p under condition `cids[p]` of the batch `cond`,
    `cert` (leading axis: conditions)."""
    take = lambda tree, i: jax.tree.map(lambda a: a[i], tree)
    return jax.vmap(lambda c, x: detect_one(model, take(cond, c), take(cert, c), x, box=box,
                                            widths=widths, scale=scale, math=math))(cids, states)


def _box(window: Window, work):
    return escape_box(window, work.escape, xp=jnp)


def cycle_outcomes(model, cond, cert: Certificates, outcomes, states, window: Window, work, scale):
    """`outcomes` (B,) of states (B, 2), state b under condition b, with UNDECIDED replaced by
    `Outcome.LIMIT_CYCLE` where `detect_one` finds a closed orbit (one host sync for the count)."""
    undecided = outcomes == int(Outcome.UNDECIDED)
    count = int(jnp.sum(undecided))
    if count == 0:
        return outcomes
    (idx,) = jnp.nonzero(undecided, size=bucket(count), fill_value=0)
    found = detect(model, cond, cert, idx.astype(jnp.int32), states[idx], _box(window, work),
                   window.widths, scale, math=work.math).found
    found = found & (jnp.arange(idx.shape[0]) < count)
    hit = jnp.zeros(outcomes.shape, bool).at[idx].max(found)
    return jnp.where(hit, jnp.int8(int(Outcome.LIMIT_CYCLE)), outcomes)


@jax.jit
def _mark(grid: LabelGrid, points, found):
    flat = grid.labels.reshape(-1)
    at = jnp.where(found, points, flat.size)
    labels = flat.at[at].set(jnp.int8(int(Outcome.LIMIT_CYCLE)), mode="drop")
    return eqx.tree_at(lambda g: g.labels, grid, labels.reshape(grid.labels.shape))


def label_cycles(model, cond, cert: Certificates, grid: LabelGrid, geometry, work, *, scale,
                 chunk: int) -> LabelGrid:
    """`grid` with its UNDECIDED points on a detected closed orbit labelled
    `Outcome.LIMIT_CYCLE` (notes kept), in calls of at most `chunk` points (each call's size a
    power of two). `geometry`: `queue.points_geometry` of the grid; `work`: the certifying
    `QueuePass` (escape factors, functions); `scale`: the horizon's extension."""
    points, count = select(grid.labels == int(Outcome.UNDECIDED))
    if count == 0:
        return grid
    origin, spacing, nr, npts, window = geometry
    box = _box(window, work)
    size = min(chunk, bucket(count))
    for start in range(0, count, size):
        at = jnp.take(points, start + jnp.arange(size), mode="clip")
        cid = (at // npts).astype(jnp.int32)
        b, r = grid_point(at % npts, nr, origin, spacing, origin[0].dtype)
        found = detect(model, cond, cert, cid, jnp.stack([b, r], -1), box, window.widths, scale,
                       math=work.math).found
        grid = _mark(grid, at, found & (start + jnp.arange(size) < count))
    return grid
