"""The text `pendjax atlas info` prints: an atlas file's header, each sweep's axes and grid, and
tables of region area, existence, UNDECIDED points and δ_c along each varying axis.

numpy only (it reads an open `pendjax.atlas.store.AtlasFile`); every unit is the one the file
stores with the variable or axis.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..conventions import ContinuationEvent
from . import clipped, elasticities, robust


def describe(atlas, rows: int = 12) -> str:
    """The description of an open `AtlasFile`, with at most `rows` rows per table."""
    a = atlas.attrs
    done, total = atlas.progress()
    size = atlas.path.stat().st_size / 1e6
    checked = "" if atlas.attributes_checked else " (attributes not checksummed: written " \
        "before format version 4)"
    lines = [f"{atlas.path}: {a['format']} v{a['format_version']}, "
             f"{'complete' if atlas.complete else f'INCOMPLETE ({done}/{total})'}, {size:.2f} MB"
             + checked,
             f"created {a.get('created', '?')}, completed {a.get('completed') or '-'}; "
             + ", ".join(f"{k} {v}" for k, v in atlas.versions.items()),
             f"spec {a.get('spec_source', '?')} (sha256 {str(a.get('spec_sha256', ''))[:12]}…)"]
    for name in atlas.sweeps:
        lines += ["", *_sweep(atlas[name], rows)]
    return "\n".join(lines)


def _fmt(x) -> str:
    return f"{x:.4g}" if x == x else "nan"


def _unit(sweep, name) -> str:
    """" unit" of a stored axis or variable ("" where dimensionless)."""
    unit = sweep.units(name)
    return "" if unit == "1" else f" {unit}"


def _head(sweep, name) -> str:
    """Column head "name [unit]" of a stored axis or variable."""
    return f"{name} [{sweep.units(name)}]"


def _axis_text(sweep, name) -> str:
    values = sweep.axis(name)
    if values.size == 1:
        return f"{name} = {_fmt(values[0])}{_unit(sweep, name)}"
    return f"{name} ({values.size}) {_fmt(values[0])}…{_fmt(values[-1])}{_unit(sweep, name)}"


def _sweep(s, rows: int) -> list[str]:
    """The lines of one sweep (`SweepData`): axes, grid, summary, tables."""
    beta_r, r = s.axis("beta_r"), s.axis("r")
    about = f" — {s.description}" if s.description else ""
    lines = [f"sweep {s.name}: {s.size} conditions{about}",
             "  " + "; ".join(_axis_text(s, d) for d in (*s.dims, *s.ties)),
             f"  grid beta_r {beta_r.size} × r {r.size} over [{_fmt(beta_r[0])}, "
             f"{_fmt(beta_r[-1])}]{_unit(s, 'beta_r')} × [{_fmt(r[0])}, {_fmt(r[-1])}]"
             f"{_unit(s, 'r')}"]
    area, exists = s.read("area"), s.read("exists").astype(bool)
    undecided = s.read("n_undecided")
    lines.append(f"  stable equilibrium exists at {int(exists.sum())}/{exists.size} conditions; "
                 f"area {_fmt(np.nanmin(area))}…{_fmt(np.nanmax(area))}{_unit(s, 'area')}; "
                 f"{int(undecided.sum())} undecided grid points, "
                 f"{int(s.read('n_limit_cycle').sum())} on a limit cycle"
                 + ("" if s.format_version >= 5 else " (built without cycle detection)"))
    if "delta_c" in s.variables:
        lines += [f"  {_critical_text(s, name)}" for name in ("delta_c", "delta_c_neg")]
    lines += clipped.lines(s, rows)
    lines += refinement_lines(s)
    lines += elasticities.lines(s, rows)
    lines += robust.lines(s)
    return lines + _table(s, area, exists, undecided, rows)


def refinement_lines(s) -> list[str]:
    """Where an adaptive sweep (`SweepData.refinement`) got nodes, each with its round, and why
    its rounds stopped; [] for a sweep on the spec's nodes only."""
    record = s.refinement
    if record is None:
        return []
    budgets = ", ".join(f"{a} {n}" for a, n in record["max_nodes"].items())
    out = [f"  adaptive: {record['rounds']} round(s) on {', '.join(record['axes'])} "
           f"(tolerance {_fmt(record['tolerance'])} rad/s; new nodes at most: {budgets})"]
    for a in record["axes"]:
        values, rounds = s.axis(a), record["node_round"][a]
        added = [f"{_fmt(v)} (round {k})" for v, k in zip(values, rounds) if k > 0]
        worst = max(record["cell_error"][a], default=0.0)
        out.append(f"    {a}: {len(added)} node(s) added{': ' if added else ''}"
                   f"{', '.join(added)}; largest cell error {_fmt(worst)} rad/s, stopped by "
                   f"{record['stopped'][a]}")
    return out


REASONS = {ContinuationEvent.SADDLE_NODE: "saddle-node found",
           ContinuationEvent.NO_FOLD: "no fold up to delta_max or the window's edge",
           ContinuationEvent.OTHER_EVENT: "the branch lost stability another way first (Hopf) "
                                          "or is not stable at delta = 0",
           ContinuationEvent.FAILED: "the continuation did not converge"}
"""Why a δ_c is what it is, in words, per stored `delta_c_reason` code."""

REASON_NOT_STORED = "reason not stored"
"""What `atlas info` says of a NaN δ_c of an atlas older than format version 4."""


def reason_counts(s, name: str) -> dict[str, int] | None:
    """`ContinuationEvent` name (lower case) → conditions of the sweep `s` whose δ_c `name`
    ("delta_c" or "delta_c_neg") ended so; None where the atlas stores no reason."""
    if f"{name}_reason" not in s.variables:
        return None
    codes = s.read(f"{name}_reason")
    return {e.name.lower(): int(np.count_nonzero(codes == e)) for e in ContinuationEvent
            if np.any(codes == e)}


def _critical_text(s, name: str) -> str:
    """One line on a sweep's δ_c (`name`): its value where one condition, else how many were
    found, and why the others are NaN (their `ContinuationEvent`s)."""
    values = s.read(name)
    label = "delta_c" if name == "delta_c" else "delta_c(-)"
    found = int(np.isfinite(values).sum())
    head = (f"{label} = {_fmt(float(values.flat[0]))}{_unit(s, name)}" if values.size == 1
            else f"{label} found at {found}/{values.size} conditions")
    if found == values.size:
        return head
    counts = reason_counts(s, name)
    if counts is None:
        return f"{head} ({REASON_NOT_STORED})"
    why = [(REASONS[ContinuationEvent[k.upper()]], n) for k, n in counts.items()
           if k != "saddle_node"]
    return f"{head} ({'; '.join(text if values.size == 1 else f'{text}: {n}' for text, n in why)})"


def _table(s, area, exists, undecided, rows: int) -> list[str]:
    """Rows of area/existence along each varying axis (means over the other axes)."""
    out = []
    delta_c = s.read("delta_c") if "delta_c" in s.variables else None
    for axis in s.varying or s.dims[:1]:
        k = s.dims.index(axis)
        other = tuple(i for i in range(len(s.dims)) if i != k)
        values = s.axis(axis)
        head = (f"    {_head(s, axis):>16} {_head(s, 'area'):>15} {'exists':>7} "
                f"{'undecided':>9}")
        with_dc = delta_c is not None and axis != "delta"
        out += ["", head + (f" {_head(s, 'delta_c'):>13}" if with_dc else "")]
        pick = np.unique(np.linspace(0, values.size - 1, min(rows, values.size)).round().astype(int))
        for i in pick:
            ar, ex = np.take(area, i, axis=k), np.take(exists, i, axis=k)
            mean_area = _fmt(float(np.nanmean(ar))) if np.isfinite(ar).any() else "nan"
            row = (f"    {_fmt(values[i]):>16} {mean_area:>15} "
                   f"{f'{ex.mean():.0%}' if ex.size > 1 else ('yes' if ex.all() else 'no'):>7} "
                   f"{int(np.take(undecided, i, axis=k).sum()):>9}")
            if with_dc:
                dc = np.take(delta_c, i, axis=k - ("delta" in s.dims[:k]))
                row += f" {_fmt(float(np.nanmean(dc))) if np.isfinite(dc).any() else 'nan':>13}"
            out.append(row)
        if pick.size < values.size:
            out.append(f"    ({pick.size} of the {values.size} {axis} nodes shown, spread over the axis; "
                       f"--rows {values.size} shows all)")
        averaged = [s.dims[i] for i in other if s.shape[i] > 1]
        if averaged:
            out.append(f"    (area and delta_c: means over {', '.join(averaged)}; exists: fraction)")
    return out


# -- the paper's Fig. 6(a): the region closes at ±δ_c ---------------------------------------------


class SteeringClosure(NamedTuple):
    """Fig. 6(a) of a sweep that varies δ alone: `delta` its δ nodes (rad), `area` the stable area
    at each (rad²/s), `delta_c` the critical steering angle at its one (v_x, s_f, s_r, ΔF) (rad;
    NaN where none was found or the atlas has no δ_c), and `closes`: the area is 0 at every node
    with |δ| > δ_c and positive at every other node (False where δ_c is NaN)."""

    delta: np.ndarray
    area: np.ndarray
    delta_c: float
    closes: bool


def steering_closure(sweep) -> SteeringClosure:
    """The `SteeringClosure` of a sweep (`SweepData`) whose only varying axis is `delta`."""
    if sweep.varying != ("delta",):
        raise ValueError(f"sweep {sweep.name!r} varies {', '.join(sweep.varying) or 'no axis'}; "
                         f"the closure at ±delta_c needs a sweep that varies delta alone")
    delta = np.asarray(sweep.axis("delta"), dtype=float)
    area = np.asarray(sweep.read("area"), dtype=float).reshape(delta.size)
    dc = float(np.asarray(sweep.read("delta_c")).flat[0]) if "delta_c" in sweep.variables \
        else float("nan")
    beyond = np.abs(delta) > dc
    closes = bool(np.isfinite(dc) and np.all(area[beyond] == 0) and np.all(area[~beyond] > 0))
    return SteeringClosure(delta, area, dc, closes)


# -- machine-readable: `pendjax atlas info --json` and `pendjax atlas query --json` ----------------

JSON_SCHEMA = "pendjax-atlas-info/1"
"""The `schema` key of `describe_json`'s output (bumped when a key changes meaning)."""


def _number(x):
    """A float for JSON: NaN and ±inf as None (JSON has neither)."""
    x = float(x)
    return x if np.isfinite(x) else None


def _stats(values, units: str) -> dict:
    """{units, count (finite), min, max, mean} of an array (None where no value is finite)."""
    a = np.asarray(values, dtype=float).reshape(-1)
    finite = a[np.isfinite(a)]
    some = finite.size > 0
    return {"units": units, "count": int(finite.size), "of": int(a.size),
            "min": _number(finite.min()) if some else None,
            "max": _number(finite.max()) if some else None,
            "mean": _number(finite.mean()) if some else None}


def _axis_json(s, name: str) -> dict:
    values = s.axis(name)
    out = {"units": s.units(name), "size": int(values.size), "values": [float(v) for v in values]}
    if name in s.ties:
        out["tied_to"] = s.ties[name]
    return out


def sweep_json(s) -> dict:
    """The machine-readable description of one sweep (`SweepData`), see `describe_json`."""
    beta_r, r = s.axis("beta_r"), s.axis("r")
    exists = s.read("exists").astype(bool)
    grid = lambda name, v: {"units": s.units(name), "size": int(v.size), "min": float(v[0]),
                            "max": float(v[-1])}
    out = {
        "name": s.name, "description": s.description, "conditions": int(s.size),
        "dims": list(s.dims), "varying": list(s.varying), "ties": dict(s.ties),
        "axes": {d: _axis_json(s, d) for d in (*s.dims, *s.ties)},
        "grid": {"beta_r": grid("beta_r", beta_r), "r": grid("r", r),
                 "points_per_condition": int(beta_r.size * r.size)},
        "counts": {"stable_equilibrium_exists": int(exists.sum()),
                   "stable_points": int(s.read("n_stable").sum()),
                   "diverged_points": int(s.read("n_diverged").sum()),
                   "undecided_points": int(s.read("n_undecided").sum()),
                   "limit_cycle_points": int(s.read("n_limit_cycle").sum()),
                   "multi_interval_columns": int(s.read("multi_interval").astype(bool).sum())},
        "area": _stats(s.read("area"), s.units("area")),
        "window_clipping": clipped.sweep_json(s),
        "refinement": s.refinement,
        "sensitivity": elasticities.sweep_json(s),
        "robust": robust.sweep_json(s),
    }
    for name in ("delta_c", "delta_c_neg"):
        out[name] = _stats(s.read(name), s.units(name)) if name in s.variables else None
        if out[name] is not None:
            out[name]["reasons"] = reason_counts(s, name)
    return out


def describe_json(atlas) -> dict:
    """The machine-readable description of an open `AtlasFile` (`pendjax atlas info --json`).

    Keys: `schema`, `file`, `size_bytes`, `format`, `format_version`, `complete`,
    `conditions_written`, `conditions_total`, `title`, `created`, `completed`, `spec` (`source`,
    `sha256`), `versions` (package → version) and `sweeps`: a list with, per sweep, `name`,
    `description`, `conditions`, `dims`, `varying`, `ties`, `axes` (axis → `units`, `size`,
    `values`, `tied_to` for a tied axis), `grid` (`beta_r`, `r`: `units`, `size`, `min`, `max`),
    `counts` (conditions with a stable equilibrium; stable, diverged and undecided grid points;
    columns with several stable intervals), `area` (within the window), `window_clipping` (where
    the window clips the stable set: `pendjax.atlas.clipped.sweep_json`), `refinement` (an
    adaptive sweep's record, `SweepData.refinement`; null for a plain sweep), `sensitivity`
    (the parameters and largest elasticities, `pendjax.atlas.elasticities.sweep_json`; null
    without sensitivity datasets), `robust` (the parameter box and the grid points stable for
    every value, `pendjax.atlas.robust.sweep_json`; null without a varying parameter axis),
    `delta_c`, `delta_c_neg` (`units`, `count`
    of finite values `of` all, `min`, `max`, `mean`, and for δ_c `reasons`: how many conditions'
    continuations ended in each `ContinuationEvent`, by its lower-case name, `saddle_node` the
    ones found, null where the atlas stores no reason (format version < 4); None where δ_c is not
    stored), `attributes_checked` (whether the file's attributes carry verified checksums).
    Non-finite numbers are null.
    """
    a = atlas.attrs
    done, total = atlas.progress()
    return {
        "schema": JSON_SCHEMA, "file": str(atlas.path), "size_bytes": atlas.path.stat().st_size,
        "format": a["format"], "format_version": int(a["format_version"]),
        "complete": bool(atlas.complete), "conditions_written": done, "conditions_total": total,
        "attributes_checked": bool(atlas.attributes_checked),
        "title": str(a.get("title", "")), "created": a.get("created"),
        "completed": a.get("completed") or None,
        "spec": {"source": a.get("spec_source"), "sha256": a.get("spec_sha256")},
        "versions": dict(atlas.versions),
        "sweeps": [sweep_json(atlas[name]) for name in atlas.sweeps],
    }


def query_json(label, margin, sweep: str | None = None, query: dict | None = None, *,
               condition: dict | None = None, clipped=(), nominal=(), error=None,
               confident=None) -> dict:
    """One `pendjax atlas query --json` answer: `label` (the `Label` name), `code` (its int8
    code), `margin` (rad/s; null where NaN or infinite: UNDECIDED, INVALID, or no stable column),
    `margin_units`, where given `error` (the margin's error bound, rad/s; null where NaN: no
    stored bound, or INVALID) and `confident` (whether the label is established, |margin| >
    error: false marks a flagged answer), and where given `sweep` (the sweep that answered), `query` (the inputs, SI
    units), `condition` (each condition axis at the value the answer was computed at, SI; null
    where INVALID), `clipped` (the inputs moved onto the sweep with `--out-of-range clip`) and
    `nominal` (the omitted axes the sweep varies, taken at the atlas's nominal value)."""
    from ..conventions import Label

    code = int(label)
    out = {"label": Label(code).name, "code": code, "margin": _number(margin),
           "margin_units": "rad/s"}
    if confident is not None:
        out["error"], out["confident"] = _number(error), bool(confident)
    if sweep is not None:
        out["sweep"] = sweep
    if query is not None:
        out["query"] = {k: _number(v) for k, v in query.items()}
    if condition is not None:
        out["condition"] = {k: _number(v) for k, v in condition.items()}
        out["clipped"], out["nominal"] = list(clipped), list(nominal)
    return out


UNDECIDED_WARNING = 0.01
"""A build warns about a sweep whose grid points are UNDECIDED beyond this share."""


def undecided_warnings(path) -> list[str]:
    """A warning per sweep of the atlas at `path` whose grid points are UNDECIDED beyond
    `UNDECIDED_WARNING` (from the stored `n_undecided` counts)."""
    from .store import open_atlas

    out = []
    with open_atlas(path) as atlas:
        for name in atlas.sweeps:
            s = atlas[name]
            points = s.size * s.axis("beta_r").size * s.axis("r").size
            undecided = int(s.read("n_undecided").sum())
            if undecided > UNDECIDED_WARNING * points:
                out.append(f"pendjax: warning: sweep {name!r}: {undecided / points:.1%} of its grid "
                           f"points ({undecided} of {points}) are UNDECIDED at the integration "
                           "horizon, and the classifiers answer UNDECIDED there; lengthen [numerics] "
                           "horizon (k, t_max) and rebuild with --overwrite")
    return out
