"""Benchmark: a batch of equilibrium and critical-steering solves, against a scipy loop.

Times `pendjax.equilibria` on N conditions (v_x swept) after compilation, and compares with what a
user would otherwise write: a Python loop calling scipy.optimize.fsolve from a grid of seeds per
condition (timed on a subset and extrapolated). Also times `critical_steering` on a batch.
Usage: python scripts/bench_equilibria.py [--n 10000]
"""

from __future__ import annotations

import argparse
import time

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from scipy.optimize import fsolve  # noqa: E402

import pendjax as pj  # noqa: E402


def reference_model():
    tire = pj.tires.MagicFormula(B=10.0, C=1.9, E=0.97, mu=1.0)
    return pj.RearSlipModel(vehicle=pj.Vehicle(m=2000.0, Iz=3500.0, lf=1.3, lr=1.5, h=0.6), front=tire, rear=tire)


def best_of(fn, repeat=3):
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        best = min(best, time.perf_counter() - t0)
    return best


def scipy_loop(model, vxs, seeds):
    rhs = jax.jit(lambda x, vx: model.rhs(x, pj.Condition(vx=vx)))
    jac = jax.jit(lambda x, vx: model.jacobian(x, pj.Condition(vx=vx)))
    found = []
    for vx in vxs:
        roots = []
        for s in seeds:
            x, _, ok, _ = fsolve(lambda y: np.asarray(rhs(y, vx)), s, fprime=lambda y: np.asarray(jac(y, vx)),
                                 full_output=True)
            if ok == 1 and not any(np.allclose(x, r, atol=1e-6) for r in roots):
                roots.append(x)
        found.append(len(roots))
    return found


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=10_000, help="number of conditions")
    args = ap.parse_args()
    model = reference_model()
    cond = pj.Condition(vx=jnp.linspace(10.0, 40.0, args.n), load_shift=-0.03)
    pj.equilibria(model, cond)  # compile
    t_eq = best_of(lambda: pj.equilibria(model, cond).points)
    seeds = [np.array([b, r]) for b in np.linspace(-0.5, 0.5, 7) for r in np.linspace(-1.5, 1.5, 7)]
    n_sub = 20
    t0 = time.perf_counter()
    scipy_loop(model, np.linspace(10.0, 40.0, n_sub), seeds)
    t_scipy = (time.perf_counter() - t0) / n_sub * args.n
    pj.critical_steering(model, cond)
    t_dc = best_of(lambda: pj.critical_steering(model, cond), repeat=1)
    print(f"devices: {jax.devices()}")
    print(f"equilibria, {args.n} conditions (float64, after compile): {t_eq:.3f} s "
          f"= {args.n / t_eq:,.0f} conditions/s")
    print(f"scipy fsolve loop (49 seeds/condition, {n_sub} timed, extrapolated): {t_scipy:.1f} s "
          f"-> pendjax is {t_scipy / t_eq:,.0f}x faster")
    print(f"critical_steering, {args.n} conditions: {t_dc:.3f} s = {args.n / t_dc:,.0f} conditions/s")


if __name__ == "__main__":
    main()
