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
# # Phase portraits, the stable region and the saddle-node bifurcation (Figs. 4 and 5)
#
# Reproduces, for the (β_r, r) single-track model of docs/model.md §3 with hybrid LuGre tires:
#
# - **Fig. 4(a)**: the (β_r, r) phase portrait at δ = 0, v_x = 25 m/s — one stable equilibrium at
#   the origin, two saddles, their stable manifolds (separatrices) bounding the shaded stable region;
# - **Fig. 4(b)**: every equilibrium branch against the steering angle δ (stable ●, saddle □,
#   unstable ■), by continuation from every equilibrium at δ = 0 and at the ends of the range, as
#   the paper draws it (the equilibria trajectory in the (β_r, r) plane) and as β_r*(δ), r*(δ),
#   with the saddle-node at δ_c (the paper: "around 3.3 degs") marked;
# - **Fig. 5**: the portrait at slip ratio 0 and 0.1 (both axles);
# - the **β versus β_r** comparison: the same stable regions drawn in the side-slip angle β of the
#   centre of gravity, and why the paper (and industrial practice) states stability in β_r;
# - the **three stability labels** of a state (○ stable, ★ unstable but a stable region exists,
#   △ unstable with no stable region) over the window, below and above δ_c.
#
# **Substitute parameters.** The paper's Ford Explorer data are not public. We use
# `pendjax.presets.ford_explorer_paper()`: the Table II substitute of docs/paper.md §4
# (m = 2000 kg, I_z = m l_f l_r, hybrid LuGre tires of the §4 friction table) with l_f/l and the rear
# tire's friction calibrated by `scripts/calibrate_paper_preset.py` so that δ_c = 3.3° at 25 m/s, as
# the paper reports. (The uncalibrated substitute `ford_explorer("hybrid")` saturates its front axle
# first and has no saddle-node at all.) The portrait's numbers therefore match the paper's
# qualitatively — one stable node, two saddles, δ_c ≈ 3.3° — not to the digit.

# %%
import jax

jax.config.update("jax_enable_x64", True)   # this notebook's choice; the library never sets it
import matplotlib.pyplot as plt
import numpy as np

import pendjax as pj
from pendjax import gallery
from pendjax.bifurcation import equilibrium_branches
from pendjax.plot import LABEL_STYLES, branch_diagram, labelled_scatter

FULL = gallery.full_size()   # PENDJAX_SIZE=reduced (the test suite) runs small sizes
N_GRID = 201 if FULL else 41          # label grid per axis of the portraits
N_DELTA = 161 if FULL else 41         # steering angles of Fig. 4(b)
N_LABEL = 25 if FULL else 9           # states per axis of the label map
print(f"size: {gallery.size()}; figures go to {gallery.figure_dir()}")

# %% [markdown]
# ## The model and its equilibria at δ = 0
#
# Equilibria are all roots of f(β_r, r) = 0 in the escape box, each classified from the
# eigenvalues of its Jacobian.

# %%
model = pj.presets.ford_explorer_paper()
VX = 25.0
nominal = pj.Condition(vx=VX)
eq0 = pj.equilibria(model, nominal)
KIND = {pj.STABLE: "stable", pj.SADDLE: "saddle", pj.UNSTABLE: "unstable"}
for p, k, v in zip(np.asarray(eq0.points), np.asarray(eq0.kind), np.asarray(eq0.valid)):
    if v:
        lam = np.linalg.eigvals(np.asarray(model.jacobian(p, nominal)))
        print(f"β_r = {np.degrees(p[0]):+7.2f}°, r = {p[1]:+.4f} rad/s: {KIND[int(k)]:8s} "
              f"eigenvalues {np.round(lam, 3)}")
kinds0 = sorted(KIND[int(k)] for k, v in zip(np.asarray(eq0.kind), np.asarray(eq0.valid)) if v)
assert kinds0 == ["saddle", "saddle", "stable"], kinds0   # the paper's Fig. 4(a) topology [fact 13]

# %% [markdown]
# ## Stable regions of several conditions in one batch
#
# One `stable_region` call (method "both": grid labels and traced separatrices) serves Fig. 4(a),
# Fig. 5 and the β comparison: δ = 0 at slip 0 and 0.1, and δ = 1.5°, 3° at slip 0.

# %%
grid = pj.StateGrid(beta_r=(-0.5, 0.5, N_GRID), r=(-1.5, 1.5, N_GRID))
cases = {"δ = 0": (0.0, 0.0), "δ = 0, s = 0.1": (0.0, 0.1),
         "δ = 1.5°": (np.radians(1.5), 0.0), "δ = 3°": (np.radians(3.0), 0.0)}
deltas, slips = (np.array(v) for v in zip(*cases.values()))
conds = pj.Condition(delta=deltas, vx=VX, slip_f=slips, slip_r=slips)
regions = pj.stable_region(model, conds, grid, method="both")
region = {name: jax.tree.map(lambda a, i=i: a[i], regions) for i, name in enumerate(cases)}
case_cond = {name: pj.Condition(delta=d, vx=VX, slip_f=s, slip_r=s)
             for name, (d, s) in cases.items()}
for name, reg in region.items():
    print(f"{name:16s} area {float(reg.summary.area):.4f} rad²/s, grid/separatrix disagreements "
          f"{int(reg.summary.unexplained)}, undecided points {int(reg.summary.counts[2])}")

# %% [markdown]
# ## Fig. 4(a): the phase portrait at δ = 0
#
# Grey: the vector field; blue: sample trajectories from the window's edge; red: the saddles'
# stable manifolds; green: the stable region (grid labels). ● stable equilibrium, □ saddle.

# %%
fig, ax = plt.subplots(figsize=(7, 5.5))
pj.plot.phase_portrait(model, case_cond["δ = 0"], ax=ax, grid=grid, region=region["δ = 0"],
                       degrees=True)
ax.set_title(f"Fig. 4(a): δ = 0, v_x = {VX:g} m/s, s_f = s_r = 0, ΔF = 0")
gallery.save_figure(fig, "fig04a_portrait")

# %% [markdown]
# The portrait is point-symmetric about the origin at δ = 0 (f(−x) = −f(x)): a check on the
# computed region, independent of how it was computed.

# %%
st = np.asarray(region["δ = 0"].stable)
mismatch = np.mean(st != st[::-1, ::-1])
print(f"cells whose mirror image has the other label: {100 * mismatch:.2f} %")
assert mismatch < 0.02

# %% [markdown]
# ## Fig. 4(b): the equilibrium branches against δ and the saddle-node at δ_c
#
# `equilibrium_branches` follows every equilibrium found at δ = 0 and at δ = ±δ_max (so branches
# that never reach δ = 0 inside the window are found too) both ways in δ by pseudo-arclength
# continuation, round the folds, and classifies every point from its Jacobian. A fold where a
# stable equilibrium meets a saddle is the saddle-node; `pj.critical_steering` (the primary branch
# alone) must put δ_c at the same δ.
#
# Panel (a) is the paper's drawing: the equilibria trajectory in the (β_r, r) plane as δ changes,
# one marker per equilibrium at evenly spaced δ (● stable, □ saddle, ■ unstable; ✕ the fold).
# Every equilibrium lies on the curve r = l F_yr(β_r)/(l_f m v_x) (the front force at ṙ = 0 is
# l_r F_yr/l_f), so δ only moves the equilibria along it. Panels (b), (c): β_r* and r* against δ.

# %%
delta_c = float(pj.critical_steering(model, nominal))
print(f"δ_c = {np.degrees(delta_c):.4f}° (paper: ≈ 3.3°)")
branch_options = pj.ContinuationOptions(delta_max=1.75 * delta_c, h_max=0.005, max_steps=800)
diagram = equilibrium_branches(model, nominal, branch_options)
fig = branch_diagram(diagram)
fig.suptitle(f"Fig. 4(b): equilibrium branches against δ, v_x = {VX:g} m/s (the paper's car)")
gallery.save_figure(fig, "fig04b_branches")
for b in diagram.branches:
    found = {KIND[int(k)]: int(np.sum(b.kinds == k)) for k in np.unique(b.kinds)}
    print(f"branch from seed δ = {np.degrees(b.seed[2]):+.2f}°: {len(b.points)} points, "
          f"δ ∈ [{np.degrees(b.points[:, 2].min()):.2f}°, {np.degrees(b.points[:, 2].max()):.2f}°], {found}")
for f in diagram.folds:
    print(f"fold at δ = {np.degrees(f.point[2]):+.4f}°, (β_r, r) = ({np.degrees(f.point[0]):+.2f}°, "
          f"{f.point[1]:+.4f} rad/s), {'saddle-node' if f.saddle_node else 'kinds ' + str(f.kinds)}")

# %% [markdown]
# The paper's facts, checked on the diagram: "the stable equilibrium ... moves towards saddle point
# #1" and "at a critical steering angle, the stable equilibrium will merge with the unstable
# saddle equilibrium and then there is no stable region" at "around 3.3 degs": one S-shaped branch
# through the origin, stable between the two saddle-nodes at ±δ_c, saddles outside them.
# Completeness: every equilibrium an independent search (`pj.equilibria` on a δ sweep) finds lies
# on a traced branch, with the same kind.

# %%
nodes = diagram.saddle_nodes
assert len(nodes) == 2 and len(diagram.folds) == 2
np.testing.assert_allclose([f.point[2] for f in nodes], [-delta_c, delta_c], rtol=1e-6)
assert abs(np.degrees(delta_c) - 3.3) < 0.05  # [fact 16]
sweep = np.linspace(-1.6 * delta_c, 1.6 * delta_c, N_DELTA)
eq = pj.equilibria(model, pj.Condition(delta=sweep, vx=VX))
pts, kinds, valid = np.asarray(eq.points), np.asarray(eq.kind), np.asarray(eq.valid)
found = np.array([[*pts[i, k], sweep[i]] for i in range(len(sweep)) for k in range(pts.shape[1]) if valid[i, k]])
assert diagram.distance(found).max() < 2e-3, diagram.distance(found).max()
sampled, sampled_kinds = diagram.sample(sweep)
assert len(sampled) == len(found)
stable_pts = sampled[sampled_kinds == pj.STABLE]
assert np.all(np.abs(stable_pts[:, 2]) <= delta_c * (1 + 1e-9))      # stable only up to ±δ_c
assert np.all(sampled_kinds[np.abs(sampled[:, 2]) > delta_c] == pj.SADDLE)
print(f"{len(found)} equilibria of the sweep, all on the traced branches "
      f"(largest distance {diagram.distance(found).max():.1e})")
# "it moves towards to saddle point #1": the stable point's distance to the nearer saddle falls
steps = np.linspace(0.0, 0.99 * delta_c, 12)
gap = []
for d in steps:
    p_d, k_d = diagram.sample([d])
    st, sad = p_d[k_d == pj.STABLE][0], p_d[k_d == pj.SADDLE]
    gap.append(np.min(np.hypot(np.degrees(sad[:, 0] - st[0]), sad[:, 1] - st[1])))
assert np.all(np.diff(gap) < 0), gap  # [fact 14]
print("distance of the stable equilibrium to saddle #1 (deg, rad/s mixed) from δ = 0 to 0.99 δ_c:",
      np.round(gap, 2))

# %% [markdown]
# **Not reproduced: the solid squares after the bifurcation.** The paper plots "unstable
# equilibria (solid squares) after the bifurcation occurs". The calibrated car has none: past
# ±δ_c the only equilibrium left in the window is the far saddle (□), and no unstable node or focus
# exists anywhere on the branches (✕ marks the merged point, the paper's "first solid square").
# Unstable equilibria do exist for the uncalibrated, front-limited substitute
# `ford_explorer("hybrid")`: there saddle #1 meets an unstable node (■) at a fold near 2.5°
# (docs/paper.md §4), while its stable branch never folds; shown below for comparison. Which
# topology the paper's car has cannot be decided without its data.

# %%
substitute = pj.presets.ford_explorer("hybrid")
diagram_sub = equilibrium_branches(substitute, nominal, branch_options)
fig = branch_diagram(diagram_sub)
fig.suptitle(f"Equilibrium branches of the front-limited substitute ford_explorer('hybrid'), v_x = {VX:g} m/s")
gallery.save_figure(fig, "fig04b_substitute")
kinds_paper = set(np.concatenate([b.kinds for b in diagram.branches]).tolist())
kinds_sub = set(np.concatenate([b.kinds for b in diagram_sub.branches]).tolist())
assert pj.UNSTABLE not in kinds_paper                               # the paper's ■: not reproduced [fact 17]
assert pj.UNSTABLE in kinds_sub and not diagram_sub.saddle_nodes
assert all(f.kinds == (pj.SADDLE, pj.UNSTABLE) for f in diagram_sub.folds)
print("paper's car: kinds", sorted(KIND[k] for k in kinds_paper), "; substitute: kinds",
      sorted(KIND[k] for k in kinds_sub), ", folds", [f"{np.degrees(f.point[2]):+.2f}°" for f in diagram_sub.folds])

# %% [markdown]
# Check of the fold against the equilibrium sweep (independent of the continuation): a stable
# equilibrium exists on every sampled δ below δ_c and on none above it.

# %%
has_stable = np.any(valid & (kinds == pj.STABLE), axis=1)
assert has_stable[np.abs(sweep) < 0.98 * delta_c].all()
assert not has_stable[np.abs(sweep) > 1.02 * delta_c].any()
print("stable equilibrium exists exactly for |δ| < δ_c on the sweep")

# %% [markdown]
# ## Fig. 5: slip ratio 0 versus 0.1
#
# A slip ratio on both axles uses part of each tire's friction longitudinally, so less is left for
# the lateral force: the saddles move inward and the stable region shrinks.

# %%
fig, axes = plt.subplots(1, 2, figsize=(13, 5.2), sharey=True)
for ax, name in zip(axes, ("δ = 0", "δ = 0, s = 0.1")):
    pj.plot.phase_portrait(model, case_cond[name], ax=ax, grid=grid, region=region[name],
                           degrees=True)
    s = float(case_cond[name].slip_f)
    ax.set_title(f"s_f = s_r = {s:g}: area {float(region[name].summary.area):.3f} rad²/s")
fig.suptitle(f"Fig. 5: δ = 0, v_x = {VX:g} m/s")
gallery.save_figure(fig, "fig05_slip")
shrink = float(region["δ = 0, s = 0.1"].summary.area) / float(region["δ = 0"].summary.area)
print(f"area at s = 0.1 over the area at s = 0: {shrink:.2f}")
assert shrink < 0.85  # "much smaller": at least 15 % smaller (the paper's slip value is lost) [fact 18]

# %% [markdown]
# ## β versus β_r
#
# The paper states stability in the rear slip angle β_r rather than the side-slip angle β of the
# centre of gravity. With frozen v_x the two are one coordinate change apart,
# tan β = tan β_r + l_r r / v_x (docs/model.md §3), so the regions below are the same sets drawn
# twice. In β_r the rear tire's slip angle *is* the state (α_r = −β_r) and does not depend on δ:
# the rear axle's saturation (its force peak, dotted) is a fixed vertical line, and the boundary of
# the region reads directly as a rear-tire specification. In β the same sets are sheared by
# l_r r / v_x, and the rear tire's peak moves with r.

# %%
beta_r_axis, r_axis = grid.axes()
B, R = np.meshgrid(beta_r_axis, r_axis, indexing="ij")
to_beta = np.arctan(np.tan(B) + float(model.vehicle.lr) * R / VX)
alphas = np.radians(np.linspace(0.0, 25.0, 2001))
veh = model.vehicle
rear_tire_load = float(veh.m) * 9.81 * float(veh.lf / veh.l) / 2       # N, ΔF = 0
_, fy = model.rear.forces(alphas, 0.0 * alphas, 0.0 * alphas + rear_tire_load, VX)
alpha_peak = float(alphas[np.argmax(np.asarray(fy))])
fig, axes = plt.subplots(1, 2, figsize=(12, 5), sharey=True)
colors = {"δ = 0": "tab:green", "δ = 1.5°": "tab:orange", "δ = 3°": "tab:purple"}
for ax, x, xlabel in ((axes[0], B, "β_r [deg]"), (axes[1], to_beta, "β [deg]")):
    for name, color in colors.items():
        ax.contour(np.degrees(x), R, np.asarray(region[name].stable).astype(float), levels=[0.5],
                   colors=[color])
        ax.plot([], [], color=color, label=f"stable region, {name}")
    ax.set_xlabel(xlabel)
    ax.grid(alpha=0.3)
for side in (-1, 1):
    axes[0].axvline(side * np.degrees(alpha_peak), color="k", ls=":", lw=1)
    beta_peak = np.degrees(np.arctan(np.tan(side * alpha_peak) + float(model.vehicle.lr) * r_axis / VX))
    axes[1].plot(beta_peak, r_axis, color="k", ls=":", lw=1,
                 label="rear tire at its force peak" if side == 1 else None)
axes[0].set_ylabel("r [rad/s]")
axes[1].legend(fontsize=8, loc="upper left")
axes[0].set_title("(β_r, r): rear-tire peak |α_r| = |β_r| is fixed")
axes[1].set_title("(β, r): the same sets, sheared by l_r r / v_x")
fig.suptitle(f"Stable regions in β_r and in β, v_x = {VX:g} m/s")
gallery.save_figure(fig, "beta_vs_beta_r")
# β is increasing in β_r at each r: the map is one-to-one, so the β-region is the β_r-region's image
assert np.all(np.diff(to_beta, axis=0) > 0)  # the same sets, not a more precise one [fact 1]
print(f"rear tire force peak at α = {np.degrees(alpha_peak):.2f}°")

# %% [markdown]
# ## The three stability labels
#
# `pj.classify_states` labels each state under its own condition: ○ stable (inside the stable
# region), ★ unstable but a stable region exists, △ unstable and no stable region (past δ_c).

# %%
label_deltas = np.array([0.0, 0.8 * delta_c, 1.2 * delta_c])
states = np.stack(np.meshgrid(np.linspace(-0.45, 0.45, N_LABEL), np.linspace(-1.4, 1.4, N_LABEL),
                              indexing="ij"), -1)
labels = np.asarray(pj.classify_states(
    model, np.broadcast_to(states, (3,) + states.shape),
    pj.Condition(delta=label_deltas[:, None, None], vx=VX)))
fig, axes = plt.subplots(1, 3, figsize=(15, 4.8), sharey=True)
for ax, d, lab in zip(axes, label_deltas, labels):
    labelled_scatter(ax, np.degrees(states[..., 0]).ravel(), states[..., 1].ravel(), lab.ravel(),
                     s=22)
    ax.set_title(f"δ = {np.degrees(d):.2f}° ({d / delta_c:.1f} δ_c)")
    ax.set_xlabel("β_r [deg]")
axes[0].set_ylabel("r [rad/s]")
legend = {t: h for ax in axes for h, t in zip(*ax.get_legend_handles_labels())}
fig.legend(legend.values(), legend.keys(), loc="lower center", ncol=len(legend), fontsize=9)
fig.subplots_adjust(bottom=0.2)
fig.suptitle(f"Stability label of each state, v_x = {VX:g} m/s")
gallery.save_figure(fig, "stability_labels")
names = {v: s["label"] for v, s in LABEL_STYLES.items()}
for d, lab in zip(label_deltas, labels):
    counts = {names[v]: int(np.sum(lab == v)) for v in LABEL_STYLES}
    print(f"δ = {np.degrees(d):5.2f}°: {counts}")
assert np.all(labels[2] == pj.NO_STABLE_REGION)             # past the saddle-node [fact 23]
assert labels[0][N_LABEL // 2, N_LABEL // 2] == pj.STABLE_STATE   # the origin at δ = 0
