"""The primary equilibrium branch in δ and its saddle-node (fold): the critical steering angle δ_c.

The primary equilibrium is the stable one at the origin-side of the δ = 0 phase portrait
(docs/model.md §5). It is followed in δ by pseudo-arclength continuation in (β_r, r, δ): a predictor
along the tangent of the solution curve and a Newton corrector on the hyperplane normal to it, so the
path goes round a fold instead of jumping to another branch. A fold shows as the δ-component of the
tangent changing sign; it is then solved exactly from f = 0, det J = 0. Only a fold reached while the
branch is a stable node/focus, whose other eigenvalue is negative (a stable equilibrium meeting a
saddle), counts as δ_c; a loss of stability of another kind (trace crossing zero: Hopf; a determinant
sign change without a fold) ends the search with `OTHER_EVENT`, and a branch that reaches `delta_max`
or leaves the window without a fold gives `NO_FOLD`. In both cases δ_c is NaN.

Gradients of δ_c and of the fold point follow from the implicit function theorem applied to the
fold system (one Newton step from the stop-gradient solution), not from the continuation loop.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from . import _display
from ._batch import batched
from ._linalg import (computed_value, implicit_root, newton_update, solve_small, tolerance, trace_det,
                      value_and_jacobian)
from ._validate import is_traced
from .conventions import ContinuationEvent
from .dynamics import AbstractModel
from .options import ContinuationOptions
from .params import Condition

_RUNNING, _REACHED = -1, 4
"""Internal states of the continuation loop (never returned): still going; reached the target."""
_SADDLE_NODE, _NO_FOLD, _OTHER_EVENT, _FAILED = (int(e) for e in ContinuationEvent)


class CriticalSteering(eqx.Module):
    """Result of `critical_steering_info` (leading axes = the condition's batch shape).

    - `delta_c`: steering angle of the saddle-node, rad (NaN unless `event == SADDLE_NODE`).
    - `point`: (β_r, r) of the fold, (..., 2) (NaN unless a saddle-node).
    - `event`: int8 `ContinuationEvent` code.
    - `delta_end`: the δ where the continuation stopped, rad.
    """

    delta_c: jax.Array
    point: jax.Array
    event: jax.Array
    delta_end: jax.Array

    def __repr__(self) -> str:
        if is_traced(self):
            return eqx.tree_pformat(self)
        shape = np.shape(self.delta_c)
        if shape:
            found = np.isfinite(np.asarray(self.delta_c))
            return (_display.batch_header("CriticalSteering", shape)
                    + f": saddle-node at {int(found.sum())}, none at {int((~found).sum())}")
        event = ContinuationEvent(int(self.event))
        if event != ContinuationEvent.SADDLE_NODE:
            return (f"CriticalSteering(no δ_c: {event.name}, continuation stopped at δ = "
                    f"{_display.angle(self.delta_end)})")
        b, r = (float(v) for v in np.asarray(self.point))
        return (f"CriticalSteering(δ_c = {_display.angle(self.delta_c)}, SADDLE_NODE at "
                f"β_r = {_display.angle(b)}, r = {r:+.4g} rad/s)")


class Branch(eqx.Module):
    """The end of a continuation of the primary branch: `status` (a `ContinuationEvent` code, or
    the internal REACHED code), the last two branch points `z_prev`, `z` = (β_r, r, δ); with
    `record`, also the accepted branch points `path` (record, 3) in order from the start, of
    which the first `count` are filled (the rest repeat the last one); with `polish`, `polished`
    = (x, f(x), ∂f/∂x) of the Newton polish at the target δ."""

    status: jax.Array
    z_prev: jax.Array
    z: jax.Array
    path: jax.Array | None = None
    count: jax.Array | None = None
    polished: tuple | None = None


class PrimaryEquilibrium(eqx.Module):
    """The primary equilibrium at `cond.delta`: `point` (..., 2) (β_r, r), NaN where it does not
    exist, and `exists` (...,) bool (False past the fold, or if the branch lost stability)."""

    point: jax.Array
    exists: jax.Array


def _with_delta(cond, delta):
    return eqx.tree_at(lambda c: c.delta, cond, delta)


_START, _CORRECT, _POLISH, _DONE = 0, 1, 2, 3
"""Phases of `_follow`'s loop: Newton at the start δ; the continuation's corrector; Newton at the
target δ (`polish`); finished."""
_START_ITERS, _CORRECTOR_ITERS, _POLISH_ITERS = 30, 9, 8
"""Newton steps at the start δ, corrector iterations per continuation step, Newton steps of the
polish at the target δ."""


def _follow(model, cond, side, target, options: ContinuationOptions, start=None,
            events: bool = True, record: int = 0, polish: bool = False) -> Branch:
    """Follow the primary branch from δ = 0 towards δ = target (side = ±1).

    Generalised for `pendjax.bifurcation`: `start` = (β_r, r, δ) starts the continuation at that
    equilibrium instead of the primary one at δ = 0 (polished at its δ; the start direction is
    still δ increasing for side = +1); `events=False` goes round folds and through changes of
    stability instead of stopping there (the walk ends when |δ| reaches |target|, the branch
    leaves the window, or after `max_steps`); `record` > 0 (static) keeps the first `record`
    accepted points in `Branch.path`; `polish` (static) then runs Newton at δ = target from the
    interpolation of the last two branch points (`Branch.polished`).

    One loop body linearises F(β_r, r, δ) once per pass, so the model's derivative code is traced
    once: the passes are the damped Newton steps in (β_r, r) at the start δ (`_START_ITERS`, then
    one pass that only evaluates), each continuation step's `_CORRECTOR_ITERS` corrector
    iterations, and with `polish` the Newton steps at the target δ (`_POLISH_ITERS`, then one pass
    that only evaluates).
    """
    dtype = jnp.result_type(cond.vx)
    tol = tolerance(dtype)
    F = lambda z: model.rhs(z[:2], _with_delta(cond, z[2]))  # (β_r, r, δ) → (β̇_r, ṙ)
    (b0, b1), (r0, r1) = options.window
    max_steps, h_max = options.max_steps, options.h_max
    max_step = jnp.array([0.05, 0.15], dtype)
    i32 = lambda v: jnp.asarray(v, jnp.int32)

    def tangent(A, t_prev):
        """Unit null vector of the 2×3 Jacobian, oriented along t_prev."""
        t = jnp.cross(A[0], A[1])
        t = t / jnp.linalg.norm(t)
        return jnp.where(jnp.dot(t, t_prev) < 0, -t, t)

    delta0 = jnp.zeros(1, dtype) if start is None else jnp.asarray(start, dtype)[2:3]
    guess = jnp.zeros(2, dtype) if start is None else jnp.asarray(start, dtype)[:2]
    target = jnp.reshape(jnp.asarray(target, dtype), (1,))
    h_min, h_fold = 1e-9, 1e-7
    size = max(int(record), 1)

    def started(z0, F0, A0):
        """The branch at its start z0 (the last Newton pass, linearisation (F0, A0) there)."""
        tr0, det0 = trace_det(A0[:, :2])
        start_ok = (jnp.max(jnp.abs(F0)) < tol) & ((tr0 < 0) & (det0 > 0) if events else True)
        t0 = tangent(A0, jnp.array([0.0, 0.0, side], dtype))
        status0 = jnp.where(start_ok, _RUNNING, _OTHER_EVENT if events else _FAILED)
        return (z0, t0, jnp.asarray(0.25 * h_max, dtype), z0, i32(status0), i32(0),
                jnp.broadcast_to(z0, (size, 3)), i32(1))

    def accepted(w, Fw, A, zp, branch):
        """The branch after a continuation step whose corrector ended at w, (Fw, A) the
        linearisation of the iterate before it (the checks use it)."""
        z, t, h, z_prev, status, step, path, count = branch
        ok = (jnp.all(jnp.isfinite(w)) & (jnp.max(jnp.abs(Fw)) < tol)
              & (jnp.linalg.norm(w - zp) < 0.5 * h))
        tn = tangent(A, t)
        tr, det = trace_det(A[:, :2])
        outside = (w[0] < b0) | (w[0] > b1) | (w[1] < r0) | (w[1] > r1)
        if events:
            folded = tn[2] * side < 0
            lost = ~folded & ((tr >= 0) | (det <= 0))
            reached = (w[2] - target[0]) * side >= 0
            new_status = jnp.where(folded, _SADDLE_NODE, jnp.where(
                lost, _OTHER_EVENT, jnp.where(reached, _REACHED, jnp.where(outside, _NO_FOLD, _RUNNING))))
            # a step across the fold is retaken shorter until it is tiny, so the branch is followed
            # right up to δ_c and a target just below δ_c is reached, not jumped over
            ok = ok & ~(folded & (h > h_fold))
        else:
            folded = jnp.asarray(False)
            reached = jnp.abs(w[2]) >= jnp.abs(target[0])
            new_status = jnp.where(reached, _REACHED, jnp.where(outside, _NO_FOLD, _RUNNING))
        h_fail = 0.5 * h
        status_fail = jnp.where((h_fail < h_min) & ~folded, _FAILED, _RUNNING)
        path = jnp.where(ok, path.at[jnp.minimum(count, size - 1)].set(w), path)
        return (jnp.where(ok, w, z), jnp.where(ok, tn, t), jnp.where(ok, jnp.minimum(1.5 * h, h_max), h_fail),
                jnp.where(ok, z, z_prev), i32(jnp.where(ok, new_status, status_fail)), step + 1, path,
                count + ok.astype(count.dtype))

    def polish_start(branch):
        """(β_r, r) interpolated to δ = target between the last two branch points, and target."""
        z, z_prev = branch[0], branch[3]
        span = z[2] - z_prev[2]
        frac = jnp.where(span != 0, (target[0] - z_prev[2]) / jnp.where(span != 0, span, 1.0), 1.0)
        return jnp.concatenate([z_prev[:2] + jnp.clip(frac, 0.0, 1.0) * (z[:2] - z_prev[:2]), target])

    def select(which, a, b):
        return jax.tree.map(lambda u, v: jnp.where(which, u, v), a, b)

    def body(s):
        phase, i, w, zp, _, _, branch = s
        Fw, A = value_and_jacobian(F, w)
        in_start, in_corr, in_polish = phase == _START, phase == _CORRECT, phase == _POLISH
        last = i == jnp.where(in_start, _START_ITERS, jnp.where(in_corr, _CORRECTOR_ITERS - 1,
                                                                 _POLISH_ITERS))
        # Newton at fixed δ (start and polish; the last pass evaluates without stepping)
        newton = jnp.where(last, w, jnp.concatenate([newton_update(w[:2], Fw, A[:, :2], max_step),
                                                      w[2:]]))
        # the corrector: Newton on (F(w) = 0, t·(w − zp) = 0), on the hyperplane normal to t
        t = branch[1]
        G = jnp.concatenate([Fw, jnp.dot(t, w - zp)[None]])
        corrected = w - solve_small(jnp.concatenate([A, t[None]]), G)
        ended = last & (in_start | in_corr)
        branch = select(in_start & last, started(w, Fw, A),
                        select(in_corr & last, accepted(corrected, Fw, A, zp, branch), branch))
        z, t, h, _, status, step = branch[:6]
        going = (status == _RUNNING) & (step < max_steps)
        predicted = z + h * t
        after = jnp.where(going, _CORRECT, _POLISH if polish else _DONE)
        phase = jnp.where(ended, after, jnp.where(in_polish & last, _DONE, phase))
        w = jnp.where(ended, jnp.where(going, predicted, polish_start(branch)),
                      jnp.where(in_corr, corrected, newton))
        return (i32(phase), jnp.where(ended, 0, i + 1), w, jnp.where(ended & going, predicted, zp),
                Fw, A, branch)

    placeholder = (jnp.zeros(3, dtype),) * 2 + (jnp.asarray(0.0, dtype), jnp.zeros(3, dtype),
                                                 i32(_RUNNING), i32(0), jnp.zeros((size, 3), dtype), i32(1))
    init = (i32(_START), i32(0), jnp.concatenate([guess, delta0]), jnp.zeros(3, dtype),
            jnp.zeros(2, dtype), jnp.zeros((2, 3), dtype), placeholder)
    _, _, w, _, Fw, A, branch = jax.lax.while_loop(lambda s: s[0] != _DONE, body, init)
    z, _, _, z_prev, status, step, path, count = branch
    status = jnp.where(status == _RUNNING, jnp.where(step >= max_steps, _NO_FOLD, _FAILED), status)
    polished = (w[:2], Fw, A[:, :2]) if polish else None
    if record:
        filled = jnp.arange(size) < count
        path = jnp.where(filled[:, None], path, z)
        return Branch(status=status, z_prev=z_prev, z=z, path=path, count=jnp.minimum(count, size),
                      polished=polished)
    return Branch(status=status, z_prev=z_prev, z=z, polished=polished)


def follow_branch_one(model: AbstractModel, cond: Condition, options: ContinuationOptions) -> Branch:
    """Follow the primary branch of one condition from δ = 0 towards δ = side·delta_max
    (`cond.delta` ignored); the branch's model and condition are held constant (no gradient)."""
    sg_model, sg_cond = jax.lax.stop_gradient((model, cond))
    side = jnp.asarray(options.side, jnp.result_type(cond.vx))
    return _follow(sg_model, sg_cond, side, side * options.delta_max, options)


def _fold_system(model, cond):
    """H(z) = (f(β_r, r; δ), det ∂f/∂x), zero at a fold, z = (β_r, r, δ)."""

    def H(z):
        c = _with_delta(cond, z[2])
        f, J = value_and_jacobian(lambda x: model.rhs(x, c), z[:2])
        return jnp.concatenate([f, (J[0, 0] * J[1, 1] - J[0, 1] * J[1, 0])[None]])

    return H


def fold_delta(model, cond: Condition, fold) -> jax.Array:
    """δ_c at a known fold `fold` = (β_r, r, δ_c) of (model, cond), with its gradient.

    The value is `fold[2]` (up to the solver tolerance); the gradient with respect to the model and
    the condition is that of the implicit function theorem applied to the fold system
    (f = 0, det ∂f/∂x = 0) at `fold`, the same as `critical_steering` gives, but without tracing
    the continuation: a small function that compiles in seconds. `fold` is held constant.
    """
    return implicit_root(_fold_system(model, cond), jax.lax.stop_gradient(fold))[2]


_REFINE_ITERS = 13
"""Newton steps on the fold system from the continuation's last bracket."""


def critical_steering_one(model: AbstractModel, cond: Condition,
                          options: ContinuationOptions) -> CriticalSteering:
    """δ_c of one condition on `options.side` (the kernel of `critical_steering_info`)."""
    dtype = jnp.result_type(cond.vx)
    branch = follow_branch_one(model, cond, options)
    z_prev, z = branch.z_prev, branch.z
    status = jnp.where(branch.status == _REACHED, _NO_FOLD, branch.status)
    H = _fold_system(model, cond)
    Hsg = _fold_system(*jax.lax.stop_gradient((model, cond)))

    def refine(i, carry):
        # Newton on H = 0, carrying the residual and Jacobian of the iterate it stepped from: the
        # fold system's second derivatives are traced once, and that Jacobian (one converged step
        # behind) also serves the trace check and the implicit-function gradient; the last pass
        # only evaluates H at the last iterate (the implicit-function value)
        w, Hw_prev, J_prev, _ = carry
        Hw, J = value_and_jacobian(Hsg, w)
        last = i == _REFINE_ITERS
        return (jnp.where(last, w, w - solve_small(J, Hw)), jnp.where(last, Hw_prev, Hw),
                jnp.where(last, J_prev, J), Hw)

    zero3 = jnp.zeros(3, dtype)
    start = (0.5 * (z_prev + z), zero3, jnp.zeros((3, 3), dtype), zero3)
    w, Hw, J, H_last = jax.lax.fori_loop(0, _REFINE_ITERS + 1, refine, start)
    # the fold must be a stable node meeting a saddle: its other eigenvalue (the trace) negative
    tr, _ = trace_det(J[:2, :2])
    converged = (jnp.max(jnp.abs(Hw[:2])) < tolerance(dtype)) & jnp.all(jnp.isfinite(w))
    is_sn = status == _SADDLE_NODE
    status = jnp.where(is_sn & ~converged, _FAILED, jnp.where(is_sn & (tr >= 0), _OTHER_EVENT, status))
    good = status == _SADDLE_NODE
    w = jnp.where(good, w, jnp.ones_like(w))
    H_last = computed_value(lambda m, c, y: _fold_system(m, c)(y), (model, cond, jax.lax.stop_gradient(w)),
                            jnp.where(good, H_last, 0.0))
    w = implicit_root(H, w, jacobian=jnp.where(good, J, jnp.eye(3, dtype=dtype)), value=H_last)
    nan = jnp.array(jnp.nan, dtype)
    return CriticalSteering(delta_c=jnp.where(good, w[2], nan), point=jnp.where(good, w[:2], nan),
                            event=status.astype(jnp.int8), delta_end=z[2])


def primary_one(model: AbstractModel, cond: Condition,
                options: ContinuationOptions) -> PrimaryEquilibrium:
    """The primary equilibrium of one condition at `cond.delta`, continued from δ = 0 (the kernel
    of `primary_equilibrium`; `options.side` and `delta_max` are not used)."""
    dtype = jnp.result_type(cond.vx)
    sg_model, sg_cond = jax.lax.stop_gradient((model, cond))
    side = jnp.where(sg_cond.delta < 0, -1.0, 1.0).astype(dtype)
    # the branch, interpolated to the target δ between its last two points and polished there
    branch = _follow(sg_model, sg_cond, side, sg_cond.delta, options, polish=True)
    status = branch.status
    at_zero = sg_cond.delta == 0
    x, fx, J = branch.polished
    tr, det = trace_det(J)
    stable = (tr < 0) & (det > 0) & (jnp.max(jnp.abs(fx)) < tolerance(dtype))
    exists = ((status == _REACHED) | at_zero & (status != _OTHER_EVENT)) & stable
    # f(x) on the model with gradients: the polish's last value (at x, on the same model values),
    # differentiated only where a gradient is asked for
    x = jnp.where(exists, x, jnp.zeros_like(x))
    fx = computed_value(lambda m, c, y: m.rhs(y, c), (model, cond, jax.lax.stop_gradient(x)),
                        jnp.where(exists, fx, 0.0))
    x = implicit_root(lambda y: model.rhs(y, cond), x,
                      jacobian=jnp.where(exists, J, jnp.eye(2, dtype=dtype)), value=fx)
    return PrimaryEquilibrium(point=jnp.where(exists, x, jnp.array(jnp.nan, dtype)), exists=exists)


_critical = batched(critical_steering_one)
_primary = batched(primary_one)


def _options(options, side):
    options = ContinuationOptions() if options is None else options
    return options if side is None else eqx.tree_at(lambda o: o.side, options, float(side))


def critical_steering_info(model: AbstractModel, cond: Condition,
                           options: ContinuationOptions | None = None, *, side: int | None = None,
                           dtype=None) -> CriticalSteering:
    """Follow the primary branch from δ = 0 and locate its saddle-node; see the module docstring.

    **Arguments:**
    - `model`, `cond`: the model and condition(s); `cond.delta` is ignored.
    - `options`: `ContinuationOptions` (window, side, δ_max, step sizes).
    - `side`: shorthand for `options.side`: +1 for δ > 0 (δ_c positive), −1 for δ < 0.
    - `dtype`: floating dtype of the computation.

    **Returns:** a `CriticalSteering` with leading axes `cond.shape`.
    """
    if side is not None and side not in (1, -1):
        raise ValueError(f"side must be +1 or -1, got {side!r}")
    return _critical(model, cond, _options(options, side), dtype)


def critical_steering(model: AbstractModel, cond: Condition,
                      options: ContinuationOptions | None = None, *, side: int | None = None,
                      dtype=None):
    """Critical steering angle δ_c, rad: the saddle-node of the primary branch (NaN if none).

    Positive for the default side +1; `cond.delta` is ignored; batched over `cond`. Arguments as
    for `critical_steering_info`, which also reports which event ended the search.
    """
    return critical_steering_info(model, cond, options, side=side, dtype=dtype).delta_c


def primary_equilibrium(model: AbstractModel, cond: Condition,
                        options: ContinuationOptions | None = None, *,
                        dtype=None) -> PrimaryEquilibrium:
    """The primary (continued-from-origin) stable equilibrium at `cond.delta`.

    **Returns:** a `PrimaryEquilibrium`: `point` (..., 2) (β_r, r), NaN where it does not exist,
    and `exists` (...,) bool, False past the fold δ_c or when the branch lost stability before
    reaching `cond.delta`.
    """
    return _primary(model, cond, ContinuationOptions() if options is None else options, dtype)
