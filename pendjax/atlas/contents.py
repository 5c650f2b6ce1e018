"""What an atlas holds, from Python: its sweeps, each sweep's condition axes, and the whole file as
xarray objects (`Atlas.sweeps` / `conditions` / `to_xarray` and their `Lookup` twins).

numpy only (xarray is imported by `to_xarray` alone, and is optional: see `pendjax._xarray`).

    atlas = pj.Atlas.open("atlas/paper.h5")       # or pendjax.lookup.Lookup.open(...)
    atlas.sweeps                  # {'delta': ('delta',), 'vx': ('vx',), 'slip': ('slip_f',), ...}
    atlas.conditions("vx")        # axis → AxisValues (values, units, tie) of every condition axis
    atlas.conditions("vx")["vx"].values               # the 16 speeds, m/s
    atlas.to_xarray("vx")         # one sweep: xarray.Dataset; to_xarray(): xarray.DataTree
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

import numpy as np

from .. import _xarray
from .. import conventions as cv
from ..conventions import EquilibriumKind, Label
from . import choice, store


def _unit(units: str) -> str:
    return "" if units == "1" else f" {units}"


@dataclasses.dataclass(frozen=True, eq=False)
class AxisValues:
    """The values of one condition axis in a sweep: `values` (1-D numpy array, SI units), `units`,
    `long_name`, and `tied_to` (the axis it equals, for a tied axis such as `slip_r = "slip_f"`;
    its values are then the leader's). `np.asarray(axis)` and `len(axis)` work."""

    name: str
    values: np.ndarray
    units: str
    long_name: str
    tied_to: str | None = None

    def __array__(self, dtype=None, copy=None):
        return np.asarray(self.values, dtype=dtype)

    def __len__(self) -> int:
        return int(self.values.size)

    @property
    def fixed(self) -> bool:
        """True where the sweep holds the axis at one value."""
        return self.values.size == 1

    def __repr__(self) -> str:
        if self.tied_to is not None:
            return f"{self.name} = {self.tied_to} (tied)"
        if self.fixed:
            return f"{self.name} = {float(self.values[0]):.6g}{_unit(self.units)}"
        return (f"{self.name}: {self.values.size} values {float(self.values[0]):.6g}…"
                f"{float(self.values[-1]):.6g}{_unit(self.units)}")


class Conditions(Mapping):
    """Condition axis → `AxisValues` of one sweep, for every axis of `CONDITION_NAMES` (in that
    order): the varying ones (`varying`), those held fixed (`fixed`: axis → value) and the tied
    ones. `size` is the number of conditions of the sweep."""

    def __init__(self, sweep: str, axes: dict[str, AxisValues]):
        self.sweep, self._axes = sweep, dict(axes)

    def __getitem__(self, name: str) -> AxisValues:
        try:
            return self._axes[name]
        except KeyError:
            raise KeyError(f"{name!r} is not a condition axis; the axes are "
                           f"{', '.join(self._axes)}") from None

    def __iter__(self):
        return iter(self._axes)

    def __len__(self) -> int:
        return len(self._axes)

    @property
    def varying(self) -> tuple[str, ...]:
        """The axes with several values that are not tied to another (those a query must give)."""
        return tuple(k for k, a in self._axes.items() if a.tied_to is None and not a.fixed)

    @property
    def fixed(self) -> dict[str, float]:
        """Axis → value of the axes the sweep holds fixed."""
        return {k: float(a.values[0]) for k, a in self._axes.items()
                if a.tied_to is None and a.fixed}

    @property
    def size(self) -> int:
        return int(np.prod([len(self._axes[k]) for k in self.varying], dtype=np.int64))

    def __repr__(self) -> str:
        width = max(map(len, self._axes))
        lines = [f"Conditions of sweep {self.sweep!r}: {self.size} conditions, varying "
                 f"{', '.join(self.varying) or 'none'}"]
        for name, a in self._axes.items():
            if a.tied_to is not None:
                text = f"= {a.tied_to} (tied)"
            elif a.fixed:
                text = f"= {float(a.values[0]):.6g}{_unit(a.units)}"
            else:
                text = (f"  {a.values.size} values {float(a.values[0]):.6g}…"
                        f"{float(a.values[-1]):.6g}{_unit(a.units)}")
            lines.append(f"  {name:<{width}} {text}")
        return "\n".join(lines)


def sweeps(metas) -> dict[str, tuple[str, ...]]:
    """Sweep name → its varying condition axes (the `SweepMeta`s of an `Atlas` or a `Lookup`)."""
    return {m.name: tuple(m.varying) for m in metas}


def conditions(meta) -> Conditions:
    """The `Conditions` of a sweep from its `pendjax.atlas.layout.SweepMeta`."""
    values = dict(zip(meta.varying, (np.asarray(a, np.float64) for a in meta.axes)))
    values.update({k: np.array([v], np.float64) for k, v in meta.fixed})
    ties = dict(meta.ties)
    axes = {}
    for axis in cv.CONDITION_AXES:
        lead = ties.get(axis.name)
        axes[axis.name] = AxisValues(axis.name, values[lead or axis.name], axis.units,
                                     axis.long_name, lead)
    return Conditions(meta.name, axes)


def pick(metas, group: str) -> object:
    """The `SweepMeta` named `group` (a `ValueError` naming the sweeps otherwise)."""
    by_name = {m.name: m for m in metas}
    choice.check_group(by_name, group)
    return by_name[group]


class SweepContents:
    """What `Lookup` and `Atlas` say of their sweeps: `sweeps`, `conditions(group)` and
    `to_xarray`. A subclass has `path`, `groups` and `_sweep_metas()` (its `SweepMeta`s)."""

    @property
    def sweeps(self) -> dict[str, tuple[str, ...]]:
        """Sweep name → its varying condition axes (those a query of that sweep must give)."""
        return sweeps(self._sweep_metas())

    def conditions(self, group: str) -> Conditions:
        """The condition axes of sweep `group`: axis → `AxisValues` (values in SI units, units,
        the axis it is tied to), every axis of `pendjax.conventions.CONDITION_NAMES`; its
        `varying` and `fixed` say which the sweep varies and holds."""
        return conditions(pick(self._sweep_metas(), group))

    def __repr__(self) -> str:
        """The file, its sweeps (name, conditions, the axes each varies or ties) and the grid."""
        metas = list(self._sweep_metas())
        source = repr(str(self.path)) if self.path else "no file"
        grid = f" on a {len(metas[0].beta_r)} × {metas[0].n_r} (β_r × r) grid" if metas else ""
        default = f", default sweep {self.group!r}" if self.group else ""
        lines = [f"{type(self).__name__} of {source}: {len(metas)} sweep(s){grid}{default}"]
        width = max((len(m.name) for m in metas), default=0)
        for m in metas:
            axes = [f"{d} {len(a)} values {a[0]:.6g}…{a[-1]:.6g}{_unit(m.unit(d))}"
                    for d, a in zip(m.varying, m.axes)]
            axes += [f"{follower} = {lead} (tied)" for follower, lead in m.ties]
            size = int(np.prod([len(a) for a in m.axes], dtype=np.int64))
            lines.append(f"  {m.name:<{width}}  {size} condition(s): {', '.join(axes) or 'fixed'}")
        return "\n".join(lines)

    def to_xarray(self, group: str | None = None, *, decode: bool = True):
        """Sweep `group` of the file as an `xarray.Dataset` (dims: the condition axes, `beta_r`,
        `r`, ...; units and long names; `label` per grid point), or every sweep as an
        `xarray.DataTree`; read from `path`, into memory. `decode`: labels and kinds by name
        (default) or as integer codes with CF flags. Needs xarray; see `sweep_dataset`."""
        return to_xarray(self.path, self.groups, group, decode)


# -- xarray ----------------------------------------------------------------------------------------

SKIPPED = ("done", "critical_done")
"""Variables of the file `to_xarray` leaves out: the build's resume masks (all 1 in a complete
atlas, the only kind `Atlas` and `Lookup` open)."""


def _attrs(name: str, sweep=None) -> dict:
    """`units` and `long_name` of an axis: a condition or state axis's own, a parameter axis's
    as `sweep` stores them."""
    if name not in cv.AXES:
        return {"units": sweep.units(name), "long_name": sweep.long_name(name)}
    axis = cv.AXES[name]
    return {"units": axis.units, "long_name": axis.long_name}


def sweep_dataset(sweep, decode: bool = True):
    """One sweep (`pendjax.atlas.store.SweepData`) as an `xarray.Dataset`, read into memory.

    Dims and coordinates as in the file (`xarray.open_dataset(path, engine="h5netcdf",
    group=NAME)` shows the same): every parameter axis (a dotted path, `tires.rear.mu`, with the
    units and long name stored), every condition axis (size 1 where the sweep holds it fixed;
    `ds.squeeze()` drops those), a tied axis as a coordinate along its leader, `beta_r`, `r`,
    `slot`, `eig`, `interval` (and, with sensitivity datasets, `wrt` with the coordinates
    `parameter`, `parameter_units`, `parameter_value`: the parameters' paths, units and values);
    every coordinate and variable with `units` and `long_name`. The
    variables are the file's but `done`/`critical_done` (`SKIPPED`), in the current format
    version whatever the file's (`margin_error`, the classifier's error bound per node, NaN for
    a file older than version 5), plus `label`, the `Label` of every grid point; `decode` as in
    `pendjax._xarray`.
    """
    xr = _xarray.require_xarray()
    dims = sweep.dims
    coords = {d: xr.Variable((d,), sweep.axis(d), _attrs(d, sweep)) for d in (*dims, "beta_r", "r")}
    for follower, lead in sweep.ties.items():
        coords[follower] = xr.Variable((lead,), sweep.axis(follower), _attrs(follower, sweep))
    slots = sweep.axis("slot").size
    index = {"slot": slots, "eig": 2, "interval": sweep.intervals, "side": store.SIDE_COUNT}
    for name, n in index.items():
        coords[name] = xr.Variable((name,), np.arange(n, dtype="i4"),
                                   {"units": "1", "long_name": store.INDEX_AXES[name]})
    record = sweep.sensitivity
    if record:
        coords[store.WRT] = xr.Variable((store.WRT,), np.arange(len(record), dtype="i4"),
                                        {"units": "1", "long_name": store.WRT_LONG_NAME})
        for key, long_name in (("path", "parameter path (pendjax.parampath)"),
                               ("units", "units of the parameter"),
                               ("value", "value of the parameter in the model")):
            name = "parameter" if key == "path" else f"parameter_{key}"
            coords[name] = xr.Variable((store.WRT,), np.array([p[key] for p in record]),
                                       {"long_name": long_name})
    variables = {}
    for name in sweep.variables:
        if name in SKIPPED:
            continue
        var = store.VARIABLES[name]
        values, attrs = sweep.read(name), {"units": var.units, "long_name": var.long_name}
        if name == "eq_kind":
            values, extra = _xarray.coded(values, EquilibriumKind, decode)
        elif name in _xarray.MASKS:
            values, extra = _xarray.mask(values, decode)
        else:
            extra = var.flag_attributes(slots) if var.flags is not None else {}
        variables[name] = xr.Variable(var.dimensions(dims), values, {**attrs, **extra})
    if "margin_error" not in variables:  # a file older than version 5: no stored bound
        var = store.VARIABLES["margin_error"]
        variables["margin_error"] = xr.Variable(
            var.dimensions(dims), np.full(sweep.shape + (sweep.axis("beta_r").size,), np.nan),
            {"units": var.units, "long_name": var.long_name + "; NaN: not stored (format < 5)"})
    label, extra = _xarray.coded(_xarray.grid_labels(sweep.read("labels"), sweep.read("exists")),
                                 Label, decode)
    variables["label"] = xr.Variable((*dims, "beta_r", "r"), label,
                                     {"units": "1", "long_name": _xarray.LABEL_LONG_NAME, **extra})
    attrs = {"sweep": sweep.name, "description": sweep.description, "dims": " ".join(dims),
             "ties": " ".join(f"{f}={lead}" for f, lead in sweep.ties.items())}
    return xr.Dataset(variables, coords=coords, attrs=attrs)


def to_xarray(path, groups, group: str | None = None, decode: bool = True):
    """`Atlas.to_xarray` / `Lookup.to_xarray` of the atlas file at `path` whose sweeps `groups`
    the caller holds: the sweep `group` as an `xarray.Dataset`, or (None) every one of `groups` as
    an `xarray.DataTree` (one child per sweep; the root holds the file's attributes: title, spec,
    model, versions)."""
    if not path:
        raise ValueError("to_xarray needs the atlas file this object was opened from (path is not set)")
    if group is not None and group not in groups:
        raise ValueError(f"no sweep {group!r} in this atlas; it has {', '.join(groups)}")
    xr = _xarray.require_xarray()
    with store.open_atlas(path) as f:
        if group is not None:
            ds = sweep_dataset(f[group], decode)
            ds.attrs["source_file"] = str(path)
            return ds
        root = xr.Dataset(attrs={**f.attrs, "source_file": str(path)})
        nodes = {"/": root, **{name: sweep_dataset(f[name], decode) for name in groups}}
    return xr.DataTree.from_dict(nodes)
