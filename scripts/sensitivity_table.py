"""Which parameters make the Explorer's stable region grow or shrink, and δ_c move: elasticities.

At the paper's nominal point (δ = 0, v_x = 25 m/s, zero slip, ΔF = 0) this differentiates, with
respect to every vehicle and tire parameter and every condition field, (i) the stable-region area
inside the window β_r ∈ [−0.5, 0.5] rad, r ∈ [−1.5, 1.5] rad/s (region engine, separatrix
crossings), (ii) the critical steering angle δ_c (implicit function theorem at the fold) and (iii)
the yaw rate of the β_r < 0 saddle, and prints the elasticities ∂log y/∂log p (percent change of y
per percent of p), largest first, for the substitute `ford_explorer("hybrid")` and the calibrated
`ford_explorer_paper()`. The substitute has no fold at ΔF = 0 (front-limited: δ_c is NaN), so its
δ_c row is skipped and δ_c elasticities are reported for the calibrated preset. Writes a bar chart
OUT/sensitivity_elasticities.png and one CSV per (model, quantity).

Usage: python scripts/sensitivity_table.py [--out out] [--top 12] [--grid 64]
"""

from __future__ import annotations

import argparse
import csv
import pathlib
import time

import jax
import matplotlib

jax.config.update("jax_enable_x64", True)
matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import pendjax as pj  # noqa: E402
from pendjax import presets, sensitivity as S  # noqa: E402
from pendjax.calibrate import PAPER_CONDITION  # noqa: E402
from pendjax.plot.sensitivity import elasticity_bars  # noqa: E402


def quantities(n):
    grid = pj.StateGrid(beta_r=(-0.5, 0.5, n), r=(-1.5, 1.5, n))
    return {
        "area [rad^2/s]": S.region_area(grid),
        "delta_c [rad]": S.critical_steering_angle(),
        "saddle r [rad/s]": S.equilibrium_coordinate(1, kind=pj.SADDLE, which=0),
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out")
    ap.add_argument("--top", type=int, default=12, help="rows printed and plotted per quantity")
    ap.add_argument("--grid", type=int, default=64, help="state-grid points per axis for the area")
    args = ap.parse_args(argv)
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    models = {"ford_explorer('hybrid')": presets.ford_explorer("hybrid"),
              "ford_explorer_paper()": presets.ford_explorer_paper()}
    results = {}
    for model_name, model in models.items():
        for qname, q in quantities(args.grid).items():
            t = time.perf_counter()
            sens = S.sensitivity(q, model, PAPER_CONDITION)
            tag = f"{model_name} / {qname}"
            if not np.isfinite(float(sens.value)):
                print(f"\n== {tag}: NaN (no saddle-node on the primary branch at this condition); skipped")
                continue
            results[f"{model_name}\n{qname}"] = sens
            print(f"\n== {tag}   ({time.perf_counter() - t:.0f} s)")
            print(S.format_table(sens, top=args.top))
            slug = "".join(c if c.isalnum() else "_" for c in f"{model_name}_{qname.split()[0]}").strip("_")
            with open(out / f"sensitivity_{slug}.csv", "w", newline="") as fh:
                w = csv.writer(fh)
                w.writerow(["parameter", "value", "gradient", "elasticity"])
                w.writerows(S.sensitivity_table(sens))
    fig = elasticity_bars(results, top=args.top)
    fig.savefig(out / "sensitivity_elasticities.png", dpi=120)
    plt.close(fig)
    print(f"\nplot: {out / 'sensitivity_elasticities.png'}; total {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
