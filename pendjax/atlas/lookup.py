"""Atlas lookups with numpy only, for code that must not depend on JAX (this module never
imports it).

`Lookup.open(path)` reads the stability surfaces of an atlas file into memory; `classify(...)`
labels states (STABLE, UNSTABLE_REGION_EXISTS, NO_STABLE_REGION, UNDECIDED, LIMIT_CYCLE, INVALID;
`Label`) and
gives their signed yaw-rate margin in rad/s; `assess(...)` adds the share of the atlas data behind
each answer that is UNDECIDED. Every answer also says where it was computed: `sweep`,
`condition` (the condition axes at the values used), `clipped` and `nominal` (what was moved onto
the sweep, or taken at the atlas's nominal value); `where()` puts that in words. The algorithm
(interpolation, stable intervals, UNDECIDED data, `exists`, out-of-range choices, the choice of
sweep) is the one of `pendjax.atlas.query.Atlas.classify`, shared through `pendjax.atlas.interp`,
whose docstring states it; both paths give the same answers, bit for bit. A query of
Python numbers takes the scalar path of `pendjax.atlas.scalar` (the same steps on Python tuples,
no numpy arrays), which costs microseconds.

    from pendjax.atlas.lookup import Lookup, Label     # or pendjax.lookup, the same names
    atlas = Lookup.open("atlas/paper.h5")
    label, margin = atlas.classify(0.02, 0.1, vx=30.0)   # the "vx" sweep: others nominal
    label is Label.STABLE
"""

from __future__ import annotations

import concurrent.futures
import tomllib

import numpy as np

from ..conventions import CONDITION_NAMES, Label
from . import choice, contents, interp, layout, rule, scalar
from .answers import Assessment, Classification, answered
from .interp import OutOfRange
from .robust import RobustAnswers
from .store import AtlasError, open_atlas

__all__ = ["AtlasError", "Assessment", "Classification", "Label", "Lookup", "OutOfRange",
           "read_sweeps"]

_SCALARS = (float, int)
_PLAIN = frozenset({float, int, type(None)})


def _is_scalar(beta_r, r, values) -> bool:
    """Whether a query (the state, and the condition `values`: None where omitted) is of Python
    numbers only, booleans aside (then it takes the `pendjax.atlas.scalar` path; anything else is
    checked by `interp.check_arguments`). Exact float/int types are recognised by one set test."""
    if beta_r is None or r is None:
        return False
    if {type(beta_r), type(r), *map(type, values)} <= _PLAIN:
        return True
    given = (v for v in values if v is not None)
    return all(isinstance(v, _SCALARS) and not isinstance(v, bool) for v in (beta_r, r, *given))


def read_sweeps(path, group: str | None = None) -> dict[str, tuple[layout.SweepMeta, layout.Data]]:
    """Sweep name → (meta, numpy data) of an atlas file (all sweeps, or only `group`).

    Raises `AtlasError` for a missing, foreign, damaged or incomplete file or an unknown group.
    """
    with open_atlas(path) as f:
        names = f.sweeps if group is None else (f[group].name,)
        nominal = _nominal(f.spec_text)
        return {name: layout.load(f[name], nominal) for name in names}


def _nominal(spec_text: str) -> dict[str, float]:
    """Axis → value of the `[nominal]` table of an atlas's spec (the spec parser checked it when
    the atlas was built; anything else is left to `pendjax.conventions.NOMINAL`)."""
    try:
        table = tomllib.loads(spec_text).get("nominal", {})
    except tomllib.TOMLDecodeError:
        return {}
    return {k: float(v) for k, v in table.items()
            if k in CONDITION_NAMES and type(v) in (int, float)} if isinstance(table, dict) else {}


class Lookup(contents.SweepContents, RobustAnswers):
    """The stability surfaces of an atlas file, in memory, classified with numpy.

    **Arguments:**
    - `sweeps`: name → (meta, data), as `read_sweeps` returns; use `Lookup.open(path)`.
    - `group`: the default sweep of `classify` (None: chosen per call, see `classify`).
    """

    def __init__(self, sweeps: dict, group: str | None = None, path=None):
        self.path = path
        self.metas = {k: m for k, (m, _) in sweeps.items()}
        self._data = {k: d for k, (_, d) in sweeps.items()}
        self._scalar: dict[str, scalar.ScalarSweep] = {}
        self._order = sorted(self.metas, key=lambda k: len(self.metas[k].varying))
        self.group = group

    @classmethod
    def open(cls, path, group: str | None = None) -> Lookup:
        """Read an atlas file (every sweep, or only `group`, which is then the default)."""
        return cls(read_sweeps(path, group), group=group, path=path)

    @property
    def groups(self) -> tuple[str, ...]:
        return tuple(self.metas)

    def classify(self, beta_r, r, *, delta=None, vx=None, slip_f=None, slip_r=None, load_shift=None,
                 params: dict | None = None, group: str | None = None,
                 out_of_range: str = "error") -> Classification:
        """Label and signed margin of states (β_r rad, r rad/s) at conditions (SI units).

        **Arguments:**
        - `beta_r`, `r`, and the condition axes `delta` (rad), `vx` (m/s), `slip_f`, `slip_r`,
          `load_shift` (fractions): arrays that broadcast together. An omitted axis takes the
          sweep's value where the sweep holds it fixed (or tied to another axis).
        - `params`: {parameter path: value(s)} for an atlas with parameter axes
          (`pendjax.atlas.paxes`), e.g. `{"tires.rear.mu": 0.8}` (the path as stored, or the
          model's attribute path `"rear.mu"`); a parameter axis that a sweep varies must be
          given (it has no nominal value), one it holds fixed may be omitted.
        - `group`: the sweep to use; default the one given to `open`, else chosen by coverage
          (`pendjax.atlas.choice.choose`): the first sweep (fewest varying axes first, then file
          order) that holds every query, an omitted axis that it varies taken at the atlas's
          nominal value; where none holds them all, an `OutOfRange` naming every sweep and why
          (with "error"), else the one holding most.
        - `out_of_range`: "error" (raise `OutOfRange`), "clip" or "nan"; see `pendjax.atlas.interp`.

        **Returns:** `Classification(label, margin)`: int8 codes of `Label` and float64 margins in
        rad/s (> 0 inside; −inf where no column is stable; NaN where UNDECIDED or INVALID); a
        `Label` and a float for a query of Python scalars; with `sweep`, `condition`, `clipped`,
        `moved` and `nominal`, where it was computed (`pendjax.atlas.answers._Answered`).
        """
        label, margin, _, error, confident, where = self._answer(
            beta_r, r, (delta, vx, slip_f, slip_r, load_shift), group, out_of_range, params)
        return answered(Classification(label, margin), where, error, confident)

    def assess(self, beta_r, r, *, delta=None, vx=None, slip_f=None, slip_r=None, load_shift=None,
               params: dict | None = None, group: str | None = None,
               out_of_range: str = "error") -> Assessment:
        """`classify`, and the share (0..1) of the query's atlas column left UNDECIDED.

        **Returns:** `Assessment(label, margin, undecided)` (`undecided`: float64, NaN where
        INVALID; a float for a query of Python scalars).
        """
        *answer, error, confident, where = self._answer(
            beta_r, r, (delta, vx, slip_f, slip_r, load_shift), group, out_of_range, params)
        return answered(Assessment(*answer), where, error, confident)

    def _answer(self, beta_r, r, values: tuple, group, out_of_range: str, params=None) -> tuple:
        """(label, margin, undecided, error, confident, where: the arguments of
        `answers.answered`) of queries with the condition `values` in `CONDITION_NAMES` order
        (None: omitted) and the parameter values `params` (which take the numpy path)."""
        params = interp.query_parameters(params)
        with_parameters = params or any(len(m.names) > len(CONDITION_NAMES)
                                        for m in self.metas.values())
        scalar = _is_scalar(beta_r, r, (*values, *params.values()))
        if with_parameters or not scalar:  # the scalar path knows the conditions only
            cond = {**dict(zip(CONDITION_NAMES, values)), **params}
            interp.check_arguments(beta_r, r, cond)
            name, cond, nominal = choice.choose(rule.NUMPY, self.metas, beta_r, r, cond,
                                                group or self.group, out_of_range)
            meta = self.metas[name]
            answer = _batched(meta, self._data[name], beta_r, r, cond, out_of_range)
            if scalar:  # Python numbers in, a Label and floats out, as on the scalar path
                label, *rest = (x.item() for x in answer)
                answer = (Label(label), *rest)
            return (*answer, (meta, beta_r, cond, nominal))
        sweep, values, nominal = self._scalar_sweep_for(beta_r, r, values, group, out_of_range)
        *answer, ok = sweep.answer(beta_r, r, values, out_of_range)
        if not ok and out_of_range == "error":
            interp.check_inside(sweep.meta, False, beta_r, r, dict(zip(CONDITION_NAMES, values)))
        return (*answer, (sweep.meta, beta_r, values, nominal))

    def sweep_for(self, beta_r, r, *, group: str | None = None, **cond) -> str:
        """The name of the sweep `classify` would answer these queries from (with
        `out_of_range="clip"` or "nan" where no sweep holds them all)."""
        if not _is_scalar(beta_r, r, tuple(cond.values())):
            interp.check_arguments(beta_r, r, cond)
            return choice.choose(rule.NUMPY, self.metas, beta_r, r, cond, group or self.group)[0]
        interp.check_names(cond)
        values = tuple(cond.get(a) for a in CONDITION_NAMES)
        return self._scalar_sweep_for(beta_r, r, values, group)[0].meta.name

    def _sweep_metas(self):
        return self.metas.values()

    def _numpy(self, name: str) -> layout.Data:
        return self._data[name]

    def _scalar_sweep_for(self, beta_r, r, values: tuple, group, out_of_range: str = "clip"):
        """(sweep, condition values to evaluate there, the axes of them taken at the nominal
        value) of one query of Python numbers (condition `values` in `CONDITION_NAMES` order):
        `group`, the default one or the only one, else by `choice.choose`'s rule: the first
        sweep (fewest varying axes, then file order) that holds the query, an omitted axis it
        varies at the nominal value; where none does, an `OutOfRange` naming every sweep with
        `out_of_range="error"`, else the first of those that move the fewest arguments."""
        name = group or self.group or (next(iter(self.metas)) if len(self.metas) == 1 else None)
        if name is not None:
            return self._scalar.get(name) or self._scalar_sweep(name), values, ()
        tried = []
        for name in self._order:
            sweep = self._scalar.get(name) or self._scalar_sweep(name)
            filled, nominal = sweep.fill(values)
            if sweep.covers(beta_r, r, filled):
                return sweep, filled, nominal
            tried.append((sweep, filled, nominal))
        if out_of_range == "error":
            raise OutOfRange(choice.refusal([
                choice.why_not(s.meta, beta_r, r, dict(zip(CONDITION_NAMES, v)), n)
                for s, v, n in tried]))
        return min(tried, key=lambda t: choice.moved_count(t[0].meta, beta_r,
                                                           dict(zip(CONDITION_NAMES, t[1]))))

    def _scalar_sweep(self, name: str) -> scalar.ScalarSweep:
        choice.check_group(self.metas, name)
        sweep = self._scalar[name] = scalar.ScalarSweep(self.metas[name], self._data[name])
        return sweep


CHUNK = 16384
"""Queries per numpy pass of a large batch (so the temporaries stay in cache: ~1.5x faster)."""

THREADS = 1
"""Threads that share the chunks of a large batch (numpy releases the GIL in its loops). One by
default: on the 2-core benchmark machine two threads were no faster on a one-axis sweep and 20 %
slower on the 5-axis sweep (its many short numpy calls contend for the GIL); set it higher to try."""


def _batched(meta, data, beta_r, r, cond: dict, out_of_range: str) -> tuple:
    """(label, margin, undecided, error, confident) of `evaluate` over a broadcast batch, `CHUNK`
    queries at a time (on `THREADS` threads where there are several chunks)."""
    given = {k: np.asarray(v, np.float64) for k, v in cond.items() if v is not None}
    args = [np.asarray(beta_r, np.float64), np.asarray(r, np.float64), *given.values()]
    shape = np.broadcast_shapes(*(a.shape for a in args))
    flat = [np.broadcast_to(a, shape).reshape(-1) for a in args]
    size = flat[0].size
    out = (np.empty(size, np.int8), np.empty(size, np.float64), np.empty(size, np.float64),
           np.empty(size, np.float64), np.empty(size, bool))

    def chunk(start: int) -> None:
        b, rr, *values = (a[start:start + CHUNK] for a in flat)
        part = dict(zip(given, values))
        *answer, ok = interp.evaluate(rule.NUMPY, meta, data, b, rr, part, out_of_range)
        if out_of_range == "error":
            interp.check_inside(meta, ok, b, rr, part)
        for whole, piece in zip(out, answer):
            whole[start:start + CHUNK] = piece

    starts = range(0, max(size, 1), CHUNK)
    if len(starts) == 1 or THREADS == 1:
        for start in starts:
            chunk(start)
    else:
        with concurrent.futures.ThreadPoolExecutor(THREADS) as pool:
            list(pool.map(chunk, starts))  # in order: the first failing chunk raises
    return tuple(x.reshape(shape) for x in out)
