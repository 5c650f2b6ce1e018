"""Fit the hybrid LuGre tire to the Explorer's Magic Formula over slip and normal load (paper Fig. 3).

Reference: `pendjax.presets.explorer_tire("magic")`, the project's substitute Magic Formula (fixed
B, C, E, μ: its forces are linear in F_n, so F/F_n is the same curve at every load). Samples:
F_x(s) at α = 0 for s ∈ [−1, 1] and F_y(α) at s = 0 for α ∈ [−20°, 20°], at v = 25 m/s and
F_n ∈ {0.5, 1.0, 1.5}·F_n0 (F_n0 = 4905 N). Fitted: σ0x, σ0y, μ_s, μ_c, v_s of `HybridLuGre` in
log-parameters with optax L-BFGS from the §4 substitute set (deterministic). Writes the fitted
parameters with their provenance to pendjax/presets_data/hybrid_fit_magic.json (read by
`pendjax.presets.explorer_tire_fitted`) and the Fig. 3-style plot to OUT/fig3_hybrid_vs_magic.png.

Usage: python scripts/calibrate_lugre.py [--out out] [--steps 100] [--no-write]
"""

from __future__ import annotations

import argparse
import pathlib
import time

import jax
import matplotlib

jax.config.update("jax_enable_x64", True)
matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402

from pendjax import calibrate, presets  # noqa: E402
from pendjax.plot import tires as tire_plots  # noqa: E402
from pendjax.tires import NOMINAL_LOAD  # noqa: E402

DATA = pathlib.Path(__file__).resolve().parents[1] / "pendjax" / "presets_data" / "hybrid_fit_magic.json"
LOAD_FACTORS = (0.5, 1.0, 1.5)
VX = 25.0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out", help="folder for the plot")
    ap.add_argument("--steps", type=int, default=100, help="L-BFGS iterations at most")
    ap.add_argument("--no-write", action="store_true", help="do not update presets_data/")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    reference = presets.explorer_tire("magic")
    start = presets.explorer_tire("hybrid")
    data = calibrate.tire_fit_data(reference, loads=[f * NOMINAL_LOAD for f in LOAD_FACTORS], vx=VX)
    e0 = calibrate.tire_fit_error(start, data)
    print(f"start (substitute hybrid): RMS error {e0.rms:.4f} F_n")

    def progress(i, loss, gnorm, u):
        if i % 5 == 0:
            print(f"  iter {i:3d}  loss {loss:.6e}  |grad| {gnorm:.2e}  ({time.perf_counter() - t0:.1f} s)",
                  flush=True)

    fit = calibrate.fit_hybrid_to_magic(data, start=start, steps=args.steps, callback=progress)
    elapsed = time.perf_counter() - t0
    e = fit.error
    print(f"fitted in {len(fit.trace.loss) - 1} iterations, {elapsed:.1f} s; final |grad| {fit.trace.grad_norm:.1e}")
    for f in calibrate.TIRE_FIT_FIELDS:
        print(f"  {f:8s} {getattr(start, f):10.4g} -> {getattr(fit.tire, f):10.4g}")
    print("error per unit load      F_n/F_n0:  " + "  ".join(f"{x:6.2f}" for x in LOAD_FACTORS))
    for name, arr in (("F_x RMS", e.rms_x), ("F_x max", e.max_x), ("F_y RMS", e.rms_y), ("F_y max", e.max_y)):
        print(f"  {name:22s}             " + "  ".join(f"{x:6.3f}" for x in arr))
    print(f"overall RMS error {e.rms:.4f} F_n")
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    fig = tire_plots.pure_slip({"Magic Formula": reference, "hybrid (fitted)": fit.tire}, data.loads, vx=VX)
    fig.savefig(out / "fig3_hybrid_vs_magic.png", dpi=120)
    plt.close(fig)
    print(f"plot: {out / 'fig3_hybrid_vs_magic.png'}")
    if not args.no_write:
        provenance = {
            "script": "scripts/calibrate_lugre.py",
            "reference": 'pendjax.presets.explorer_tire("magic")',
            "start": 'pendjax.presets.explorer_tire("hybrid")',
            "loads_N": [float(x) for x in data.loads], "vx_m_s": VX,
            "slips": "linspace(-1, 1, 81) at alpha = 0",
            "alphas": "radians(linspace(-20, 20, 41)) at s = 0",
            "fitted": list(calibrate.TIRE_FIT_FIELDS),
            "loss": "mean(((Fx - Fx_ref)/Fn)^2) + mean(((Fy - Fy_ref)/Fn)^2)",
            "optimizer": f"optax.lbfgs, log-parameters, {len(fit.trace.loss) - 1} iterations",
        }
        errors = {"load_factors": list(LOAD_FACTORS), "rms_x": e.rms_x.tolist(), "max_x": e.max_x.tolist(),
                  "rms_y": e.rms_y.tolist(), "max_y": e.max_y.tolist(), "rms": e.rms}
        calibrate.write_record(DATA, provenance, tire=calibrate.parameter_dict(fit.tire),
                               error_per_unit_load=errors)
        print(f"wrote {DATA}")


if __name__ == "__main__":
    main()
