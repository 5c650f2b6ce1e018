"""Every equilibrium branch of the (β_r, r) model against the steering angle δ (the paper's Fig. 4b).

`equilibrium_branches` finds the equilibria at a few seed angles (δ = 0 and the ends of the range,
so branches that never reach δ = 0 inside the window are found too), follows each one both ways
in δ by the pseudo-arclength continuation of `pendjax.critical` (generalised there: a start point
and `events=False`, so the walk goes round folds and through changes of stability), drops walks
that retrace a branch already found, classifies every point (stable ●, saddle □, unstable ■) and
locates the folds, where the branch turns back in δ (f = 0, det ∂f/∂x = 0, solved exactly). A fold
between a stable equilibrium and a saddle is the saddle-node of δ_c.

The result is numpy data for plots and checks (`BranchDiagram`); it is not differentiable (δ_c
and its gradients come from `pendjax.critical`). Units: β_r rad, r rad/s, δ rad.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from ._batch import cast_floats
from ._linalg import kind_of, solve_small, tolerance, value_and_jacobian
from .conventions import EquilibriumKind
from .critical import _fold_system, _follow, _with_delta
from .equilibrium import equilibria
from .options import ContinuationOptions, EquilibriumOptions
from .params import Condition

DEFAULT_OPTIONS = ContinuationOptions(delta_max=0.1, h_max=0.005, max_steps=800)
"""Branches over |δ| ≤ 0.1 rad (≈ 1.7 δ_c of the paper's car), arclength steps ≤ 0.005."""


@dataclasses.dataclass(frozen=True)
class EquilibriumBranch:
    """One branch: `points` (n, 3) (β_r, r, δ) in order along it, `kinds` (n,) int8
    `EquilibriumKind`, `seed` (3,) the equilibrium it was followed from."""

    points: np.ndarray
    kinds: np.ndarray
    seed: np.ndarray

    def pieces(self):
        """Index ranges [i0, i1] of the pieces on which δ is monotone (split at the folds)."""
        d = np.diff(self.points[:, 2])
        sign = np.sign(d)
        cuts = [0] + [i for i in range(1, len(sign)) if sign[i] != 0 and sign[i - 1] != 0
                      and sign[i] != sign[i - 1]] + [len(self.points) - 1]
        return [(a, b) for a, b in zip(cuts[:-1], cuts[1:]) if b > a]

    def sample(self, deltas):
        """The branch's equilibria at the steering angles `deltas` (rad): ((m, 3) points,
        (m,) kinds), interpolated linearly on each δ-monotone piece (kinds of the nearer point)."""
        deltas = np.asarray(deltas, float)
        pts, kinds = [], []
        for a, b in self.pieces():
            seg = self.points[a:b + 1]
            order = np.argsort(seg[:, 2])
            d = seg[order, 2]
            inside = deltas[(deltas >= d[0]) & (deltas <= d[-1])]
            if inside.size == 0:
                continue
            x = np.stack([np.interp(inside, d, seg[order, i]) for i in range(3)], axis=-1)
            nearest = np.clip(np.searchsorted(d, inside), 0, len(d) - 1)
            pts.append(x)
            kinds.append(self.kinds[a:b + 1][order][nearest])
        if not pts:
            return np.zeros((0, 3)), np.zeros(0, np.int8)
        return np.concatenate(pts), np.concatenate(kinds)


@dataclasses.dataclass(frozen=True)
class Fold:
    """A fold of a branch: `point` (3,) (β_r, r, δ) with f = 0 and det ∂f/∂x = 0, and the `kinds`
    of the branch on its two sides (sorted). `saddle_node`: a stable equilibrium meets a saddle."""

    point: np.ndarray
    kinds: tuple

    @property
    def saddle_node(self) -> bool:
        return self.kinds == tuple(sorted((int(EquilibriumKind.STABLE), int(EquilibriumKind.SADDLE))))


@dataclasses.dataclass(frozen=True)
class StabilityChange:
    """A change of kind along a branch without a fold (e.g. a Hopf point: the trace crosses 0):
    `point` (3,) midway between the two branch points, `kinds` (before, after) along the branch."""

    point: np.ndarray
    kinds: tuple


@dataclasses.dataclass(frozen=True)
class BranchDiagram:
    """The equilibrium branches of one condition against δ (see the module docstring).

    - `branches`: the distinct branches found; `folds`: their folds (`Fold`); `changes`: other
      changes of kind along them (`StabilityChange`).
    - `seeds`: every seed equilibrium (k, 3); `delta_max`: the half-range of δ, rad.
    """

    branches: tuple
    folds: tuple
    changes: tuple
    seeds: np.ndarray
    delta_max: float

    @property
    def saddle_nodes(self) -> tuple:
        """The folds where a stable equilibrium meets a saddle, by δ."""
        return tuple(sorted((f for f in self.folds if f.saddle_node), key=lambda f: f.point[2]))

    def sample(self, deltas):
        """Every branch's equilibria at `deltas`: ((m, 3) points, (m,) kinds)."""
        parts = [b.sample(deltas) for b in self.branches]
        return (np.concatenate([p for p, _ in parts]) if parts else np.zeros((0, 3)),
                np.concatenate([k for _, k in parts]) if parts else np.zeros(0, np.int8))

    def distance(self, points, scale=(0.5, 1.5, 0.1)):
        """Distance of each (β_r, r, δ) in `points` (m, 3) to the nearest branch, in units of
        `scale` per axis (default: half the default window and 0.1 rad of δ)."""
        points = np.atleast_2d(np.asarray(points, float)) / np.asarray(scale)
        best = np.full(points.shape[0], np.inf)
        for b in self.branches:
            seg = b.points / np.asarray(scale)
            if len(seg) == 1:
                best = np.minimum(best, np.linalg.norm(points - seg[0], axis=-1))
                continue
            a, d = seg[:-1], np.diff(seg, axis=0)
            lengths = np.maximum(np.sum(d * d, axis=-1), 1e-300)
            u = np.clip(np.einsum("mkj,kj->mk", points[:, None, :] - a[None], d) / lengths, 0, 1)
            near = a[None] + u[..., None] * d[None]
            best = np.minimum(best, np.min(np.linalg.norm(points[:, None, :] - near, axis=-1), axis=1))
        return best


def _seed_conditions(cond: Condition, deltas):
    return Condition(delta=jnp.asarray(deltas, float), vx=cond.vx, slip_f=cond.slip_f,
                     slip_r=cond.slip_r, load_shift=cond.load_shift, vx_dot=cond.vx_dot)


@jax.jit
def _kinds(model, cond, points):
    """`EquilibriumKind` of each (β_r, r, δ) in `points` (n, 3)."""

    def one(z):
        return jax.jacfwd(lambda x: model.rhs(x, _with_delta(cond, z[2])))(z[:2])

    return kind_of(jax.vmap(one)(points))


@jax.jit
def _refine_folds(model, cond, guesses):
    """Newton on the fold system H = (f, det ∂f/∂x) = 0 from each guess (k, 3); (points, ok)."""
    H = _fold_system(model, cond)

    def one(z):
        def step(_, w):
            Hw, J = value_and_jacobian(H, w)
            return w - solve_small(J, Hw)

        w = jax.lax.fori_loop(0, 12, step, z)
        res = H(w)
        ok = jnp.all(jnp.isfinite(w)) & (jnp.max(jnp.abs(res[:2])) < tolerance(w.dtype))
        return w, ok

    return jax.vmap(one)(guesses)


def _trace_program(record: int):
    def trace(model, cond, options, starts, sides):
        def one(z0, side):
            b = _follow(model, cond, side, side * options.delta_max, options, start=z0,
                        events=False, record=record)
            return b.path, b.count, b.status

        return jax.vmap(one)(starts, sides)

    return jax.jit(trace)


_TRACE = {}


def equilibrium_branches(model, cond: Condition, options: ContinuationOptions | None = None, *,
                         seeds=None, equilibrium_options: EquilibriumOptions | None = None,
                         dtype=None) -> BranchDiagram:
    """Every equilibrium branch of `model` at the (scalar) condition `cond` for |δ| ≤ delta_max.

    **Arguments:**
    - `model`, `cond`: the model and one condition (`cond.delta` is ignored).
    - `options`: `ContinuationOptions`: `window` (a branch ends where it leaves it), `delta_max`
      (the half-range of δ, rad), `h_max` (largest arclength step), `max_steps` (per direction,
      static). Default `DEFAULT_OPTIONS`.
    - `seeds`: steering angles (rad) whose equilibria start branches (default: −delta_max, 0,
      delta_max).
    - `equilibrium_options`: the search for the seeds (default: the continuation's window).
    - `dtype`: floating dtype (default: JAX's default float).

    **Returns:** a `BranchDiagram`.
    """
    options = DEFAULT_OPTIONS if options is None else options
    dmax = float(options.delta_max)
    seeds = (-dmax, 0.0, dmax) if seeds is None else tuple(float(s) for s in seeds)
    eq_opts = EquilibriumOptions(window=options.window) if equilibrium_options is None \
        else equilibrium_options
    dtype = jnp.result_type(float) if dtype is None else dtype
    model, cond, options = cast_floats((model, cond.broadcast(dtype), options), dtype)
    if cond.shape != ():
        raise ValueError(f"equilibrium_branches takes one condition, got shape {cond.shape}")
    eq = equilibria(model, _seed_conditions(cond, seeds), eq_opts, dtype=dtype)
    valid = np.asarray(eq.valid)
    pts = np.asarray(eq.points)
    starts = np.array([[*pts[i, k], seeds[i]] for i in range(len(seeds)) for k in range(valid.shape[1])
                       if valid[i, k]]).reshape(-1, 3)
    # seeds at δ = 0 first: a far seed on a branch already followed from δ = 0 is dropped
    starts = starts[np.argsort(np.abs(starts[:, 2]), kind="stable")]
    record = int(options.max_steps) + 1
    trace = _TRACE.setdefault(record, _trace_program(record))
    n = len(starts)
    both = jnp.asarray(np.concatenate([starts, starts]), dtype)
    sides = jnp.asarray(np.concatenate([np.ones(n), -np.ones(n)]), dtype)
    paths, counts, _ = (np.asarray(a) for a in trace(model, cond, options, both, sides))
    branches, scale = [], (0.5, 1.5, max(dmax, 1e-3))
    for i in range(n):
        up, down = paths[i][:counts[i]], paths[n + i][:counts[n + i]]
        line = np.concatenate([down[::-1], up[1:]])
        if branches:
            so_far = BranchDiagram(tuple(branches), (), (), starts, dmax)
            if so_far.distance(starts[i:i + 1], scale)[0] < 1e-3:
                continue
        kinds = np.asarray(_kinds(model, cond, jnp.asarray(line, dtype)))
        branches.append(EquilibriumBranch(points=line, kinds=kinds, seed=starts[i]))
    folds, changes = _events(model, cond, branches, dtype)
    return BranchDiagram(branches=tuple(branches), folds=folds, changes=changes, seeds=starts,
                         delta_max=dmax)


def _events(model, cond, branches, dtype):
    """The folds (δ turns back; refined on the fold system) and the other kind changes."""
    guesses, sides, changes = [], [], []
    for b in branches:
        d = np.diff(b.points[:, 2])
        for i in range(1, len(d)):
            if d[i] * d[i - 1] < 0:
                guesses.append(b.points[i])
                sides.append(tuple(sorted((int(b.kinds[max(i - 2, 0)]),
                                           int(b.kinds[min(i + 2, len(b.kinds) - 1)])))))
        turn = {i for i in range(1, len(d)) if d[i] * d[i - 1] < 0}
        for i in np.nonzero(b.kinds[1:] != b.kinds[:-1])[0]:
            if not any(abs(int(i) - j) <= 2 for j in turn):
                changes.append(StabilityChange(point=0.5 * (b.points[i] + b.points[i + 1]),
                                               kinds=(int(b.kinds[i]), int(b.kinds[i + 1]))))
    if not guesses:
        return (), tuple(changes)
    points, ok = (np.asarray(a) for a in _refine_folds(model, cond, jnp.asarray(np.array(guesses), dtype)))
    folds = tuple(Fold(point=np.where(good, p, g), kinds=k)
                  for p, good, g, k in zip(points, ok, guesses, sides))
    return folds, tuple(changes)
