"""Atlas files for the store, build, fault and forgery tests: `write_fake` (a synthetic atlas of
atlas/tiny.toml, random arrays of the right shapes, consistent as a build's are), `as_older`
(rewrite an atlas as an older format version wrote it), `copy` and `edit` (a damaged copy of a
good file), and `assert_same_contents` (two files equal bit for bit but for their times)."""

import shutil

import h5py
import numpy as np

from pendjax.atlas import build as atlas_build
from pendjax.atlas import store
from pendjax.atlas.spec import load_spec, parse_spec
from pendjax.atlas.store import integrity
from pendjax.conventions import NO_SLOT, ContinuationEvent, EquilibriumKind
from helpers import ROOT

SLOTS = 3
"""Equilibrium slots of `write_fake`'s atlas."""
INTERVALS = 2
"""Stable intervals stored per column in `write_fake`'s atlas."""


SMOOTH_EDGES = np.array([-1.4, -0.5, -0.3, 1.0, 1.2, 1.4])
"""The interval edges (rad/s) that `fake(smooth=True)` draws its columns' edges around."""


def fake(task, spec, rng, smooth=False):
    """Arrays of the right shapes and dtypes for one chunk (values drawn from `rng`), consistent
    as a build's are (`integrity.check_invariants`): counts from the labels, 0 to 3 ascending
    intervals per column (the first `INTERVALS` stored, NaN in column 0), `exists` and `primary`
    from the equilibrium kinds (the first condition: an empty slot, no primary), δ_c NaN where
    its reason is not a saddle-node (the first condition: δ_c found, δ_c(-) not). `smooth`: an
    atlas whose classifier says mostly STABLE or not, confidently: no UNDECIDED grid points, 1 or
    `INTERVALS` intervals per column with edges within ~0.003 rad/s of `SMOOTH_EDGES`, a stable
    slot."""
    nb, nr = spec.grid.beta_r[2], spec.grid.r[2]
    n = task.size
    if task.job == "critical":
        out = {}
        for name, sign in (("delta_c", 1), ("delta_c_neg", -1)):
            reason = rng.choice(list(ContinuationEvent), n).astype(np.int8)
            reason[0] = ContinuationEvent.SADDLE_NODE if sign > 0 else ContinuationEvent.NO_FOLD
            out[name] = np.where(reason == ContinuationEvent.SADDLE_NODE,
                                 sign * rng.uniform(0.01, 0.1, n), np.nan)
            out[f"{name}_reason"] = reason
        return out
    labels = rng.integers(-2, SLOTS, (n, nb, nr)).astype(np.int8)
    count = rng.integers(0, 4, (n, nb))
    edges = np.sort(rng.uniform(-1, 1, (n, nb, 6)), axis=-1)
    if smooth:
        labels = np.where(labels < 0, -1, 0).astype(np.int8)
        count = np.full((n, nb), INTERVALS)
        edges = np.sort(SMOOTH_EDGES + 0.003 * rng.normal(size=(n, nb, 6)), axis=-1)
    count[:, 0] = 0
    held = np.arange(INTERVALS) < np.minimum(count, INTERVALS)[..., None]
    lo, hi = np.where(held, edges[..., 0:2 * INTERVALS:2], np.nan), \
        np.where(held, edges[..., 1:2 * INTERVALS:2], np.nan)
    some = count > 0
    kind = rng.choice(list(EquilibriumKind), (n, SLOTS)).astype(np.int8)  # NONE: empty slot
    kind[0] = [EquilibriumKind.SADDLE, EquilibriumKind.NONE, EquilibriumKind.UNSTABLE]
    if smooth:
        kind[:, 0] = EquilibriumKind.STABLE
    stable = kind == EquilibriumKind.STABLE
    undecided = store.undecided_per_column(labels)
    return {
        "labels": labels,
        "r_lo": np.where(some, edges[..., 0], np.nan), "r_hi": np.where(some, edges[..., -1], np.nan),
        "interval_lo": lo, "interval_hi": hi,
        "n_intervals": count.astype(np.int16),
        "n_undecided_column": undecided,
        **store.edge_variables(labels),
        **store.limit_cycle_columns(labels, spec.grid.axes()[1]),
        "multi_interval": (count > 1).astype(np.int8),
        "area": rng.uniform(0, 3, n), "exists": stable.any(-1).astype(np.int8),
        "primary": np.where(stable.any(-1), np.argmax(stable, -1), NO_SLOT).astype(np.int8),
        "n_stable": (labels >= 0).sum((1, 2)), "n_diverged": (labels == -1).sum((1, 2)),
        "n_undecided": undecided.sum(-1), "n_limit_cycle": (labels == -6).sum((1, 2)),
        "eq_beta_r": rng.normal(size=(n, SLOTS)), "eq_r": rng.normal(size=(n, SLOTS)),
        "eq_kind": kind,
        "eq_eig_re": rng.normal(size=(n, SLOTS, 2)), "eq_eig_im": rng.normal(size=(n, SLOTS, 2)),
    }


def write_fake(path, *, stop_after=None):
    """A synthetic atlas of atlas/tiny.toml at `path` (.part left unfinished after `stop_after`
    chunks); returns (spec, {(sweep, job): {var: full array}})."""
    spec = load_spec(ROOT / "atlas" / "tiny.toml")
    part = atlas_build.part_path(path)
    rng = np.random.default_rng(0)
    expected = {}
    with store.AtlasWriter.create(part, atlas_build.layouts(spec, SLOTS), spec_text=spec.text,
                                  spec_sha256=spec.sha256, intervals=INTERVALS, title=spec.title,
                                  model=spec.model()) as writer:
        for i, task in enumerate(atlas_build.chunk_tasks(spec)):
            if stop_after is not None and i == stop_after:
                return spec, expected
            arrays = fake(task, spec, rng)
            writer.write(task.sweep, task.job, task.index[: task.size], arrays)
            for k, v in arrays.items():
                expected.setdefault((task.sweep, task.job), {}).setdefault(k, []).append(v)
        writer.finish(path)
    return spec, {key: {k: np.concatenate(v) for k, v in d.items()} for key, d in expected.items()}


def contents(path):
    """Every dataset and attribute of an HDF5 file, less the creation/completion times, the spec's
    path and the checksum of the root attributes (which covers the first and the last)."""
    out = {}
    with h5py.File(path, "r") as f:
        out["/"] = {k: v for k, v in f.attrs.items()
                    if k not in ("created", "completed", "spec_source", "attributes_sha256")}
        f.visititems(lambda name, obj: out.__setitem__(name, obj[...]) if isinstance(obj, h5py.Dataset) else None)
    return out


def assert_same_contents(a, b):
    """Files `a` and `b` hold the same `contents`, bit for bit (NaN equal to NaN)."""
    ca, cb = contents(a), contents(b)
    assert ca.keys() == cb.keys()
    for k in ca:
        if k == "/":
            assert ca[k].keys() == cb[k].keys()
            for attr in ca[k]:
                np.testing.assert_array_equal(ca[k][attr], cb[k][attr], err_msg=attr)
        else:
            np.testing.assert_array_equal(ca[k], cb[k], err_msg=k)  # NaN == NaN here, bit for bit


def as_older(path, version: int) -> None:
    """Mark an atlas as written in an older format `version` and drop what the later versions
    added: the attribute checksums (version 4; resealed for version 4 itself), the δ_c reasons
    (version 4), the window's clipping record and the limit-cycle counts and runs (version 5)."""
    with h5py.File(path, "r+") as f:
        f.attrs["format_version"] = version
        for name in str(f.attrs["sweeps"]).split():
            for var in [k for k, v in store.VARIABLES.items()
                        if v.since in (4, 5) and v.since > version and k in f[name]]:
                del f[name][var]
            if version < 5:
                del f[name]["side"]
        objects = [f]
        f.visititems(lambda name, obj: objects.append(obj))
        for obj in objects:
            if version >= 4:
                integrity.seal(obj)
            else:
                obj.attrs.pop(integrity.ATTRIBUTES_SHA256, None)


def copy(good, tmp_path, name="bad.h5"):
    """A copy of the file `good` in `tmp_path`, to be damaged."""
    out = tmp_path / name
    shutil.copyfile(good, out)
    return out


def edit(path, dataset: str, fn) -> None:
    """Rewrite the values of `dataset` in place (HDF5 recomputes its checksum)."""
    with h5py.File(path, "r+") as f:
        f[dataset][...] = fn(f[dataset][...])


_TINY = (ROOT / "atlas" / "tiny.toml").read_text()
TWO_PARAMETERS = _TINY[: _TINY.index("[sweep.")].replace("num = 32", "num = 12") + """
[sweep.two]
"tires.rear.mu" = [0.5, 0.7, 1.0]
"vehicle.lf" = [1.0, 1.2]
vx = [20.0, 30.0]
"""
"""A spec of atlas/tiny.toml's car on a 12 x 12 grid with one sweep, "two", of two parameter axes
and a condition axis (for `write_fake_sensitivity`: the worst-case and robust tests)."""


TWO_SWEEPS = _TINY[: _TINY.index("[sweep.")].replace("num = 32", "num = 12") + """
[sweep.delta]
delta = [-0.02, 0.0, 0.02]

[sweep.vx]
vx = [20.0, 25.0, 30.0]
"""
"""atlas/tiny.toml's car on a 12 x 12 grid with a δ sweep and a v_x sweep (the worst-case tests'
sweep choice)."""


def fake_sensitivity(task, spec, rng, parameters: int):
    """Random sensitivity datasets (d_, e_) of one chunk of `spec` with `parameters` parameters:
    the region job's area, r_lo, r_hi or the δ_c job's two δ_c, NaN in β_r column 0."""
    nb, n = spec.grid.beta_r[2], task.size
    out = {}
    for name, (dims, _, job, _) in store.SURFACES.items():
        if job != task.job:
            continue
        shape = (n, nb, parameters) if "beta_r" in dims else (n, parameters)
        for prefix in ("d_", "e_"):
            data = rng.normal(size=shape)
            if "beta_r" in dims:
                data[:, 0] = np.nan
            out[prefix + name] = data
    return out


def write_fake_sensitivity(path, text, smooth=False):
    """A synthetic atlas of the spec `text` at `path`: `fake` arrays (of `smooth`), and
    `fake_sensitivity` ones for a sweep with sensitivity datasets; returns
    {(sweep, job): {var: full array}}."""
    spec = parse_spec(text)
    part = atlas_build.part_path(path)
    rng = np.random.default_rng(1)
    expected = {}
    with store.AtlasWriter.create(part, atlas_build.layouts(spec, SLOTS), spec_text=spec.text,
                                  spec_sha256=spec.sha256, intervals=INTERVALS,
                                  model=spec.model()) as writer:
        for task in atlas_build.chunk_tasks(spec):
            sweep = spec.sweep(task.sweep)
            arrays = fake(task, spec, rng, smooth)
            if sweep.sensitivity:
                arrays.update(fake_sensitivity(task, spec, rng, len(sweep.sensitivity)))
            writer.write(task.sweep, task.job, task.index[: task.size], arrays)
            for k, v in arrays.items():
                expected.setdefault((task.sweep, task.job), {}).setdefault(k, []).append(v)
        writer.finish(path)
    return {key: {k: np.concatenate(v) for k, v in d.items()} for key, d in expected.items()}
