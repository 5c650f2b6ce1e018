"""Benchmark of the stable region's default path at scale, against brute force, in one process.

    .venv/bin/python scripts/bench_scale.py [--sizes 256,512,1024,2048,4096] [--a-max 1024]
        [--agree 50] [--agree-n 1024] [--skip atlas,big,memory,agree] [--json out.json]

Explorer substitute with hybrid tires (`pendjax.presets.ford_explorer`), one CPU device per core
(`PENDJAX_BENCH_DEVICES` overrides), the persistent compilation cache on (`pendjax.cache`).
Every number is printed with the machine's load average when it was measured.

1. Sizes: for each n, the nominal condition (δ = 0, v_x = 25 m/s) on an n × n grid by
   (a) today's float64 brute force (`method="grid"`, `precision="float64"`, `extend=1`, today's
   queue: 4096 lanes per device all stepped while one is live; for n up to `--a-max`), (b) the
   new default (`stable_region(model, cond, grid)`: coarse-to-fine, mixed precision, extended
   horizon) and (c) today's `fast=True` brute force (`method="grid"`,
   float32, `extend=1`): seconds and grid points per second after compilation (each program is
   compiled first by a run with a one-step horizon, which leaves the timed run's work
   unchanged), ratios against (a) and (c), and label disagreements against (a) (points (a)
   decided; the points (a) left UNDECIDED are counted apart with what (b) made of them).
2. Agreement: `--agree` conditions (nominal, braking, near the fold, slip, speed, a
   multi-interval column, random; and the Fiala car's continuum of equilibria) at
   `--agree-n`², (b) against (a) point for point.
3. Atlas: `pendjax atlas build atlas/paper.toml` in a fresh process with an empty cache (cold)
   and again (warm), and the UNDECIDED share of its grid points; the same two builds with the
   trace store off (`PENDJAX_TRACE_STORE=off`, the compilation cache alone) as the baseline.
4. Big: a 10⁴-condition × 256² spec (δ, v_x, slip, ΔF, 10 values each), a sample of its chunks
   each run twice (the first compiles what it needs), the build extrapolated from the second
   runs (stated as such, with the sample's standard error and the compiling the sample met).
5. Memory: the peak resident memory of a fresh process running (b) at each size.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import resource
import subprocess
import sys
import tempfile
import time

import jax

from pendjax.cache import enable_compilation_cache

ROOT = pathlib.Path(__file__).resolve().parents[1]
jax.config.update("jax_enable_x64", True)
jax.config.update("jax_num_cpu_devices", int(os.environ.get("PENDJAX_BENCH_DEVICES", os.cpu_count() or 1)))
try:
    enable_compilation_cache()
except ValueError as err:  # PENDJAX_CACHE_MAX_MB is not a size
    raise SystemExit(f"bench_scale: error: {err}") from None

import numpy as np  # noqa: E402

import pendjax as pj  # noqa: E402
from pendjax.atlas import build as atlas_build  # noqa: E402
from pendjax.atlas.store import open_atlas  # noqa: E402
from pendjax.atlas.spec import parse_spec  # noqa: E402

TODAY = pj.RegionOptions(method="grid", precision="float64", extend=1, lanes=4096, group=4096)
"""(a) today's float64 brute force: every point, float64, the plain horizon, and today's queue
(4096 lanes per device, all stepped while any is live)."""
FAST = TODAY.replace(precision="float32")
"""(c) today's `fast=True` brute force."""
DEFAULT = pj.RegionOptions()
"""(b) the new default."""


def load() -> float:
    return round(os.getloadavg()[0], 2)


def grid_of(n: int) -> pj.StateGrid:
    return pj.StateGrid(beta_r=(-0.5, 0.5, n), r=(-1.5, 1.5, n))


def timed(fn):
    """(seconds, result, load average at the start) of one call, waiting for the result."""
    start_load, t = load(), time.perf_counter()
    out = jax.block_until_ready(fn())
    return time.perf_counter() - t, out, start_load


def region(model, cond, n, options, *, warm=False):
    """`stable_region` at n², after a warm-up that compiles its programs: for brute force a
    one-step horizon (the same programs, no work), else a full run."""
    opts = options.replace(grid=grid_of(n))
    if warm:
        short = opts.replace(horizon=(1e-6, 1e-3, 1e-3)) if opts.method == "grid" else opts
        jax.block_until_ready(pj.stable_region(model, cond, options=short))
    return timed(lambda: pj.stable_region(model, cond, options=opts))


def compare(ours, ref):
    """Label disagreements of `ours` against `ref` on the points `ref` decided, and what
    `ours` made of the points `ref` left UNDECIDED."""
    a, b = np.asarray(ref.labels), np.asarray(ours.labels)
    decided = a != pj.UNDECIDED
    return {"disagree": int(np.sum((a != b) & decided)), "ref_undecided": int(np.sum(~decided)),
            "ref_undecided_still": int(np.sum(~decided & (b == pj.UNDECIDED)))}


def sizes(model, ns, a_max):
    cond = pj.Condition(vx=25.0)
    rows = []
    for n in ns:
        row = {"n": n, "points": n * n}
        tb, b, lb = region(model, cond, n, DEFAULT, warm=True)
        row.update(b_s=tb, b_pts_per_s=n * n / tb, b_load=lb, b_integrated=int(b.stats.integrated),
                   b_certified=int(b.stats.certified), b_undecided=int(b.summary.counts[2]))
        tc, c, lc = region(model, cond, n, FAST, warm=True)
        row.update(c_s=tc, c_pts_per_s=n * n / tc, c_load=lc, b_speedup_vs_c=tc / tb)
        if n <= a_max:
            ta, a, la = region(model, cond, n, TODAY, warm=True)
            row.update(a_s=ta, a_pts_per_s=n * n / ta, a_load=la, b_speedup_vs_a=ta / tb,
                       c_speedup_vs_a=ta / tc, b_vs_a=compare(b, a), c_vs_a=compare(c, a))
        rows.append(row)
        print(json.dumps(row), flush=True)
    return rows


def agreement_set(n_cond: int):
    """(hybrid conditions, Fiala conditions) of the agreement test set."""
    rows = [{}, {"vx": 15.0}, {"vx": 35.0}]
    rows += [{"load_shift": s} for s in (-0.03, -0.06, -0.1, -0.2, -0.3)]
    # near the fold under braking: δ_c = 2.40° at ΔF = −0.06 (README), both sides of it
    rows += [{"load_shift": -0.06, "delta": f * np.radians(2.40)} for f in (0.9, 0.98, 1.02, 1.1)]
    rows += [{"slip_f": s, "slip_r": s} for s in (0.05, 0.1, 0.2, 0.3)]
    rows += [{"slip_r": s} for s in (-0.1, -0.05, 0.05)] + [{"slip_f": -0.1}]
    rows += [{"delta": d} for d in (-0.06, -0.03, 0.03, 0.06)]
    rows += [dict(delta=-0.016, vx=15.372, slip_f=-0.011, slip_r=-0.13, load_shift=0.009)]  # multi
    rng = np.random.default_rng(13)
    while len(rows) < n_cond - 2:
        rows.append(dict(delta=rng.uniform(-0.05, 0.05), vx=rng.uniform(12, 38),
                         slip_f=rng.uniform(-0.15, 0.15), slip_r=rng.uniform(-0.15, 0.15),
                         load_shift=rng.uniform(-0.15, 0.1)))
    fiala = [{}, {"vx": 20.0}]
    return rows[: max(1, n_cond - 2)], fiala


def _cond(row):
    return pj.Condition(**{**dict(pj.conventions.NOMINAL), **row})


def agree(n_cond: int, n: int):
    hybrid, fiala = agreement_set(n_cond)
    out = {"n": n, "conditions": 0, "disagree": 0, "ref_undecided": 0, "ref_undecided_still": 0,
           "multi_interval_conditions": 0, "t_a_s": 0.0, "t_b_s": 0.0, "load": [load()]}
    for model, rows in ((pj.presets.ford_explorer("hybrid"), hybrid),
                        (pj.presets.ford_explorer("fiala"), fiala)):
        for row in rows:
            cond, today = _cond(row), TODAY.replace(grid=grid_of(n))
            ta, a, _ = timed(lambda m=model, c=cond, o=today: pj.stable_region(m, c, options=o))
            tb, b, _ = timed(lambda m=model, c=cond: pj.stable_region(m, c, grid_of(n)))
            c = compare(b, a)
            for k in ("disagree", "ref_undecided", "ref_undecided_still"):
                out[k] += c[k]
            out["conditions"] += 1
            out["multi_interval_conditions"] += int(np.asarray(a.summary.multi_interval).any())
            out["t_a_s"] += ta
            out["t_b_s"] += tb
            if c["disagree"]:
                print("DISAGREEMENT", row, c, flush=True)
    out["load"].append(load())
    print(json.dumps(out), flush=True)
    return out


def atlas():
    """Cold and warm `pendjax atlas build` of the default spec in fresh processes, each with an
    empty cache at first: as users run it; with the trace store off (`PENDJAX_TRACE_STORE=off`:
    the compilation cache alone, the baseline of `cold_ratio` and `warm_ratio`)."""
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        h5 = pathlib.Path(tmp) / "paper.h5"
        for prefix, traces in (("", "on"), ("no_trace_store_", "off")):
            env = {**os.environ, "PENDJAX_CACHE_DIR": str(pathlib.Path(tmp) / f"cache-{prefix}"),
                   "PENDJAX_TRACE_STORE": traces}
            env.pop("JAX_COMPILATION_CACHE_DIR", None)
            for run in ("cold", "warm"):
                lo, t = load(), time.perf_counter()
                subprocess.run([sys.executable, "-m", "pendjax.cli", "atlas", "build",
                                str(ROOT / "atlas" / "paper.toml"), "-o", str(h5), "--overwrite",
                                "-q"], check=True, env=env, cwd=ROOT, capture_output=True)
                out[f"{prefix}{run}_s"], out[f"{prefix}{run}_load"] = time.perf_counter() - t, lo
        out["cold_ratio"] = out["no_trace_store_cold_s"] / out["cold_s"]
        out["warm_ratio"] = out["no_trace_store_warm_s"] / out["warm_s"]
        with open_atlas(h5) as f:
            points = undecided = 0
            for name in f.sweeps:
                s = f[name]
                n_und = s.read("n_undecided")
                undecided += int(n_und.sum())
                points += n_und.size * s.axis("beta_r").size * s.axis("r").size
        out.update(points=points, undecided=undecided, undecided_fraction=undecided / points)
    print(json.dumps(out), flush=True)
    return out


BIG_SPEC = """
title = "10^4 conditions x 256^2 (bench_scale.py)"
[vehicle]
preset = "ford_explorer"
tire = "hybrid"
[grid]
beta_r = { start = -0.5, stop = 0.5, num = 256 }
r = { start = -1.5, stop = 1.5, num = 256 }
[numerics]
dtype = "float64"
chunk = 16
critical = true
[sweep.big]
delta = { start = -0.06, stop = 0.06, num = 10 }
vx = { start = 12.0, stop = 38.0, num = 10 }
slip_f = { start = 0.0, stop = 0.2, num = 10 }
slip_r = "slip_f"
load_shift = { start = -0.2, stop = 0.1, num = 10 }
"""


def big(sample: int):
    """A sample of the 10⁴-condition spec's chunks (drawn without replacement, seed 0), each run
    twice: the first run compiles what the chunk needs that earlier chunks did not (a larger
    power-of-two bucket of refinement cells or listed points), the second is timed. The build is
    extrapolated from the second runs, with the sample's standard error, plus the compiling the
    sample met (its first runs less its second runs: a one-off cost, not multiplied)."""
    spec = parse_spec(BIG_SPEC)
    tasks = atlas_build.chunk_tasks(spec)
    out = {"conditions": spec.size, "load": [load()]}
    rng = np.random.default_rng(0)
    bundle = spec.bundle()
    seconds_of = lambda task: timed(lambda: atlas_build.run_task(bundle, task))[0]
    for job in ("region", "critical"):
        mine = [t for t in tasks if t.job == job]
        pick = rng.choice(len(mine), size=min(sample, len(mine)), replace=False)
        first, seconds = [], []
        for k in pick:
            first.append(seconds_of(mine[k]))
            seconds.append(seconds_of(mine[k]))
        mean = float(np.mean(seconds))
        se = float(np.std(seconds, ddof=1) / np.sqrt(len(seconds))) if len(seconds) > 1 else 0.0
        out[f"{job}_chunks"] = len(mine)
        out[f"{job}_sampled"] = len(seconds)
        out[f"{job}_chunk_s_mean"] = mean
        out[f"{job}_chunk_s_range"] = [float(np.min(seconds)), float(np.max(seconds))]
        out[f"{job}_compile_s"] = float(np.sum(np.maximum(np.subtract(first, seconds), 0.0)))
        out[f"{job}_extrapolated_s"] = mean * len(mine) + out[f"{job}_compile_s"]
        out[f"{job}_extrapolated_se_s"] = se * len(mine)
    out["extrapolated_total_s"] = out["region_extrapolated_s"] + out["critical_extrapolated_s"]
    # the sample's standard error of the total (the two jobs' samples are independent)
    out["extrapolated_total_se_s"] = float(np.hypot(out["region_extrapolated_se_s"],
                                                    out["critical_extrapolated_se_s"]))
    out["load"].append(load())
    print(json.dumps(out), flush=True)
    return out


def memory(ns):
    """Peak resident memory of a fresh process computing the default region at each n (its
    VmHWM: `ru_maxrss` of a child starts at its parent's)."""
    out = {}
    for n in ns:
        code = ("import jax; jax.config.update('jax_enable_x64', True);"
                f"jax.config.update('jax_num_cpu_devices', {jax.local_device_count()});"
                "from pendjax.cache import enable_compilation_cache; enable_compilation_cache();"
                "import pendjax as pj;"
                f"g = pj.StateGrid(beta_r=(-0.5, 0.5, {n}), r=(-1.5, 1.5, {n}));"
                "r = pj.stable_region(pj.presets.ford_explorer('hybrid'), pj.Condition(vx=25.0), g);"
                "jax.block_until_ready(r);"
                "print([l.split()[1] for l in open('/proc/self/status') if l.startswith('VmHWM')][0])")
        res = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                             text=True, cwd=ROOT)
        out[n] = int(res.stdout.split()[-1]) / 1024.0    # kB → MiB
    print(json.dumps({"peak_rss_mib": out}), flush=True)
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="256,512,1024,2048,4096")
    ap.add_argument("--a-max", type=int, default=1024, help="largest n for (a) (cost ∝ n²)")
    ap.add_argument("--agree", type=int, default=50, help="conditions of the agreement set")
    ap.add_argument("--agree-n", type=int, default=1024, help="grid size of the agreement set")
    ap.add_argument("--big-sample", type=int, default=16, help="chunks of each job timed in (4)")
    ap.add_argument("--skip", default="", help="comma-separated stages to skip: "
                    "sizes, agree, atlas, big, memory")
    ap.add_argument("--json", help="write the results to this file")
    args = ap.parse_args()
    skip = set(filter(None, args.skip.split(",")))
    ns = [int(v) for v in args.sizes.split(",")]
    res = {"devices": jax.local_device_count(), "cpu_count": os.cpu_count(), "load_start": load()}
    model = pj.presets.ford_explorer("hybrid")
    if "sizes" not in skip:
        res["sizes"] = sizes(model, ns, args.a_max)
    if "atlas" not in skip:
        res["atlas"] = atlas()
    if "big" not in skip:
        res["big"] = big(args.big_sample)
    if "memory" not in skip:
        res["memory_peak_rss_mib"] = memory(ns)
    if "agree" not in skip:
        res["agree"] = agree(args.agree, args.agree_n)
    res["bench_peak_rss_mib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    res["load_end"] = load()
    print(json.dumps(res, indent=1))
    if args.json:
        pathlib.Path(args.json).write_text(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
