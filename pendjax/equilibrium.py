"""Equilibria of the (β_r, r) model: every root in a window, with its type and eigenvalues.

Every equilibrium lies on a curve r(β_r) (`RearSlipModel.equilibrium_curve`), so the 2-D search
reduces to the sign changes of one scalar over the β_r window: all brackets are refined at once
(vmapped bisection, then a Newton step on the full 2-D system; no Python loop), each bracket gives
one root, sorted by β_r in a fixed number of slots, and each root gets its Jacobian eigenvalues and
type. The curve includes the v̇_x term when the condition gives `vx_dot` (docs/model.md §3).
Gradients of the roots with respect to the condition and to every model parameter come from
the implicit function theorem (one Newton step from the stop-gradient root, as in
`implicit_root`), not from unrolling Newton.

`equilibria_one(model, cond, options)` is the per-condition kernel; `equilibria` its batch function.
"""

from __future__ import annotations

from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from . import _display
from ._batch import batched
from ._linalg import computed_value, eig2, kind_of, solve_small, tolerance, value_and_jacobian
from ._types import Eigenvalues, Kinds, Mask, Points
from ._validate import is_traced
from .conventions import EquilibriumKind
from .dynamics import AbstractModel
from .options import EquilibriumOptions
from .params import Condition


class Equilibria(eqx.Module):
    """Equilibria of one condition (or a batch: leading axes = the condition's shape).

    - `points`: (..., K, 2) (β_r, r) in (rad, rad/s), NaN in empty slots, sorted by β_r.
    - `kind`: (..., K) int8 `EquilibriumKind` codes, `EquilibriumKind.NONE` in empty slots.
    - `eigvals`: (..., K, 2) complex Jacobian eigenvalues, larger real part first.
    - `valid`: (..., K) bool.
    """

    points: Points
    kind: Kinds
    eigvals: Eigenvalues
    valid: Mask

    def found(self) -> list[Equilibrium]:
        """The valid equilibria of one condition, in slot order (β_r ascending)."""
        if np.ndim(self.valid) != 1:
            raise ValueError(f"found() needs one condition; this holds a batch of shape "
                             f"{np.shape(self.valid)[:-1]} (index it first, e.g. eq[3])")
        pts, kinds, eig = np.asarray(self.points), np.asarray(self.kind), np.asarray(self.eigvals)
        return [Equilibrium(EquilibriumKind(int(kinds[k])), float(pts[k, 0]), float(pts[k, 1]),
                            tuple(complex(e) for e in eig[k]), k)
                for k in np.flatnonzero(np.asarray(self.valid))]

    def __getitem__(self, index) -> Equilibria:
        """The equilibria of the batch entry `index` (leading axes only)."""
        return jax.tree.map(lambda a: a[index], self)

    def __repr__(self) -> str:
        if is_traced(self):
            return eqx.tree_pformat(self)
        shape = np.shape(self.valid)[:-1]
        if shape:
            counts = np.asarray(self.valid).sum(-1)
            return (_display.batch_header("Equilibria", shape)
                    + f": {int(counts.min())}–{int(counts.max())} equilibria per condition")
        lines = [f"Equilibria({len(self.found())} of {np.shape(self.valid)[-1]} slots)"]
        lines += [f"  {e}" for e in self.found()]
        return "\n".join(lines)


class Equilibrium(NamedTuple):
    """One equilibrium: its `kind`, `beta_r` (rad), `r` (rad/s), Jacobian `eigvals` (1/s) and
    `slot` in its `Equilibria`."""

    kind: EquilibriumKind
    beta_r: float
    r: float
    eigvals: tuple
    slot: int

    def __str__(self) -> str:
        lam = ", ".join(f"{z.real:+.4g}{z.imag:+.4g}j" if z.imag else f"{z.real:+.4g}"
                        for z in self.eigvals)
        return (f"{self.kind.name.lower():8s} β_r = {_display.angle(self.beta_r)}, "
                f"r = {_display.clean(self.r):+.4g} rad/s, λ = {lam} 1/s")


def _scan_and_bisect(g, bs, max_points: int, iters: int):
    """Roots of the scalar g over the samples `bs` (scan,): up to `max_points` brackets [bs[i],
    bs[i+1]] where g changes sign, each bisected `iters` times. `g(v)` returns (g's values (K,),
    aux: a pytree of (K, ...) arrays). Returns (β (K,), has (K,) bool: the slot holds a bracket,
    aux at β), K = min(max_points, scan − 1).

    One loop body evaluates g on K values per pass, so g is traced once: the first ⌈scan/K⌉
    passes sample g at `bs`, the later ones at the brackets' midpoints, the last one at β (its
    aux only). Values within the band 64 ε max|g(bs)| of 0 count as 0 (a three-valued sign): a
    root on a sample is bracketed on both sides (the caller deduplicates), and the edge of an
    interval where g vanishes to rounding (e.g. two fully sliding Fiala axles: a continuum of
    equilibria) is found where g leaves the band, symmetrically, not where its rounding noise
    changes sign."""
    scan = bs.shape[0]
    width = min(max_points, scan - 1)  # slots: a scan of fewer samples has fewer brackets
    passes = -(-scan // width)
    padded = jnp.concatenate([bs, jnp.full(passes * width - scan, bs[-1], bs.dtype)])

    def sign(x, band):
        return jnp.where(jnp.abs(x) <= band, 0.0, jnp.sign(x))

    def brackets(gs):
        band = 64 * jnp.finfo(bs.dtype).eps * jnp.max(jnp.abs(gs))
        sgn = sign(gs, band)
        change = sgn[:-1] != sgn[1:]
        idx = jnp.argsort(jnp.where(change, jnp.arange(scan - 1), scan))[:max_points]
        return bs[idx], bs[idx + 1], gs[idx], band, change[idx]

    def step(i, carry):
        gs, a, b, ga, band, has, _ = carry
        sampling = i < passes
        at = jnp.minimum(i, passes - 1) * width
        v = jnp.where(sampling, jax.lax.dynamic_slice(padded, (at,), (width,)), 0.5 * (a + b))
        gv, aux = g(v)
        gs = jnp.where(sampling, jax.lax.dynamic_update_slice(gs, gv, (at,)), gs)
        left = sign(gv, band) == sign(ga, band)
        bisected = jnp.where(left, v, a), jnp.where(left, b, v), jnp.where(left, gv, ga), band, has
        # the loop counter is never batched, so this stays a conditional under vmap
        kept = jax.lax.cond(i == passes - 1, lambda: brackets(gs[:scan]), lambda: (a, b, ga, band, has))
        hold = sampling | (i == passes + iters)  # the last pass keeps the brackets
        return (gs,) + jax.tree.map(lambda u, w: jnp.where(hold, u, w), kept, bisected) + (aux,)

    zeros = jnp.zeros(width, bs.dtype)
    aux0 = jax.tree.map(lambda s: jnp.zeros(s.shape, s.dtype), jax.eval_shape(g, zeros)[1])
    init = (jnp.zeros(passes * width, bs.dtype), zeros, zeros, zeros, jnp.zeros((), bs.dtype),
            jnp.zeros(width, bool), aux0)
    _, a, b, _, _, has, aux = jax.lax.fori_loop(0, passes + iters + 1, step, init)
    return 0.5 * (a + b), has, aux


def equilibria_one(model: AbstractModel, cond: Condition,
                   options: EquilibriumOptions) -> Equilibria:
    """The equilibria of one condition inside `options.window` (the kernel of `equilibria`)."""
    return equilibria_and_jacobians(model, cond, options)[0]


def equilibria_and_jacobians(model: AbstractModel, cond: Condition,
                             options: EquilibriumOptions) -> tuple[Equilibria, jax.Array]:
    """`equilibria_one` and the Jacobians ∂f/∂x (K, 2, 2) at its valid slots' points (any value,
    NaN included, in the other slots), for stages that need them (computed once here)."""
    (b0, b1), (r0, r1) = options.window
    scan, max_points = options.scan, options.max_points
    dtype = jnp.result_type(cond.vx)
    fun = lambda x: model.rhs(x, cond)
    # brackets: sign changes of ṙ along the equilibrium curve, sampled over the β_r window; g's
    # values feed comparisons only, so it is evaluated without gradients
    sg_model, sg_cond = jax.lax.stop_gradient((model, cond))
    def g(b):  # (ṙ along the curve, the curve)
        on_curve = sg_model.equilibrium_curve(b, sg_cond)
        return sg_model.rhs(on_curve, sg_cond)[..., 1], on_curve

    bs = jnp.linspace(b0, b1, scan, dtype=dtype)
    beta, has, curve = _scan_and_bisect(g, bs, max_points, options.iters)
    # the curve at the roots with its gradient (used where the Newton polish is not kept)
    curve = computed_value(lambda m, c, b: m.equilibrium_curve(b, c), (model, cond, beta), curve)
    step = bs[1] - bs[0]

    def polish(i, carry):
        # pass 0 at the bisection root: the implicit-function Newton step (`implicit_root`);
        # pass 1 at the kept point: its residual and Jacobian. One body: the model's derivative
        # code is traced once.
        x, _, _ = carry
        fx, Jx = jax.vmap(lambda y: value_and_jacobian(fun, y))(x)
        polished = x - solve_small(jax.lax.stop_gradient(Jx), fx)
        # keep the Newton polish only where it stays in the bracket (a singular Jacobian, i.e. a
        # non-isolated equilibrium, would throw it away)
        near = jnp.all(jnp.isfinite(polished), axis=-1) & (jnp.abs(polished[:, 0] - curve[:, 0]) <= step)
        return jnp.where(i == 0, jnp.where(near[:, None], polished, curve), x), fx, Jx

    zeros = jnp.zeros_like(curve)
    pts, values, J = jax.lax.fori_loop(0, 2, polish, (jax.lax.stop_gradient(curve), zeros,
                                                      jnp.stack([zeros, zeros], -1)))
    res = jnp.max(jnp.abs(values), axis=-1)
    inside = (pts[:, 0] >= b0) & (pts[:, 0] <= b1) & (pts[:, 1] >= r0) & (pts[:, 1] <= r1)
    valid = has & inside & (res < tolerance(dtype)) & jnp.all(jnp.isfinite(pts), axis=-1)
    repeat = jnp.concatenate([jnp.zeros(1, bool), valid[:-1] & (jnp.abs(jnp.diff(pts[:, 0])) < 1e-6 * step)])
    valid = valid & ~repeat
    nan = jnp.array(jnp.nan, dtype)
    return Equilibria(
        points=jnp.where(valid[:, None], pts, nan),
        kind=jnp.where(valid, kind_of(J), int(EquilibriumKind.NONE)).astype(jnp.int8),
        eigvals=jnp.where(valid[:, None], eig2(J), nan),
        valid=valid,
    ), J


_equilibria = batched(equilibria_one)


def equilibria(model: AbstractModel, cond: Condition,
               options: EquilibriumOptions = EquilibriumOptions(), *, dtype=None) -> Equilibria:
    """All equilibria of `model` at `cond` inside `options.window`, for one condition or a batch.

    **Arguments:**
    - `model`: an `AbstractModel` (e.g. a `RearSlipModel`).
    - `cond`: a `Condition`; array fields broadcast into a batch.
    - `options`: `EquilibriumOptions` (window, scan samples, slots, bisection iterations).
    - `dtype`: floating dtype of the computation (default: the condition's, JAX's default float).

    **Returns:** an `Equilibria` with leading axes `cond.shape`.

    Example: `pj.equilibria(model, pj.Condition(vx=jnp.linspace(10, 40, 31)))`.
    """
    return _equilibria(model, cond, options, dtype)
