"""The README's main job: the default vehicle's key facts, the default atlas, its table and plots.

1. Ford Explorer substitute (`pendjax.presets`): δ = 0 equilibria and critical steering angles at
   25 m/s for every built-in tire, and a phase portrait (the paper's Fig. 4a).
2. Builds `atlas/paper.toml` into `atlas/paper.h5` (resuming an interrupted build, reusing a
   complete one, rebuilding one made from another version of the spec) with the default region
   path, prints the build's time and its UNDECIDED grid points with their reasons, `pendjax atlas
   info`, and writes the Fig. 6 surfaces of its four one-axis sweeps as PNG.
3. Writes the atlas's explorer page (`pendjax atlas explore`): one self-contained HTML file.

JAX runs with one CPU device per core and the persistent compilation cache and trace store on
(`pendjax.cache`: `PENDJAX_CACHE_DIR` moves or disables them), so a second run neither traces nor
compiles the programs again.

Usage: python scripts/main_job.py [--out out] [--spec atlas/paper.toml]
"""

from __future__ import annotations

import argparse
import pathlib
import time

import jax

from pendjax.cache import enable_compilation_cache, use_host_cores

jax.config.update("jax_enable_x64", True)
use_host_cores()
try:
    enable_compilation_cache()
except ValueError as err:  # PENDJAX_CACHE_MAX_MB is not a size
    raise SystemExit(f"main_job: error: {err}") from None

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import pendjax as pj  # noqa: E402
from pendjax.explore.page import write_explorer  # noqa: E402
from pendjax.atlas.report import steering_closure  # noqa: E402
from pendjax.cli import main as cli  # noqa: E402

EVENT_NAMES = {pj.ContinuationEvent.SADDLE_NODE: "saddle-node",
               pj.ContinuationEvent.NO_FOLD: "no fold up to delta_max",
               pj.ContinuationEvent.OTHER_EVENT: "other bifurcation first",
               pj.ContinuationEvent.FAILED: "continuation failed"}


def vehicle_facts(out: pathlib.Path) -> None:
    print("== Ford Explorer substitute (pendjax.presets.ford_explorer), v_x = 25 m/s ==")
    nominal = pj.Condition(vx=25.0)
    braking = pj.Condition(vx=25.0, load_shift=-0.05)
    for kind in pj.presets.TIRE_KINDS:
        model = pj.presets.ford_explorer(kind)
        eq = pj.equilibria(model, nominal)
        valid = np.asarray(eq.valid)
        pts = [f"({np.degrees(p[0]):+.2f} deg, {p[1]:+.3f} rad/s) {pj.EquilibriumKind(int(k)).name.lower()}"
               for p, k in zip(np.asarray(eq.points)[valid], np.asarray(eq.kind)[valid])]
        print(f"{kind:>7} tire, delta = 0 equilibria: " + "; ".join(pts))
        for name, cond in (("dF = 0", nominal), ("dF = -0.05", braking)):
            info = pj.critical_steering_info(model, cond)
            dc = float(info.delta_c)
            shown = f"{np.degrees(dc):.3f} deg" if np.isfinite(dc) else "NaN"
            print(f"{'':>7}   critical steering angle, {name}: {shown} ({EVENT_NAMES[int(info.event)]})")
    fig, ax = plt.subplots(figsize=(6.5, 5))
    pj.plot.phase_portrait(pj.presets.ford_explorer("hybrid"), nominal, ax=ax, degrees=True)
    ax.set_title("Phase portrait, Explorer substitute, δ = 0, v_x = 25 m/s")
    path = out / "phase_portrait_delta0.png"
    fig.savefig(path, dpi=130, bbox_inches="tight")
    plt.close(fig)
    print(f"wrote {path}")


def atlas_job(spec: pathlib.Path, out: pathlib.Path) -> None:
    h5 = spec.with_suffix(".h5")
    print(f"\n== atlas: {spec} -> {h5} ==")
    stale = h5.exists() and not pj.atlas.is_current(spec, h5)
    if stale:
        print(f"{h5} was built from another version of {spec}: rebuilding it")
    t0 = time.perf_counter()
    report = pj.atlas.build_atlas(spec, h5, resume=True, overwrite=stale)
    print(f"build: {time.perf_counter() - t0:.1f} s ({report.conditions} conditions computed)")
    if report.points:
        undecided = sum(report.undecided.values())
        why = ", ".join(f"{k} {v}" for k, v in report.undecided.items())
        print(f"grid points: {report.points}, integrated {report.integrated} "
              f"({report.integrated / report.points:.1%}, the rest filled by the refinement); "
              f"UNDECIDED {undecided} ({undecided / report.points:.4%}; {why})")
    cli(["atlas", "info", str(h5)])
    fig6a_summary(h5)
    for sweep in ("delta", "vx", "slip", "load_shift"):
        cli(["atlas", "plot", str(h5), "--sweep", sweep, "-o", str(out / f"fig6_{sweep}.png")])
    page = write_explorer(h5, out / "explorer.html")
    print(f"explorer: {page} ({page.stat().st_size / 2**20:.1f} MiB; open it in a browser, or "
          f"`pendjax atlas explore {h5} --live` for a live server)")


def fig6a_summary(h5: pathlib.Path) -> None:
    """Fig. 6(a) of the atlas: delta_c at the nominal point and the stable area against delta."""
    with pj.atlas.open_atlas(h5) as atlas:
        if "delta" not in atlas.sweeps:
            return
        fig6a = steering_closure(atlas["delta"])
    dc = fig6a.delta_c
    print(f"\n== Fig. 6(a): delta_c at the nominal point = {np.degrees(dc):.2f} deg ({dc:.4f} rad) ==")
    for d, a in zip(fig6a.delta, fig6a.area):
        print(f"  delta = {np.degrees(d):+6.2f} deg: stable area {a:.4f} rad^2/s")
    print(f"  the stable region {'closes at' if fig6a.closes else 'does NOT close at'} +-delta_c: "
          f"area {'0' if fig6a.closes else 'not 0'} for |delta| > delta_c")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=pathlib.Path, default=pathlib.Path("out"), help="folder for the plots")
    ap.add_argument("--spec", type=pathlib.Path, default=pathlib.Path("atlas/paper.toml"))
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    vehicle_facts(args.out)
    atlas_job(args.spec, args.out)


if __name__ == "__main__":
    main()
