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

import abc
from typing import ClassVar, NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._batch import cast_floats
from .conventions import ContinuationEvent, EquilibriumKind
from .critical import critical_steering_info, critical_steering_one, fold_delta
from .equilibrium import equilibria_one
from .grid import StateGrid
from .parampath import path_name
from .options import ContinuationOptions, EquilibriumOptions, RegionOptions, SeparatrixOptions
from .params import Condition


class AbstractQuantity(eqx.Module):
    """A scalar stability quantity `q(model, cond) -> y` (0-d array), differentiable in both.

    Subclasses implement `__call__`; `prepare(model, cond)` may return a cheaper quantity with
    the same value and first derivatives at that point (evaluated once, on the concrete point,
    before differentiating); `mode` is the differentiation mode `sensitivity` uses by default.
    """

    mode: ClassVar[str] = "reverse"

    @abc.abstractmethod
    def __call__(self, model, cond: Condition) -> jax.Array:
        """The quantity's value, in its unit."""

    def prepare(self, model, cond: Condition) -> AbstractQuantity:
        """The quantity to differentiate at (model, cond) (default: itself)."""
        return self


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


def sensitivity(quantity: AbstractQuantity, model, cond: Condition, *, mode: str | None = None,
                dtype=jnp.float64) -> Sensitivity:
    """Value, gradient and elasticities of a scalar `quantity(model, cond)`.

    **Arguments:**
    - `quantity`: an `AbstractQuantity`; see `critical_steering_angle`,
      `equilibrium_coordinate` and `region_area` for ready ones. It is replaced by its
      `prepare(model, cond)` (evaluated on the concrete point, e.g. to locate a fold once)
      before differentiating.
    - `model`: the model pytree (e.g. a `RearSlipModel`); every floating leaf is a parameter.
    - `cond`: a single (unbatched) `Condition`; each of its five fields is a parameter.
    - `mode`: `"reverse"` (`jax.grad`, one backward pass for every parameter) or `"forward"`
      (`jax.jacfwd`, one forward pass per parameter); both give the same numbers (the area's to
      round-off: a stopped separatrix steps from finite points only, so no zero cotangent meets a
      non-finite value). `None`: `quantity.mode` ("reverse" for the ready quantities).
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
    if not isinstance(quantity, AbstractQuantity):
        raise TypeError(f"quantity must be a pendjax.sensitivity.AbstractQuantity, got {quantity!r}")
    mode = quantity.mode if mode is None else mode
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


def _leaves_with_names(tree, prefix):
    leaves, _ = jax.tree_util.tree_flatten_with_path(tree)
    return {f"{prefix}{path_name(p)}": v for p, v in leaves}


def sensitivity_table(sens: Sensitivity, *, sort: bool = True) -> list[Row]:
    """The `Sensitivity` as rows (name, p, ∂y/∂p, elasticity), one per scalar parameter.

    Names are parameter paths (`pendjax.parampath`): `vehicle.lf`, `tires.front.mu_s`,
    `tires.rear.sigma0y`, ... for the model and `cond.vx`, ... for the condition. `sort`: by
    |elasticity|, largest first (NaN last).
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


class FoldDelta(AbstractQuantity):
    """δ_c at the known fold `fold` = (β_r, r, δ_c) (`fold_delta`), rad."""

    fold: jax.Array

    def __call__(self, model, cond):
        return fold_delta(model, cond, self.fold)


class NoValue(AbstractQuantity):
    """NaN, with NaN gradients (a quantity that does not exist at this point)."""

    def __call__(self, model, cond):
        return jnp.nan * sum(jnp.sum(x) for x in jax.tree.leaves(
            eqx.filter((model, cond), eqx.is_inexact_array)))


class critical_steering_angle(AbstractQuantity):  # noqa: N801 (named like the functions beside it)
    """δ_c(model, cond), rad (`pendjax.critical_steering`): NaN, with NaN gradients, without a fold.

    `side` (+1 or −1) and `options` (`ContinuationOptions`) as for `critical_steering_info`.
    Called directly it differentiates through the continuation kernel; `sensitivity` first calls
    `prepare`, which finds the fold once (forward only) and differentiates `fold_delta` there:
    same numbers, far less to compile.
    """

    side: float = 1.0
    options: ContinuationOptions = ContinuationOptions()

    def _options(self):
        return eqx.tree_at(lambda o: o.side, self.options, self.side)

    def __call__(self, model, cond):
        return critical_steering_one(model, cond, self._options()).delta_c

    def prepare(self, model, cond) -> AbstractQuantity:
        info = critical_steering_info(model, cond, self._options())
        if int(info.event) != ContinuationEvent.SADDLE_NODE:
            return NoValue()
        return FoldDelta(jnp.concatenate([info.point, info.delta_c[None]]))


class equilibrium_coordinate(AbstractQuantity):  # noqa: N801
    """A coordinate of one equilibrium: β_r (`component=0`, rad) or r (`component=1`, rad/s) of
    the `which`-th equilibrium of type `kind` (`EquilibriumKind`), counted in increasing β_r.
    NaN if there is no such equilibrium. `options`: the `EquilibriumOptions` of the search."""

    component: int = eqx.field(static=True)
    kind: int = eqx.field(static=True, default=int(EquilibriumKind.STABLE))
    which: int = eqx.field(static=True, default=0)
    options: EquilibriumOptions = EquilibriumOptions()

    def __check_init__(self):
        if self.component not in (0, 1):
            raise ValueError(f"component must be 0 (beta_r) or 1 (r), got {self.component!r}")

    def __call__(self, model, cond):
        eq = equilibria_one(model, cond, self.options)
        match = eq.valid & (eq.kind == self.kind)
        pick = match & (jnp.cumsum(match) - 1 == self.which)
        coords = jnp.where(pick, eq.points[:, self.component], 0.0)
        return jnp.where(jnp.any(pick), jnp.sum(coords), jnp.nan)


class region_area(AbstractQuantity):  # noqa: N801
    """Area of the stable region inside the grid's window, rad·rad/s (`pendjax.stable_region`).

    The region engine labels the grid (RK4, not differentiable: labels are integers) and places the
    boundary inside each boundary cell where a traced separatrix crosses the column; the area is
    differentiable through those crossings. `prepare` (called by `sensitivity`) labels the grid
    once at the concrete point with `method="both"` and returns `AreaWithLabels`: the summary of
    the separatrix kernel with the labels held fixed (`pendjax.region.summary.area_one`). This is
    the derivative of the area as long as no grid point changes side, i.e. for perturbations below
    a cell. Where the region reaches the window edge the area does not change (the window clips it).

    **Arguments:** `grid` (a `StateGrid`, default 256²), `options` (`RegionOptions`; default
    method "both" with 1024 separatrix steps of 1/256 window units; its grid is replaced by
    `grid` where given).
    """

    options: RegionOptions

    def __init__(self, grid=None, options: RegionOptions | None = None):
        if options is None:
            options = RegionOptions(separatrix=SeparatrixOptions(steps=1024, h=1.0 / 256))
        changes = {"method": "both"}
        if grid is not None:
            changes["grid"] = StateGrid.make(grid)
        self.options = options.replace(**changes)

    @property
    def grid(self) -> StateGrid:
        return self.options.grid

    def region(self, model, cond):
        """The full `Region` (method "both") at (model, cond)."""
        from .region import stable_region

        return stable_region(model, cond, options=self.options)

    def __call__(self, model, cond):
        return self.region(model, cond).summary.area

    def prepare(self, model, cond) -> AbstractQuantity:
        return AreaWithLabels(self.options, self.region(model, cond).stable)


class AreaWithLabels(AbstractQuantity):
    """The stable area with the stable mask `stable` (nβ, nr) held fixed, rad·rad/s."""

    options: RegionOptions
    stable: jax.Array

    def __call__(self, model, cond):
        from .region.summary import area_one

        return area_one(model, cond, self.options, self.stable)
