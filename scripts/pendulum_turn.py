"""Pendulum turn, racing driver vs typical driver (Yi et al. 2012, §IV–V, Table III, Figs. 7–14).

Runs the reconstructed racing-driver inputs (pendjax/manoeuvre/data/pendulum_inputs.csv) on the
paper's car (`presets.ford_explorer_paper()` as the two-track model `manoeuvre.paper_twotrack`),
takes its path as the track, runs the MacAdam preview driver on it at each a_x,max (braking
bounded by a_x,max within the vehicle's 0.8 g, a_y,max 0.5 g, no speed cap; load-split brakes with
a wheel-slip limiter), labels every instant with the same car's frozen model, and writes to OUT
(default out/pendulum/):

- table3.csv and a printed table: travel time, J̄, Ā, max |β_r| and the fraction of time in
  each stability label, per driver; the stretches outside the stable region (where, the largest
  deceleration, ΔF and slips there) and the correlations of J with A (Fig. 14c);
- fig07_track.png (paths), fig08_tires.png, fig09_inputs.png, fig10_motion.png (racing driver's
  signals), fig11_comparison.png (β_r and r along the track with labels),
  fig12_13_stability.png ((β_r, r, t) paths with labels), fig14_agility.png (J(s), A(s), J vs A
  instantaneous and as running averages).

Usage: python scripts/pendulum_turn.py [OUT] [--ax-max 1.5 3] [--labeler region|integrate]
"""

from __future__ import annotations

import argparse
import pathlib
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import pendjax as pj  # noqa: E402
from pendjax.manoeuvre import (  # noqa: E402
    agility_correlations, compare, equilibrium_labeler, paper_twotrack, region_labeler)
from pendjax.gallery import write_figure, write_table  # noqa: E402
from pendjax.plot import pendulum as figures  # noqa: E402


def pick_labeler(kind: str, model):
    """(labeler, description) for the frozen (β_r, r) model of `model`'s vehicle and tires."""
    rear_slip = pj.RearSlipModel(model.vehicle, model.front, model.rear)
    if kind == "region":
        return region_labeler(rear_slip), "pendjax.region.classify_states"
    return equilibrium_labeler(rear_slip), "forward integration (manoeuvre.equilibrium_labeler)"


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
    model = paper_twotrack()
    labeler, labeler_name = pick_labeler(args.labeler, model)
    print(f"tire: {type(model.front).__name__}; labels: {labeler_name}")
    runs = compare(model, tuple(args.ax_max), labeler=labeler, label_every=args.label_every)
    rows = [dict(row, labeler=labeler_name) for row in figures.table3(runs)]
    write_table(rows, out / "table3.csv")
    print(figures.format_table3(rows))
    for run in runs:
        corr = agility_correlations(run)
        print(f"{run.name}: corr(J, A) = {corr['instantaneous']:.2f}, corr(J-bar, A-bar) = "
              f"{corr['running']:.2f}")
        for st in run.unstable_stretches():
            print(f"  outside the stable region at t = {st['t'][0]:.2f}-{st['t'][1]:.2f} s, "
                  f"s = {st['s'][0]:.0f}-{st['s'][1]:.0f} m ({'/'.join(st['labels'])}): "
                  f"a_x down to {st['ax_min']:.2f} m/s^2, dF down to {st['load_shift_min']:+.3f}")
    racing = runs[0]
    plots = [("fig07_track", figures.plot_track, runs), ("fig08_tires", figures.plot_tires, racing),
             ("fig09_inputs", figures.plot_inputs, racing),
             ("fig10_motion", figures.plot_motion, racing),
             ("fig11_comparison", figures.plot_comparison, runs),
             ("fig12_13_stability", figures.plot_stability_3d, runs),
             ("fig14_agility", figures.plot_agility_relation, runs)]
    for name, plot, data in plots:
        fig = plot(data)
        write_figure(fig, out / f"{name}.png")
        plt.close(fig)
    print(f"wrote {out}/table3.csv and figures in {time.perf_counter() - start:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
