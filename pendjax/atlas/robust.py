"""Robust answers of an atlas with parameter axes: "stable for every value in the box".

`robust_sweep(meta, data)` collapses a sweep's varying parameter axes: per node of its other
axes and β_r column where every parameter node holds the same intervals, interval k keeps the
bounds [max lo_k, min hi_k] over those nodes (where one of them is empty, or the nodes do not
hold the same intervals, the column keeps none and is UNDECIDED); `exists` is the least over the
nodes, the UNDECIDED points and the error bound the most, and a limit cycle at any node makes the
whole window its run (a robust answer is then never STABLE there). The rule of
`pendjax.atlas.rule` answers on the collapsed sweep as on any other (`classify_robust`).
docs/atlas-format.md §4.2 says what is guaranteed: at a node of the other axes a robust STABLE
answer is STABLE for every value of the box; between them a confident one is. `RobustAnswers`
gives an atlas (`Lookup`, `Atlas`) `classify_robust` and `worst_case` (`pendjax.atlas.worst`).
Imports numpy only.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..conventions import Label
from . import choice, interp, layout, rule, worst
from .answers import Classification, WorstCase, answered
from .layout import FIELDS, Data, SweepMeta
from .store.schema import is_parameter

_STABLE = int(Label.STABLE)


def parameter_axes(meta: SweepMeta) -> tuple[str, ...]:
    """The parameter axes (dotted paths) that sweep `meta` varies."""
    return tuple(d for d in meta.varying if is_parameter(d))


def robust_sweep(meta: SweepMeta, data: Data) -> tuple[SweepMeta, Data]:
    """(meta, data) of sweep `meta` with its varying parameter axes collapsed over their whole
    range (the module docstring); ValueError where it varies none."""
    params = parameter_axes(meta)
    if not params:
        raise ValueError(f"{meta.describe()} varies no parameter axis: it has no robust answer")
    keep = [i for i, d in enumerate(meta.varying) if d not in params]
    shape = (*(len(a) for a in meta.axes), len(meta.beta_r))
    gone = tuple(i for i, d in enumerate(meta.varying) if d in params)
    rows = data.rows.reshape(len(data.rows), *shape)
    same, bounds = np.ones(rows[0].min(gone).shape, bool), []
    for k in range(meta.intervals):
        w, lo, hi = rows[len(FIELDS) + 3 * k: len(FIELDS) + 3 * k + 3]
        held = (w == 1.0).all(gone)
        top, bottom = np.where(held, lo.max(gone), 0.0), np.where(held, hi.min(gone), 0.0)
        same &= (held | (w == 0.0).all(gone)) & (top <= bottom)
        bounds.append((held, top, bottom))
    cycle = (rows[2] > 0.0).any(gone)  # a run anywhere: the whole window (never STABLE there)
    (r0, r1) = meta.r_window
    columns = [rows[0].min(gone), np.where(same, rows[1].max(gone), float(meta.n_r)),
               cycle.astype(float), np.where(cycle, r0 - 1.0, 0.0), np.where(cycle, r1 + 1.0, 0.0)]
    for held, top, bottom in bounds:
        kept = held & same
        columns += [kept.astype(float), np.where(kept, top, 0.0), np.where(kept, bottom, 0.0)]
    error = data.error.reshape(shape).max(gone)
    axes = [meta.axes[i] for i in keep]
    nb = len(meta.beta_r)
    strides = tuple(nb * math.prod(len(a) for a in axes[j + 1:]) for j in range(len(axes)))
    stacked = np.stack([c.reshape(-1) for c in columns])
    collapsed = dataclasses.replace(
        meta, varying=tuple(meta.varying[i] for i in keep), axes=tuple(axes), strides=strides,
        fixed=tuple((d, v) for d, v in meta.fixed if not is_parameter(d)),
        ties=tuple((f, d) for f, d in meta.ties if not is_parameter(f)),
        steps=tuple(meta.steps[i] for i in keep),
        zero=tuple(k for k, c in enumerate(stacked) if not np.any(c) and not np.any(np.signbit(c))))
    return collapsed, Data(axes=tuple(data.axes[i] for i in keep), beta_r=data.beta_r,
                           rows=stacked, cells=tuple(data.cells[i] for i in keep),
                           error=error.reshape(-1),
                           widths=(*(data.widths[i] for i in keep), data.widths[-1]))


def grid_counts(meta: SweepMeta, data: Data) -> tuple[int, int]:
    """(robust, per-value least) counts of (β_r, r) grid points STABLE at the nodes of sweep
    `meta`: those robustly STABLE (`robust_sweep`) summed over the nodes of the other axes, and
    the least over the parameter nodes of those STABLE at each (for `atlas info`)."""
    r = np.linspace(*meta.r_window, meta.n_r)
    collapsed, reduced = robust_sweep(meta, data)
    return (_stable_points(collapsed, reduced, r).sum(),
            _stable_points(meta, data, r).reshape(*(len(a) for a in meta.axes), -1).sum(
                tuple(i for i, d in enumerate(meta.varying) if not is_parameter(d)) + (-1,)).min())


def sweep_json(sweep) -> dict | None:
    """{"over": {axis: [lo, hi]}, "robust_points", "least_points"} of a stored sweep
    (`SweepData`) that varies a parameter axis (`grid_counts`), else None."""
    if not any(n > 1 and is_parameter(d) for d, n in zip(sweep.dims, sweep.shape)):
        return None  # no varying parameter axis: nothing to read
    meta, data = layout.load(sweep)
    robust_n, least = grid_counts(meta, data)
    over = {d: [a[0], a[-1]] for d, a in zip(meta.varying, meta.axes) if is_parameter(d)}
    return {"over": over, "robust_points": int(robust_n), "least_points": int(least)}


def lines(sweep) -> list[str]:
    """The `atlas info` line of a sweep's robust answer (none without a parameter axis)."""
    about = sweep_json(sweep)
    if about is None:
        return []
    box = ", ".join(f"{d} [{lo:.4g}, {hi:.4g}]" for d, (lo, hi) in about["over"].items())
    return [f"  robust over {box}: {about['robust_points']} (beta_r, r) grid points stable for "
            f"every value (classify_robust), {about['least_points']} at the least stable value"]


def _stable_points(meta: SweepMeta, data: Data, r):
    """Per node (C order of the varying axes and β_r), the count of grid values `r` labelled STABLE
    there by the rule (at a node its weights are 0 and 1: the stored intervals)."""
    grids = np.meshgrid(*meta.axes, meta.beta_r, indexing="ij")
    values = [g.reshape(-1, 1) for g in grids]
    xs, b = values[:-1], values[-1]
    label = rule.classify(rule.NUMPY, meta, data, b, r, xs, [], False)[0]
    return (label == _STABLE).sum(-1)


class RobustAnswers:
    """`classify_robust` and `worst_case` as methods of an atlas (`Lookup`, `Atlas`): a subclass
    has `metas` (name → `SweepMeta`, or a tuple of them), `group` and `_numpy(name)` (the
    sweep's numpy `Data`)."""

    def _meta_dict(self) -> dict:
        return self.metas if isinstance(self.metas, dict) else {m.name: m for m in self.metas}

    def classify_robust(self, beta_r, r, *, delta=None, vx=None, slip_f=None, slip_r=None,
                        load_shift=None, group: str | None = None,
                        out_of_range: str = "error") -> Classification:
        """Label and margin of states "stable for every value of the sweep's parameter axes".

        **Arguments:** those of `classify` without `params`; `group` a sweep that varies a
        parameter axis (default: the one given to `open`, else chosen by coverage among those).

        **Returns:** `Classification(label, margin)` of the collapsed sweep (`robust_sweep`):
        STABLE (margin: the distance to the nearer edge of the robust interval) where, at the
        nodes of the other axes, every parameter value of the sweep's range gives STABLE;
        between them a confident STABLE answer is STABLE for every value, a STABLE one that is
        not confident an estimate (docs/atlas-format.md §4.2); any other label says "not stable
        for every value"; `confident` as `classify`'s, with the largest error bound over the
        parameter nodes.
        """
        interp.check_arguments(beta_r, r, {})
        cache = self.__dict__.setdefault("_robust", {})
        metas = {n: m for n, m in self._meta_dict().items() if parameter_axes(m)}
        if not metas:
            raise ValueError("this atlas has no sweep with a varying parameter axis: "
                             "classify_robust needs one")
        for name in metas:
            if name not in cache:
                cache[name] = robust_sweep(metas[name], self._numpy(name))
        cond = {"delta": delta, "vx": vx, "slip_f": slip_f, "slip_r": slip_r,
                "load_shift": load_shift}
        name, nominal = group or (self.group if self.group in metas else None), ()
        if name is None:
            name, cond, nominal = choice.choose(rule.NUMPY, {n: c[0] for n, c in cache.items()},
                                                np.asarray(beta_r), np.asarray(r), cond, None,
                                                out_of_range)
        choice.check_group(metas, name)
        meta, data = cache[name]
        label, margin, _, error, confident, ok = interp.evaluate(rule.NUMPY, meta, data, beta_r,
                                                                 r, cond, out_of_range)
        if out_of_range == "error":
            interp.check_inside(meta, ok, np.asarray(beta_r), np.asarray(r), cond)
        if not np.shape(label):
            label, margin, error, confident = Label(int(label)), float(margin), float(error), \
                bool(confident)
        return answered(Classification(label, margin), (meta, beta_r, cond, nominal), error,
                        confident)

    def worst_case(self, beta_r, r, *, over: dict, delta=None, vx=None, slip_f=None,
                   slip_r=None, load_shift=None, params: dict | None = None,
                   group: str | None = None, out_of_range: str = "error") -> WorstCase:
        """The worst answer of `classify` over an interval of one varying axis, per state.

        **Arguments:** those of `classify`, and `over`: {axis: (lo, hi)}, one axis that the sweep
        varies (a parameter path such as `"tires.rear.mu"`, or a condition axis), SI units, not
        also given in `params` or as a condition. The interval must lie on the axis (within its
        tolerance), else `OutOfRange`; `out_of_range="clip"` clamps it onto the axis. Without
        `group` the sweep is chosen as `classify` chooses, among the sweeps that vary the axis.

        **Returns:** `WorstCase(label, margin, at)`: the answer of `classify` at the value `at`
        ({axis: value(s)}) of the interval where it is worst (UNDECIDED and INVALID first, then
        the other labels that are not STABLE, then STABLE, each by the lowest margin), exact for
        the classifier's interpolant (docs/atlas-format.md §4.1); `confident` for a STABLE worst
        answer only where every value of the interval is confidently STABLE.
        """
        if not isinstance(over, dict) or len(over) != 1:
            raise ValueError("over must be {axis: (lo, hi)} for one axis, e.g. "
                             f"{{'tires.rear.mu': (0.5, 1.0)}}, got {over!r}")
        ((path, interval),) = interp.query_parameters(over).items()
        cond = {"delta": delta, "vx": vx, "slip_f": slip_f, "slip_r": slip_r,
                "load_shift": load_shift, **interp.query_parameters(params)}
        if cond.get(path) is not None:
            raise ValueError(f"{path} is given both in over and as a value")
        interp.check_arguments(beta_r, r, cond)
        metas = self._meta_dict()
        name, nominal = group or self.group, ()
        middle = {**cond, path: 0.5 * sum(worst.bounds(path, interval))}
        if name is None:  # among the sweeps that vary the axis
            varying = {n: m for n, m in metas.items() if path in m.varying}
            if not varying:
                raise ValueError(f"over: no sweep of this atlas varies {path!r}")
            name, middle, nominal = choice.choose(rule.NUMPY, varying, np.asarray(beta_r),
                                                  np.asarray(r), middle, None, out_of_range)
        choice.check_group(metas, name)
        meta = metas[name]
        label, margin, _, error, confident, _, at = worst.worst_case(
            meta, self._numpy(name), beta_r, r, middle, path, interval, out_of_range)
        if not np.shape(label):
            label, margin, at = Label(int(label)), float(margin), float(at)
            error, confident = float(error), bool(confident)
        where = (meta, beta_r, {**middle, path: at}, nominal)
        return answered(WorstCase(label, margin, {path: at}), where, error, confident)
