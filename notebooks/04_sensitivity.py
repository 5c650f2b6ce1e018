# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#   kernelspec:
#     display_name: Python 3 (ipykernel)
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Sensitivities and calibration: what moves the stable region and δ_c
#
# **Reproduces** the paper's reported bifurcation (δ_c ≈ 3.3° at v_x = 25 m/s, δ = 0, zero slip,
# ΔF = 0, `docs/paper.md` §5) with the calibrated Explorer, and adds what the paper only
# discusses in words: how strongly each vehicle and tire parameter and each input moves (i) the
# stable-region area in the window β_r ∈ [−0.5, 0.5] rad, r ∈ [−1.5, 1.5] rad/s, (ii) the critical
# steering angle δ_c and (iii) the yaw rate of the β_r < 0 saddle. Reported as elasticities
# ∂log y/∂log p (percent change of y per percent change of p), by automatic differentiation
# (`pendjax.sensitivity`; implicit function theorem at roots and folds, separatrix crossings for
# the area). Same numbers as `scripts/sensitivity_table.py`.
#
# **Substitute parameters.** The paper's Tables I and II were not recovered
# (`docs/paper.md` §4):
#
# - `presets.ford_explorer("hybrid")`: the §4 Ford Explorer substitute (m = 2000 kg, l_f = 1.30 m,
#   l_r = 1.55 m, I_z = 4000 kg m², h = 0.70 m, T = 1.50 m, R_w = 0.36 m, I_w = 1.8 kg m²) with the
#   §4 dry-asphalt hybrid tire on both axles (σ0x = 150, σ0y = 100 1/m, μ_s = 1.2, μ_c = 0.8,
#   v_s = 3.1 m/s, L = 0.20 m). It is front-limited: it has no saddle-node of the primary branch
#   at ΔF = 0, so its δ_c is NaN.
# - `presets.ford_explorer_paper()`: that substitute calibrated to the paper's δ_c = 3.3°
#   (`scripts/calibrate_paper_preset.py`, record `presets_data/ford_explorer_paper.json`): the
#   least relative change of l_f/l and of the rear tire's friction (μ_s, μ_c × k_r), with the
#   wheelbase kept and I_z = m l_f l_r.
# - `presets.explorer_tire_fitted()`: the hybrid tire fitted to the Magic Formula substitute
#   (`scripts/calibrate_lugre.py`, record `presets_data/hybrid_fit_magic.json`; see
#   `01_tires`).
#
# **What differs from the paper.** The paper reports δ_c ≈ 3.3° for its (unrecovered) Explorer;
# here δ_c = 3.3° is the calibration *target*, so matching it checks the calibration, not the
# model. The elasticities are this project's; the paper has no such table.

# %%
import jax
jax.config.update("jax_enable_x64", True)   # this notebook's choice; the library never sets it
import numpy as np
import matplotlib.pyplot as plt
import pendjax as pj
from pendjax import gallery

FULL = gallery.full_size()   # PENDJAX_SIZE=reduced (the test suite) runs small sizes

# %%
import json
import time
from importlib import resources

from pendjax import calibrate, presets, sensitivity as S
from pendjax.calibrate import PAPER_CONDITION
from pendjax.plot.sensitivity import elasticity_bars

# Sizes. The region-area and δ_c elasticities compile for minutes on a small CPU (their second
# derivatives through the hybrid tire), so the reduced size computes only the saddle's
# elasticities; the full size computes all three quantities.
GRID_N = 64                             # state-grid points per axis for the region area (full size)
QUANTITY_KEYS = ("area", "delta_c", "saddle_r") if FULL else ("saddle_r",)
FIT_STEPS = 100 if FULL else 0          # L-BFGS iterations of the tire-fit rerun (0: the start only)
TOP = 12                                # rows shown per quantity

MODELS = {"ford_explorer('hybrid')": presets.ford_explorer("hybrid"),
          "ford_explorer_paper()": presets.ford_explorer_paper()}


def record(name):
    """A preset's stored calibration record (presets_data/<name>)."""
    return json.loads((resources.files("pendjax") / "presets_data" / name).read_text())


# %% [markdown]
# ## Calibration results
#
# The two stored calibration records: where the numbers come from, and what changed.

# %%
paper_rec, tire_rec = record("ford_explorer_paper.json"), record("hybrid_fit_magic.json")
for name, rec in (("ford_explorer_paper.json", paper_rec), ("hybrid_fit_magic.json", tire_rec)):
    print(f"== {name}")
    for key, value in rec["provenance"].items():
        print(f"  {key:<20} {value}")

# %%
base = MODELS["ford_explorer('hybrid')"]
start_tire = presets.explorer_tire("hybrid")
changes = ([("ford_explorer_paper", f"vehicle.{k}", getattr(base.vehicle, k), v)
            for k, v in paper_rec["vehicle"].items()]
           + [("ford_explorer_paper", f"tires.rear.{k}", getattr(base.rear, k), v) for k, v in paper_rec["rear"].items()]
           + [("explorer_tire_fitted", f"tire.{k}", getattr(start_tire, k), v) for k, v in tire_rec["tire"].items()])
calibration = [{"preset": preset, "parameter": p, "before": round(float(b), 6), "after": round(float(a), 6),
                "change_percent": round(100.0 * (a / b - 1.0), 2)}
               for preset, p, b, a in changes if not np.isclose(a, b, rtol=1e-12)]
print(f"{'preset':<22}{'parameter':<16}{'before':>12}{'after':>12}{'change %':>10}")
for r in calibration:
    print(f"{r['preset']:<22}{r['parameter']:<16}{r['before']:>12.5g}{r['after']:>12.5g}{r['change_percent']:>10.2f}")
gallery.save_table(calibration, "calibration")

# %% [markdown]
# Only the parameters that changed are listed. The paper preset lowers the rear tire's friction by
# 8.8 %, so the rear axle saturates first, which the paper's saddle-node of the primary branch
# needs (the substitute saturates its front axle first and has no such fold, §4 "Check of δ_c on
# the substitutes"), and moves the centre of gravity 2.3 cm forward (l_f/l from 0.456 to 0.448;
# I_z = m l_f l_r follows), which raises δ_c to the target: a more rear-limited balance would fold
# earlier. The tire fit stiffens the bristles by about 50 % (σ0x) and 60 % (σ0y), lowers μ_s by
# 12 % and μ_c by 32 %, and raises the Stribeck speed v_s six-fold, so the fitted force falls
# gradually past its peak towards μ_c = 0.55 F_n, as the Magic Formula's does (0.59 F_n at s = 1).

# %% [markdown]
# ### δ_c of the calibrated preset, live
#
# `pj.critical_steering` follows the primary branch from δ = 0 to its saddle-node; independently
# of it, the primary (stable) equilibrium must exist just below the stored δ_c and be gone just
# above it (`pj.equilibria`), where it has merged with a saddle.

# %%
paper = MODELS["ford_explorer_paper()"]
stored_dc = paper_rec["provenance"]["delta_c_rad"]
print(f"stored δ_c = {np.degrees(stored_dc):.4f}°  (target {np.degrees(calibrate.PAPER_DELTA_C):.4f}°)")
t = time.perf_counter()
dc = float(pj.critical_steering(paper, PAPER_CONDITION))
print(f"pj.critical_steering: δ_c = {np.degrees(dc):.4f}°  ({time.perf_counter() - t:.0f} s)")
assert abs(dc - stored_dc) < 1e-6
margin = np.radians(0.02)
eq = pj.equilibria(paper, pj.Condition(delta=np.array([stored_dc - margin, stored_dc + margin]), vx=PAPER_CONDITION.vx))
stable = np.asarray(eq.valid & (eq.kind == pj.STABLE)).sum(axis=1)
print(f"stable equilibria at δ_c − 0.02°: {stable[0]},  at δ_c + 0.02°: {stable[1]}")
assert list(stable) == [1, 0], stable   # the saddle-node: the stable equilibrium is gone past δ_c

# %% [markdown]
# ### The tire fit, rerun
#
# `calibrate.fit_hybrid_to_magic` from the §4 substitute, as `scripts/calibrate_lugre.py` runs it
# (the full size converges to the stored parameters; the reduced size only evaluates the start,
# since compiling the L-BFGS step takes ≈ 20 s).

# %%
loads = tire_rec["provenance"]["loads_N"]
data = calibrate.tire_fit_data(presets.explorer_tire("magic"), loads=loads, vx=tire_rec["provenance"]["vx_m_s"])
t = time.perf_counter()
fit = calibrate.fit_hybrid_to_magic(data, start=start_tire, steps=FIT_STEPS)
print(f"{len(fit.trace.loss) - 1} iterations in {time.perf_counter() - t:.1f} s: loss {fit.trace.loss[0]:.4g} -> "
      f"{fit.trace.loss[-1]:.4g}, RMS error {fit.error.rms:.4f} F_n (stored: {tire_rec['error_per_unit_load']['rms']:.4f})")
for f in calibrate.TIRE_FIT_FIELDS:
    print(f"  {f:<8} {getattr(start_tire, f):10.4g} -> {getattr(fit.tire, f):10.4g}   (stored {tire_rec['tire'][f]:.4g})")
if FULL:
    assert np.isclose(fit.error.rms, tire_rec["error_per_unit_load"]["rms"], rtol=1e-3)

# %% [markdown]
# ## Elasticities at the nominal point
#
# δ = 0, v_x = 25 m/s, zero slip, ΔF = 0 (`calibrate.PAPER_CONDITION`). Each leaf of the model and
# of the condition is differentiated on its own, all others fixed: I_z is its own parameter (not
# m l_f l_r), and front and rear tires are separate leaves. The reduced size computes the saddle's
# elasticities only (see the sizes above); the substitute has no fold, so it has no δ_c rows at
# any size.

# %%
grid = pj.StateGrid(beta_r=(-0.5, 0.5, GRID_N), r=(-1.5, 1.5, GRID_N))
QUANTITIES = {"area": ("area [rad²/s]", S.region_area(grid)),
              "delta_c": ("δ_c [rad]", S.critical_steering_angle()),
              "saddle_r": ("saddle r [rad/s]", S.equilibrium_coordinate(1, kind=pj.SADDLE, which=0))}
results, tables = {}, {}
for key in QUANTITY_KEYS:
    label, quantity = QUANTITIES[key]
    for model_name, model in MODELS.items():
        if key == "delta_c" and model_name == "ford_explorer('hybrid')":
            continue  # front-limited substitute: no saddle-node, δ_c is NaN
        t = time.perf_counter()
        sens = S.sensitivity(quantity, model, PAPER_CONDITION)
        print(f"\n== {model_name} / {label}   ({time.perf_counter() - t:.0f} s)")
        print(S.format_table(sens, top=TOP))
        results[f"{model_name}\n{label}"] = sens
        tables.setdefault(key, []).extend(
            {"model": model_name, "parameter": r.name, "value": r.value, "gradient": r.gradient,
             "elasticity": r.elasticity} for r in S.sensitivity_table(sens))
for key, rows in tables.items():
    gallery.save_table(rows, f"sensitivity_{key}")

# %%
fig = elasticity_bars(results, top=TOP)
gallery.save_figure(fig, "sensitivity_elasticities")

# %% [markdown]
# Two checks that do not depend on the numbers: the hybrid tire's forces are homogeneous of
# degree 1 in (F_n, F_n0), so scaling m, I_z and both tires' nominal load F_n0 by one factor
# leaves the model unchanged, and the four elasticities must sum to zero; and I_z only scales ṙ,
# so it cannot move an equilibrium or a fold.

# %%
for title, sens in results.items():
    e = {r.name: r.elasticity for r in S.sensitivity_table(sens)}
    scaling = e["vehicle.m"] + e["vehicle.Iz"] + e["tires.front.Fn0"] + e["tires.rear.Fn0"]
    print(f"{' / '.join(title.splitlines()):<48} e_m + e_Iz + e_Fn0,f + e_Fn0,r = {scaling:+.1e},  e_Iz = {e['vehicle.Iz']:+.3f}")
    assert abs(scaling) < 1e-8
    if "area" not in title:
        assert abs(e["vehicle.Iz"]) < 1e-8

# %% [markdown]
# ## Reading the table
#
# **Saddle yaw rate** (both sizes). The β_r < 0 saddle sits at r ≈ 0.35 rad/s (substitute) and
# 0.33 rad/s (paper preset), with elasticity ≈ −1.05 in v_x and ≈ +0.7 (substitute) to +0.85
# (paper preset) in the rear friction (μ_c plus μ_s): it is the rear axle's friction limit, where
# the lateral acceleration v_x r is about the rear friction times g (μ_c g/v_x = 0.31 rad/s for
# the substitute), so r falls like 1/v_x and rises with the rear friction; the stiffnesses barely
# matter.
#
# **Stable-region area** (full size). 1.85 rad²/s for the substitute, 1.56 rad²/s for the paper
# preset (whose rear tire has 8.8 % less friction). The area grows with the rear friction
# (μ_c: +1.8 and +1.1) and shrinks with the speed (≈ −1, as the saddles' r) and with the front
# friction (μ_c: −1.1 and −0.46): the region is bounded by the separatrices of the rear-limited
# saddles, which a stronger front axle presumably reaches sooner. Mass and yaw inertia pull in
# opposite directions (m ≈ +0.7, I_z ≈ −0.5).
#
# **Critical steering angle** (full size, paper preset only: the substitute has no fold).
# δ_c = 3.30° is by far the most sensitive quantity: elasticities of about 3 in the axle geometry
# (l_r +3.6, l_f −3.0) and in the nominal loads (F_n0 front −3.5, rear +3.0), about 2.5–2.8 in each
# axle's lateral stiffness σ0y·L (front −2.8, rear +2.5; σ0y and L enter only as their product) and
# in the Coulomb friction (rear +2.6, front −2.4). Whatever strengthens the rear axle against the
# front delays the fold, whatever strengthens the front brings it on: a 1 % change of the
# front/rear balance moves δ_c by about 3 %. This quantifies the caution of
# `docs/paper.md` §4 (δ_c "very sensitive to l_f/l_r, to the load sensitivity of the
# tire, and to the front/rear tire parameters"), and it is why the paper's 3.3° could be matched
# by changing l_f/l by 1.8 % and the rear friction by 8.8 %.

# %% [markdown]
# ## A region safe on a dry and on a wet road
#
# `pj.robust_region` (docs/model.md, "Robust stable regions") gives the states stable for every
# value of a parameter in a range, here the road's friction μ ∈ [0.5, 1.0] under both axles of the
# Magic Formula substitute (`presets.ford_explorer("magic")`, μ = 0.91; the paths `"tires.front.mu"` and
# `"tires.rear.mu"` tied to one value; D = μ F_z, so μ scales the cornering stiffness too). It computes
# the region at samples of the range (one set of compiled programs: the friction is a traced
# leaf) and guards the gaps between them with the derivatives of each column's edges r_lo, r_hi
# with respect to μ. Exact at the samples; between them an estimate, under the assumption that
# the edges move no faster than their largest sampled rate.

# %%
ROBUST_N = 64 if FULL else 25                  # state-grid points per axis
car = presets.ford_explorer("magic")
rgrid = pj.StateGrid(beta_r=(-0.5, 0.5, ROBUST_N), r=(-1.5, 1.5, ROBUST_N))
t = time.perf_counter()
rob = pj.robust_region(car, PAPER_CONDITION, rgrid,
                       over={("tires.front.mu", "tires.rear.mu"): (0.5, 1.0)},
                       samples=3 if FULL else 2)
print(f"{len(rob.values)} regions and their edge derivatives in {time.perf_counter() - t:.0f} s")
counts = rob.counts()
for v, n in zip(rob.values[:, 0], counts["sampled"]):
    print(f"  μ = {v:.2f}: {n} stable grid points")
print(f"  stable at every sample: {counts['intersection']}, robust (guarded): {counts['robust']}")
assert np.all(rob.sampled >= rob.stable[None])      # inside every sampled region
beta_grid, r_grid = rgrid.axes()


def draw_regions(regions, name: str) -> None:
    """The edges of the (β_r, r) grid masks `regions` ((mask, colour, label), ...), saved as `name`."""
    fig, ax = plt.subplots(figsize=(5.5, 4.5))
    for mask, colour, label in regions:
        ax.contour(beta_grid, r_grid, mask.T.astype(float), levels=[0.5], colors=colour)
        ax.plot([], [], color=colour, label=label)
    ax.set_xlabel("β_r [rad]")
    ax.set_ylabel("r [rad/s]")
    ax.legend(loc="upper right", fontsize=8)
    gallery.save_figure(fig, name)


draw_regions(((rob.sampled[-1], "tab:blue", "μ = 1.0 (dry)"),
              (rob.sampled[0], "tab:orange", "μ = 0.5 (wet)"),
              (rob.stable, "tab:green", "stable for all μ ∈ [0.5, 1.0]")), "robust_region_mu")

# %% [markdown]
# ### The same question to an atlas
#
# An atlas sweep with the friction as a parameter axis (docs/atlas-format.md §1.2) answers it
# online, from its regions at the μ nodes (here the samples above): `classify_robust` gives the
# states stable for every μ of the sweep's range (at the atlas's nodes exactly the states stable
# at every μ node, §4.2), and `worst_case` the classifier's worst answer over any interval of μ
# and the μ where it occurs (exact for the atlas's interpolant, §4.1). Both are the worst case of
# the interpolant between the μ nodes, not of the model: the guard of `robust_region` above is
# the model's estimate between them. How many answers are `confident` depends on the error bound,
# which along a μ axis of few nodes holds much of the edges' change between them.

# %%
import tempfile
import pathlib

from pendjax.atlas.build import build_atlas
from pendjax.atlas.lookup import Label, Lookup
from pendjax.atlas.spec import parse_spec


def spec_head(title: str, n: int) -> str:
    """The car, the n x n state grid and the numerics of this notebook's atlas specs (TOML)."""
    return f"""
title = "{title}"
[vehicle]
preset = "ford_explorer"
tire = "magic"
[grid]
beta_r = {{ start = -0.5, stop = 0.5, num = {n} }}
r = {{ start = -1.5, stop = 1.5, num = {n} }}
[numerics]
method = "both"
"""


ROAD_MU = "{ start = 0.5, stop = 1.0, num = 3 }" if FULL else "[0.5, 1.0]"  # the samples above
road_text = spec_head("the road's friction as a parameter axis", ROBUST_N) + f"""chunk = 1
[sweep.road]
vx = {PAPER_CONDITION.vx}
"tires.rear.mu" = {ROAD_MU}
"tires.front.mu" = "tires.rear.mu"
"""
with tempfile.TemporaryDirectory() as folder:
    out = pathlib.Path(folder) / "road.h5"
    t = time.perf_counter()
    build_atlas(parse_spec(road_text), out, progress=False)
    print(f"atlas of μ ∈ {ROAD_MU} built in {time.perf_counter() - t:.0f} s")
    road = Lookup.open(out)
B, R = np.meshgrid(beta_grid, r_grid, indexing="ij")
dry = road.classify(B, R, params={"tires.rear.mu": 1.0}).label == Label.STABLE
wet = road.classify(B, R, params={"tires.rear.mu": 0.5}).label == Label.STABLE
safe = road.classify_robust(B, R)
worst = road.worst_case(B, R, over={"tires.rear.mu": (0.5, 1.0)})
robust_stable = safe.label == Label.STABLE
print(f"dry {dry.sum()}, wet {wet.sum()}, both {(dry & wet).sum()} grid points; "
      f"stable for every μ (classify_robust) {robust_stable.sum()}, "
      f"of them confident {(robust_stable & safe.confident).sum()}; "
      f"robust_region's guarded set {rob.stable.sum()}")
assert np.all(dry[robust_stable] & wet[robust_stable])      # inside both regions
assert np.all(worst.label[robust_stable] == Label.STABLE)   # and STABLE at the worst μ
draw_regions(((dry, "tab:blue", "μ = 1.0 (dry)"), (wet, "tab:orange", "μ = 0.5 (wet)"),
              (robust_stable, "tab:green", "atlas: stable for every μ"),
              (rob.stable, "tab:red", "robust_region (guarded)")), "robust_atlas_mu")

# %% [markdown]
# ## A sensitivity atlas: how the parameters move the boundary over a sweep
#
# An atlas sweep can store, per condition, the derivatives of its surfaces (area, δ_c, r_lo and
# r_hi per β_r column) with respect to named parameters, with their elasticities
# (`[sweep.<name>.sensitivity]`, docs/atlas-format.md §2.1 "v7"): the numbers `sensitivity` gives
# at one condition (the labels held, so valid below a grid cell's effect), computed in the build
# in forward mode over the listed parameters. Here the Magic Formula substitute over a v_x sweep,
# with respect to the rear tire's friction and l_f; `atlas info` ranks the elasticities, and the
# map shows ∂r_hi/∂p over (β_r, v_x) (`pendjax atlas plot --sensitivity`).

# %%
from pendjax.atlas import elasticities, store
from pendjax.atlas.plot import plot_sensitivity

REAR_MU = "tires.rear.mu"
SENS_N = 64 if FULL else 24                      # state-grid points per axis
SENS_VX = "{ start = 10.0, stop = 40.0, num = 7 }" if FULL else "[15.0, 25.0]"
spec_text = spec_head("sensitivity atlas of the Magic Formula substitute", SENS_N) + f"""chunk = 4
[sweep.vx]
vx = {SENS_VX}
[sweep.vx.sensitivity]
parameters = ["{REAR_MU}", "vehicle.lf"]
"""
with tempfile.TemporaryDirectory() as folder:
    out = pathlib.Path(folder) / "sensitivity.h5"
    t = time.perf_counter()
    build_atlas(parse_spec(spec_text), out, progress=False)
    print(f"built in {time.perf_counter() - t:.0f} s")
    with store.open_atlas(out) as atlas:
        print("\n".join(elasticities.lines(atlas["vx"])))
        fig = plot_sensitivity(atlas["vx"])
gallery.save_figure(fig, "sensitivity_atlas_d_r_hi")
