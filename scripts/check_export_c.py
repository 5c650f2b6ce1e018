"""Check the C export of an atlas against `Lookup` on 10^6 random queries per sweep (issue 35):
the export (`pendjax atlas export`) compiled with `cc -std=c99 -Wall -Wextra -Werror -O2`
answers each sweep's queries, inside and outside its ranges (tests/c_export.py's `queries`: ranges
widened by `--widen`, NaN and ±inf, nodes, fixed axes off their value), with Lookup's labels,
margins (to 1e-12 relative, and counted bit for bit) and UNDECIDED shares: with out_of_range
"clip" and "nan" against Lookup's numpy path on all of them, with "error" (C: status
OUT_OF_RANGE where Lookup raises) and with the sweep chosen on `--scalar` of them, one at a time
through Lookup's scalar path. Exits 1 on any difference.

    python scripts/check_export_c.py [--atlas atlas/paper.h5] [--n 1000000]
"""

from __future__ import annotations

import argparse
import pathlib
import subprocess
import sys
import tempfile
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
import c_export as ce  # noqa: E402

from pendjax.conventions import CONDITION_NAMES, Label  # noqa: E402
from pendjax.lookup import Lookup  # noqa: E402


def error_mode(clip: dict, nan: dict, q: dict) -> dict:
    """Lookup's answers with out_of_range="error" as the C interface gives them, from its "clip"
    and "nan" answers: it raises (C: OUT_OF_RANGE, INVALID) exactly where a finite query is
    INVALID with "nan" (outside the sweep), and answers as "clip" elsewhere."""
    finite = np.isfinite(np.stack([q[k] for k in ("beta_r", "r", *CONDITION_NAMES)])).all(0)
    outside = finite & (nan["label"] == int(Label.INVALID))
    out = {k: v.copy() for k, v in clip.items()}
    out["status"][outside] = ce.STATUS["OUT_OF_RANGE"]
    out["label"][outside] = int(Label.INVALID)
    out["margin"][outside] = out["undecided"][outside] = np.nan
    out["sweep"][outside] = -1
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--atlas", type=pathlib.Path, default=ROOT / "atlas" / "paper.h5")
    p.add_argument("--n", type=int, default=1_000_000, help="queries per sweep (default 10^6)")
    p.add_argument("--scalar", type=int, default=20_000,
                   help="of them, checked one at a time with 'error' and the sweep chosen")
    p.add_argument("--widen", type=float, default=0.1,
                   help="share of each axis's span added on both sides (default 0.1)")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    if ce.compiler() is None:
        print("no C compiler (cc, gcc, clang) found", file=sys.stderr)
        return 2
    lookup, rng, failed = Lookup.open(args.atlas), np.random.default_rng(args.seed), False
    print(f"atlas {args.atlas}; {args.n} queries per sweep; load {_uptime()}")
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        exe = ce.build(args.atlas, tmp)
        size = sum(f.stat().st_size for f in pathlib.Path(tmp).glob("pjx_atlas.*"))
        print(f"export + compile (-O2): {time.perf_counter() - start:.1f} s, {size / 1e6:.1f} MB of C")
        for k, (name, meta) in enumerate(lookup.metas.items()):
            q = ce.queries(meta, args.n, rng, widen=args.widen)
            got = {mode: ce.answer(exe, k, mode, q) for mode in ce.MODES}
            want = {mode: ce.expected_batch(lookup, name, mode, q) for mode in ("clip", "nan")}
            want["error"] = error_mode(want["clip"], want["nan"], q)
            part = {c: q[c][:args.scalar] for c in q}
            rows = [(mode, args.n, ce.mismatches(got[mode], want[mode])) for mode in ce.MODES]
            for mode in ("error", "clip"):
                c = {key: v[:args.scalar] for key, v in ce.answer(exe, k, mode, part).items()}
                rows.append((f"{mode}, scalar", args.scalar, ce.mismatches(
                    c, ce.expected(lookup, name, mode, part))))
                rows.append((f"{mode}, chosen", args.scalar, ce.mismatches(
                    ce.answer(exe, ce.AUTO, mode, part), ce.expected(lookup, None, mode, part))))
            inside = np.mean(got["error"]["status"] == ce.STATUS["OK"])
            labels = {Label(v).name: int(c) for v, c in zip(*np.unique(got["clip"]["label"],
                                                                      return_counts=True))}
            print(f"\nsweep {name!r} ({len(meta.varying)} varying axes): {inside:.1%} of the "
                  f"queries inside; labels (clip) {labels}")
            for mode, n, bad in rows:
                failed |= any(bad[key] for key in ("status", "label", "sweep", "margin", "undecided"))
                print(f"  {mode:15s} {n:8d} queries: differ in status {bad['status']}, label "
                      f"{bad['label']}, sweep {bad['sweep']}, margin (1e-12) {bad['margin']}, "
                      f"undecided {bad['undecided']}; margins not bit for bit {bad['bitwise']}")
    print(f"\nload {_uptime()}")
    print("FAILED: the C export differs from Lookup" if failed else "OK: identical answers")
    return 1 if failed else 0


def _uptime() -> str:
    return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()


if __name__ == "__main__":
    sys.exit(main())
