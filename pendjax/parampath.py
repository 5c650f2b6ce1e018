"""Scalar parameters of a model named by their path: `"tires.rear.mu"`, `"vehicle.lf"`, ...

A *path* is the dotted chain of attribute names from the model to one floating leaf, the tire
fields `front` and `rear` written under `tires` as a spec's tables are (`tires.front.B`): the
names `pendjax.sensitivity.sensitivity_table` prints and an atlas stores: `vehicle.m`,
`tires.front.B`, `tires.rear.mu_s`, `tires.rear.load.mu_dfz` (a Magic Formula's `MF52Load`),
`tires.rear.sigma0y` (LuGre). The bare attribute path (`"rear.mu"`) is accepted as input too
(`canonical` turns it into the stored spelling). Only fields that hold
a number are parameters: static fields (`MagicFormula.mf_slips`), sub-models and optional fields
left at `None` are not. The scaling factors of a .tir file are folded into the coefficients when
the file is read (`pendjax.tires.mf_from_tir`), unless the tire keeps them as its `scaling`
(`MagicFormula.from_tir(..., scaling=True)`; an atlas spec does so for an axle whose factors a
sweep names): then each is a parameter, `tires.rear.scaling.LMUY` (dimensionless).

`get_parameter`, `set_parameter` (`eqx.tree_at`; the owner's checks run again on a concrete value,
and a traced value passes through, so a parameter can be a traced leaf of one compiled program)
and `parameter_axis`, the parameter as a `conventions.Axis` named by its path, with the unit, the
long name and the physical range of `pendjax._validate.PHYSICAL_BOUNDS` where its owner records
them (`Vehicle` in `params.VEHICLE_QUANTITIES`, each tire in its `QUANTITIES`). A bad path raises
ValueError naming it and the valid ones.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import numpy as np

from ._validate import PHYSICAL_BOUNDS, is_traced
from .conventions import TIRES, Axis, canonical_path
from .params import VEHICLE_QUANTITIES, Vehicle

_OWNERS = {"vehicle": "vehicle", "front": "front tire", "rear": "rear tire"}
"""First attribute of a path → the words of its long name (others: the attribute itself)."""

canonical = canonical_path
"""The stored spelling of a parameter path (`tires.rear.mu` for `rear.mu`; others unchanged)."""


def _attributes(path: str) -> str:
    """The model's attribute path of a parameter path (`tires.rear.mu` → `rear.mu`)."""
    prefix = TIRES + "."
    return path[len(prefix):] if path.startswith(prefix) else path


def _is_number(value) -> bool:
    if isinstance(value, bool) or value is None:
        return False
    if isinstance(value, (float, int)):
        return isinstance(value, float)
    dtype = getattr(value, "dtype", None)
    return dtype is not None and np.issubdtype(np.dtype(dtype), np.floating)


def path_name(keypath) -> str:
    """The dotted name ("tires.rear.mu") of a `jax.tree_util` key path: attribute names, dict
    keys and sequence indices joined by ".", a tire field under `tires` (`canonical`; the names
    `parameter_paths` and `sensitivity_table` use)."""
    parts = []
    for k in keypath:
        for attr in ("name", "key", "idx"):
            if hasattr(k, attr):
                parts.append(str(getattr(k, attr)))
                break
        else:
            parts.append(str(k))
    return canonical(".".join(parts))


def parameter_paths(model) -> tuple[str, ...]:
    """Every parameter path of `model` (its floating leaves, in field order)."""
    leaves, _ = jax.tree_util.tree_flatten_with_path(model)
    return tuple(path_name(p) for p, value in leaves if _is_number(value))


def _resolve(model, path: str):
    """(owner module, field name) of `path` in `model`; ValueError naming the valid paths."""
    if not isinstance(path, str) or not path:
        raise TypeError("a parameter path must be a non-empty string like 'tires.rear.mu', got "
                        f"{path!r}")
    *head, name = _attributes(path).split(".")
    owner = model
    for part in head:
        owner = getattr(owner, part, None) if isinstance(owner, eqx.Module) else None
    valid = parameter_paths(model)
    if canonical(path) not in valid:
        hint = ""
        if isinstance(owner, eqx.Module) and getattr(owner, name, 0) is None:
            hint = f" ({path} is None in this model: set it where the tire is made)"
        raise ValueError(f"unknown model parameter {path!r}{hint}; the parameters of this "
                         f"{type(model).__name__} are: {', '.join(valid)}")
    return owner, name


def get_parameter(model, path: str):
    """The value of the parameter `path` of `model` (as stored: a float or an array)."""
    owner, name = _resolve(model, path)
    return getattr(owner, name)


def set_parameter(model, path: str, value):
    """`model` with the parameter `path` replaced by `value` (a number or array, traced or not).

    A concrete value is checked by its owner as at construction (ValueError naming the field and
    the value, e.g. `Fiala.mu must be > 0, got -1.0`); a traced one is not (checks skip tracers).
    """
    _, name = _resolve(model, path)
    new = eqx.tree_at(lambda m: getattr(_owner_of(m, path), name), model, value)
    owner = _owner_of(new, path)
    check = getattr(type(owner), "__check_init__", None)
    if check is not None and not is_traced(value):
        check(owner)
    return new


def set_parameters(model, values: dict):
    """`model` with each parameter of `values` replaced (`set_parameter`): {path: value}, or
    {(path, path, ...): value} for parameters tied to one value (both axles' μ on one road)."""
    for key, value in values.items():
        for path in _tied(key):
            model = set_parameter(model, path, value)
    return model


def _tied(key) -> tuple:
    """The paths of a key of `set_parameters` or `parameter_box`: a path or a tuple of them."""
    return key if isinstance(key, tuple) and key else (key,)


def _owner_of(model, path: str):
    obj = model
    for part in _attributes(path).split(".")[:-1]:
        obj = getattr(obj, part)
    return obj


def _quantities(owner) -> dict:
    """Field → `PHYSICAL_BOUNDS` quantity of a parameter's owner (empty where none recorded)."""
    if isinstance(owner, Vehicle):
        return VEHICLE_QUANTITIES
    return dict(getattr(type(owner), "QUANTITIES", {}))


def parameter_axis(model, path: str) -> Axis:
    """The parameter `path` of `model` as an `Axis`: `name` the path (`canonical`), the
    quantity's `symbol`, `units` and physical range (`PHYSICAL_BOUNDS`), and `long_name` "<owner>: <quantity>
    (<field>)", e.g. `rear tire: friction coefficient (mu)` (the owner's `LONG_NAMES` entry
    for the quantity where it has one: `rear tire scaling: scale of the F_y peak friction
    (LMUY)`). Where the owner records no
    quantity for the field, the symbol is the field's name, the units are "unknown" and the
    range is unbounded."""
    owner, name = _resolve(model, path)
    head = _attributes(path).split(".")
    where = " ".join([_OWNERS.get(head[0], head[0])] + head[1:-1])
    quantity = _quantities(owner).get(name)
    path = canonical(path)
    if quantity is None:
        return Axis(path, name, "unknown", f"{where}: {type(owner).__name__}.{name}")
    bound = PHYSICAL_BOUNDS[quantity]
    long_name = getattr(type(owner), "LONG_NAMES", {}).get(name, bound.long_name)
    return Axis(path, bound.symbol, bound.units, f"{where}: {long_name} ({name})",
                bound.lo, bound.hi, bound.closed)


def parameter_box(model, over: dict) -> dict:
    """`over` ({path: (lo, hi)}, a key may be a tuple of paths tied to one value) checked: known
    paths, finite lo ≤ hi inside each parameter's physical range; returns {key: (lo, hi)} as
    floats, each path `canonical`. ValueError naming the key and the value."""
    if not isinstance(over, dict) or not over:
        raise ValueError(f"over must be a non-empty dict {{path: (lo, hi)}}, got {over!r}")
    out = {}
    for key, bounds in over.items():
        try:
            lo, hi = (float(b) for b in bounds)
        except (TypeError, ValueError):
            raise ValueError(f"over[{key!r}] must be a pair (lo, hi) of numbers, got {bounds!r}") from None
        if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
            raise ValueError(f"over[{key!r}] must be finite numbers with lo <= hi, got {bounds!r}")
        for path in _tied(key):
            axis = parameter_axis(model, path)
            for v in (lo, hi):
                if not axis.contains(v):
                    raise ValueError(f"over[{key!r}] = {bounds!r}: {v!r} is outside the physical "
                                     f"range of {axis.long_name}, {axis.allowed}")
        tied = tuple(canonical(p) for p in _tied(key))
        out[tied if isinstance(key, tuple) else tied[0]] = (lo, hi)
    return out

