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
# # Tires: the hybrid LuGre model against the Magic Formula (Fig. 3, Remark 2)
#
# **Reproduces** the paper's Fig. 3 (longitudinal force F_x against slip ratio s at zero slip
# angle, v = 25 m/s, several normal loads F_n, hybrid physical/dynamic model against the "magic"
# formula) and its Remark 2 (at nonzero slip angles the two models predict similar forces), with
# the lateral force F_y(α), the combined-slip curves, and the table of peak values and stiffnesses
# of `docs/paper.md` §3.5.
#
# **Substitute parameters** (the paper's Table I and its Magic Formula coefficients were not
# recovered; `docs/paper.md` §4, `pendjax/presets.py`):
#
# | tire | source | parameters |
# |---|---|---|
# | hybrid (substitute) | `presets.explorer_tire("hybrid")`, §4 dry-asphalt set | σ0x = 150 1/m, σ0y = 100 1/m, μ_s = 1.2, μ_c = 0.8, v_s = 3.1 m/s, L = 0.20 m, F_n0 = m g/4 = 4905 N |
# | Magic Formula (substitute) | `presets.explorer_tire("magic")`, fitted by hand to the hybrid curves at F_n0 | B = 8.7, C = 1.9, E = 0.97, μ = 0.91; B_x = 14, C_x = 1.65, E_x = 0.3; fixed coefficients, so F/F_n is the same at every load |
# | hybrid (fitted) | `presets.explorer_tire_fitted()`, `presets_data/hybrid_fit_magic.json` (`scripts/calibrate_lugre.py`, optax L-BFGS) | σ0x, σ0y, μ_s, μ_c, v_s fitted to the Magic Formula substitute over s ∈ [−1, 1], α ∈ [−20°, 20°], F_n ∈ {0.5, 1, 1.5}·F_n0 |
# | Fiala (table only) | `presets.explorer_tire("fiala")` | C_α = 15 F_n/rad, μ = 0.91 (brush model, same lateral stiffness and peak) |
#
# **What differs from the paper.** The paper's hybrid parameters were fitted to test data and
# CarSim; its Magic Formula is a published tire [22] with its own load dependence. Here both sides
# of the comparison are substitutes: the Magic Formula reference has load-independent coefficients
# (forces linear in F_n), whereas the hybrid model's peak friction falls with load. So the
# comparison shows how closely the hybrid *structure* can follow a Magic Formula, not the paper's
# numbers. Forces are per tire, in the wheel-plane frame (s > 0 traction, α > 0 gives F_y > 0).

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
from importlib import resources

from pendjax import calibrate, presets
from pendjax.plot import tires as tire_plots
from pendjax.tires import NOMINAL_LOAD

VX = 25.0                                           # wheel speed, m/s (as in Fig. 3)
LOADS = [f * NOMINAL_LOAD for f in (0.5, 1.0, 1.5)]  # normal loads F_n, N
PEAK_POINTS = 2001 if FULL else 401                 # samples of s ∈ [0, 1] and α ∈ [0°, 30°] for the peaks

TIRES = {
    "hybrid (substitute)": presets.explorer_tire("hybrid"),
    "hybrid (fitted)": presets.explorer_tire_fitted(),
    "Magic Formula": presets.explorer_tire("magic"),
}

# %% [markdown]
# ## Fig. 3: F_x(s) at α = 0 under three normal loads
#
# Colours are the loads, line styles the tires.

# %%
fig = tire_plots.longitudinal_curves(TIRES, LOADS, vx=VX)
gallery.save_figure(fig, "fig03_fx")

# %% [markdown]
# The same curves per unit load, F_x/F_n: the Magic Formula substitute collapses onto one curve
# (fixed coefficients), while the hybrid model's peak friction and its slip at the peak change
# with load (the slip stiffness C_s = (3/4) σ0x L F_n0 does not depend on F_n, so C_s/F_n falls).

# %%
fig = tire_plots.longitudinal_curves(TIRES, LOADS, vx=VX, normalise=True)
gallery.save_figure(fig, "fig03_fx_normalised")

# %% [markdown]
# ## F_y(α) at s = 0 (the lateral counterpart of Fig. 3)

# %%
fig = tire_plots.lateral_curves(TIRES, LOADS, vx=VX)
gallery.save_figure(fig, "fig03_fy")

# %% [markdown]
# ## Peak values and small-slip stiffnesses (§3.5 table)
#
# Peak F_x/F_n over s ∈ [0, 1] and the slip where it occurs, F_x/F_n at s = 1 (spinning wheel),
# peak F_y/F_n over α ∈ [0°, 30°] and its α, and the stiffnesses C_s = ∂F_x/∂s and
# C_α = ∂F_y/∂α at zero slip by automatic differentiation (`jax.grad`), per unit load.

# %%
def first_max(x):
    """Index of the first sample at the maximum of x (a plateau, as the Fiala tire's, counts from its start)."""
    return int(np.flatnonzero(x >= x.max() - 1e-9 * abs(x.max()))[0])


def peak_row(name, tire, Fn):
    s = np.linspace(0.0, 1.0, PEAK_POINTS)
    a = np.radians(np.linspace(0.0, 30.0, PEAK_POINTS))
    Fx = np.asarray(tire.forces(0.0 * s, s, Fn + 0.0 * s, VX)[0]) / Fn
    Fy = np.asarray(tire.forces(a, 0.0 * a, Fn + 0.0 * a, VX)[1]) / Fn
    C_s = jax.grad(lambda x: tire.forces(0.0, x, Fn, VX)[0])(0.0)    # N per unit slip
    C_a = jax.grad(lambda x: tire.forces(x, 0.0, Fn, VX)[1])(0.0)    # N/rad
    i, j = first_max(Fx), first_max(Fy)
    return {"tire": name, "Fn_N": Fn, "Fn_over_Fn0": Fn / NOMINAL_LOAD,
            "peak_Fx_over_Fn": Fx[i], "s_at_peak": s[i], "Fx_over_Fn_at_s1": Fx[-1],
            "Cs_over_Fn": float(C_s) / Fn, "peak_Fy_over_Fn": Fy[j],
            "alpha_at_peak_deg": np.degrees(a[j]), "Ca_over_Fn_per_rad": float(C_a) / Fn}


peak_tires = {**TIRES, "Fiala": presets.explorer_tire("fiala")}
peaks = [peak_row(name, tire, Fn) for name, tire in peak_tires.items() for Fn in LOADS]
print(f"{'tire':<20}{'Fn/Fn0':>7}{'Fx/Fn max':>10}{'at s':>7}{'Fx/Fn(1)':>9}{'Cs/Fn':>7}"
      f"{'Fy/Fn max':>10}{'at α°':>7}{'Cα/Fn':>7}")
for r in peaks:
    print(f"{r['tire']:<20}{r['Fn_over_Fn0']:>7.2f}{r['peak_Fx_over_Fn']:>10.3f}{r['s_at_peak']:>7.3f}"
          f"{r['Fx_over_Fn_at_s1']:>9.3f}{r['Cs_over_Fn']:>7.1f}{r['peak_Fy_over_Fn']:>10.3f}"
          f"{r['alpha_at_peak_deg']:>7.1f}{r['Ca_over_Fn_per_rad']:>7.1f}")
gallery.save_table(peaks, "tire_peaks")

# %% [markdown]
# The autodiff stiffnesses of the hybrid tire agree with its closed forms
# C_s = (3/4) σ0x L F_n0 and C_α = (3/4) σ0y L F_n0, which do not depend on the load:

# %%
for name in ("hybrid (substitute)", "hybrid (fitted)"):
    tire = TIRES[name]
    for r in (r for r in peaks if r["tire"] == name):
        assert np.isclose(r["Cs_over_Fn"] * r["Fn_N"], float(tire.slip_stiffness()), rtol=1e-9)
        assert np.isclose(r["Ca_over_Fn_per_rad"] * r["Fn_N"], float(tire.cornering_stiffness()), rtol=1e-9)
    print(f"{name:<20} C_s = {float(tire.slip_stiffness()):7.0f} N,  C_α = {float(tire.cornering_stiffness()):7.0f} N/rad"
          " (autodiff = closed form at every load)")

# %% [markdown]
# The substitute hybrid rows are close to the §3.5 table of `docs/paper.md`: the F_y
# columns and both stiffnesses agree (peak F_y/F_n 0.97, 0.91, 0.88 at α ≈ 5.5°, 11.6°, 17.6°;
# C_s/F_n 45, 22.5, 15; C_α/F_n 30, 15, 10 per rad); the F_x peaks are 1–3 % lower and at slightly
# larger slip (0.065, 0.135, 0.21 against 0.06, 0.12, 0.18), and F_x/F_n at s = 1 is μ_c = 0.80
# (the spinning-wheel limit of this slip ratio) where the table has g(25 m/s) = 0.82. Either way
# the hybrid model's peak friction falls with load and its peak moves to larger slip, whereas the
# Magic Formula and Fiala rows are the same at every load (forces linear in F_n). The fitted
# hybrid is stiffer (C_s/F_n = 34 at F_n0 against the Magic Formula's 21) and peaks earlier: the
# fit trades the small-slip slope for the shape past the peak, where most samples lie.

# %% [markdown]
# ## Fit error of the fitted hybrid tire
#
# RMS and maximum force error against the Magic Formula substitute on the fit's own samples
# (F_x(s) at α = 0 for s ∈ [−1, 1], F_y(α) at s = 0 for α ∈ [−20°, 20°]), per unit load, for the
# §4 substitute hybrid (the fit's start) and the fitted one (`calibrate.tire_fit_error`).

# %%
data = calibrate.tire_fit_data(TIRES["Magic Formula"], loads=LOADS, vx=VX)
fit_rows = []
for name in ("hybrid (substitute)", "hybrid (fitted)"):
    e = calibrate.tire_fit_error(TIRES[name], data)
    for k, Fn in enumerate(LOADS):
        fit_rows.append({"tire": name, "Fn_over_Fn0": Fn / NOMINAL_LOAD,
                         "rms_Fx_over_Fn": e.rms_x[k], "max_Fx_over_Fn": e.max_x[k],
                         "rms_Fy_over_Fn": e.rms_y[k], "max_Fy_over_Fn": e.max_y[k]})
    print(f"{name:<20} overall RMS error {e.rms:.4f} F_n")
print(f"{'tire':<20}{'Fn/Fn0':>7}{'Fx RMS':>8}{'Fx max':>8}{'Fy RMS':>8}{'Fy max':>8}   (units of F_n)")
for r in fit_rows:
    print(f"{r['tire']:<20}{r['Fn_over_Fn0']:>7.2f}{r['rms_Fx_over_Fn']:>8.3f}{r['max_Fx_over_Fn']:>8.3f}"
          f"{r['rms_Fy_over_Fn']:>8.3f}{r['max_Fy_over_Fn']:>8.3f}")
gallery.save_table(fit_rows, "tire_fit_error")

record = json.loads((resources.files("pendjax") / "presets_data" / "hybrid_fit_magic.json").read_text())
stored = record["error_per_unit_load"]
assert np.isclose(calibrate.tire_fit_error(TIRES["hybrid (fitted)"], data).rms, stored["rms"], rtol=1e-6)  # [fact 10]
print(f"stored with the preset: overall RMS {stored['rms']:.4f} F_n (matches)")

# %% [markdown]
# The fit lowers the overall RMS error from 0.147 F_n to 0.093 F_n, but not to zero: one set of
# friction parameters cannot follow a load-linear Magic Formula at every load, because the hybrid
# model's peak friction and its slip at the peak change with load. The nominal load fits best
# (RMS ≈ 0.06 F_n in F_x and F_y); at half load the largest error even grows (F_x max 0.37 F_n,
# near the peak, where the fitted hybrid is steeper).

# %% [markdown]
# ## Remark 2: combined slip
#
# At the nominal load, F_y(α) with the wheel held at a slip ratio s (traction), and F_x(s) with
# the tire held at a slip angle α: the more one direction uses of the friction, the less is left
# for the other. Forces per unit load.

# %%
COMBINED_SLIPS = (0.0, 0.05, 0.1, 0.2)        # held slip ratios, –
COMBINED_ANGLES = (0.0, 2.0, 5.0, 10.0)       # held slip angles, deg
fig = tire_plots.combined_slip(TIRES, NOMINAL_LOAD, vx=VX, slips=COMBINED_SLIPS, alphas_deg=COMBINED_ANGLES)
gallery.save_figure(fig, "remark2_combined")

# %% [markdown]
# The combined-slip envelope: F_y against F_x as the slip ratio runs from locked (s = −1) to
# spinning (s = 1) at fixed slip angles.

# %%
fig = tire_plots.friction_envelope(TIRES, NOMINAL_LOAD, vx=VX)
gallery.save_figure(fig, "remark2_envelope")

# %% [markdown]
# How similar, in numbers: the RMS difference between the fitted hybrid tire and the Magic Formula
# over α ∈ [−20°, 20°] at each held s (F_y), and over s ∈ [−1, 1] at each held α (F_x), per unit
# load. The fit saw only s = 0 and α = 0 curves; the held-slip rows are a prediction.

# %%
def rms_difference(alpha, slip):
    """RMS over the samples of (F_x, F_y) of the fitted hybrid minus the Magic Formula, per F_n."""
    Fn = NOMINAL_LOAD + 0.0 * alpha
    F = [np.asarray(TIRES[name].forces(alpha, slip, Fn, VX)) for name in ("hybrid (fitted)", "Magic Formula")]
    return np.sqrt(np.mean((F[0] - F[1]) ** 2, axis=1)) / NOMINAL_LOAD


a = np.radians(np.linspace(-20.0, 20.0, tire_plots.SAMPLES))
s = np.linspace(-1.0, 1.0, tire_plots.SAMPLES)
combined_rows = ([{"held": f"s = {x:g}", "force": "F_y", "rms_difference_over_Fn": rms_difference(a, x + 0 * a)[1]}
                  for x in COMBINED_SLIPS]
                 + [{"held": f"alpha = {x:g} deg", "force": "F_x",
                     "rms_difference_over_Fn": rms_difference(np.radians(x) + 0 * s, s)[0]}
                    for x in COMBINED_ANGLES])
for r in combined_rows:
    print(f"{r['force']} at held {r['held']:<14} RMS difference {r['rms_difference_over_Fn']:.4f} F_n")
gallery.save_table(combined_rows, "remark2_combined_difference")

# %% [markdown]
# As Remark 2 says, at nonzero slip the two models behave alike: the held-slip curves keep their
# ordering and peak levels, the envelopes have the same friction-circle shape, and the RMS
# difference between the fitted hybrid and the Magic Formula stays at 0.03–0.08 F_n, the size of
# the pure-slip fit error at this load (≈ 0.06 F_n), although the fit never saw combined slip. The
# substitute hybrid (not fitted) differs more at small slip angles: its α = 2° and 5° envelopes
# are flat-topped, its lateral force hardly drops as the longitudinal force builds up until the
# friction limit is near. The largest differences sit at
# large slip (sliding), where the hybrid force follows the Stribeck curve g(‖v_r‖) and the Magic
# Formula its curvature factor E.
