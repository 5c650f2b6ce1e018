"""Pendulum turn, racing driver vs typical driver (Yi et al. 2012, §IV–V, Table III, Figs. 7–14).

Runs the reconstructed racing-driver inputs (pendjax/manoeuvre/data/pendulum_inputs.csv) on the
two-track Ford Explorer substitute, takes its path as the track, runs the MacAdam preview driver on
it at each a_x,max, and writes to OUT (default out/pendulum/):

- table3.csv and a printed table: travel time, J̄, Ā, max |β_r| and the fraction of time in
  each stability label, per driver;
- fig07_track.png (paths), fig08_tires.png, fig09_inputs.png, fig10_motion.png (racing driver's
  signals), fig11_comparison.png (β_r and r along the track with labels),
  fig12_13_stability.png ((β_r, r, t) paths with labels), fig14_agility.png (J(s), A(s), J vs A).

Usage: python scripts/pendulum_turn.py [OUT] [--ax-max 1.5 3] [--labeler region|integrate]
"""

from __future__ import annotations

import argparse
import csv
import pathlib
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import pendjax as pj  # noqa: E402
from pendjax.manoeuvre import compare, equilibrium_labeler, explorer_twotrack  # noqa: E402
from pendjax.manoeuvre.pendulum import LABEL_NAMES, UNDECIDED, region_labeler  # noqa: E402

MARKERS = {0: ("o", "none", "tab:green", "stable ○"),
           1: ("*", "tab:red", "tab:red", "unstable, stable region exists ★"),
           2: ("^", "none", "tab:blue", "unstable, no stable region △"),
           UNDECIDED: ("d", "none", "grey", "undecided")}
WHEELS = ("fl", "fr", "rl", "rr")


def pick_labeler(kind: str, model):
    """(labeler, description) for the frozen (β_r, r) model of `model`'s vehicle and tires."""
    rear_slip = pj.RearSlipModel(model.vehicle, model.front, model.rear)
    if kind == "region":
        return region_labeler(rear_slip), "pendjax.region.classify_states"
    return equilibrium_labeler(rear_slip), "forward integration (manoeuvre.equilibrium_labeler)"


def labelled_scatter(ax, x, y, labels, **kw):
    """Scatter (x, y) with the marker of each point's label."""
    for value, (marker, face, edge, name) in MARKERS.items():
        sel = labels == value
        if np.any(sel):
            ax.scatter(x[sel], y[sel], marker=marker, facecolors=face,
                       edgecolors=edge, s=28, linewidths=0.9, label=name, **kw)


def write_table(runs, out: pathlib.Path, labeler_name: str):
    rows = [dict(run.row(), labeler=labeler_name) for run in runs]
    with open(out / "table3.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    head = f"{'driver':24s} {'time s':>7s} {'J̄ m/s³':>8s} {'Ā':>6s} {'max|β_r| °':>10s}  " + \
        "  ".join(f"{n[:14]:>14s}" for n in LABEL_NAMES.values())
    print(head)
    for row in rows:
        fr = "  ".join(f"{row['frac_' + n]:14.3f}" for n in LABEL_NAMES.values())
        print(f"{row['driver']:24s} {row['travel_time_s']:7.2f} {row['J_bar_m_s3']:8.3f} "
              f"{row['A_bar']:6.3f} {row['max_abs_beta_r_deg']:10.1f}  {fr}")


def plot_track(runs, out):
    fig, ax = plt.subplots(figsize=(6, 5))
    for run in runs:
        ax.plot(run.signals.X, run.signals.Y, label=run.name)
    ax.set_xlabel("X (m)")
    ax.set_ylabel("Y (m)")
    ax.set_aspect("equal")
    ax.legend()
    ax.set_title("Pendulum-turn track (Figs. 7, 11a)")
    fig.savefig(out / "fig07_track.png", dpi=130, bbox_inches="tight")
    plt.close(fig)


def finish(fig, axes, bottom, title, path, legend_size=8):
    """Legend and grid on every axis, 't (s)' under the bottom row, then title, save and close."""
    for ax in axes:
        ax.legend(fontsize=legend_size)
        ax.grid(alpha=0.3)
    for ax in bottom:
        ax.set_xlabel("t (s)")
    fig.suptitle(title)
    fig.savefig(path, dpi=130, bbox_inches="tight")
    plt.close(fig)


def plot_racing_signals(run, out):
    t, s = run.t, run.signals
    fig, axes = plt.subplots(3, 2, figsize=(11, 9), sharex=True)
    panels = [(s.Fx, "F_x (N)", "(a) longitudinal tire force"),
              (s.Fy, "F_y (N)", "(b) lateral tire force"),
              (s.Fz, "F_z (N)", "(c) normal load"), (s.slip, "λ (–)", "(d) slip ratio"),
              (np.rad2deg(s.alpha), "α (deg)", "(e) slip angles and β")]
    for ax, (data, ylabel, title) in zip(axes.flat, panels):
        for k, w in enumerate(WHEELS):
            ax.plot(t, np.asarray(data)[:, k], label=w)
        ax.set_ylabel(ylabel)
        ax.set_title(title, fontsize=9)
    axes.flat[4].plot(t, np.rad2deg(s.beta), "k--", label="β")
    axes.flat[4].plot(t, np.rad2deg(s.beta_r), "k:", label="β_r")
    ax = axes.flat[5]
    ax.plot(t, 100 * np.asarray(s.load_shift), label="ΔF (%)")
    ax.set_ylabel("ΔF (% of weight)")
    ax.set_title("(f) longitudinal load shift", fontsize=9)
    finish(fig, axes.flat, axes[-1], "Racing driver, per-tire signals (Fig. 8)",
           out / "fig08_tires.png", legend_size=7)

    inp = s.inputs
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    a1.plot(t, np.rad2deg(inp.delta), label="δ (deg)")
    a1.plot(t, np.rad2deg(s.r), label="r (deg/s)")
    a1.set_ylabel("δ (deg), r (deg/s)")
    drive = np.asarray(inp.drive_f) + np.asarray(inp.drive_r)
    brake = np.asarray(inp.brake_f) + np.asarray(inp.brake_r)
    a2.plot(t, drive / max(drive.max(), 1e-9), label="throttle (drive torque / max)")
    a2.plot(t, -brake / max(brake.max(), 1e-9), label="brake (−brake torque / max)")
    a2.set_ylabel("normalised actuation (–)")
    finish(fig, (a1, a2), (a2,), "Racing driver inputs (Fig. 9)", out / "fig09_inputs.png")

    fig, axes = plt.subplots(2, 2, figsize=(10, 7), sharex=True)
    axes[0, 0].plot(t, s.vx, label="v_x")
    axes[0, 0].plot(t, s.vy, label="v_y")
    axes[0, 0].set_ylabel("v_x, v_y (m/s)")
    axes[0, 1].plot(t, s.ax, label="a_x")
    axes[0, 1].plot(t, s.ay, label="a_y")
    axes[0, 1].set_ylabel("a_x, a_y (m/s²)")
    axes[1, 0].plot(t, s.r, label="r")
    axes[1, 0].set_ylabel("r (rad/s)")
    alpha = np.rad2deg(np.asarray(s.alpha))
    axes[1, 1].plot(t, np.rad2deg(s.beta), label="β")
    axes[1, 1].plot(t, alpha[:, :2].mean(1), label="α_f (axle mean)")
    axes[1, 1].plot(t, alpha[:, 2:].mean(1), label="α_r (axle mean)")
    axes[1, 1].set_ylabel("β, α (deg)")
    finish(fig, axes.flat, axes[-1], "Racing driver motion (Fig. 10, simulation only)",
           out / "fig10_motion.png")


def label_index(run):
    """Output-sample index of each labelled instant."""
    return np.searchsorted(run.t, run.label_t[:len(run.labels)] - 1e-9)


def plot_comparison(runs, out):
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(9, 7), sharex=True)
    for run in runs:
        s_all = np.asarray(run.agility.s)
        line, = a1.plot(s_all, np.rad2deg(run.signals.beta_r), lw=0.8, label=run.name)
        a2.plot(s_all, run.signals.r, lw=0.8, color=line.get_color())
        if len(run.labels):
            i = label_index(run)
            s = s_all[i]
            labelled_scatter(a1, s, np.rad2deg(np.asarray(run.signals.beta_r)[i]), run.labels)
            labelled_scatter(a2, s, np.asarray(run.signals.r)[i], run.labels)
    a1.set_ylabel("β_r (deg)")
    a2.set_ylabel("r (rad/s)")
    a2.set_xlabel("s (m)")
    handles, names = a1.get_legend_handles_labels()
    unique = dict(zip(names, handles))
    a1.legend(unique.values(), unique.keys(), fontsize=7)
    for ax in (a1, a2):
        ax.grid(alpha=0.3)
    fig.suptitle("Rear slip angle and yaw rate along the track, stability labels (Fig. 11b, c)")
    fig.savefig(out / "fig11_comparison.png", dpi=130, bbox_inches="tight")
    plt.close(fig)


def plot_stability_3d(runs, out):
    fig = plt.figure(figsize=(5 * len(runs), 5))
    for k, run in enumerate(runs):
        ax = fig.add_subplot(1, len(runs), k + 1, projection="3d")
        ax.plot(np.rad2deg(run.signals.beta_r), run.signals.r, run.t, color="k", lw=0.6)
        i = label_index(run)
        b, r = np.rad2deg(np.asarray(run.signals.beta_r))[i], np.asarray(run.signals.r)[i]
        for value, (marker, face, edge, name) in MARKERS.items():
            sel = run.labels == value
            if np.any(sel):
                ax.scatter(b[sel], r[sel], run.t[i][sel], marker=marker, facecolors=face,
                           edgecolors=edge, s=20, label=name)
        ax.set_xlabel("β_r (deg)")
        ax.set_ylabel("r (rad/s)")
        ax.set_zlabel("t (s)")
        ax.set_title(run.name, fontsize=9)
        if k == 0:
            ax.legend(fontsize=7, loc="upper left")
    fig.suptitle("(β_r, r) trajectories and instantaneous stability (Figs. 12, 13)")
    fig.savefig(out / "fig12_13_stability.png", dpi=130, bbox_inches="tight")
    plt.close(fig)


def plot_agility(runs, out):
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.5))
    for run in runs:
        ag = run.agility
        axes[0].plot(ag.s, ag.J, lw=0.8, label=run.name)
        axes[1].plot(ag.s, ag.A, lw=0.8, label=run.name)
        axes[2].scatter(ag.A, ag.J, s=3, label=run.name)
    axes[0].set_xlabel("s (m)")
    axes[0].set_ylabel("J(s) (m/s³)")
    axes[0].set_title("(a) lateral jerk J(s)")
    axes[1].set_xlabel("s (m)")
    axes[1].set_ylabel("A(s) (–)")
    axes[1].set_title("(b) relative lateral acceleration A(s)")
    axes[2].set_xlabel("A (–)")
    axes[2].set_ylabel("J (m/s³)")
    axes[2].set_title("(c) J versus A")
    finish(fig, axes, (), "Agility metrics (Fig. 14)", out / "fig14_agility.png")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", nargs="?", default="out/pendulum", help="output folder")
    parser.add_argument("--ax-max", type=float, nargs="+", default=[1.5, 3.0],
                        help="typical driver's a_x,max values, m/s²")
    parser.add_argument("--labeler", choices=("region", "integrate"), default="region",
                        help="region: pendjax.region.classify_states (default); integrate: the "
                        "independent forward-integration cross-check")
    parser.add_argument("--label-every", type=int, default=5,
                        help="label every n-th 10 ms output sample")
    args = parser.parse_args(argv)
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    model = explorer_twotrack()
    labeler, labeler_name = pick_labeler(args.labeler, model)
    print(f"tire: {type(model.front).__name__}; labels: {labeler_name}")
    runs = compare(model, tuple(args.ax_max), labeler=labeler, label_every=args.label_every)
    write_table(runs, out, labeler_name)
    plot_track(runs, out)
    plot_racing_signals(runs[0], out)
    plot_comparison(runs, out)
    plot_stability_3d(runs, out)
    plot_agility(runs, out)
    print(f"wrote {out}/table3.csv and figures in {time.perf_counter() - start:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
