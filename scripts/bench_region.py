"""Benchmark of the stable-region engine against scipy and numpy baselines (one process).

    .venv/bin/python scripts/bench_region.py [--n 1024] [--scipy-points 300] [--numpy-rows 64]

Same grid and condition for every method (reference vehicle A, δ = 0, v_x = 25 m/s):
(a) a scipy `solve_ivp` (RK45, rtol 1e-6) loop over a random subset of initial conditions,
extrapolated to the grid; (b) numpy-vectorised fixed-step RK4 in float32 over a band of grid rows
(same dt and horizon as pendjax, no early exit), extrapolated; (c) pendjax `stable_region` with
`fast=True` by brute force (`method="grid"`, the plain horizon: the whole call, equilibria,
certificates, the work queue, summary), and the queue kernel alone; (d) pendjax separatrix of
one condition. `scripts/bench_scale.py` measures the default path (coarse-to-fine, mixed
precision) against brute force. Times are best of `--repeats` after
compilation; the machine may be shared, so numbers can be affected by other load.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_num_cpu_devices", int(os.environ.get("PENDJAX_BENCH_DEVICES", "2")))

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from scipy.integrate import solve_ivp  # noqa: E402

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tests"))
import pendjax as pj  # noqa: E402
from pendjax._batch import cast_floats  # noqa: E402
from pendjax.fastmath import FAST, MathOps  # noqa: E402
from pendjax.region import boundary_cells, certify, run_jobs, trace_separatrices  # noqa: E402
from pendjax.region.separatrix import near_boundary  # noqa: E402

from helpers import model_a  # noqa: E402


CPU = {}
"""Process CPU seconds (all threads) of the best repetition of each `best_time` call, by label."""


def best_time(fn, repeats, label=None):
    """(best wall seconds, output); the CPU seconds of that repetition go to CPU[label]."""
    out, best, cpu = None, np.inf, np.inf
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        out = jax.block_until_ready(fn())
        wall, used = time.perf_counter() - t, time.process_time() - c
        if wall < best:
            best, cpu = wall, used
    if label:
        CPU[label] = cpu
    return best, out


def numpy_rhs(p, b, r, delta, vx):
    """docs/model.md §3 with the Magic Formula (pure lateral slip), numpy, float32 in → float32."""
    f32 = np.float32
    tb = np.tan(b)
    af = f32(delta) - np.arctan(tb + f32(p["l"]) * r / f32(vx))

    def fy(alpha, Fz):
        u = f32(p["B"]) * alpha
        return f32(p["mu"] * Fz) * np.sin(f32(p["C"]) * np.arctan(u - f32(p["E"]) * (u - np.arctan(u))))

    Fyf, Fyr = fy(af, p["Fzf"]), fy(-b, p["Fzr"])
    FY = Fyf * f32(np.cos(delta)) + Fyr
    Mz = f32(p["lf"] * np.cos(delta)) * Fyf - f32(p["lr"]) * Fyr
    rdot = Mz * f32(1.0 / p["Iz"])
    cb = np.cos(b)
    bdot = cb * cb * (FY * f32(1.0 / (p["m"] * vx)) - f32(p["lr"] / vx) * rdot - r)
    return bdot, rdot


def count_ops(model, cond):
    """Elementary-function calls per rhs evaluation (instrumented MathOps), and XLA's flop count."""
    counts = {}

    def counted(name, fn):
        def g(x):
            counts[name] = counts.get(name, 0) + 1
            return fn(x)
        return g

    ops = MathOps(*(counted(n, f) for n, f in zip(MathOps._fields, FAST)))
    x = jnp.zeros((1024, 2), jnp.float32)
    c32 = jax.tree.map(lambda a: jnp.asarray(a, jnp.float32), cond)
    m32 = jax.tree.map(lambda a: jnp.asarray(a, jnp.float32), model)
    jax.make_jaxpr(lambda y: m32.rhs(y, c32, math=ops))(x)
    cost = jax.jit(lambda y: m32.rhs(y, c32, math=FAST)).lower(x).compile().cost_analysis()
    cost = cost[0] if isinstance(cost, (list, tuple)) else cost
    return counts, float(cost.get("flops", np.nan)) / x.shape[0]


def transcendental_throughput(repeats):
    """Measured FAST atan+sin evaluations per second on all local devices (compute-bound chain)."""
    n_dev = jax.local_device_count()
    x = jnp.asarray(np.random.default_rng(0).uniform(-2, 2, (n_dev, 1 << 16)).astype(np.float32))
    x = jax.device_put(x, jax.sharding.NamedSharding(
        jax.make_mesh((n_dev,), ("d",), axis_types=(jax.sharding.AxisType.Auto,)),
        jax.sharding.PartitionSpec("d")))
    reps, inner = 8, 8

    @jax.jit
    def chain(x):
        def body(_, y):
            for _ in range(inner):
                # the barrier stops XLA from fusing the chain into one kernel that recomputes
                # each level for every use of it
                y = jax.lax.optimization_barrier(FAST.sin(FAST.atan(y) * 1.9))
            return y
        return jax.lax.fori_loop(0, reps, body, x)

    jax.block_until_ready(chain(x))
    t, _ = best_time(lambda: chain(x), repeats, "throughput")
    numpy_t, xs = np.inf, np.asarray(x).ravel()
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(8):
            np.sin(np.arctan(xs) * np.float32(1.9))
        numpy_t = min(numpy_t, time.perf_counter() - t0)
    evals = 2 * x.size * reps * inner
    return evals / t, evals / CPU["throughput"], 2 * xs.size * 8 / numpy_t



def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=1024, help="grid points per axis (default 1024)")
    ap.add_argument("--scipy-points", type=int, default=300, help="initial conditions for (a)")
    ap.add_argument("--numpy-rows", type=int, default=64, help="β_r rows of the grid for (b)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", help="write the results to this file")
    args = ap.parse_args()

    model = model_a()
    cond = pj.Condition(delta=0.0, vx=25.0)
    n = args.n
    grid = pj.StateGrid(beta_r=(-0.5, 0.5, n), r=(-1.5, 1.5, n))
    N = grid.size
    opts = pj.RegionOptions(grid=grid, method="grid", precision="float32", extend=1)
    res = {"n": n, "devices": jax.local_device_count(), "cpu_count": os.cpu_count()}

    # -- (c) pendjax grid ---------------------------------------------------------------------
    t0 = time.perf_counter()
    region = jax.block_until_ready(pj.stable_region(model, cond, options=opts))
    res["c_first_call_s"] = time.perf_counter() - t0
    t_c, region = best_time(lambda: pj.stable_region(model, cond, options=opts), args.repeats, "c")
    labels = np.asarray(region.labels)
    eq = region.equilibria
    flat = jax.tree.map(lambda a: a[None], cond.broadcast(jnp.float64))
    cert = certify(model, flat, opts).certificates
    working = cast_floats(opts, jnp.float64).passes()[0]  # as stable_region casts them
    run = lambda: run_jobs(model, flat, cert, working, grid=grid, max_jobs=opts.label.max_jobs,
                           scale=opts.label.extend)
    t_kernel, (_, _, stats) = best_time(run, args.repeats, "kernel")
    state_steps = float(stats.state_steps)
    dt, steps = float(cert.dt[0]), int(cert.max_steps[0])
    res.update(c_stable_region_s=t_c, c_kernel_s=t_kernel, c_state_steps=state_steps,
               c_mean_steps_per_point=state_steps / N, dt=dt, horizon_steps=steps,
               horizon_s=dt * steps, c_ics_per_s=N / t_c, c_state_steps_per_s=state_steps / t_kernel,
               c_stable_region_cpu_s=CPU["c"], c_kernel_cpu_s=CPU["kernel"],
               c_state_steps_per_cpu_s=state_steps / CPU["kernel"])

    # -- (d) pendjax separatrix ------------------------------------------------------------------
    trace = lambda: trace_separatrices(model, cond, grid=grid)
    jax.block_until_ready(trace())
    t_d, sep = best_time(trace, max(args.repeats, 7), "d")
    res["d_separatrix_s"] = t_d
    res["d_separatrix_cpu_s"] = CPU["d"]
    near = np.asarray(near_boundary(boundary_cells(sep, grid)))

    # -- (a) scipy loop ----------------------------------------------------------------------
    rng = np.random.default_rng(0)
    pts = grid.points().reshape(-1, 2)
    sub = rng.choice(N, size=min(args.scipy_points, N), replace=False)
    stable_pt = np.asarray(eq.points)[np.asarray(eq.kind) == pj.STABLE][0]
    f = lambda t, x: np.asarray(model.rhs(x, cond))
    f_np = lambda t, x: np.array(numpy_rhs(P, np.float64(x[0]), np.float64(x[1]), 0.0, 25.0))
    v = model.vehicle
    W = v.m * pj.params.G
    P = dict(l=v.lf + v.lr, lf=v.lf, lr=v.lr, m=v.m, Iz=v.Iz, B=model.rear.B, C=model.rear.C,
             E=model.rear.E, mu=model.rear.mu, Fzf=W * v.lr / (v.lf + v.lr), Fzr=W * v.lf / (v.lf + v.lr))
    del f
    scipy_stable = np.zeros(sub.size, bool)
    nfev = 0
    t0, c0 = time.perf_counter(), time.process_time()
    for k, i in enumerate(sub):
        sol = solve_ivp(f_np, (0.0, dt * steps), pts[i], rtol=1e-6, atol=1e-9)
        nfev += sol.nfev
        scipy_stable[k] = np.linalg.norm(sol.y[:, -1] - stable_pt) < 2e-3
    t_a = (time.perf_counter() - t0) / sub.size * N
    res["a_scipy_cpu_s_extrapolated"] = (time.process_time() - c0) / sub.size * N
    res.update(a_scipy_s_extrapolated=t_a, a_ics_per_s=N / t_a, a_points=int(sub.size),
               a_rhs_evals_per_point=nfev / sub.size)

    # -- (b) numpy RK4 float32 ---------------------------------------------------------------
    rows = min(args.numpy_rows, n)
    row0 = (n - rows) // 2
    band = grid.points()[row0:row0 + rows].reshape(-1, 2).astype(np.float32)
    b, r = band[:, 0].copy(), band[:, 1].copy()
    h = np.float32(dt)
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(steps):
        k1 = numpy_rhs(P, b, r, 0.0, 25.0)
        k2 = numpy_rhs(P, b + h / 2 * k1[0], r + h / 2 * k1[1], 0.0, 25.0)
        k3 = numpy_rhs(P, b + h / 2 * k2[0], r + h / 2 * k2[1], 0.0, 25.0)
        k4 = numpy_rhs(P, b + h * k3[0], r + h * k3[1], 0.0, 25.0)
        b = b + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        r = r + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
    t_b = (time.perf_counter() - t0) / band.shape[0] * N
    res["b_numpy_cpu_s_extrapolated"] = (time.process_time() - c0) / band.shape[0] * N
    numpy_stable = np.hypot(b - stable_pt[0], r - stable_pt[1]) < 2e-3
    res.update(b_numpy_s_extrapolated=t_b, b_ics_per_s=N / t_b, b_points=int(band.shape[0]),
               b_state_steps_per_s=N * steps / t_b)

    # -- ratios ------------------------------------------------------------------------------
    res["a_state_steps_per_s"] = N * res["a_rhs_evals_per_point"] / 6 / t_a  # RK45: 6 evals/step
    for name, t in (("c", t_c), ("d_per_condition", t_d)):
        res[f"{name}_speedup_vs_scipy"] = t_a / t
        res[f"{name}_speedup_vs_numpy"] = t_b / t
    res["c_kernel_speedup_vs_scipy"] = t_a / t_kernel
    res["c_kernel_speedup_vs_numpy"] = t_b / t_kernel
    res["c_state_steps_ratio_vs_numpy"] = res["c_state_steps_per_s"] / res["b_state_steps_per_s"]

    # -- throughput bound --------------------------------------------------------------------
    counts, flops = count_ops(model, cond)
    per_step = {k: 4 * c for k, c in counts.items()}          # 4 rhs evaluations per RK4 step
    transc = sum(c for k, c in per_step.items() if k != "sqrt")
    thr, thr_cpu, thr_np = transcendental_throughput(args.repeats)
    # the limit: numpy's SIMD atan+sin rate (one thread, measured) on every core, shared by the
    # rhs's transcendental calls (sqrt not counted); XLA flops give the arithmetic side
    cores = os.cpu_count() or 1
    limit = thr_np * cores / transc
    res.update(rhs_function_calls=counts, rhs_xla_flops=flops, transcendentals_per_step=transc,
               measured_fast_chain_transcendentals_per_s=thr,
               measured_numpy_transcendentals_per_s_per_core=thr_np,
               state_step_limit_per_s=limit,
               c_fraction_of_limit=res["c_state_steps_per_s"] / limit,
               c_gflops=res["c_state_steps_per_s"] * 4 * flops / 1e9)
    # load-independent ratios: CPU seconds (all threads) instead of wall seconds
    res["c_cpu_speedup_vs_scipy"] = res["a_scipy_cpu_s_extrapolated"] / CPU["c"]
    res["c_cpu_speedup_vs_numpy"] = res["b_numpy_cpu_s_extrapolated"] / CPU["c"]

    # -- agreement ---------------------------------------------------------------------------
    ours = labels.reshape(-1) >= 0
    dis_a = ours[sub] != scipy_stable
    band_idx = np.arange(row0 * n, (row0 + rows) * n)
    dis_b = ours[band_idx] != numpy_stable
    near_flat = near.reshape(-1)
    res.update(
        agree_scipy_disagree_fraction=float(dis_a.mean()),
        agree_scipy_all_within_one_cell=bool(np.all(near_flat[sub][dis_a])),
        agree_numpy_disagree_fraction=float(dis_b.mean()),
        agree_numpy_all_within_one_cell=bool(np.all(near_flat[band_idx][dis_b])),
        stable_fraction=float(ours.mean()), undecided=int(region.summary.counts[2]),
        boundary_band_fraction=float(near.mean()),
    )

    width = max(len(k) for k in res)
    for k, v in res.items():
        print(f"{k:<{width}}  {v:.4g}" if isinstance(v, float) else f"{k:<{width}}  {v}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(res, fh, indent=1)


if __name__ == "__main__":
    main()
