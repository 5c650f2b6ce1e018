"""Shared test fixtures: reference vehicle A (tests/data/reference_vehicle_A.json), spec texts
(`TINY`: atlas/tiny.toml, `FAULT`: the fault suite's build, `BASE` + `SWEEP`: a car and one
sweep, `tir_car_spec`: a car on a .tir tire), and atlases written directly (`write_atlas`: no region program compiled) with analytic or random surfaces:
the linear `surfaces` of `SPEC`'s sweeps (`write_synthetic`), random intervals (`write_random`),
several intervals per column (`INTERVALS_SPEC`, `interval_columns`)."""

from __future__ import annotations

import json
import pathlib

import jax.numpy as jnp
import numpy as np
import pytest

import pendjax as pj
from pendjax.atlas import build as atlas_build
from pendjax.atlas import store
from pendjax.atlas.spec import parse_spec
from pendjax.conventions import NO_SLOT, ContinuationEvent, EquilibriumKind, Outcome
from pendjax.dynamics import AbstractModel
from pendjax.fastmath import EXACT
from pendjax.region import programs

DATA = pathlib.Path(__file__).resolve().parent / "data"
"""Test data kept in the repository (tests/data/README.md says what each file is)."""
REFERENCE_A = DATA / "reference_vehicle_A.json"


def reference_a():
    """The reference values of vehicle A: equilibria, stable fractions and δ_c computed by an
    independent numpy/scipy implementation of the (β_r, r) model of docs/model.md §3."""
    return json.loads(REFERENCE_A.read_text())


def model_a() -> pj.RearSlipModel:
    """Reference vehicle A: Magic Formula (pure lateral slip) on both axles."""
    ref = reference_a()
    t = ref["tire"]
    tire = pj.tires.MagicFormula(B=t["B"], C=t["C"], E=t["E"], mu=t["mu"])
    return pj.RearSlipModel(vehicle=pj.Vehicle(**ref["vehicle"]), front=tire, rear=tire)


class Strip(AbstractModel):
    """A field whose stable region is known for every parameter: ṙ = −r (1 − r²/ρ²) and
    x = β_r − s r relaxing, ẋ = −x. The region is the strip |r| < ρ (every β_r), bounded by the
    stable manifolds r = ±ρ of the saddles (sρ, ±ρ), with ρ(a) = c0 + c1 a + c2 a²; its area in
    a window of β_r width w is 2ρw while ρ is inside the window."""

    a: float
    c0: float = 0.76
    c1: float = 0.3
    c2: float = 0.0
    s: float = 0.2

    def rho(self):
        return self.c0 + self.c1 * self.a + self.c2 * self.a ** 2

    def rhs(self, x, cond, math=EXACT):
        beta, r = x[..., 0], x[..., 1]
        rdot = -r * (1.0 - (r / self.rho()) ** 2)
        return jnp.stack([-(beta - self.s * r) + self.s * rdot, rdot], axis=-1)

    def equilibrium_curve(self, beta_r, cond, math=EXACT):
        """The invariant line β_r = s r, which holds every equilibrium."""
        return jnp.stack([beta_r, beta_r / self.s], axis=-1)

    def check_condition(self, cond):
        pass


# -- atlases written directly -----------------------------------------------------------------------

ROOT = DATA.parents[1]
"""The repository."""

TINY = (ROOT / "atlas" / "tiny.toml").read_text()

FAULT = (TINY.replace("num = 32", "num = 16").replace("chunk = 2", "chunk = 1")
         .replace("critical = true", "critical = false")
         .replace("delta = [0.0, 0.04]", "delta = [-0.04, 0.0, 0.04]"))
"""atlas/tiny.toml on a 16 x 16 grid, without δ_c, in chunks of one condition: five chunks
(three steering conditions, two tied slip ones)."""


def tir_car_spec(title: str = "a .tir car", description: str = "its steering") -> str:
    """The Explorer (`ford_explorer`) with its front tire from `front.tir` beside the spec, on a
    16 × 16 grid in float64, chunks of two, no δ_c, one steering sweep of two conditions, under
    `title` and with `description` on the atlas and the sweep (TOML literal strings: no "'").
    One compiled build for every text: tests/suite_order.py keeps its users on one worker."""
    return f"""
title = '{title}'
description = '{description}'

[vehicle]
preset = "ford_explorer"

[tires.front]
tir = "front.tir"
side = "left"

[grid]
beta_r = {{ start = -0.5, stop = 0.5, num = 16 }}
r = {{ start = -1.5, stop = 1.5, num = 16 }}

[numerics]
dtype = "float64"
chunk = 2
critical = false

[sweep.delta]
description = '{description}'
delta = [0.0, 0.04]
"""

BASE = """
[vehicle]
m = 2000.0
Iz = 3500.0
lf = 1.3
lr = 1.5

[tires.front]
model = "magic"
B = 10.0
C = 1.9
E = 0.97
"""
"""A car (vehicle and front tire) with no sweep: the start of a spec text."""
SWEEP = "\n[sweep.a]\nvx = [25.0]\n"
"""One sweep of one condition, to complete `BASE`."""


def small_spec(sweeps: str) -> str:
    """atlas/tiny.toml's vehicle on a 9 × 13 grid (β_r step 0.125 rad, r step 0.25 rad/s), no
    δ_c, with the `[sweep.*]` tables of `sweeps`."""
    return TINY[: TINY.index("[grid]")] + """
[grid]
beta_r = { start = -0.5, stop = 0.5, num = 9 }
r = { start = -1.5, stop = 1.5, num = 13 }
[numerics]
critical = false
""" + sweeps


SPEC = small_spec("""[sweep.vx]
vx = [10.0, 20.0, 30.0, 40.0]
[sweep.slip]
slip_f = [0.0, 0.1]
slip_r = "slip_f"
[sweep.full]
delta = [-0.04, 0.0, 0.04]
vx = [15.0, 25.0, 35.0]
slip_f = [-0.1, 0.1]
slip_r = [-0.1, 0.1]
load_shift = [-0.1, 0.0, 0.1]
""")

BETA_EDGE = 0.3
"""Columns with β_r above this hold no stable point (NaN surfaces)."""


def surfaces(beta_r, delta, vx, slip_f, slip_r, load_shift):
    """The synthetic (r_lo, r_hi), linear in every argument (rad/s)."""
    r_lo = -1.0 + 0.4 * beta_r + 0.01 * (vx - 25.0) + 2.0 * delta + 0.5 * slip_f
    r_hi = 1.0 - 0.3 * beta_r - 0.01 * (vx - 25.0) + 2.0 * delta - 0.3 * slip_r + 0.2 * load_shift
    return r_lo, r_hi


def no_equilibrium(vx):
    """Conditions of the synthetic atlas without a stable equilibrium."""
    return vx >= 40.0


def write_atlas(path, spec_text: str, columns) -> pathlib.Path:
    """An atlas at `path` with the layout of `spec_text` (nothing computed) whose region arrays
    come from `columns(conditions, beta_r, r)`: a dict of `interval_lo`, `interval_hi`
    (n, nβ, K; NaN: no interval), `exists` (n,) and `labels` (n, nβ, nr), and optionally
    `n_intervals`; the envelope, counts and equilibria follow from them. Returns the path."""
    spec = parse_spec(spec_text, check_model=False)
    part = atlas_build.part_path(path)
    beta_r, r = spec.grid.axes()
    first = spec.sweeps[0]
    intervals = columns(first.conditions(), beta_r, r)["interval_lo"].shape[-1]
    with store.AtlasWriter.create(part, atlas_build.layouts(spec, 2), spec_text=spec.text,
                                  spec_sha256=spec.sha256, intervals=intervals) as writer:
        for sweep in spec.sweeps:
            n = sweep.size
            arrays = columns(sweep.conditions(), beta_r, r)
            lo, hi, exists, labels = (arrays[k] for k in ("interval_lo", "interval_hi", "exists",
                                                          "labels"))
            held = np.isfinite(lo).sum(-1)
            last = np.take_along_axis(hi, np.maximum(held - 1, 0)[..., None], -1)[..., 0]
            kind = np.full((n, 2), EquilibriumKind.NONE, np.int8)  # slot 0: stable where exists
            kind[:, 0] = np.where(exists, EquilibriumKind.STABLE, EquilibriumKind.NONE)
            counts = [(labels >= 0).sum((1, 2)), (labels == Outcome.DIVERGED).sum((1, 2)),
                      (labels == Outcome.UNDECIDED).sum((1, 2))]
            arrays = {
                "r_lo": lo[..., 0], "r_hi": np.where(held > 0, last, np.nan),
                "n_intervals": held.astype(np.int16), **arrays,
                "multi_interval": (held > 1).astype(np.int8),
                "n_undecided_column": store.undecided_per_column(labels),
                **store.edge_variables(labels),
                **store.limit_cycle_columns(labels, r),
                "n_limit_cycle": (labels == Outcome.LIMIT_CYCLE).sum((1, 2)),
                "area": np.zeros(n), "primary": np.where(exists, 0, NO_SLOT).astype(np.int8),
                "n_stable": counts[0], "n_diverged": counts[1], "n_undecided": counts[2],
                "eq_beta_r": np.zeros((n, 2)), "eq_r": np.zeros((n, 2)), "eq_kind": kind,
                "eq_eig_re": np.zeros((n, 2, 2)), "eq_eig_im": np.zeros((n, 2, 2)),
            }
            writer.write(sweep.name, "region", np.arange(n), arrays)
            if spec.numerics.critical:
                m = int(np.prod(atlas_build.job_shape(sweep, "critical")))
                none = np.full(m, ContinuationEvent.NO_FOLD, np.int8)  # no δ_c: NaN, no fold
                writer.write(sweep.name, "critical", np.arange(m),
                             {"delta_c": np.full(m, np.nan), "delta_c_neg": np.full(m, np.nan),
                              "delta_c_reason": none, "delta_c_neg_reason": none})
        return writer.finish(path)


def linear_columns(c, beta_r, r):
    """The columns of the synthetic `surfaces` (one interval each; labels consistent with them:
    slot 0 inside, DIVERGED outside)."""
    args = [c[a][:, None] for a in ("delta", "vx", "slip_f", "slip_r", "load_shift")]
    r_lo, r_hi = surfaces(beta_r[None, :], *args)
    gone = (beta_r[None, :] > BETA_EDGE) | no_equilibrium(c["vx"])[:, None]
    r_lo, r_hi = np.where(gone, np.nan, r_lo), np.where(gone, np.nan, r_hi)
    inside = (r[None, None, :] >= r_lo[..., None]) & (r[None, None, :] <= r_hi[..., None])
    return {"interval_lo": r_lo[..., None], "interval_hi": r_hi[..., None],
            "exists": (~no_equilibrium(c["vx"])).astype(np.int8),
            "labels": np.where(inside, 0, Outcome.DIVERGED).astype(np.int8)}


def write_synthetic(path, spec_text: str = SPEC) -> pathlib.Path:
    """An atlas at `path` with the layout of `spec_text` and the synthetic `surfaces`."""
    return write_atlas(path, spec_text, linear_columns)


def random_full_queries(rng, n):
    """Queries inside the "full" sweep, β_r within the columns that hold stable points."""
    return dict(beta_r=rng.uniform(-0.5, 0.25, n), r=rng.uniform(-1.5, 1.5, n),
                delta=rng.uniform(-0.04, 0.04, n), vx=rng.uniform(15, 35, n),
                slip_f=rng.uniform(-0.1, 0.1, n), slip_r=rng.uniform(-0.1, 0.1, n),
                load_shift=rng.uniform(-0.1, 0.1, n))


def random_columns(c, beta_r, r):
    """Columns of 0–2 random stable intervals (nonlinear in every axis: no interpolation rule
    reproduces them by accident), `exists` random where no column is stable, and random
    UNDECIDED points outside the intervals; the same for the same conditions."""
    rng = np.random.default_rng(int.from_bytes(
        np.stack([c[a] for a in ("delta", "vx", "slip_f", "slip_r", "load_shift")]).tobytes()[:8],
        "little") % 2 ** 32)
    n, nb = c["vx"].size, beta_r.size
    edges = np.sort(rng.uniform(r[0], r[-1], (n, nb, 4)), axis=-1)
    count = rng.integers(0, 3, (n, nb))
    keep = np.arange(2)[None, None, :] < count[..., None]
    lo, hi = np.where(keep, edges[..., 0::2], np.nan), np.where(keep, edges[..., 1::2], np.nan)
    inside = np.any((r[None, None, None, :] >= lo[..., None]) & (r <= hi[..., None]), axis=2)
    labels = np.where(inside, 0, Outcome.DIVERGED)
    labels = np.where(~inside & (rng.random(labels.shape) < 0.08), Outcome.UNDECIDED, labels)
    exists = (count.max(axis=1) > 0) | (rng.random(n) < 0.5)
    return {"interval_lo": lo, "interval_hi": hi, "exists": exists.astype(np.int8),
            "labels": labels.astype(np.int8)}


RANDOM_SPEC = SPEC + """[sweep.uneven]
vx = [10.0, 11.0, 11.5, 20.0, 33.0, 40.0]
"""
"""SPEC and a sweep on a non-uniform axis (located through `layout.cell_guess`'s table)."""


def write_random(path) -> pathlib.Path:
    """An atlas of `random_columns` with the layout of `RANDOM_SPEC`."""
    return write_atlas(path, RANDOM_SPEC, random_columns)


INTERVALS_SPEC = small_spec("""[sweep.gap]
vx = [10.0, 20.0, 30.0]
[sweep.split]
vx = [10.0, 20.0]
delta = 0.01
""")
INTERVALS_DR = 0.25
"""The r step of INTERVALS_SPEC's grid, rad/s."""


def gap_surfaces(beta_r, vx):
    """The two intervals [lo, a] and [b, hi] of the "gap" sweep, linear in β_r and v_x (rad/s)."""
    lo, hi = -1.0 + 0.01 * (vx - 25.0), 1.0 - 0.01 * (vx - 25.0)
    g = 0.2 * beta_r + 0.004 * (vx - 20.0)
    return lo, g - 0.25, g + 0.25, hi


def interval_columns(c, beta_r, r):
    """The columns of INTERVALS_SPEC's sweeps. "gap": two intervals per column; the columns β_r ≥ 0.375 also hold an
    UNDECIDED point above their upper interval (1 of 13: below `UNDECIDED_SHARE`). "split": at
    v_x = 10 the intervals [−1, −0.2], [0.2, 1], at v_x = 20 the single [−1, 1]; column
    β_r = −0.5 holds no stable point and one UNDECIDED one; column β_r = 0.5 holds three
    intervals, two stored."""
    n, nb = c["vx"].size, beta_r.size
    lo, hi = np.full((n, nb, 2), np.nan), np.full((n, nb, 2), np.nan)
    if c["delta"][0] == 0.0:  # the "gap" sweep
        l, a, b, h = gap_surfaces(beta_r[None, :], c["vx"][:, None])
        lo[..., 0], hi[..., 0], lo[..., 1], hi[..., 1] = l, a, b, h
    else:
        lo[..., 0], hi[..., 0] = -1.0, 1.0
        lo[c["vx"] == 10.0, :, 0], hi[c["vx"] == 10.0, :, 0] = -1.0, -0.2
        lo[c["vx"] == 10.0, :, 1], hi[c["vx"] == 10.0, :, 1] = 0.2, 1.0
        lo[:, 0], hi[:, 0] = np.nan, np.nan
        lo[:, -1], hi[:, -1] = [-1.0, -0.25], [-0.5, 0.25]
    inside = np.any((r[None, None, None, :] >= lo[..., None]) & (r <= hi[..., None]), axis=2)
    labels = np.where(inside, 0, Outcome.DIVERGED).astype(np.int8)
    count = np.isfinite(lo).sum(-1)
    if c["delta"][0] == 0.0:
        above = (r[None, None, :] > hi[..., 1, None]) & (r <= hi[..., 1, None] + INTERVALS_DR)
        labels[:, beta_r >= 0.375] = np.where(above, Outcome.UNDECIDED, labels)[:, beta_r >= 0.375]
    else:
        labels[:, 0, 6] = Outcome.UNDECIDED
        labels[:, -1, 9:] = np.where(r[9:] <= 1.0, 0, Outcome.DIVERGED)  # the third interval
        count[:, -1] = 3
    return {"interval_lo": lo, "interval_hi": hi, "exists": np.ones(n, np.int8),
            "labels": labels, "n_intervals": count.astype(np.int16)}


def compiled():
    """Traces of the model's programs and compiled variants of the label grid's programs (no
    model inside; counted by their jit caches: the suite runs with no trace store)."""
    traces = programs.traces()
    return {"queue": traces["queue"], "prepare": traces["prepare"], "critical": traces["critical"],
            "small": programs.grid_variants()}


def check_rectangle(xs, ys, lim):
    """The closed outline (xs, ys) is the Beal–Gerdes rectangle of `lim`: its four corners
    (−α⁺ or α⁻, ±r_max), each once, and back to the first."""
    outline = np.column_stack([xs, ys])
    assert outline.shape == (5, 2) and np.array_equal(outline[0], outline[-1])
    corners = {(x, y) for x in (-lim.alpha_pos, lim.alpha_neg) for y in (-lim.r_max, lim.r_max)}
    for x, y in outline[:-1]:
        match = [c for c in corners if c == pytest.approx((x, y), rel=1e-12, abs=1e-15)]
        assert len(match) == 1, ((x, y), corners)
        corners.remove(match[0])
    assert not corners


REAR_MU = "tires.rear.mu"
"""The rear tire's friction coefficient as a parameter path (`pendjax.parampath`)."""
LF = "vehicle.lf"
"""The distance from the centre of gravity to the front axle as a parameter path."""


def sensitivity_spec(mu: float = 0.9, lf: float = 1.3, vx="[15.0, 25.0]",
                     parameters=(REAR_MU, LF), method: str = "both") -> str:
    """A small spec (24 × 24 grid, chunks of one condition, δ_c on) of tiny.toml's car with its
    rear tire's μ = `mu` and l_f = `lf`, method `method`, and one sweep `v` over `vx` with the
    sensitivity datasets of `parameters` (none: a plain sweep)."""
    sens = ("" if not parameters else "[sweep.v.sensitivity]\nparameters = ["
            + ", ".join(f'"{p}"' for p in parameters) + "]\n")
    return f"""[vehicle]
m = 2000.0
Iz = 3500.0
lf = {lf!r}
lr = 1.5
h = 0.6
[tires.front]
model = "magic"
B = 10.0
C = 1.9
E = 0.97
mu = 1.0
[tires.rear]
model = "magic"
B = 10.0
C = 1.9
E = 0.97
mu = {mu!r}
[grid]
beta_r = {{ start = -0.5, stop = 0.5, num = 24 }}
r = {{ start = -1.5, stop = 1.5, num = 24 }}
[numerics]
method = "{method}"
chunk = 1
[sweep.v]
vx = {vx}
{sens}"""
