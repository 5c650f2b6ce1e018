"""Accuracy check of the atlas classifier against fresh integrations.

At random conditions inside each sweep of an atlas (uniform over the varying axes, so off the
atlas's nodes) and random states (β_r, r) uniform over the window (off the grid), the states are
labelled directly by integration (`pj.classify_states`, with the numeric options of the atlas's
own spec) and by the classifier (`Lookup.assess`), and compared.

Reported per sweep and overall:
- the mislabels (both decided, labels differ), split by their distance to the classifier's
  interpolated boundary in grid cells: the smallest k of 1, 2, 4 for which the classifier's
  label changes within ±k cells along r, β_r or any varying condition axis, or "> 4"; issue
  14's target is no mislabel farther than one cell. One cell along a condition axis is a fixed
  physical length: the spacing at the query of the sweep's nodes as its spec writes them (an
  adaptive sweep's round-0 nodes, `base_axes`), so an atlas with added nodes is measured with
  the same ruler as the plain one (with the node spacing at the query, each added node would
  halve the unit and double every distance);
- the classifier's UNDECIDED answers and what the integration said there, and the integration's
  UNDECIDED states and what the classifier said there (the target: never STABLE or UNSTABLE);
- the confusion counts (integration label → classifier label), and what the classifier said
  where the integration found a limit cycle;
- the mislabels among the confident answers (`Classification.confident`: |margin| > the
  atlas's error bound; issue 31's target is none) and among the flagged ones, and the share of
  flagged answers (aim: at most 10 %).

    python scripts/check_classifier.py atlas/paper.h5 [more.h5 ...] [--n 16] [--states 512] [--sweep vx ...] [--seed 0]
"""

from __future__ import annotations

import argparse
import collections
import hashlib
import time

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402

import pendjax as pj  # noqa: E402
from pendjax.atlas.spec import parse_spec  # noqa: E402
from pendjax.atlas.store import open_atlas  # noqa: E402
from pendjax.lookup import Label, Lookup  # noqa: E402

REACH = (1, 2, 4)
"""The distances to the boundary (grid cells) the mislabels are split by."""


def random_queries(meta, n: int, states: int, rng) -> dict:
    """`states` random states at each of n random conditions, flat: the varying axes uniform, the
    fixed ones at their values, tied ones equal to their leaders."""
    cond = {d: np.repeat(rng.uniform(a[0], a[-1], n), states) for d, a in zip(meta.varying, meta.axes)}
    cond.update({d: np.full(n * states, v) for d, v in meta.fixed})
    cond.update({f: cond[lead] for f, lead in meta.ties})
    (b0, b1), (r0, r1) = (meta.beta_r[0], meta.beta_r[-1]), meta.r_window
    return {"beta_r": rng.uniform(b0, b1, n * states), "r": rng.uniform(r0, r1, n * states), **cond}


def base_axes(sweep, meta) -> list[np.ndarray]:
    """Per varying axis of `meta`, the nodes the spec writes: those of round 0 of an adaptive
    sweep's record (`SweepData.refinement`), every node otherwise."""
    record = sweep.refinement
    rounds = {} if record is None else record["node_round"]
    return [np.asarray(a)[np.asarray(rounds[d]) == 0] if d in rounds else np.asarray(a)
            for d, a in zip(meta.varying, meta.axes)]


def steps(meta, base: list, q: dict) -> dict:
    """One grid cell along each axis at each query: Δr, Δβ_r, and each varying axis's spacing
    of the nodes `base` (`base_axes`) at the query."""
    out = {"r": np.full(q["r"].shape, meta.r_step), "beta_r": np.full(q["r"].shape,
                                                                     meta.beta_r[1] - meta.beta_r[0])}
    for d, a in zip(meta.varying, base):
        i = np.clip(np.searchsorted(a, q[d], side="right") - 1, 0, len(a) - 2)
        out[d] = np.diff(a)[i]
    return out


def boundary_reach(lookup, name: str, base: list, q: dict, label) -> np.ndarray:
    """Per query, the smallest k of `REACH` for which the classifier's label changes within ±k
    cells (`steps` of the nodes `base`) along some axis (np.inf: none up to the largest)."""
    meta = lookup.metas[name]
    step, given = steps(meta, base, q), {k: v for k, v in q.items() if k in meta.varying or k in ("beta_r", "r")}
    reach = np.full(label.shape, np.inf)
    for k in sorted(REACH, reverse=True):
        for axis, h in step.items():
            for sign in (-1, 1):
                moved = dict(given, **{axis: given[axis] + sign * k * h})
                moved = lookup.classify(**moved, group=name, out_of_range="clip").label
                reach = np.where(moved != label, k, reach)
    return reach


def integrated(spec, model, q: dict, truths: dict) -> tuple[np.ndarray, float]:
    """(the integration's labels of the queries `q`, seconds); the same queries, car and
    options are integrated once for every atlas of a run (`truths` keeps them)."""
    key = hashlib.sha256(repr((sorted((k, v.tobytes()) for k, v in q.items()),
                               spec.numerics.region, model)).encode()).hexdigest()
    if key not in truths:
        t0 = time.perf_counter()
        x = jnp.stack([jnp.asarray(q["beta_r"]), jnp.asarray(q["r"])], axis=-1)
        cond = pj.Condition(**{k: jnp.asarray(q[k]) for k in ("delta", "vx", "slip_f", "slip_r",
                                                                 "load_shift")})
        truth = np.asarray(pj.classify_states(model, x, cond, options=spec.numerics.region))
        truths[key] = truth, time.perf_counter() - t0
    return truths[key]


def check_sweep(lookup, spec, model, name: str, base: list, n: int, states: int, rng,
                truths: dict) -> dict:
    meta = lookup.metas[name]
    q = random_queries(meta, n, states, rng)
    truth, seconds = integrated(spec, model, q, truths)
    given = {k: v for k, v in q.items() if k in meta.varying or k in ("beta_r", "r")}
    answer = lookup.assess(**given, group=name)
    decided = (truth != Label.UNDECIDED) & (answer.label != Label.UNDECIDED)
    wrong = decided & (answer.label != truth)
    confident = np.asarray(answer.confident, bool)
    reach = boundary_reach(lookup, name, base, given, answer.label)
    split = {f"<= {k}": int((wrong & (reach == k)).sum()) for k in REACH}
    split[f"> {REACH[-1]}"] = int((wrong & ~np.isfinite(reach)).sum())
    pairs = collections.Counter(zip(truth.tolist(), answer.label.tolist()))
    name_of = lambda code: Label(code).name
    return {
        "sweep": name, "queries": truth.size, "seconds": seconds, "mislabels": int(wrong.sum()),
        "decided": int(decided.sum()), "by_cells": split,
        "confident_mislabels": int((wrong & confident).sum()),
        "flagged_mislabels": int((wrong & ~confident).sum()), "flagged": int((~confident).sum()),
        "answered_undecided": {name_of(t): c for (t, a), c in sorted(pairs.items())
                               if a == Label.UNDECIDED},
        "truth_undecided": {name_of(a): c for (t, a), c in sorted(pairs.items())
                            if t == Label.UNDECIDED},
        "confusion": {f"{name_of(t)}->{name_of(a)}": c for (t, a), c in sorted(pairs.items())
                      if t != a and Label.UNDECIDED not in (t, a)},
        "cycles": {name_of(a): c for (t, a), c in sorted(pairs.items())
                   if t == Label.LIMIT_CYCLE},
    }


def report(path, args, truths: dict) -> None:
    """Check the atlas at `path` and print its rows and totals."""
    lookup = Lookup.open(path)
    with open_atlas(path) as f:
        spec = parse_spec(f.spec_text, check_model=False)
        base = {name: base_axes(f[name], lookup.metas[name]) for name in lookup.groups}
    model = spec.model()
    rng = np.random.default_rng(args.seed)
    rows = []
    print(f"atlas {path}:")
    for name in args.sweep or lookup.groups:
        if not lookup.metas[name].varying:
            continue
        row = check_sweep(lookup, spec, model, name, base[name], args.n, args.states, rng, truths)
        rows.append(row)
        print(f"sweep {name}: {row['mislabels']}/{row['decided']} decided queries mislabelled "
              f"({row['mislabels'] / max(row['decided'], 1):.3%}); by distance to the interpolated "
              f"boundary in cells {row['by_cells']}; answered UNDECIDED where the integration said "
              f"{row['answered_undecided']}; integration UNDECIDED answered {row['truth_undecided']}; "
              f"{row['confusion']}; integration LIMIT_CYCLE answered {row['cycles']}; mislabels "
              f"confident {row['confident_mislabels']}, flagged {row['flagged_mislabels']}; flagged "
              f"answers {row['flagged']}/{row['queries']} "
              f"({row['flagged'] / max(row['queries'], 1):.1%}) ({row['seconds']:.0f} s of "
              "integration)")
    total = collections.Counter()
    for row in rows:
        total.update({k: row[k] for k in ("queries", "decided", "mislabels", "confident_mislabels",
                                          "flagged_mislabels", "flagged")})
        total.update({f"cells {k}": v for k, v in row["by_cells"].items()})
        total.update({f"truth UNDECIDED -> {k}": v for k, v in row["truth_undecided"].items()})
        total.update({f"answered UNDECIDED, truth {k}": v for k, v in row["answered_undecided"].items()})
        total.update({f"truth LIMIT_CYCLE -> {k}": v for k, v in row["cycles"].items()})
    print(f"\noverall: {dict(total)}")
    far = total[f"cells > {REACH[-1]}"] + sum(total[f"cells <= {k}"] for k in REACH[1:])
    confident = total["truth UNDECIDED -> STABLE"] + total["truth UNDECIDED -> UNSTABLE_REGION_EXISTS"]
    print(f"targets: mislabels farther than one cell from the boundary: {far} (target 0); "
          f"integration UNDECIDED answered STABLE or UNSTABLE: {confident} (target 0); "
          f"confident mislabels: {total['confident_mislabels']} (target 0), flagged mislabels: "
          f"{total['flagged_mislabels']}; flagged answers: {total['flagged']} of "
          f"{total['queries']} ({total['flagged'] / max(total['queries'], 1):.1%}; aim <= 10 %)")


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("atlas", nargs="+", help="atlas file(s) (HDF5); several are checked on the "
                   "same queries where their sweeps span the same ranges (integrated once)")
    p.add_argument("--n", type=int, default=16, help="random conditions per sweep (default 16)")
    p.add_argument("--states", type=int, default=512, help="random states per condition (default 512)")
    p.add_argument("--sweep", action="append", help="sweep(s) to check (default: all)")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    truths: dict = {}
    for path in args.atlas:
        report(path, args, truths)


if __name__ == "__main__":
    main()
