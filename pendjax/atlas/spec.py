"""The sweep specification of an atlas: a TOML file read into a validated, immutable `AtlasSpec`.

One file describes one atlas: the vehicle and its tires, the (β_r, r) grid, the numeric options and
one or more named sweeps (`[sweep.<name>]` tables), each an outer product of the five condition axes
(δ, v_x, s_f, s_r, ΔF; SI units, docs/model.md §3) that becomes one HDF5 group. The format is
documented with an example in `docs/atlas-format.md`; every error names the key, the value and what
is allowed.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import pathlib
import re
from types import MappingProxyType
from typing import Any
from collections.abc import Mapping

import numpy as np

from .. import budget
from .. import conventions as cv
from .. import presets
from ..grid import StateGrid
from ..options import RegionOptions
from ..parampath import canonical
from . import derivatives, paxes, refinement
from . import spec_values as sv
from .errors import SpecError
from .refinement import Refinement
from .spec_values import read_text, read_toml

AXES = cv.CONDITION_NAMES
"""The condition axes, in the order of the stored dimensions."""

TIRE_MODELS = MappingProxyType({"linear": "Linear", "magic": "MagicFormula", "fiala": "Fiala",
                                "hybrid": "HybridLuGre"})
"""Spec name of a tire model → class name in `pendjax.tires`."""

PRESETS = MappingProxyType({"ford_explorer": presets.ford_explorer,
                            "ford_explorer_paper": presets.ford_explorer_paper,
                            "ford_explorer_paper_load_dependent":
                                presets.ford_explorer_paper_load_dependent,
                            "commonroad": presets.commonroad})
"""Spec name of a vehicle preset → the function of `pendjax.presets` returning its `RearSlipModel`
(called with the [vehicle] table's other keys as keyword arguments). Every name a spec accepts is
a key here; a test builds each one."""

VEHICLE_FIELDS = ("m", "Iz", "lf", "lr", "h", "T", "Rw", "Iw")
VEHICLE_REQUIRED = ("m", "Iz", "lf", "lr")
DTYPES = ("float64", "float32")
METHODS = ("refine", "grid", "both")
"""Region methods an atlas can use (all give labels; "separatrix" alone gives none)."""

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


# -- axes ------------------------------------------------------------------------------------------

MAX_NUM = 10**6
"""The most values of one axis (a range's `num`), so reading a spec never allocates much; the
build's size is checked against `pendjax.budget` (`AtlasSpec.estimate`)."""


def axis_values(value, key: str, *, min_num: int = 1) -> np.ndarray:
    """A 1-D float64 array from a number, a list of numbers or a `{start, stop, num}` table.

    The values must be strictly increasing, at most `MAX_NUM` of them; `key` names the value in
    error messages.
    """
    if isinstance(value, dict):
        sv.known(value, key, ("start", "stop", "num"))
        for part in ("start", "stop", "num"):
            if part not in value:
                raise SpecError(f"{key}: a range table needs start, stop and num; {part!r} is missing")
        start, stop = sv.number(value["start"], f"{key}.start"), sv.number(value["stop"], f"{key}.stop")
        num = sv.integer(value["num"], f"{key}.num", min_num, MAX_NUM)
        if num == 1 and start != stop:
            raise SpecError(f"{key}: num = 1 needs start == stop, got start = {start!r}, stop = {stop!r}")
        if num > 1 and not stop > start:
            raise SpecError(f"{key}: axis must be strictly increasing: stop ({stop!r}) must be > "
                            f"start ({start!r})")
        values = np.linspace(start, stop, num)
    elif isinstance(value, list):
        if not value:
            raise SpecError(f"{key}: axis is empty; give at least {min_num} value(s)")
        values = np.array([sv.number(v, f"{key}[{i}]") for i, v in enumerate(value)])
        if values.size < min_num:
            raise SpecError(f"{key}: needs at least {min_num} values, got {values.size}")
        steps = np.diff(values)
        if np.any(steps <= 0):
            i = int(np.argmax(steps <= 0)) + 1
            raise SpecError(f"{key}: axis must be strictly increasing, got {value!r} "
                            f"(value {value[i]!r} at position {i} follows {value[i - 1]!r})")
    else:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SpecError(f"{key}: expected a number, a list of numbers or a {{start, stop, num}} "
                            f"table, got {sv.show(value)}")
        values = np.array([sv.number(value, key)])
    return values


def condition_values(axis: str, value, key: str) -> np.ndarray:
    """`axis_values` plus the physical range of condition axis `axis`."""
    values = axis_values(value, key)
    bad = ~cv.AXES[axis].contains(values)
    if np.any(bad):
        raise SpecError(f"{key}: must be {cv.AXES[axis].allowed}, got {float(values[bad][0])!r}")
    return values


@dataclasses.dataclass(frozen=True, eq=False)
class Sweep:
    """One named sweep: an outer product of the condition axes, stored as one HDF5 group.

    - `name`: the `[sweep.<name>]` table name (and the group name).
    - `values`: axis name → 1-D float64 array, for all five axes and every parameter axis (a
      tied axis holds its leader's).
    - `ties`: follower → leader, for axes given as the name of another axis (`slip_r = "slip_f"`,
      `"tires.front.mu" = "tires.rear.mu"`).
    - `description`: free text.
    - `refine`: the sweep's adaptive refinement (`pendjax.atlas.refinement.Refinement`, its
      `[sweep.<name>.refine]` table; None: the grid is the spec's); `values` are then round 0's.
    - `paths`: the parameter axes (canonical paths, spec order; `pendjax.atlas.paxes`).
    - `sensitivity`: the model parameter paths of its sensitivity datasets (the
      `[sweep.<name>.sensitivity]` table, `pendjax.atlas.derivatives`; (): none).
    """

    name: str
    values: Mapping[str, np.ndarray]
    ties: Mapping[str, str]
    description: str = ""
    refine: Refinement | None = None
    paths: tuple[str, ...] = ()
    sensitivity: tuple[str, ...] = ()

    @property
    def dims(self) -> tuple[str, ...]:
        """The stored dimensions: the parameter axes, then the five condition axes, less the tied
        followers."""
        return tuple(a for a in (*self.paths, *AXES) if a not in self.ties)

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(self.values[d].size for d in self.dims)

    @property
    def size(self) -> int:
        return math.prod(self.shape)

    @property
    def most(self) -> int:
        """The most conditions the sweep can have: its size once a refinement has spent every
        axis's `max_nodes`."""
        if self.refine is None:
            return self.size
        grow = dict(self.refine.max_nodes)
        return math.prod(n + grow.get(d, 0) for d, n in zip(self.dims, self.shape))

    @property
    def varying(self) -> tuple[str, ...]:
        """Dimensions with more than one value."""
        return tuple(d for d in self.dims if self.values[d].size > 1)

    def conditions(self, flat_index=None) -> dict[str, np.ndarray]:
        """Axis name → condition values at the flat (C-order over `dims`) indices (default: all)."""
        flat = np.arange(self.size) if flat_index is None else np.asarray(flat_index)
        idx = np.unravel_index(flat, self.shape)
        out = {d: self.values[d][i] for d, i in zip(self.dims, idx)}
        for follower, leader in self.ties.items():
            out[follower] = out[leader]
        return {a: out[a] for a in AXES}

    def parameters(self, flat_index) -> dict[str, np.ndarray]:
        """Parameter path → its values at the flat indices (tied paths included; {} without
        parameter axes)."""
        idx = np.unravel_index(np.asarray(flat_index), self.shape)
        out = {d: self.values[d][i] for d, i in zip(self.dims, idx) if d in self.paths}
        return {p: out[self.ties.get(p, p)] for p in self.paths}


def _sweep(name: str, table, nominal: Mapping[str, float]) -> Sweep:
    key = f"sweep.{name}"
    if not _NAME.match(name):
        raise SpecError(f"{key}: a sweep name must be letters, digits and '_' (not starting with a "
                        f"digit), got {name!r}")
    table = sv.table(table, key)
    params = paxes.parameter_entries(table, key, AXES + ("description", "refine", derivatives.KEY))
    values, ties = paxes.parameter_values(params, key, axis_values)
    for axis in AXES:
        raw = table.get(axis, nominal[axis])
        if isinstance(raw, str):
            ties[axis] = raw
        else:
            values[axis] = condition_values(axis, raw, f"{key}.{axis}")
    tieable = AXES[1:]
    for follower, leader in [(f, lead) for f, lead in ties.items() if f not in params]:
        where = f"{key}.{follower}"
        if follower not in tieable or leader not in tieable:
            raise SpecError(f"{where}: an axis may be tied (given as the name of another axis) only "
                            f"among {', '.join(tieable)}, got {follower} = {leader!r}")
        if leader == follower or leader in ties:
            raise SpecError(f"{where}: must name an axis of this sweep given by values, got {leader!r}")
        values[follower] = values[leader]
        bad = ~cv.AXES[follower].contains(values[follower])
        if np.any(bad):
            raise SpecError(f"{where}: tied to {leader}, so {leader}'s values must also be "
                            f"{cv.AXES[follower].allowed} ({follower}), got "
                            f"{float(values[follower][bad][0])!r}")
    values = {a: values[a] for a in (*params, *AXES)}
    refine = None
    if "refine" in table and params:
        raise SpecError(f"{key}.refine: an adaptive sweep cannot have parameter axes "
                        f"({', '.join(params)}) yet; refine a sweep of conditions only")
    if "refine" in table:
        varying = tuple(a for a in AXES if a not in ties and values[a].size > 1)
        refine = refinement.parse(table["refine"], f"{key}.refine", varying, ties)
    return Sweep(name=name, values=MappingProxyType(values), ties=MappingProxyType(ties),
                 description=sv.text(table.get("description", ""), f"{key}.description"),
                 refine=refine, paths=tuple(params),
                 sensitivity=derivatives.parse(table[derivatives.KEY], f"{key}.{derivatives.KEY}")
                 if derivatives.KEY in table else ())


# -- the spec --------------------------------------------------------------------------------------


DEFAULT_GRID = StateGrid((*cv.DEFAULT_WINDOW[0], 64), (*cv.DEFAULT_WINDOW[1], 64))
"""The atlas grid when the spec has no [grid]: 64 × 64 over the default window."""


@dataclasses.dataclass(frozen=True, eq=False)
class Numerics:
    """Numeric options of the build.

    - `dtype`: "float64" or "float32": the stored data, and the equilibria and certificates.
    - `chunk`: conditions per work unit (the unit of resume and of distribution).
    - `critical`: also compute δ_c(v_x, s_f, s_r, ΔF) on both sides.
    - `region`: the `RegionOptions` of every condition: the spec's [grid], and from [numerics]
      `method` ("refine", the default, "grid" or "both"), `fast` (precision "float32"; absent:
      the default "mixed"), `step` (`prepare.dt`, s) and `horizon` (`prepare.horizon`)
      ((k, t_min, t_max): each condition integrates for clip(k/λ_slow, t_min, t_max) s).
    """

    dtype: str = "float64"
    chunk: int = 16
    critical: bool = True
    region: RegionOptions = RegionOptions(grid=DEFAULT_GRID)


TIR_SIDES = ("left", "right", "symmetric")
"""`side` of a `[tires.<axle>] tir = ...` table (`MagicFormula.from_tir`)."""


@dataclasses.dataclass(frozen=True)
class TireFile:
    """A .tir file a spec names: `name` as written in the spec (relative to the spec's folder),
    its decoded `text` and the SHA-256 of its bytes."""

    name: str
    text: str
    sha256: str


@dataclasses.dataclass(frozen=True, eq=False)
class AtlasSpec:
    """A validated atlas specification (see the module docstring and docs/atlas-format.md).

    `text` is the TOML source, stored verbatim in the atlas; `vehicle` and `tires` are the raw
    (checked) tables, turned into a model by `model()`; `tire_files` the .tir files the tire
    tables name (read once, so a build never reads them again).
    """

    text: str
    title: str
    description: str
    vehicle: Mapping[str, Any]
    tires: Mapping[str, Mapping[str, Any]]
    grid: StateGrid
    numerics: Numerics
    nominal: Mapping[str, float]
    sweeps: tuple[Sweep, ...]
    source: str = "<string>"
    tire_files: Mapping[str, TireFile] = dataclasses.field(default_factory=lambda: MappingProxyType({}))

    @property
    def sha256(self) -> str:
        """Identity of the spec: the SHA-256 of its text and of every .tir file it names."""
        h = hashlib.sha256(self.text.encode())
        for name in sorted(self.tire_files):
            h.update(f"\0{name}\0{self.tire_files[name].sha256}".encode())
        return h.hexdigest()

    def bundle(self) -> str:
        """The spec with its .tir files as one JSON text (what a worker process parses)."""
        files = {k: f.text for k, f in self.tire_files.items()}
        return json.dumps({"text": self.text, "source": self.source, "tire_files": files})

    @property
    def size(self) -> int:
        """Number of conditions over all sweeps."""
        return sum(s.size for s in self.sweeps)

    def estimate(self) -> budget.Estimate:
        """The build's `budget.Estimate`: its peak memory in one process (a chunk's stable
        regions and the bookkeeping of every condition) and its grid-point integrations, from
        the spec alone (`budget.atlas_estimate`; `budget.check` refuses it above the limits), an
        adaptive sweep counted at its most (`Sweep.most`)."""
        return budget.atlas_estimate(f"atlas spec {self.source}",
                                     sum(s.most for s in self.sweeps), self.numerics.chunk,
                                     self.numerics.region)

    def sweep(self, name: str) -> Sweep:
        for s in self.sweeps:
            if s.name == name:
                return s
        raise SpecError(f"no sweep {name!r}; this spec has {', '.join(s.name for s in self.sweeps)}")

    def model(self):
        """The `RearSlipModel` the spec describes (preset and/or explicit vehicle, tires); a .tir
        tire keeps its scaling factors as parameters (`MagicFormula.from_tir(..., scaling=True)`)
        where a sweep names one of them (`tires.rear.scaling.LMUY`), else folds them in."""
        named = [canonical(p) for s in self.sweeps for p in (*s.paths, *s.sensitivity)]
        kept = {a for a in ("front", "rear") if any(p.startswith(f"tires.{a}.scaling.") for p in named)}
        return _model(self.vehicle, self.tires, self.tire_files, kept)


def _grid(table) -> StateGrid:
    table = sv.table(table, "grid")
    sv.known(table, "grid", ("beta_r", "r"))
    out = {}
    for axis, default in (("beta_r", DEFAULT_GRID.beta_r), ("r", DEFAULT_GRID.r)):
        raw = table.get(axis)
        if raw is None:
            out[axis] = default
            continue
        key = f"grid.{axis}"
        if not isinstance(raw, dict):
            raise SpecError(f"{key}: expected a {{start, stop, num}} table, got {sv.show(raw)}")
        values = axis_values(raw, key, min_num=2)
        out[axis] = (float(values[0]), float(values[-1]), int(values.size))
    return StateGrid(**out)


NUMERICS_KEYS = ("dtype", "method", "fast", "step", "horizon", "chunk", "critical")
"""The keys of [numerics]."""


def _numerics(table, grid: StateGrid) -> Numerics:
    table = sv.table(table, "numerics")
    sv.known(table, "numerics", NUMERICS_KEYS)
    out, region = {}, {"grid": grid}
    for k, v in table.items():
        key = f"numerics.{k}"
        if k == "dtype":
            out[k] = sv.choice(v, key, DTYPES)
        elif k == "method":
            region["method"] = sv.choice(v, key, METHODS)
        elif k == "fast":
            region["precision"] = "float32" if sv.boolean(v, key) else "float64"
        elif k == "critical":
            out[k] = sv.boolean(v, key)
        elif k == "step":
            region["dt"] = sv.positive(v, key, " s")
        elif k == "horizon":
            region["horizon"] = _horizon(v, key)
        elif k == "chunk":
            out[k] = sv.integer(v, key, 1)
    return Numerics(**out, region=RegionOptions(**region))


def _horizon(value, key: str) -> tuple[float, float, float]:
    table = sv.table(value, key)
    sv.known(table, key, ("k", "t_min", "t_max"))
    for part in ("k", "t_min", "t_max"):
        if part not in table:
            raise SpecError(f"{key}: needs k, t_min and t_max (s); {part!r} is missing")
    k, t0, t1 = (sv.positive(table[p], f"{key}.{p}") for p in ("k", "t_min", "t_max"))
    if t1 < t0:
        raise SpecError(f"{key}: t_max ({t1!r}) must be >= t_min ({t0!r})")
    return (k, t0, t1)


def _nominal(table) -> dict[str, float]:
    table = sv.table(table, "nominal")
    sv.known(table, "nominal", AXES)
    out = dict(cv.NOMINAL)
    for axis, raw in table.items():
        key = f"nominal.{axis}"
        if isinstance(raw, (list, dict)):
            raise SpecError(f"{key}: the nominal point takes one number, got {sv.show(raw)}")
        out[axis] = float(condition_values(axis, raw, key)[0])
    return out


def _tire_class(model: str, key: str):
    from .. import tires

    cls = getattr(tires, TIRE_MODELS[model], None)
    if cls is None:
        raise SpecError(f"{key}.model: tire model {model!r} ({TIRE_MODELS[model]}) is not available "
                        "in this version of pendjax")
    return cls


def _tire_table(raw, key: str) -> dict:
    table = dict(sv.table(raw, key))
    if "tir" in table:
        sv.known(table, key, ("tir", "side", "model"))
        sv.text(table["tir"], f"{key}.tir")
        if table.get("model", "magic") != "magic":
            raise SpecError(f"{key}.model: a .tir file describes a Magic Formula tire: leave "
                            f"'model' out or give 'magic', got {sv.show(table['model'])}")
        if "side" in table:
            sv.choice(table["side"], f"{key}.side", TIR_SIDES)
        return table
    if "model" not in table:
        raise SpecError(f"{key}: a tire table needs 'model', one of {', '.join(map(repr, TIRE_MODELS))}")
    model = sv.choice(table["model"], f"{key}.model", tuple(TIRE_MODELS))
    fields = [f.name for f in dataclasses.fields(_tire_class(model, key))]
    sv.known(table, key, ["model"] + fields)
    for k, v in table.items():
        if k != "model":
            sv.number(v, f"{key}.{k}")
    return table


def _tires(table) -> dict:
    table = sv.table(table, "tires")
    sv.known(table, "tires", ("front", "rear"))
    return {axle: _tire_table(raw, f"tires.{axle}") for axle, raw in table.items()}


def _vehicle(table, tires: Mapping) -> dict:
    table = sv.table(table, "vehicle")
    preset = table.get("preset")
    if preset is None:
        sv.known(table, "vehicle", ("preset",) + VEHICLE_FIELDS)
        for k in VEHICLE_REQUIRED:
            if k not in table:
                raise SpecError(f"vehicle: an explicit vehicle needs {', '.join(VEHICLE_REQUIRED)} "
                                f"(or give 'preset', one of {', '.join(map(repr, PRESETS))}); "
                                f"{k!r} is missing")
        if "front" not in tires:
            raise SpecError("tires.front: an explicit vehicle needs a [tires.front] table "
                            "([tires.rear] defaults to the front tire)")
    else:
        sv.choice(preset, "vehicle.preset", tuple(PRESETS))
    for k, v in table.items():
        if k in VEHICLE_FIELDS:
            sv.number(v, f"vehicle.{k}")
    return table


def _model(vehicle: Mapping, tires: Mapping, tire_files: Mapping, kept=frozenset()):
    """Build the model; constructor errors are re-raised as SpecError naming the spec key."""
    import inspect

    from ..dynamics import RearSlipModel
    from ..params import Vehicle

    table = dict(vehicle)
    fields = {k: float(table.pop(k)) for k in VEHICLE_FIELDS if k in table}
    preset = table.pop("preset", None)
    try:
        if preset is None:
            base = None
            car = Vehicle(**fields)
        else:
            fn = PRESETS[preset]
            params = inspect.signature(fn).parameters
            for k in table:
                if k not in params:
                    raise SpecError(f"unknown key 'vehicle.{k}' for preset {preset!r}; allowed here: "
                                    f"preset, {', '.join([*params, *VEHICLE_FIELDS])}")
            base = fn(**table)
            car = dataclasses.replace(base.vehicle, **fields) if fields else base.vehicle
    except (TypeError, ValueError) as err:
        if isinstance(err, SpecError):
            raise
        raise SpecError(f"vehicle: {err}") from err
    built = {}
    for axle in ("front", "rear"):
        spec = tires.get(axle) or (tires.get("front") if axle == "rear" else None)
        if spec is None:
            built[axle] = getattr(base, axle)
            continue
        key = f"tires.{axle}" if axle in tires else "tires.front"
        try:
            if "tir" in spec:
                from ..tires import MagicFormula, parse_tir

                file = tire_files[spec["tir"]]
                built[axle] = MagicFormula.from_tir(parse_tir(file.text, file.name), spec.get("side"),
                                                    scaling=axle in kept)
            else:
                params = {k: float(v) for k, v in spec.items() if k != "model"}
                built[axle] = _tire_class(spec["model"], key)(**params)
        except (TypeError, ValueError) as err:
            raise SpecError(f"{key}: {err}") from err
    return RearSlipModel(vehicle=car, front=built["front"], rear=built["rear"])


def _read_tire_files(tires: Mapping, source: str, given: Mapping | None) -> dict:
    """The `TireFile` of every `tir = "..."` of the tire tables: from `given` (name → text, a
    bundle's), else read relative to the folder of the spec file `source` (the working folder
    for a spec given as a string)."""
    base = pathlib.Path(source).parent if source != "<string>" else pathlib.Path(".")
    out = {}
    for axle, table in tires.items():
        name = table.get("tir")
        if name is None or name in out:
            continue
        if given is not None:
            if name not in given:
                raise SpecError(f"tires.{axle}.tir: {name!r} is missing from the spec bundle")
            raw = given[name].encode("utf-8")
            text = given[name]
        else:
            path = base / name
            try:
                raw = path.read_bytes()
            except OSError as err:
                raise SpecError(f"tires.{axle}.tir: cannot read {str(path)!r} (relative to the "
                                f"spec's folder): {err.strerror or err}") from None
            from ..tires.tir import decode_tir

            text = decode_tir(raw)
        out[name] = TireFile(name=name, text=text, sha256=hashlib.sha256(raw).hexdigest())
    return out


def spec_from_bundle(bundle: str, *, check_model: bool = False) -> AtlasSpec:
    """The `AtlasSpec` of `AtlasSpec.bundle()`'s text (on a worker process)."""
    data = json.loads(bundle)
    return parse_spec(data["text"], data["source"], check_model=check_model,
                      tire_texts=data["tire_files"])


def parse_spec(text: str, source: str = "<string>", *, check_model: bool = True,
               tire_texts: Mapping[str, str] | None = None) -> AtlasSpec:
    """Parse and validate spec `text` (TOML); `source` names it in messages and locates the .tir
    files its tire tables name (relative to the spec's folder), unless `tire_texts` (name → text)
    gives them.

    With `check_model`, the model is also built (so bad tire or vehicle values fail here) and every
    sweep's load shifts are checked against the vehicle's static axle loads.
    """
    raw = read_toml(text, source)
    sv.known(raw, "", ("title", "description", "vehicle", "tires", "grid", "numerics", "nominal",
                     "sweep"))
    if "vehicle" not in raw:
        raise SpecError(f"{source}: missing [vehicle] table (give preset = "
                        f"{' or '.join(map(repr, PRESETS))}, or m, Iz, lf, lr)")
    sweeps_raw = sv.table(raw.get("sweep", {}), "sweep")
    if not sweeps_raw:
        raise SpecError(f"{source}: no sweeps; add at least one [sweep.<name>] table")
    tires = _tires(raw.get("tires", {}))
    nominal = _nominal(raw.get("nominal", {}))
    grid = _grid(raw.get("grid", {}))
    spec = AtlasSpec(
        text=text,
        title=sv.text(raw.get("title", ""), "title"),
        description=sv.text(raw.get("description", ""), "description"),
        vehicle=MappingProxyType(_vehicle(raw["vehicle"], tires)),
        tires=MappingProxyType(tires),
        grid=grid,
        numerics=_numerics(raw.get("numerics", {}), grid),
        nominal=MappingProxyType(nominal),
        sweeps=tuple(_sweep(name, t, nominal) for name, t in sweeps_raw.items()),
        source=source,
        tire_files=MappingProxyType(_read_tire_files(tires, source, tire_texts)),
    )
    if check_model:
        model = spec.model()
        for s in spec.sweeps:
            paxes.check_load_shift(model, s)
            paxes.check_parameters(model, s)
            if s.sensitivity:
                derivatives.check(model, f"sweep.{s.name}.{derivatives.KEY}", s.sensitivity,
                                  spec.numerics.region.method)
    return spec


def load_spec(path, *, check_model: bool = True) -> AtlasSpec:
    """Read and validate the spec file at `path` (UTF-8 TOML; see `parse_spec`)."""
    return parse_spec(read_text(path), str(path), check_model=check_model)
