"""Which sweep of an atlas answers a query (`choose`: the named one, the only one, or the first
that holds the query, omitted axes it varies at the nominal value) and the refusal that names
every sweep and why (`OutOfRange`). Imports numpy only.
"""

from __future__ import annotations

import numpy as np

from .answers import used_condition
from .interp import ACCEPT, OutOfRange, inside, outside_message
from .layout import SweepMeta


def choose(xp, metas: dict[str, SweepMeta], beta_r, r, cond: dict, group: str | None,
           out_of_range: str = "clip") -> tuple[str, dict, tuple[str, ...]]:
    """(the sweep to answer numpy queries from, the condition arguments to evaluate there, the
    axes of them taken at the nominal value); a query of Python numbers goes through
    `ScalarSweep.covers` by the same rule.

    With `group` given, that one, the arguments as given; with one sweep, that one. Otherwise
    the sweep is chosen by coverage: each sweep takes the given arguments with every omitted axis
    that it varies at the atlas's nominal value (`SweepMeta.nominal`), and the first in the order
    (fewest varying axes, then file order) that holds every query (NaN queries aside) answers, so
    a query inside a sweep that varies its conditions is answered there rather than clipped onto
    another. Where none holds them all: with `out_of_range="error"` an `OutOfRange` names every
    sweep and why it cannot answer; else the one holding the most answers (of those, the one
    that moves the fewest arguments, `moved_count`) and `out_of_range` applies to the rest.
    """
    if group is not None:
        check_group(metas, group)
        return group, cond, ()
    if len(metas) == 1:
        return next(iter(metas)), cond, ()
    nan = xp.logical_not(xp.isfinite(_probe(xp, beta_r, r, cond)))
    tried = []
    for meta in sorted(metas.values(), key=lambda m: len(m.varying)):
        filled, nominal = fill_nominal(meta, cond)
        try:
            ok = inside(xp, meta, beta_r, r, filled) | nan
        except ValueError:  # it varies a parameter the query does not give: it cannot answer
            ok = False
        count, size = (int(ok), 1) if isinstance(ok, bool) else (int(np.count_nonzero(ok)), ok.size)
        if count == size:
            return meta.name, filled, nominal
        tried.append((meta, filled, nominal, count))
    if out_of_range == "error":
        raise OutOfRange(refusal([why_not(m, beta_r, r, c, n) for m, c, n, _ in tried]))
    meta, filled, nominal, _ = max(tried, key=lambda t: (t[3], -moved_count(t[0], beta_r, t[1])))
    return meta.name, filled, nominal


def moved_count(meta: SweepMeta, beta_r, cond: dict) -> int:
    """How many arguments `out_of_range="clip"` would move onto sweep `meta` (for any query)."""
    shape = np.broadcast_shapes(np.shape(beta_r), *(np.shape(v) for v in cond.values()
                                                    if v is not None))
    moved = used_condition(meta, beta_r, cond, np.zeros(shape, np.int8))[1]
    return sum(bool(np.any(mask)) for mask in moved.values())


def why_not(meta: SweepMeta, beta_r, r, cond: dict, nominal: tuple[str, ...]) -> str:
    """Why sweep `meta` does not hold the queries (`outside_message`), naming the axes that were
    omitted and taken at the nominal value."""
    taken = f" ({', '.join(nominal)} omitted: at the nominal value)" if nominal else ""
    try:
        return outside_message(meta, beta_r, r, cond) + taken
    except ValueError as err:  # a parameter axis it varies is not given (no nominal value)
        return str(err)


def refusal(reasons: list[str]) -> str:
    """The message of a query that no sweep holds: why each sweep cannot answer it."""
    return "no sweep of this atlas holds this query: " + "; ".join(reasons) + ACCEPT


def fill_nominal(meta: SweepMeta, cond: dict) -> tuple[dict, tuple[str, ...]]:
    """(`cond` with each omitted axis that `meta` varies set to the nominal value, those axes; a
    parameter axis has no nominal value and stays omitted)."""
    nominal = dict(meta.nominal)
    missing = tuple(d for d in meta.varying if cond.get(d) is None and d in nominal)
    if not missing:
        return cond, ()
    return {**cond, **{d: nominal[d] for d in missing}}, missing


def check_group(metas: dict, group: str) -> None:
    """Raise `ValueError` unless the atlas has a sweep named `group`."""
    if group not in metas:
        raise ValueError(f"no sweep {group!r} in this atlas; it has {', '.join(metas)}")


def _probe(xp, beta_r, r, cond: dict):
    """NaN wherever any given argument is NaN (broadcast over all of them)."""
    out = xp.asarray(beta_r, dtype=float) + xp.asarray(r, dtype=float)
    for v in cond.values():
        if v is not None:
            out = out + xp.asarray(v, dtype=float)
    return out

