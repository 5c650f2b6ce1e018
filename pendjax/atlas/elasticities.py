"""The largest elasticities of a sweep's sensitivity datasets: the `atlas info` text and JSON.

numpy only (it reads a `pendjax.atlas.store.SweepData`). For each stored surface s (area, r_lo,
r_hi, delta_c, delta_c_neg) and parameter p of the sweep's `sensitivity` record, over the finite
elasticities e = (p/s)·∂s/∂p of its conditions (and β_r columns): the median and the largest
|e| (with its sign and where it is). Rows are sorted by |median|, largest first: the edges'
largest |e| sits where the edge is near r = 0 (s small), so the median is the fairer rank.
"""

from __future__ import annotations

import numpy as np

from .clipped import condition_text
from .store import SURFACES

SURFACE_ORDER = tuple(SURFACES)
"""The surfaces, in the order of the schema."""


def rows(s) -> list[dict]:
    """One dict per (surface, parameter) with finite elasticities: `surface`, `parameter`,
    `median`, `largest` (signed, the largest |e|), `condition` (flat index into the surface's
    condition dims), `beta_r` (rad, the column of an edge; None for area and δ_c), `count`."""
    record = s.sensitivity
    if not record:
        return []
    out = []
    for surface in SURFACE_ORDER:
        name = f"e_{surface}"
        if name not in s.variables:
            continue
        e = s.read(name)
        for k, p in enumerate(record):
            ek = e[..., k]
            finite = np.isfinite(ek)
            if not finite.any():
                continue
            flat = int(np.nanargmax(np.where(finite, np.abs(ek), -1.0)))
            where = np.unravel_index(flat, ek.shape)
            edge = surface in ("r_lo", "r_hi")
            cond_shape = ek.shape[:-1] if edge else ek.shape
            cond = int(np.ravel_multi_index(where[:len(cond_shape)], cond_shape))
            out.append({"surface": surface, "parameter": p["path"],
                        "median": float(np.median(ek[finite])),
                        "largest": float(ek[where]), "condition": cond,
                        "beta_r": float(s.axis("beta_r")[where[-1]]) if edge else None,
                        "count": int(finite.sum())})
    out.sort(key=lambda r: -abs(r["median"]))
    return out


def _unit(units: str) -> str:
    return "" if units == "1" else f" {units}"


def _where(s, row) -> str:
    """Where a row's largest elasticity is: its varying condition values (and β_r column)."""
    if row["surface"].startswith("delta_c"):   # the δ_c dims: the sweep's without delta
        dims = [d for d in s.dims if d != "delta"]
        index = np.unravel_index(row["condition"], [s.axis(d).size for d in dims])
        parts = [f"{d} = {float(s.axis(d)[i]):.4g}{_unit(s.units(d))}"
                 for d, i in zip(dims, index) if s.axis(d).size > 1]
        text = ", ".join(parts) or "the condition"
    else:
        text = condition_text(s, row["condition"])
    return text + ("" if row["beta_r"] is None else f", beta_r = {row['beta_r']:.3g} rad")


def lines(s, top: int = 12) -> list[str]:
    """The `atlas info` lines of a sweep's elasticities (none without sensitivity datasets)."""
    found = rows(s)
    if not found:
        return []
    params = ", ".join(f"{p['path']} = {p['value']:.4g}{_unit(p['units'])}" for p in s.sensitivity)
    out = [f"  sensitivity to {params}",
           "    largest elasticities (p/s) ds/dp, by median over the sweep:",
           f"    {'surface':<12}{'parameter':<22}{'median':>9}{'largest':>10}  at"]
    for r in found[:top]:
        out.append(f"    {r['surface']:<12}{r['parameter']:<22}{r['median']:>+9.3g}"
                   f"{r['largest']:>+10.3g}  {_where(s, r)}")
    return out


def sweep_json(s) -> dict | None:
    """`atlas info --json`'s `sensitivity` of a sweep: {`parameters`: the record (path, value,
    units, symbol, long_name), `elasticities`: `rows` with `at` (where the largest is, as text)};
    None without sensitivity datasets."""
    if not s.sensitivity:
        return None
    return {"parameters": s.sensitivity,
            "elasticities": [{**r, "at": _where(s, r)} for r in rows(s)]}
