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
# # Agility and the pendulum turn: racing driver against typical driver (Figs. 7–14, Table III)
#
# **Reproduces** the paper's §IV–V comparison: a racing driver's pendulum turn (a "Scandinavian
# flick": counter-steer, brake, steer hard into the turn, slide, steer back), then the MacAdam
# preview driver ("typical driver") on the same track at two aggressiveness levels. For each run:
#
# - **Table III**: travel time, the functional agility metrics J̄ = J_L (mean lateral jerk, (13))
#   and Ā = A_L (mean relative lateral acceleration, (17)), max |β_r| and the fraction of time in
#   each stability label;
# - **Fig. 11**: β_r and r along the track, with the stability label of each instant;
# - **Figs. 12, 13**: the (β_r, r, t) paths with the labels;
# - **Fig. 14**: J(s), A(s) and J against A;
# - and, since they come for free from the same simulation, **Figs. 7–10**: the track, the racing
#   driver's per-tire signals, inputs and motion.
#
# The stability label of an instant is that of the frozen (β_r, r) model at the instant's
# condition (δ, v_x, axle slip ratios, each its wheels' slips weighted by their loads, ΔF = a_x h/(g l)): ○ stable (inside the stable region),
# ★ unstable while a stable region exists, △ no stable region at all (docs/model.md §5).
#
# **Substitute parameters** (`pendjax.manoeuvre.pendulum`; docs/paper.md §4, §7):
#
# | part | the paper | here |
# |---|---|---|
# | vehicle | instrumented Ford Explorer, CarSim model | the paper's car `presets.ford_explorer_paper()` (the Table II substitute calibrated to δ_c = 3.3°: m = 2000 kg, l_f = 1.277 m, l_r = 1.573 m, I_z = m l_f l_r, h = 0.70 m) as the two-track (four-wheel) model `manoeuvre.paper_twotrack()`, T = 1.50 m |
# | tire | hybrid model, Table I | its hybrid LuGre tires (§4 dry-asphalt set; rear friction × 0.912 from the calibration), F_n0 = m g/4 |
# | racing driver | measured test data (not public) | reconstructed open-loop inputs `pendjax/manoeuvre/data/pendulum_inputs.csv`: **synthetic**, hand-tuned on this car to the event timing of §IV-A; its path is the track |
# | typical driver | CarSim's MacAdam driver, velocity profile [28] | `manoeuvre.PreviewDriver` (MacAdam optimal preview, 1 s preview, 0.1 s lag) on a forward–backward velocity profile with a_x,max = 1.5 and 3 m/s² bounding acceleration and braking alike (the paper's "magnitude of maximum longitudinal acceleration"), the vehicle braking limit 0.8 g only as an outer bound (`BRAKING_LIMIT`; its value is unknown), a_y,max = 0.5 g (`TYPICAL_AY_MAX`, unknown in the paper), no speed cap, starting at the racing driver's 20 m/s; its car brakes each wheel in proportion to its load and has a wheel-slip limiter at \|s\| = 0.1 (`manoeuvre.brakes.typical_brakes`, ABS-like; the front share is the ideal one at a_x,max) |
# | labels | §5 on each instant | `pendjax.region.classify_states` on the same car's frozen (β_r, r) model, every n-th 10 ms sample |
#
# **What differs from the paper.** There is no test data: the "racing driver" is a simulation of
# inputs written to reproduce the paper's described timing, so the Table III numbers are ours,
# not the paper's (which were not recovered), and there is no testing-vs-CarSim row. Fig. 10
# shows the simulation only. Each qualitative fact of the paper is asserted below with the
# sentence it checks; where the substitute data give a different answer, the cell says so and
# asserts what we find instead (docs/paper.md §10).

# %%
import jax
jax.config.update("jax_enable_x64", True)   # this notebook's choice; the library never sets it
import numpy as np
import pendjax as pj
from pendjax import gallery

FULL = gallery.full_size()   # PENDJAX_SIZE=reduced (the test suite) runs small sizes

# %%
from pendjax.manoeuvre import agility_correlations, compare, counterfactual_labels, paper_twotrack
from pendjax.manoeuvre import pendulum as pendulum
from pendjax.plot import pendulum as figures

AX_MAX = (1.5, 3.0)                     # typical driver's a_x,max, m/s²
LABEL_EVERY = 5 if FULL else 25         # label every n-th 10 ms output sample (50 ms vs 0.25 s)
T_TYPICAL = 40.0 if FULL else 20.0      # longest typical-driver run, s (both finish in ≈ 14 s)
TURN = (100.0, 170.0)                   # the turn on the track (arclength, m): counter-steer to exit
print(f"size: {gallery.size()}; figures go to {gallery.figure_dir()}")

# %% [markdown]
# ## The runs
#
# `compare` simulates the racing driver's inputs for 12 s from a straight start at 20 m/s on the
# paper's car, takes the path as the track, runs the typical driver on it at each a_x,max up to
# the track's end, and labels the instants with the region engine on the same car. A_L is
# normalised by a_max = max |a_y| of the racing run (the paper estimates it from the test data).

# %%
model = paper_twotrack()
runs = compare(model, ax_maxes=AX_MAX, label_every=LABEL_EVERY, t_typical=T_TYPICAL,
               require_finish=True)
racing, typical = runs[0], runs[1:]
slow, fast = typical
labeler = pendulum.region_labeler(pendulum.rear_slip_model(model))

# %% [markdown]
# ## Table III: travel time and agility

# %%
rows = figures.table3(runs)
for row, run in zip(rows, runs):
    row.update({f"turn_frac_{k}": v for k, v in run.label_fractions(TURN).items()})
gallery.save_table(rows, "table3")
print(figures.format_table3(rows))

# %% [markdown]
# The paper's Table III facts:
#
# - "the larger a_x,max used in the race car model to generate the velocity profile, the shorter
#   travel time and larger agility metrics J_L and A_L" — reproduced;
# - "It is clear that the racing car driver outperforms the typical driver in both the travel time
#   and the agility metrics" — reproduced;
# - "under a typical human driver, the rear side slip angle is much smaller (maximum less than
#   5 degs) than these by the professional racing car driver (maximum around 25 degs) though the
#   maximum magnitudes of the yaw rate are comparable" — the β_r part reproduced; the yaw rates
#   only partly: the typical drivers' largest |r| is a little over half the racing driver's, not
#   within the ±25 % that "comparable" is read as here.

# %%
for run in typical:
    assert racing.travel_time < run.travel_time  # [fact 45]
    assert racing.agility.J_L > run.agility.J_L and racing.agility.A_L > run.agility.A_L  # [fact 45]
    assert np.rad2deg(run.max_beta_r) < 5.0
assert fast.travel_time < slow.travel_time  # [fact 44]
assert fast.agility.J_L > slow.agility.J_L and fast.agility.A_L > slow.agility.A_L  # [fact 44]
assert 20.0 < np.rad2deg(racing.max_beta_r) < 32.0
r_max = [float(np.max(np.abs(np.asarray(run.signals.r)))) for run in runs]
print("max |r| [rad/s]:", [f"{r:.2f}" for r in r_max])
ratio = [r / r_max[0] for r in r_max[1:]]
assert all(0.5 < q < 0.75 for q in ratio), ratio   # NOT "comparable" (±25 %): about half [fact 35]
min_ax = {run.name: float(np.min(np.asarray(run.signals.ax))) for run in typical}
print("least a_x [m/s²]:", {k: round(v, 2) for k, v in min_ax.items()})
for ax_max, run in zip(AX_MAX, typical):              # braking bounded by a_x,max (+ tracking error)
    assert -1.15 * ax_max < min_ax[run.name] < -0.85 * ax_max

# %% [markdown]
# ## Stability along the track: where each driver leaves the stable region, and why
#
# A stretch is a run of consecutive labelled instants outside the stable region (★ or △). For each
# one: where (time, arclength), the largest deceleration, the frozen condition's most negative
# load shift ΔF and slip ratios. The reason is tested by relabelling the same instants with one
# input of the frozen condition removed: ΔF = 0 (no longitudinal load shift) or s_f = s_r = 0
# (no braking or traction slip).

# %%
stretch_rows = []
for run in runs:
    bad = np.isin(run.labels, (pj.Label.UNSTABLE_REGION_EXISTS, pj.Label.NO_STABLE_REGION))
    if bad.any():
        no_shift = counterfactual_labels(run, labeler, load_shift=0.0)
        no_slip = counterfactual_labels(run, labeler, slip_f=0.0, slip_r=0.0)
    for st in run.unstable_stretches():
        sel = bad & (run.label_t >= st["t"][0]) & (run.label_t <= st["t"][1])
        st = dict(st, driver=run.name, stable_without_load_shift=float(np.mean(no_shift[sel] == pj.Label.STABLE)),
                  stable_without_slip=float(np.mean(no_slip[sel] == pj.Label.STABLE)))
        stretch_rows.append(st)
        print(f"{run.name:22s} t {st['t'][0]:5.2f}–{st['t'][1]:5.2f} s, s {st['s'][0]:6.1f}–{st['s'][1]:6.1f} m, "
              f"{st['n']:3d} instants {'/'.join(st['labels'])}; a_x ≥ {st['ax_min']:5.2f} m/s², "
              f"ΔF ≥ {st['load_shift_min']:+.3f}, s_f ≥ {st['slip_f_min']:+.2f}, s_r ≥ {st['slip_r_min']:+.2f}; "
              f"stable with ΔF = 0: {st['stable_without_load_shift']:.0%}, with no slip: {st['stable_without_slip']:.0%}")
gallery.save_table([{k: (v if not isinstance(v, (tuple, list)) else " ".join(map(str, v))) for k, v in r.items()}
                    for r in stretch_rows], "unstable_stretches")
by_driver = {run.name: run.unstable_stretches() for run in runs}

# %% [markdown]
# **a_x,max = 3 m/s² — not reproduced.** The paper: "the increased a_x,max = 3 m/s² brings the
# unstable motion during short durations at aggressive turning points of the trajectory. The
# reason for existence of these unstable motions is due to large decelerations around these
# locations, which indeed produces large load shifting on the front and rear wheels and thus
# reduces the stable region". With the profile as the paper describes it (braking bounded by
# a_x,max) the aggressive driver decelerates at no more than about 3 m/s² (ΔF ≳ −0.09), its
# brakes never lock a wheel, and every labelled instant is stable. How far it stays from the
# edge: the margin δ_c − |δ| of each instant (δ_c of the instant's frozen condition, on the side
# of its steering) never falls to zero. The assert records what we find.

# %%
fast_st, slow_st = by_driver[fast.name], by_driver[slow.name]
assert not fast_st and fast.label_fractions()["STABLE"] == 1.0        # NOT the paper's claim [fact 39]
cond = fast.label_conditions
delta = np.asarray(cond.delta)
frozen = pendulum.rear_slip_model(model)
dc_pos = np.asarray(pj.critical_steering(frozen, cond, side=1))
dc_neg = np.asarray(pj.critical_steering(frozen, cond, side=-1))
dc = np.where(delta >= 0, dc_pos, -dc_neg)
margin = np.nan_to_num(dc, nan=np.inf) - np.abs(delta)
k = int(np.argmin(margin))
print(f"{fast.name}: least margin δ_c − |δ| = {np.degrees(margin[k]):.2f}° at t = {fast.label_t[k]:.2f} s "
      f"(δ = {np.degrees(delta[k]):+.2f}°, δ_c = {np.degrees(dc[k]):.2f}°, ΔF = {float(cond.load_shift[k]):+.3f}); "
      f"least ΔF {float(np.min(np.asarray(cond.load_shift))):+.3f}, least axle slips "
      f"{float(np.min(np.asarray(cond.slip_f))):+.3f} / {float(np.min(np.asarray(cond.slip_r))):+.3f}")
assert np.all(margin > 0.0)                                            # never past δ_c [fact 39]
assert float(np.min(np.asarray(fast.signals.slip))) > -0.2              # no wheel locks (limiter)

# %% [markdown]
# **a_x,max = 1.5 m/s² — reproduced.** The paper: "for the 1.5 m/s² case, the vehicle is under
# stable motion throughout the entire maneuver": every labelled instant of the gentle driver is
# stable.

# %%
assert not slow_st and slow.label_fractions()["STABLE"] == 1.0  # [fact 38]

# %% [markdown]
# **The racing driver — reproduced in part.** The paper: "the professional racing car driver often
# operates the vehicle outside the stable regions of the vehicle dynamics, while the typical human
# driver instead controls the vehicle within the stable regions." Within the turn (s from 100 to
# 170 m) the racing driver is outside the stable region for a large share of the time — △ while he
# steers hard into the turn (δ well past δ_c of the instant), ★ at its edges — and the typical
# drivers are inside it at every labelled instant. But the deep slide itself, with the front wheels near
# lock (≈ 7–8 s, |β_r| up to 27°), is labelled stable: with locked front wheels the front axle
# slides, saturates first, and the frozen (β_r, r) model has a stable node whose region holds the
# state. The paper's labels for these instants are not known.

# %%
turn = {run.name: run.label_fractions(TURN) for run in runs}
for name, frac in turn.items():
    print(f"{name:22s} within the turn: " + ", ".join(f"{k} {v:.0%}" for k, v in frac.items()))
assert turn[racing.name]["STABLE"] < 0.75                              # often outside, in the turn [fact 41]
assert all(turn[racing.name]["STABLE"] < turn[run.name]["STABLE"] for run in typical)
assert all(run.label_fractions()["STABLE"] == 1.0 for run in typical)  # within, throughout [fact 41]
lock = np.asarray(racing.label_conditions.slip_f) < -0.9
assert lock.any() and np.all(racing.labels[lock] == pj.Label.STABLE)  # the locked slide: stable
print(f"racing instants with the front wheels near lock (s_f < −0.9): {int(lock.sum())}, all stable")

# %% [markdown]
# The paper also notes that "with a higher a_x,max (e.g., 3 m/s²), the vehicle performs a similar
# trend of β_r as those by the professional driver, with a counter-steering action around the
# location 100 m": partly. The a_x,max = 3 driver counter-steers (by more than 0.25°) near
# s ≈ 90 m and its β_r(s) follows the racing driver's (correlation above 0.5), but the gentle
# driver does both as well: they follow the racing driver's counter-steer, which the track keeps,
# so it is not the higher a_x,max that brings them.

# %%
for run in typical:
    s_run, steer = np.asarray(run.agility.s), np.asarray(run.signals.inputs.delta)
    near = (s_run > 80.0) & (s_run < 120.0)
    print(f"{run.name}: least steering angle at 80–120 m {np.degrees(steer[near].min()):+.2f}°")
s_fast, steer_fast = np.asarray(fast.agility.s), np.asarray(fast.signals.inputs.delta)
near = (s_fast > 60.0) & (s_fast < 140.0)
k = np.argmin(np.where(near, steer_fast, np.inf))
assert np.degrees(steer_fast[k]) < -0.25 and 80.0 < s_fast[k] < 120.0  # counter-steer near 100 m [fact 36]
grid_s = np.linspace(0.0, 170.0, 341)
beta_r_on = lambda run: np.interp(grid_s, np.asarray(run.agility.s), np.asarray(run.signals.beta_r))
trend = {run.name: float(np.corrcoef(beta_r_on(run), beta_r_on(racing))[0, 1]) for run in typical}
print("correlation of β_r(s) with the racing driver's over 0–170 m:", {k: round(v, 2) for k, v in trend.items()})
assert trend[fast.name] > 0.5  # a similar trend of β_r [fact 36]
assert trend[slow.name] > 0.5  # but the gentle driver's is as similar: a_x,max does not make it [fact 36]

# %% [markdown]
# ## The track and the racing driver's run (Figs. 7–10)
#
# Fig. 7: the racing driver's path is the track; the typical drivers follow it closely.

# %%
fig = figures.plot_track(runs)
gallery.save_figure(fig, "fig07_track")

# %% [markdown]
# Fig. 8: per-tire forces, loads, slip ratios and slip angles. The front wheels lock under the
# second brake (λ → −1 between 7 and 8 s, the paper: "front-wheel lock ≈ 7.5 s"), while β_r
# reaches its peak of about −27°; the lateral load transfer nearly unloads the inner wheels.

# %%
fig = figures.plot_tires(racing)
gallery.save_figure(fig, "fig08_tires")

# %% [markdown]
# Fig. 9: the reconstructed inputs: counter-steer at ≈ 4 s, brake at ≈ 5 s, throttle blip at
# ≈ 6 s, second brake at ≈ 6.5 s, steering back by ≈ 9 s.

# %%
fig = figures.plot_inputs(racing)
gallery.save_figure(fig, "fig09_inputs")

# %% [markdown]
# Fig. 10: the resulting motion (the paper overlays test data and CarSim; here simulation only).

# %%
fig = figures.plot_motion(racing)
gallery.save_figure(fig, "fig10_motion")

# %% [markdown]
# ## Stability along the track (Figs. 11–13)
#
# Fig. 11: β_r and r against the distance travelled, with the label of each labelled instant (○
# stable, ★ outside the region while one exists, △ no stable region; grey diamonds: undecided
# within the engine's horizon, counted in Table III, never merged into a label). Figs. 12 and 13:
# the same labels on the (β_r, r, t) paths, one panel per driver.

# %%
fig = figures.plot_comparison(runs)
gallery.save_figure(fig, "fig11_comparison")
fig = figures.plot_stability_3d(runs)
gallery.save_figure(fig, "fig12_13_stability")

# %% [markdown]
# ## Agility along the track (Fig. 14)
#
# J(s) and A(s) separate the drivers where the turn is: the paper finds them "much larger [for
# the racing driver] ... particularly at locations of large trajectory radii (i.e., from 100 to
# 160 m)" — reproduced: the racing driver's largest excess of J over each typical driver lies in
# that stretch.
#
# Fig. 14(c): the paper: "the calculated [J_L] is almost in a linear relationship with [A_L] as
# shown in Fig. 14(c)" (the symbols are lost in the text copy). Both readings are drawn: the
# instantaneous J(s) against A(s), which correlate weakly (r ≈ 0.4–0.5: the jerk peaks where the
# lateral acceleration changes, not where it is large), and the running averages J̄(s) against
# Ā(s), the functional metrics (13) and (17) up to s, which lie close to straight lines
# (r ≈ 0.95–0.97). That linearity is mostly built in: both averages are divided by the same
# distance s, so on the straights (J = A = 0) they shrink by the same factor and run along a line
# through the origin. Not reproduced: the asserts record that J is not nearly linear in A.

# %%
fig = figures.plot_agility_relation(runs)
gallery.save_figure(fig, "fig14_agility")
corr = {run.name: agility_correlations(run) for run in runs}
for name, c in corr.items():
    print(f"{name:22s} corr(J, A) = {c['instantaneous']:.2f}, corr(J̄, Ā) = {c['running']:.2f}")
assert all(c["running"] > 0.9 and c["instantaneous"] < 0.6 for c in corr.values())  # not linear [fact 49]
s_grid = np.linspace(0.0, float(min(np.asarray(run.agility.s)[-1] for run in runs)), 801)
J_of = {run.name: np.interp(s_grid, np.asarray(run.agility.s), np.asarray(run.agility.J)) for run in runs}
for run in typical:
    excess = J_of[racing.name] - J_of[run.name]
    where = float(s_grid[np.argmax(excess)])
    print(f"largest J excess of the racing driver over {run.name}: at s = {where:.0f} m")
    assert 100.0 <= where <= 160.0  # [fact 47]
