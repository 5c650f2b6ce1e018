"""The classifier's single-query path: `pendjax.atlas.interp`'s algorithm for one query of Python
numbers, written out in plain Python so that it costs microseconds.

`interp.evaluate` states the algorithm once for arrays (numpy, JAX); this module is the same
steps for one query, with everything that does not depend on the query (axis tuples, widened
limits, strides, the node rows as tuples, the matching plan of each set of given arguments)
computed once per sweep. The arithmetic is the array path's, in the same order, so the answers
are the same bit for bit (tests/test_lookup.py, tests/test_classifier_v2.py check it).
"""

from __future__ import annotations

import math
from bisect import bisect_right
from operator import is_not

from ..conventions import CONDITION_NAMES, Label
from . import interp

_STABLE, _UNSTABLE, _NONE, _UNDECIDED, _INVALID = (
    Label.STABLE, Label.UNSTABLE_REGION_EXISTS, Label.NO_STABLE_REGION, Label.UNDECIDED,
    Label.INVALID)
_INF, _NAN = math.inf, math.nan
_ISFINITE = math.isfinite
_POSITION = {name: k for k, name in enumerate(CONDITION_NAMES)}
_OMITTED = (None,) * len(CONDITION_NAMES)
_MODES = interp.OUT_OF_RANGE


class ScalarSweep:
    """One sweep's surfaces prepared for single queries (`answer`).

    **Arguments:** `meta`, `data`: a sweep as `interp.load` gives it (numpy data).
    """

    def __init__(self, meta: interp.SweepMeta, data: interp.Data):
        self.meta = meta
        (self._b0, self._b1), (self._r0, self._r1) = meta.state_limits
        self._beta = (meta.beta_r, meta.beta_r[0], meta.beta_r[-1], len(meta.beta_r) - 2)
        self._rows = [tuple(row) for row in data.rows.T.tolist()]
        self._intervals = range(1, meta.intervals)
        self._r_step, self._n_r = meta.r_step, meta.n_r
        self._share = interp.UNDECIDED_SHARE * meta.n_r
        self._plans: dict = {}
        nominal = dict(meta.nominal)
        self._nominal = tuple((_POSITION[d], d, nominal[d]) for d in meta.dims)

    def _plan(self, mask: tuple) -> tuple:
        """(varying axes, checks, strides) of the queries giving the arguments marked in `mask`:
        per varying dim (its argument's position, axis, lo, hi, widened lo, hi, stride, last
        cell); per given fixed or tied axis (its position, leader's position or None, value,
        tolerance); the node strides of the varying dims and β_r."""
        if mask not in self._plans:
            meta = self.meta
            checks = tuple((_POSITION[name], None if index is None else
                            _POSITION[meta.dims[index]], value, tol)
                           for name, index, value, tol in interp._plan(meta, mask))
            dims = tuple((_POSITION[d], a, a[0], a[-1], lo, hi, stride, len(a) - 2)
                         for d, a, (lo, hi), stride in zip(meta.dims, meta.axes, meta.limits,
                                                           meta.strides))
            self._plans[mask] = dims, checks, meta.node_strides
        return self._plans[mask]

    def answer(self, beta_r, r, values: tuple, out_of_range: str) -> tuple:
        """(label, margin, undecided share, ok) of one query, as `interp.evaluate` gives them.

        `beta_r` (rad), `r` (rad/s), `values`: the five condition arguments in `CONDITION_NAMES`
        order (None: omitted); all given values are Python numbers (the caller checked). `ok` is
        false where a finite query lies outside the sweep's axes (the caller raises there with
        `out_of_range="error"`). Raises `ValueError` where the sweep varies an omitted axis.
        """
        if out_of_range not in _MODES:
            interp.check_out_of_range(out_of_range)
        mask = tuple(map(is_not, values, _OMITTED))
        dims, checks, strides = plan = self._plans.get(mask) or self._plan(mask)
        finite, ok = self._check(plan, beta_r, r, values)
        if not finite or (not ok and out_of_range == "nan"):
            return _INVALID, _NAN, _NAN, True
        index, ts = 0, []
        for position, axis, a0, a1, _, _, stride, last in dims:
            x = values[position]
            xc = a0 if x < a0 else a1 if x > a1 else x
            i = bisect_right(axis, xc) - 1
            i = 0 if i < 0 else last if i > last else i
            index += i * stride
            ts.append((xc - axis[i]) / (axis[i + 1] - axis[i]))
        axis, a0, a1, last = self._beta
        xc = a0 if beta_r < a0 else a1 if beta_r > a1 else beta_r
        i = bisect_right(axis, xc) - 1
        i = 0 if i < 0 else last if i > last else i
        ts.append((xc - axis[i]) / (axis[i + 1] - axis[i]))
        return (*self._decide(self._blend(index + i, ts, strides), r), ok)

    def fill(self, values: tuple) -> tuple[tuple, tuple[str, ...]]:
        """(`values` with each omitted axis that the sweep varies at its nominal value, those
        axes), as `interp.fill_nominal`."""
        missing = [(k, d, v) for k, d, v in self._nominal if values[k] is None]
        if not missing:
            return values, ()
        filled = list(values)
        for k, _, v in missing:
            filled[k] = v
        return tuple(filled), tuple(d for _, d, _ in missing)

    def covers(self, beta_r, r, values: tuple) -> bool:
        """Whether one query (arguments as `answer`'s) lies inside the sweep's axes, or has a
        NaN or infinite value (INVALID in any sweep). Raises `ValueError` where the sweep varies
        an omitted axis."""
        mask = tuple(map(is_not, values, _OMITTED))
        finite, ok = self._check(self._plans.get(mask) or self._plan(mask), beta_r, r, values)
        return ok or not finite

    def _check(self, plan: tuple, beta_r, r, values: tuple) -> tuple[bool, bool]:
        """(every value finite, the query inside the sweep's widened axes, fixed and tied
        values matched within their tolerance)."""
        dims, checks, _ = plan
        finite = _ISFINITE(beta_r) and _ISFINITE(r)
        ok = self._b0 <= beta_r <= self._b1 and self._r0 <= r <= self._r1
        for position, _, _, _, lo, hi, _, _ in dims:
            x = values[position]
            finite = finite and _ISFINITE(x)
            ok = ok and lo <= x <= hi
        for position, leader, value, tol in checks:
            y = values[position]
            finite = finite and _ISFINITE(y)
            ok = ok and abs(y - (value if leader is None else values[leader])) <= tol
        return finite, ok

    def _blend(self, index: int, ts: list, strides: tuple) -> list:
        """The fields at the query: the rows of the d+1 simplex vertices (step 2 of `interp`:
        fractions sorted descending, each vertex one step further along the next axis),
        weighted and summed in vertex order, as `interp`'s blend does."""
        rows = self._rows
        if len(ts) == 2:  # one varying axis: three vertices summed in one pass
            k, j = (0, 1) if ts[0] >= ts[1] else (1, 0)
            first, second = index + strides[k], index + strides[k] + strides[j]
            w0, w1, w2 = 1.0 - ts[k], ts[k] - ts[j], ts[j]
            return [x * w0 + y * w1 + z * w2
                    for x, y, z in zip(rows[index], rows[first], rows[second])]
        order = sorted(range(len(ts)), key=ts.__getitem__, reverse=True)
        k = order[0]
        previous = ts[k]
        weight = 1.0 - previous
        total = [x * weight for x in rows[index]]
        index += strides[k]
        for k in order[1:]:
            weight, previous = previous - ts[k], ts[k]
            total = [a + x * weight for a, x in zip(total, rows[index])]
            index += strides[k]
        return [a + x * previous for a, x in zip(total, rows[index])]

    def _decide(self, fields: list, r: float) -> tuple:
        """(label, margin, undecided share) from the interpolated fields (steps 3–5 of `interp`)."""
        exist, count, weight0, lo0, top = fields[0], fields[1], *fields[2:5]
        safe = weight0 if weight0 > 0.0 else 1.0
        lo0, top = lo0 / safe, top / safe
        margin = min(r - lo0, top - r) if weight0 >= 0.5 else -_INF
        split = False
        for k in self._intervals:
            weight, lo, hi = fields[2 + 3 * k: 5 + 3 * k]
            safe = weight if weight > 0.0 else 1.0
            lo, hi = lo / safe, hi / safe
            if weight >= 0.5:
                margin = max(margin, min(r - lo, hi - r))
            if weight > 0.0:
                top = max(top, hi)
            split = split or interp.CONTESTED < weight < weight0 - interp.CONTESTED
        contested = split and lo0 <= r <= top
        stable = margin >= 0.0 and not contested
        if stable:
            return _STABLE, margin, count / self._n_r
        if exist >= 0.5:
            if (-margin <= count * self._r_step or count > self._share
                    or (weight0 < 0.5 and count >= 0.5) or contested):
                return _UNDECIDED, _NAN, count / self._n_r
            return _UNSTABLE, margin, count / self._n_r
        return _NONE, margin, count / self._n_r

