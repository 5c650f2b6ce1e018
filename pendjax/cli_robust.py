"""The robust flags of `pendjax atlas query`: `--robust` (stable for every value of the sweep's
parameter axes: `Lookup.classify_robust`) and `--worst PATH=LO:HI` (the worst answer over an
interval of one axis: `Lookup.worst_case`); argument handling only (`pendjax.atlas.robust` and
`pendjax.atlas.worst` answer)."""

from __future__ import annotations

import argparse
import math


def _interval(text: str) -> tuple[str, tuple[float, float]]:
    """(axis, (lo, hi)) of a `--worst AXIS=LO:HI` flag."""
    path, sep, values = text.partition("=")
    lo, colon, hi = values.partition(":")
    try:
        bounds = (float(lo), float(hi))
    except ValueError:
        bounds = (math.nan, math.nan)
    if not sep or not colon or not path.strip() or not all(map(math.isfinite, bounds)) \
            or bounds[0] > bounds[1]:
        raise argparse.ArgumentTypeError(f"expected AXIS=LO:HI with LO <= HI finite numbers, "
                                         f"e.g. tires.rear.mu=0.5:1.0, got {text!r}")
    return path.strip(), bounds


def add_flags(p) -> None:
    """`--robust` and `--worst` in the parser `p` of `pendjax atlas query`."""
    which = p.add_mutually_exclusive_group()
    which.add_argument("--robust", action="store_true",
                       help="answer 'stable for every value of the sweep's parameter axes' "
                       "(classify_robust; no --param)")
    which.add_argument("--worst", type=_interval, default=None, metavar="AXIS=LO:HI",
                       help="the worst answer over AXIS in [LO, HI], e.g. tires.rear.mu=0.5:1.0, "
                       "exact for the atlas's interpolant; the condition printed holds the "
                       "worst value")


def classify(lookup, args, query: dict, opts: dict):
    """The answer `pendjax atlas query` prints: `classify`, `classify_robust` (`--robust`) or
    `worst_case` (`--worst`, as a `Classification`) of `lookup` at `query` with the options
    `opts` of `classify`."""
    if args.robust:
        if opts.get("params"):
            raise ValueError("--robust answers for every value of the parameter axes: drop --param")
        return lookup.classify_robust(**query, **{k: v for k, v in opts.items() if k != "params"})
    if args.worst is not None:
        from .atlas.answers import Classification, answered

        path, bounds = args.worst
        worst = lookup.worst_case(**query, **opts, over={path: bounds})
        # printed as a classification: its condition holds the worst value of the axis
        return answered(Classification(worst.label, worst.margin), worst._where, worst.error,
                        worst.confident)
    return lookup.classify(**query, **opts)
