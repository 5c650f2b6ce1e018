"""Gradients and elasticities of scalar stability quantities w.r.t. every parameter and input.

A *quantity* is a function `q(model, cond) -> y`, a scalar built from pendjax's differentiable
results: an equilibrium coordinate (rad or rad/s; implicit function theorem at the root), the
critical steering angle δ_c (rad; implicit function theorem at the fold), the stable-region area
(rad·rad/s; from the region engine). `sensitivity` differentiates y with respect to every floating
leaf of the model (vehicle and tire parameters, in their SI units) and of the `Condition`, and
normalises the gradients to elasticities ∂log y/∂log p = (p/y)·∂y/∂p: the percent change of y per
percent change of p.

Each leaf is differentiated on its own, all others held fixed: in the Explorer presets I_z is a leaf
of its own (not m·l_f·l_r), and the front and rear tires are separate leaves even when they start as
the same tire.
"""

from __future__ import annotations

from typing import Callable, NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._batch import cast_floats
from .critical import SADDLE_NODE, _fold_system, critical_steering, critical_steering_info
from .equilibrium import STABLE, equilibria, implicit_root
from .params import Condition

Quantity = Callable[[object, Condition], jax.Array]
"""`q(model, cond) -> y`: a scalar (0-d array) that is differentiable in both arguments."""


class Sensitivity(eqx.Module):
    """Result of `sensitivity`: a quantity's value, gradients and elasticities.

    - `value`: y at (model, cond), in the quantity's unit.
    - `grad_model`, `grad_cond`: ∂y/∂p, pytrees shaped like the (float-cast) model and condition;
      units: y's unit per the parameter's unit. Non-float leaves are `None`.
    - `elasticity_model`, `elasticity_cond`: (p/y)·∂y/∂p, dimensionless, same structure; NaN where
      p = 0 or y = 0 (log p or log y undefined; the gradient is still reported).
    - `model`, `cond`: the point of evaluation (float leaves as float arrays).
    """

    value: jax.Array
    grad_model: object
    grad_cond: Condition
    elasticity_model: object
    elasticity_cond: Condition
    model: object
    cond: Condition


class Row(NamedTuple):
    """One line of `sensitivity_table`: parameter path, its value p, ∂y/∂p and (p/y)·∂y/∂p."""

    name: str
    value: float
    gradient: float
    elasticity: float


def _elasticity(y, p, g):
    ok = (p != 0) & (y != 0)
    return jnp.where(ok, g * p / jnp.where(ok, y, 1.0), jnp.nan)


def sensitivity(quantity: Quantity, model, cond: Condition, *, mode: str | None = None,
                dtype=jnp.float64) -> Sensitivity:
    """Value, gradient and elasticities of a scalar `quantity(model, cond)`.

    **Arguments:**
    - `quantity`: `q(model, cond) -> y`, a scalar; see `critical_steering_angle`,
      `equilibrium_coordinate` and `region_area` for ready ones. A quantity with a method
      `prepare(model, cond) -> Quantity` is replaced by what it returns (evaluated on the concrete
      point, e.g. to locate a fold once) before differentiating.
    - `model`: the model pytree (e.g. a `RearSlipModel`); every floating leaf is a parameter.
    - `cond`: a single (unbatched) `Condition`; each of its five fields is a parameter.
    - `mode`: `"reverse"` (`jax.grad`, one backward pass) or `"forward"` (`jax.jacfwd`, one
      forward pass per parameter); both give the same numbers. `None`: the quantity's attribute
      `mode` if it has one (`region_area` asks for forward mode: the separatrix integration goes on
      past a curve's end, and the reverse pass would multiply zero cotangents by its non-finite
      values), else reverse.
    - `dtype`: the floating dtype leaves are cast to (float64 needs `jax_enable_x64`).

    **Returns:** a `Sensitivity`.

    Example:
        >>> s = sensitivity(critical_steering_angle(), model, pj.Condition(vx=25.0))
        >>> for row in sensitivity_table(s)[:5]: print(row)
    """
    model = cast_floats(model, dtype)
    cond = cast_floats(cond, dtype)
    if jnp.shape(jax.tree.leaves(cond)[0]) != () or any(jnp.ndim(f) for f in jax.tree.leaves(cond)):
        raise ValueError("sensitivity needs a single condition (scalar fields), not a batch")
    if mode is None:
        mode = getattr(quantity, "mode", "reverse")
    if hasattr(quantity, "prepare"):
        quantity = quantity.prepare(model, cond)
    dyn, static = eqx.partition(model, eqx.is_inexact_array)

    def f(dyn, cond):
        y = quantity(eqx.combine(dyn, static), cond)
        if jnp.ndim(y) != 0:
            raise ValueError(f"the quantity must be a scalar, got shape {jnp.shape(y)}")
        return y

    if mode == "reverse":
        value, (g_model, g_cond) = jax.value_and_grad(f, argnums=(0, 1))(dyn, cond)
    elif mode == "forward":
        value = f(dyn, cond)
        g_model, g_cond = jax.jacfwd(f, argnums=(0, 1))(dyn, cond)
    else:
        raise ValueError(f"mode must be 'reverse' or 'forward', got {mode!r}")
    e_model = jax.tree.map(lambda p, g: _elasticity(value, p, g), dyn, g_model)
    e_cond = jax.tree.map(lambda p, g: _elasticity(value, p, g), cond, g_cond)
    return Sensitivity(value=value, grad_model=g_model, grad_cond=g_cond, elasticity_model=e_model,
                       elasticity_cond=e_cond, model=model, cond=cond)


def _path_name(path) -> str:
    parts = []
    for k in path:
        for attr in ("name", "key", "idx"):
            if hasattr(k, attr):
                parts.append(str(getattr(k, attr)))
                break
        else:
            parts.append(str(k))
    return ".".join(parts)


def _leaves_with_names(tree, prefix):
    leaves, _ = jax.tree_util.tree_flatten_with_path(tree)
    return {f"{prefix}{_path_name(p)}": v for p, v in leaves}


def sensitivity_table(sens: Sensitivity, *, sort: bool = True) -> list[Row]:
    """The `Sensitivity` as rows (name, p, ∂y/∂p, elasticity), one per scalar parameter.

    Names are attribute paths: `vehicle.lf`, `front.mu_s`, `rear.sigma0y`, ... for the model and
    `cond.vx`, ... for the condition. `sort`: by |elasticity|, largest first (NaN last).
    """
    dyn, _ = eqx.partition(sens.model, eqx.is_inexact_array)
    rows = []
    for tree_p, tree_g, tree_e, prefix in ((dyn, sens.grad_model, sens.elasticity_model, ""),
                                           (sens.cond, sens.grad_cond, sens.elasticity_cond, "cond.")):
        ps, gs, es = (_leaves_with_names(t, prefix) for t in (tree_p, tree_g, tree_e))
        for name, p in ps.items():
            rows.append(Row(name, float(p), float(gs[name]), float(es[name])))
    if sort:
        rows.sort(key=lambda r: (np.isnan(r.elasticity), -abs(np.nan_to_num(r.elasticity))))
    return rows


def format_table(sens: Sensitivity, *, top: int | None = None, unit: str = "") -> str:
    """`sensitivity_table` as fixed-width text (value of the quantity on the first line)."""
    rows = sensitivity_table(sens)[:top]
    lines = [f"value = {float(sens.value):.6g} {unit}".rstrip(),
             f"{'parameter':<24}{'p':>13}{'dy/dp':>14}{'elasticity':>12}"]
    lines += [f"{r.name:<24}{r.value:>13.5g}{r.gradient:>14.5g}{r.elasticity:>12.4g}" for r in rows]
    return "\n".join(lines)


# -- ready-made quantities ---------------------------------------------------------------------------


def fold_delta(model, cond: Condition, fold) -> jax.Array:
    """δ_c at a known fold `fold` = (β_r, r, δ_c) of (model, cond), with its gradient.

    The value is `fold[2]` (up to the solver tolerance); the gradient with respect to the model and
    the condition is that of the implicit function theorem applied to the fold system
    (f = 0, det ∂f/∂x = 0) at `fold`, the same as `critical_steering` gives, but without tracing
    the continuation: a small function that compiles in seconds. `fold` is held constant.
    """
    return implicit_root(_fold_system(model, cond), jax.lax.stop_gradient(fold))[2]


class critical_steering_angle:  # noqa: N801 (a quantity factory, used like the functions beside it)
    """δ_c(model, cond), rad (`pendjax.critical_steering`): NaN, with NaN gradients, without a fold.

    `side` and `kwargs` as for `critical_steering_info`. Called directly it differentiates through
    `critical_steering`; `sensitivity` first calls `prepare`, which finds the fold once (forward
    only) and differentiates `fold_delta` there: same numbers, far less to compile.
    """

    def __init__(self, side: int = 1, **kwargs):
        self.side, self.kwargs = side, kwargs

    def __call__(self, model, cond):
        return critical_steering(model, cond, side=self.side, **self.kwargs)

    def prepare(self, model, cond) -> Quantity:
        info = critical_steering_info(model, cond, side=self.side, **self.kwargs)
        if int(info.event) != SADDLE_NODE:  # no fold: NaN, and NaN gradients, without tracing
            return lambda m, c: jnp.nan * sum(jnp.sum(x) for x in jax.tree.leaves(
                eqx.filter((m, c), eqx.is_inexact_array)))
        fold = jnp.concatenate([info.point, info.delta_c[None]])
        return lambda m, c: fold_delta(m, c, fold)


def equilibrium_coordinate(component: int, *, kind: int = STABLE, which: int = 0, **kwargs) -> Quantity:
    """A coordinate of one equilibrium of `pendjax.equilibria`: β_r (`component=0`, rad) or r
    (`component=1`, rad/s) of the `which`-th equilibrium of type `kind` (STABLE, SADDLE, UNSTABLE),
    counted in increasing β_r. NaN if there is no such equilibrium. `kwargs` go to `equilibria`."""
    if component not in (0, 1):
        raise ValueError(f"component must be 0 (beta_r) or 1 (r), got {component!r}")

    def q(model, cond):
        eq = equilibria(model, cond, **kwargs)
        match = eq.valid & (eq.kind == kind)
        rank = jnp.cumsum(match) - 1
        pick = match & (rank == which)
        coords = jnp.where(pick, eq.points[:, component], 0.0)
        return jnp.where(jnp.any(pick), jnp.sum(coords), jnp.nan)

    return q


class region_area:  # noqa: N801 (a quantity factory, like the functions above)
    """Area of the stable region inside the grid's window, rad·rad/s (`pendjax.stable_region`).

    The region engine labels the grid (RK4, not differentiable: labels are integers) and places the
    boundary inside each boundary cell where a traced separatrix crosses the column; the area is
    differentiable through those crossings. `prepare` (called by `sensitivity`) labels the grid
    once at the concrete point with `method="both"` and returns the area as a function of the
    model and condition with the labels held fixed: the separatrices (stable manifolds of the
    saddles, from equilibria found inside the function) move, and with them the boundary. This is
    the derivative of the area as long as no grid point changes side, i.e. for perturbations below
    a cell. Where the region reaches the window edge the area does not change (the window clips it).

    **Arguments:** `grid` (a `StateGrid`), `escape`, `separatrix_steps`, `separatrix_h` and other
    `kwargs` as for `stable_region`.
    """

    mode = "forward"

    def __init__(self, grid=None, *, escape=(2.0, 3.0), separatrix_steps: int = 1024,
                 separatrix_h: float = 1.0 / 256, **kwargs):
        from .region import StateGrid

        self.grid = StateGrid.make(grid)
        self.escape, self.steps, self.h = escape, separatrix_steps, separatrix_h
        self.kwargs = kwargs

    def region(self, model, cond):
        """The full `Region` (method "both") at (model, cond)."""
        from .region import stable_region

        return stable_region(model, cond, self.grid, method="both", escape=self.escape,
                             separatrix_steps=self.steps, separatrix_h=self.h, **self.kwargs)

    def __call__(self, model, cond):
        return self.region(model, cond).area

    def with_labels(self, stable) -> Quantity:
        """The area as a function of (model, cond) with the stable mask (nβ, nr) held fixed."""
        from .region.separatrix import column_crossings, trace_separatrices
        from .region.summary import column_summary

        grid, stable = self.grid, jnp.asarray(stable)

        def q(model, cond):
            eq = equilibria(model, cond, window=grid.escape_box(self.escape), scan=512)
            sep = trace_separatrices(model, cond, grid, eq=eq, steps=self.steps, h=self.h,
                                     escape=self.escape)
            return column_summary(stable, column_crossings(sep, grid), grid)[3]

        return q

    def prepare(self, model, cond) -> Quantity:
        return self.with_labels(self.region(model, cond).stable)
