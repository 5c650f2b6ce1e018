"""Benchmark of the C export of an atlas (issue 35) beside numpy's `Lookup`, in one run: for the
first sweep with one varying axis and the one with the most, the C classifier's time per query in
a loop over 10^6 queries (its throughput) and of one call timed alone (median, the timer's own
cost included and stated), compiled with `cc -std=c99 -O2` (`--optimise`); numpy `Lookup`'s
single query (the scalar path, Python floats) and its batch throughput (10^6 queries) in this
process; loops in CPU time (the process's: the fair figure on a busy machine, where wall clock
counts the others), the one C call on the monotonic clock (a median, which skips preemptions);
the target (≤ 1 µs per C query for the 5-D sweep) and the machine's load (`uptime`) before and
after.

    python scripts/bench_export_c.py [--atlas atlas/paper.h5] [--optimise -O2] [--n 1000000]

Without an atlas file it writes a synthetic one with atlas/paper.toml's layout (the same axes and
shapes, analytic surfaces: the timings depend on the layout only). Queries lie inside the sweep,
out_of_range "clip".
"""

from __future__ import annotations

import argparse
import pathlib
import sys
import tempfile
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "scripts"))
import c_export as ce  # noqa: E402
from bench_lookup import best, queries, synthetic_paper_atlas, uptime  # noqa: E402

from pendjax.conventions import CONDITION_NAMES  # noqa: E402
from pendjax.lookup import Lookup  # noqa: E402

TARGET_US = 1.0
"""Issue 35's target: microseconds per C query for the 5-D sweep."""


def inside_queries(meta, n: int, rng) -> dict:
    """`bench_lookup.queries` (inside the sweep) with every other condition axis given at the
    sweep's value (a tied one at its leader's): the C interface takes all five."""
    q, ties = queries(meta, n, rng), dict(meta.ties)
    for name in CONDITION_NAMES:
        if name not in q:
            q[name] = q[ties[name]] if ties.get(name) in q else np.full(n, meta.span(name)[0])
    return q


def numpy_times(lookup, name: str, q: dict, repeat: int) -> tuple[float, float]:
    """(CPU seconds per single scalar query, per query in one batch) of `Lookup`."""
    m = min(q["beta_r"].size, 20_000)
    rows = [(float(q["beta_r"][k]), float(q["r"][k]),
             {c: float(q[c][k]) for c in CONDITION_NAMES}) for k in range(m)]

    def singles():
        for b, r, cond in rows:
            lookup.classify(b, r, group=name, out_of_range="clip", **cond)

    def batch():
        lookup.classify(q["beta_r"], q["r"], group=name, out_of_range="clip",
                        **{c: q[c] for c in CONDITION_NAMES})

    return (best(singles, 1, repeat, time.process_time) / m,
            best(batch, 1, repeat, time.process_time) / q["beta_r"].size)


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--atlas", type=pathlib.Path, default=ROOT / "atlas" / "paper.h5")
    p.add_argument("--optimise", default="-O2", help="the C compiler's optimisation flag")
    p.add_argument("--n", type=int, default=1_000_000, help="queries (default 10^6, at most 2^20)")
    p.add_argument("--repeat", type=int, default=3, help="runs per timing; the best is kept")
    args = p.parse_args(argv)
    if ce.compiler() is None:
        sys.exit("no C compiler (cc, gcc, clang) found")
    with tempfile.TemporaryDirectory() as tmp:
        path = args.atlas
        if not path.exists():
            print(f"{path} not found: timing a synthetic atlas with atlas/paper.toml's layout")
            path = synthetic_paper_atlas(pathlib.Path(tmp))
        lookup, rng = Lookup.open(path), np.random.default_rng(0)
        exe = ce.build(path, pathlib.Path(tmp) / "c", optimise=args.optimise)
        print(f"atlas {path}; C: {ce.compiler()} {' '.join(ce.FLAGS)} {args.optimise}; {args.n} queries, "
              f"best of {args.repeat}")
        print(f"uptime before: {uptime()}")
        names = list(lookup.metas)
        one_axis = next((m.name for m in lookup.metas.values() if len(m.varying) == 1), None)
        widest = max(lookup.metas.values(), key=lambda m: len(m.varying)).name
        for name in dict.fromkeys(x for x in (one_axis, widest) if x is not None):
            meta = lookup.metas[name]
            q = inside_queries(meta, args.n, rng)
            start = time.perf_counter()
            c = ce.bench(exe, names.index(name), "clip", q, args.repeat)
            single, batch = numpy_times(lookup, name, q, args.repeat)
            print(f"\nsweep {name!r} ({len(meta.varying)} varying condition axes), "
                  f"{time.perf_counter() - start:.0f} s")
            print(f"  C      loop   {1e6 * c['loop_s']:8.3f} us/query  {1 / c['loop_s']:12.3g} "
                  f"queries/s   one call {1e6 * c['single_s']:.3f} us (median; the timer's own "
                  f"{1e6 * c['clock_s']:.3f} us included)")
            print(f"  numpy  single {1e6 * single:8.3f} us/query  batch {1 / batch:12.3g} "
                  f"queries/s ({1e6 * batch:.3f} us/query)")
            print(f"  C vs numpy: {single / c['loop_s']:.0f}x the single query, "
                  f"{batch / c['loop_s']:.1f}x the batch")
            if len(meta.varying) == 5:
                verdict = "meets" if c["loop_s"] * 1e6 <= TARGET_US else "misses"
                print(f"  target <= {TARGET_US} us per C query (5-D sweep): {verdict} it")
        print(f"\nuptime after: {uptime()}")


if __name__ == "__main__":
    main()
