"""The classifier's answers: `Classification` (label, margin) and `Assessment` (and the UNDECIDED
share), each with the error bound of its margin (`error`, `confident`) and where it was computed
(`answered`: the sweep, the condition used, the arguments clipped onto it, the axes taken at the
nominal value), and readable reprs. Imports numpy only.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from .. import _display
from ..conventions import CONDITION_NAMES, Label
from .layout import TOL, SweepMeta

_INVALID = int(Label.INVALID)


class _Answered:
    """Where an answer of `Classification`/`Assessment` was computed: `sweep` (the name of the
    sweep that answered), `condition` (condition axis → the value(s) the answer was computed at,
    SI units: a float per axis for a query of Python numbers, else arrays of the queries' shape;
    NaN where INVALID), `clipped` (the given arguments moved onto the sweep for some query, with
    `out_of_range="clip"`: clamped into an axis's range, or a fixed or tied axis replaced by the
    sweep's value; `moved` says per query: argument → bool or bool array) and `nominal` (the
    omitted axes that the sweep varies, taken at the atlas's nominal value; only where the sweep
    was chosen by coverage). None / () / {} for an answer rebuilt by JAX (under `jit`, where the
    caller named the sweep) or by `_replace`."""

    _where = None  # (meta, beta_r, the condition arguments as evaluated, the nominal ones)
    error = None
    """The error bound of the margin, rad/s (≥ Δr; NaN where INVALID, UNDECIDED data aside, and
    for every answer of an atlas older than format version 5, which stores no bound); None for
    an answer rebuilt by JAX or `_replace`. See `pendjax.atlas.bound`."""
    confident = None
    """Per query, whether the label is established: decided (not UNDECIDED or INVALID) and
    |margin| > `error` (for a label outside the stable intervals: beyond `error` of every
    interval any bracketing node holds, and every such node agreeing on `exists`). False for
    every answer of an atlas older than version 5. A query that is not confident still has its
    best label: it is flagged, not hidden."""

    @property
    def sweep(self) -> str | None:
        return None if self._where is None else self._where[0].name

    @property
    def condition(self) -> dict | None:
        return None if self._where is None else _used(self)[0]

    @property
    def clipped(self) -> tuple[str, ...]:
        return tuple(k for k, mask in self.moved.items() if np.any(mask))

    @property
    def moved(self) -> dict:
        return {} if self._where is None else _used(self)[1]

    @property
    def nominal(self) -> tuple[str, ...]:
        return () if self._where is None else self._where[3]

    def where(self) -> str:
        """Where the answer of one query was computed, in words: "sweep 'full' at delta 0.02
        rad, vx 22 m/s, slip_f 0 (nominal), ...", then "; clipped onto it: vx 45 → 40 m/s" for
        the arguments moved (SI units); "" for an answer that does not know."""
        if self._where is None:
            return ""
        if np.ndim(self.label):
            raise ValueError("where() describes one query; a batch has condition and moved")
        meta, beta_r, cond, nominal = self._where
        given = dict(zip(CONDITION_NAMES, cond)) if isinstance(cond, tuple) else cond
        condition, moved = _used(self)
        unit = lambda name: "" if meta.unit(name) in ("", "1") else f" {meta.unit(name)}"
        at = [f"{k} {v:.6g}{unit(k)}" + (" (nominal)" if k in nominal else "")
              for k, v in condition.items()]
        b0, b1 = meta.beta_r[0], meta.beta_r[-1]
        used = {**condition, "beta_r": min(max(float(beta_r), b0), b1)}
        clipped = [f"{k} {float(given.get(k, beta_r)):.6g} → {used[k]:.6g}{unit(k)}"
                   for k, mask in moved.items() if mask]
        text = f"sweep {meta.name!r} at {', '.join(at)}"
        return text + (f"; clipped onto it: {', '.join(clipped)}" if clipped else "")

    def _where_text(self) -> str:
        """"; error ±0.05 rad/s, confident; sweep 'vx', clipped vx" (or less) for the repr."""
        text = _display.bound(self.error, self.confident)
        if self.sweep is None:
            return text
        text += f"; sweep {self.sweep!r}"
        for name, names in (("clipped", self.clipped), ("nominal", self.nominal)):
            text += f", {name} {' '.join(names)}" if names else ""
        return text


def answered(answer, where: tuple | None, error=None, confident=None):
    """`answer` (a `Classification` or `Assessment`) with its margin's `error` bound (rad/s) and
    `confident`, and where it was computed: `where` = (sweep `meta`, the query's `beta_r`, its
    condition arguments as evaluated: a dict, None where omitted, or a tuple in
    `CONDITION_NAMES` order for a scalar query; the axes of them taken at the nominal value), or
    None (under a JAX transformation). Cheap (attributes): `condition` and `moved` are worked out
    when read."""
    answer._where = where
    answer.error, answer.confident = error, confident
    return answer


def _used(answer) -> tuple[dict, dict]:
    """(condition, moved) of an answer, cached on it (see `_Answered`)."""
    cached = answer.__dict__.get("_used")
    if cached is None:
        meta, beta_r, cond, _ = answer._where
        if isinstance(cond, tuple):  # a scalar query's values, in `CONDITION_NAMES` order
            cond = dict(zip(CONDITION_NAMES, cond))
        cached = answer.__dict__["_used"] = used_condition(meta, beta_r, cond, answer.label)
    return cached


def used_condition(meta: SweepMeta, beta_r, cond: dict, label) -> tuple[dict, dict]:
    """(condition axis → value(s) the classifier used, SI; argument → where it was moved onto
    the sweep) of queries (β_r and the condition arguments `cond`, None: omitted) answered
    with `label` from `meta`: a varying axis clamped to its range, a fixed axis its value, a
    tied axis its leader's; NaN where the label is INVALID. An argument is moved where it lies
    beyond the tolerance (`TOL`) of the sweep's range or value; floats and bools for a scalar
    `label`, else arrays of its shape."""
    shape = np.shape(label)
    out = (lambda x: x.item()) if not shape else (lambda x: x)
    invalid = np.asarray(label) == _INVALID
    ties = dict(meta.ties)
    given = {k: np.asarray(v, np.float64) for k, v in cond.items() if v is not None}
    used, moved = {}, {}
    (b_lo, b_hi) = meta.state_limits[0]
    b = np.asarray(beta_r, np.float64)
    far = {"beta_r": (b, (b < b_lo) | (b > b_hi))}
    for name in meta.names:
        lead = ties.get(name, name)
        if lead in meta.varying:
            a = meta.axes[meta.varying.index(lead)]
            value = np.clip(given[lead], a[0], a[-1])
        else:
            value = np.float64(dict(meta.fixed)[lead])
        used[name] = out(np.where(invalid, np.nan, np.broadcast_to(value, shape)))
        x = given.get(name)
        if x is None:
            continue
        if name in meta.varying:
            lo, hi = meta.limits[meta.varying.index(name)]
            far[name] = x, (x < lo) | (x > hi)
        else:
            first, last = meta.span(name)
            target = given[lead] if lead in meta.varying else first
            far[name] = x, np.abs(x - target) > TOL * max(1.0, abs(first), abs(last))
    for name, (x, beyond) in far.items():
        moved[name] = out(np.broadcast_to(np.isfinite(x) & beyond & ~invalid, shape))
    return used, moved


class _Labels(NamedTuple):
    label: Any
    margin: Any


class Classification(_Labels, _Answered):
    """`label` (int8 codes of `Label`; a `Label` for a scalar query) and `margin` (rad/s: the
    signed yaw-rate distance to the nearest edge of a stable interval at that β_r, > 0 inside;
    −inf where no column is stable; NaN where UNDECIDED or INVALID); a tuple of those two, so
    `label, margin = answer` unpacks it. Attributes: `error` (the margin's error bound, rad/s)
    and `confident` (the label is established; see `_Answered`). The answers of `classify` also
    say where they were computed: `sweep`, `condition`, `clipped` and `nominal`.

    Its repr names the label and gives the margin's unit (`Classification(STABLE, margin +0.123
    rad/s; sweep 'vx')`; for arrays, the count of each label and the margins' range); `names()`
    gives the label names."""

    def names(self):
        """The label names: a `str` for a scalar query, else an object array of `str` of the
        queries' shape (`Label[name]` maps a name back to its `Label`)."""
        return _display.names(self.label, Label)

    def counts(self) -> dict[str, int]:
        """Label name → number of queries with it (labels that do not occur left out)."""
        return _display.code_counts(self.label, Label)

    def __repr__(self) -> str:
        text = _display.classification("Classification", self.label, self.margin)
        return text[:-1] + self._where_text() + ")"


class _Assessed(NamedTuple):
    label: Any
    margin: Any
    undecided: Any


class Assessment(_Assessed, _Answered):
    """A `Classification` with `undecided`: the interpolated share (0..1) of the query's column
    grid points left UNDECIDED in the atlas (NaN where INVALID); `error`, `confident`, where it
    was computed, a readable repr and `names()` as `Classification`'s."""

    def names(self):
        """The label names, as `Classification.names`."""
        return _display.names(self.label, Label)

    def counts(self) -> dict[str, int]:
        """Label name → number of queries with it, as `Classification.counts`."""
        return _display.code_counts(self.label, Label)

    def __repr__(self) -> str:
        text = _display.classification("Assessment", self.label, self.margin, self.undecided)
        return text[:-1] + self._where_text() + ")"



class _Worst(NamedTuple):
    label: Any
    margin: Any
    at: Any


class WorstCase(_Worst, _Answered):
    """The classifier's worst answer over a parameter interval (`pendjax.atlas.worst`): `label`
    and `margin` as `Classification`'s, at the value `at` ({axis: value(s)}, SI) of the axis
    swept; `error` and `confident` those of that answer, except that a STABLE worst answer is
    `confident` only where the answer at every value of the interval is confidently STABLE."""

    def names(self):
        """The label names, as `Classification.names`."""
        return _display.names(self.label, Label)

    def __repr__(self) -> str:
        text = _display.classification("WorstCase", self.label, self.margin)[:-1]
        if not np.shape(self.label):
            text += "".join(f", at {k} = {float(v):.6g}" for k, v in self.at.items())
        return text + self._where_text() + ")"
