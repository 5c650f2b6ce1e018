"""The sensitivity datasets of an atlas sweep: derivatives of its stored surfaces with respect to
named model parameters, with their elasticities (format version 7).

A sweep's `[sweep.<name>.sensitivity]` table lists `parameters`, model paths
(`pendjax.parampath`, e.g. the rear tire's μ). For each condition the build differentiates, in
forward mode over the P parameters (one `jax.jacfwd(has_aux=True)` pass: the value and its
tangents from one trace), batched over the chunk like the other programs:

- `area`, `r_lo`, `r_hi` per β_r column (the region job): the separatrix kernel followed by the
  column summary with the condition's stable mask held fixed, the derivative
  `pendjax.sensitivity.region_area` gives: exact for perturbations below the one that moves a
  grid point across the boundary. An edge that no separatrix places (a window edge, a cell's
  midpoint) has derivative 0. Needs `numerics.method = "both"`, so that the stored surfaces are
  the separatrix-placed ones the derivatives belong to.
- `delta_c`, `delta_c_neg` (the δ_c job): the implicit function theorem at the fold the
  continuation found (`pendjax.critical.fold_delta`).

A derivative is NaN where its surface is NaN; units: the surface's per unit of the parameter.
The elasticity (p/s)·∂s/∂p is dimensionless, NaN where p or s is 0 or NaN. The parameters, with
their values, units and long names, are the group attribute `sensitivity` (JSON, `record`).
"""

from __future__ import annotations

import json

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._batch import cast_floats
from ..critical import fold_delta
from ..parampath import get_parameter, parameter_axis, set_parameters
from ..region import separatrices_one, traced_once
from ..region.queue import table_dtype
from ..region.separatrix import column_crossings
from ..region.summary import column_summary
from . import spec_values as sv
from .errors import SpecError

KEY = "sensitivity"
"""The sub-table of a sweep that asks for its sensitivity datasets."""


def parse(value, key: str) -> tuple[str, ...]:
    """The parameter paths of a `[sweep.<name>.sensitivity]` table at `key`: a non-empty list of
    distinct strings (checked against the model by `check`)."""
    table = sv.table(value, key)
    sv.known(table, key, ("parameters",))
    raw = table.get("parameters")
    if not isinstance(raw, list) or not raw:
        raise SpecError(f"{key}.parameters: expected a non-empty list of model parameter paths "
                        f"(pendjax.parampath), got {sv.show(raw)}")
    paths = tuple(sv.text(p, f"{key}.parameters[{i}]") for i, p in enumerate(raw))
    for i, p in enumerate(paths):
        if p in paths[:i]:
            raise SpecError(f"{key}.parameters[{i}]: {p!r} is listed twice")
    return paths


def check(model, key: str, paths: tuple[str, ...], method: str) -> None:
    """Refuse sensitivity `paths` (at `key`) the model does not have, or a region `method` other
    than "both" (the derivatives are those of the separatrix-placed surfaces)."""
    if method != "both":
        raise SpecError(f"{key}: sensitivity datasets need numerics.method = 'both' (the "
                        "separatrices place the stored edges, so they are differentiable), got "
                        f"{method!r}")
    for i, path in enumerate(paths):
        try:
            get_parameter(model, path)
        except (TypeError, ValueError) as err:
            raise SpecError(f"{key}.parameters[{i}]: {err}") from None


def record(model, paths: tuple[str, ...]) -> str:
    """The group attribute `sensitivity`: JSON list of {path, value, units, symbol, long_name},
    one per parameter, in the order of the `wrt` axis (value: the model's, in its SI unit)."""
    out = []
    for path in paths:
        axis = parameter_axis(model, path)
        out.append({"path": path, "value": float(np.asarray(get_parameter(model, path))),
                    "units": axis.units, "symbol": axis.symbol, "long_name": axis.long_name})
    return json.dumps(out)


def _values(model, paths, dtype):
    return jnp.stack([jnp.asarray(get_parameter(model, p), dtype) for p in paths])


def _with(name: str, s, d, p) -> dict:
    """`d_<name>` (d, NaN where the surface s is NaN) and `e_<name>` ((p/s)·d, NaN where p or s
    is 0 or NaN); d (..., P), s (...,), p (P,)."""
    s = s[..., None]
    d = jnp.where(jnp.isfinite(s), d, jnp.nan)
    ok = (p != 0) & (s != 0) & jnp.isfinite(s)
    return {f"d_{name}": d, f"e_{name}": jnp.where(ok, d * p / jnp.where(ok, s, 1.0), jnp.nan)}


@eqx.filter_jit
def _region_program(model, cond, options, stable, paths):
    """(derivatives, (area, r_lo, r_hi)) of a batch `cond` (B,) with stable masks (B, nβ, nr)."""
    values = _values(model, paths, cond.vx.dtype)

    def surfaces(v, c, s):
        m = traced_once(set_parameters(model, dict(zip(paths, v))))
        sep = separatrices_one(m, c, options.preparation(separatrices=True))
        r_lo, r_hi, _, area = column_summary(s, column_crossings(sep, options.grid), options.grid)
        return (area, r_lo, r_hi), (area, r_lo, r_hi)

    def one(c, s):
        jac, val = jax.jacfwd(surfaces, has_aux=True)(values, c, s)   # the separatrices once
        out = {}
        for name, v, d in zip(("area", "r_lo", "r_hi"), val, jac):
            out.update(_with(name, v, d, values))
        return out, val

    return jax.vmap(one)(cond, stable)


@eqx.filter_jit
def _critical_program(model, cond, fold, name, paths):
    """`d_<name>`, `e_<name>` at the folds (B, 3) = (β_r, r, δ_c) of a batch `cond` (B,)."""
    values = _values(model, paths, cond.vx.dtype)

    def one(c, z):
        f = lambda v: fold_delta(traced_once(set_parameters(model, dict(zip(paths, v)))), c, z)
        return jax.jacfwd(f)(values)

    return _with(name, fold[:, 2], jax.vmap(one)(cond, fold), values)


def region_derivatives(model, cond, options, stable, paths: tuple[str, ...]) -> dict:
    """`d_`/`e_` arrays of area (B, P) and r_lo, r_hi (B, nβ, P) of a batch `cond` (B,) with its
    stable masks `stable` (B, nβ, nr) held fixed; `options` the build's `RegionOptions` (method
    "both"). Also `sens_area`, `sens_r_lo`, `sens_r_hi`: the surfaces the derivatives belong
    to (the stored ones up to round-off; for the tests, not stored)."""
    options = cast_floats(options, table_dtype())
    out, val = jax.device_get(_region_program(model, cond, options, jnp.asarray(stable),
                                              tuple(paths)))
    out = {k: np.asarray(v) for k, v in out.items()}
    out.update({f"sens_{k}": np.asarray(v) for k, v in zip(("area", "r_lo", "r_hi"), val)})
    return out


def critical_derivatives(model, cond, name: str, delta_c, point, paths: tuple[str, ...]) -> dict:
    """`d_<name>`, `e_<name>` (B, P) of δ_c (`name` "delta_c" or "delta_c_neg", rad) at the folds
    (`point` (B, 2), `delta_c` (B,); NaN: none) of a batch `cond` (B,)."""
    fold = jnp.concatenate([jnp.asarray(point), jnp.asarray(delta_c)[:, None]], axis=-1)
    out = jax.device_get(_critical_program(model, cond, fold, name, tuple(paths)))
    return {k: np.asarray(v) for k, v in out.items()}
