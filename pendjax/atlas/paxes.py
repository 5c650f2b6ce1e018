"""Parameter axes of an atlas sweep: a model parameter (`pendjax.parampath`) swept like a condition.

A `[sweep.<name>]` key that is a parameter path, quoted (`"tires.rear.mu" = [0.6, 0.8, 1.0]`) or
written as TOML's dotted key (`tires.rear.mu = ...`, which TOML reads as nested tables), is a
parameter axis: its values are read as a condition axis's are (a number, a list, a range table)
or it names another parameter axis of the sweep, which ties the two (`"tires.front.mu" =
"tires.rear.mu"`: one road under both axles). The paths are stored in their canonical spelling
(`parampath.canonical`: `tires.rear.mu`, `vehicle.lf`). A parameter axis is a stored dimension
before the condition dimensions, so the conditions of one parameter value are contiguous in the
sweep's C order and the build cuts its chunks inside them (`blocks`): each chunk sets its one
parameter value into the model as a traced leaf, and the whole sweep runs the same programs.
The load shifts of a sweep that varies l_f or l_r are checked against each node's car
(`check_load_shift`).
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from .. import conventions as cv
from ..parampath import canonical, parameter_axis
from .errors import SpecError

RANGE_KEYS = frozenset(("start", "stop", "num"))


def parameter_entries(table: dict, key: str, reserved) -> dict:
    """{canonical path: raw value} of the parameter keys of the sweep table `table` (those not in
    `reserved`): a quoted dotted key, or the nested tables TOML makes of an unquoted one, walked
    down to a value that is not a table or is a range table."""
    out = {}

    def walk(prefix: str, value):
        if isinstance(value, dict) and not RANGE_KEYS & set(value):
            if not value:
                raise SpecError(f"{key}.{prefix}: an empty table is not a parameter axis")
            for k, v in value.items():
                walk(f"{prefix}.{k}", v)
            return
        if "." not in prefix:
            raise SpecError(f"unknown key '{key}.{prefix}'; allowed here: {', '.join(reserved)}, "
                            "or a model parameter path such as \"tires.rear.mu\" or \"vehicle.lf\"")
        path = canonical(prefix)
        if path in out:
            raise SpecError(f"{key}: the parameter {path!r} is given twice")
        out[path] = value
        return

    for k, v in table.items():
        if k not in reserved:
            walk(k, v)
    return out


def check_parameters(model, sweep) -> None:
    """Refuse a parameter axis of `sweep` that `model` does not have, or values outside the
    parameter's physical range (SpecError naming the key, the value and what is allowed)."""
    for path in sweep.paths:
        where = f"sweep.{sweep.name}.{path}"
        try:
            axis = parameter_axis(model, path)
        except ValueError as err:
            raise SpecError(f"{where}: {err}") from None
        values = sweep.values[path]
        bad = ~axis.contains(values)
        if np.any(bad):
            raise SpecError(f"{where}: {axis.long_name} must be {axis.allowed}, got "
                            f"{float(values[bad][0])!r}")


def check_load_shift(model, sweep) -> None:
    """Refuse a load shift that unloads an axle of the car at some parameter node of `sweep`: the
    limits (`conventions.load_shift_limits`) are those of each node's l_f and l_r where the
    sweep varies `vehicle.lf` or `vehicle.lr`, else the model's."""
    dims = [d for d in sweep.dims if d in sweep.paths]
    mesh = dict(zip(dims, (m.ravel() for m in np.meshgrid(*(sweep.values[d] for d in dims),
                                                          indexing="ij"))))
    at = {p: mesh[sweep.ties.get(p, p)] for p in ("vehicle.lf", "vehicle.lr") if p in sweep.paths}
    v = model.vehicle
    lf, lr = np.broadcast_arrays(at.get("vehicle.lf", v.lf), at.get("vehicle.lr", v.lr))
    lo, hi = (np.atleast_1d(np.asarray(b, np.float64)) for b in cv.load_shift_limits(lf, lr))
    shift = sweep.values["load_shift"]
    bad = (shift[None, :] <= lo[:, None]) | (shift[None, :] >= hi[:, None])
    if np.any(bad):
        node, k = (int(i[0]) for i in np.nonzero(bad))
        where = "".join(f" at {p} = {float(np.atleast_1d(v)[node]):.6g} m" for p, v in at.items())
        raise SpecError(f"sweep.{sweep.name}.load_shift: must be "
                        f"{cv.load_shift_allowed(float(lo[node]), float(hi[node]))}{where}, "
                        f"got {float(shift[k])!r}")


def block(sweep, job_dims: tuple[str, ...], job_shape: tuple[int, ...]) -> int:
    """Conditions per parameter value of a job: the product of its condition dimensions (the
    whole job for a sweep without parameter axes)."""
    return math.prod(n for d, n in zip(job_dims, job_shape) if d not in sweep.paths)


def chunk_size(sweep, chunk: int, block_size: int) -> int:
    """The conditions of one chunk of a job: the spec's `chunk`, or fewer where one parameter
    value holds fewer conditions (a chunk never spans two parameter values)."""
    return chunk if not sweep.paths else min(chunk, block_size)


def chunks(n: int, block_size: int, size: int) -> list[np.ndarray]:
    """The flat indices of each chunk of a job of `n` conditions: chunks of `size` inside each
    block of `block_size` (one block: the plain chunking)."""
    out = []
    for start in range(0, n, block_size):
        stop = min(n, start + block_size)
        out.extend(np.arange(s, min(stop, s + size)) for s in range(start, stop, size))
    return out


def chunk_of(index: np.ndarray, block_size: int, size: int) -> np.ndarray:
    """The chunk number (`chunks`' order) holding each flat index."""
    per_block = -(-block_size // size)
    index = np.asarray(index)
    return (index // block_size) * per_block + (index % block_size) // size


def flag(text: str) -> tuple[str, float]:
    """(path, value) of a `--param PATH=X` flag of `pendjax atlas query`."""
    path, sep, value = text.partition("=")
    try:
        number = float(value)
    except ValueError:
        number = math.nan
    if not sep or not path.strip() or not math.isfinite(number):
        raise argparse.ArgumentTypeError(f"expected PATH=X with X a finite number, e.g. "
                                         f"tires.rear.mu=0.8, got {text!r}")
    return path.strip(), number


def parameter_values(params: dict, key: str, axis_values) -> tuple[dict, dict]:
    """(path → values, follower path → leader path) of a sweep's parameter entries `params` (path
    → its TOML value; a string ties the path to another parameter axis of the sweep, whose values
    it then holds); `axis_values(raw, key)` reads one axis. SpecError naming the key for a tie to
    anything but a parameter axis given by values."""
    values, ties = {}, {}
    for path, raw in params.items():
        if isinstance(raw, str):
            ties[path] = canonical(raw)
        else:
            values[path] = axis_values(raw, f"{key}.{path}")
    for follower, leader in ties.items():
        if leader not in values:
            raise SpecError(f"{key}.{follower}: a parameter axis may be tied only to another "
                            f"parameter axis of this sweep given by values, got {leader!r}")
        values[follower] = values[leader]
    return values, ties
