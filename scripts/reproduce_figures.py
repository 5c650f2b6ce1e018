"""The figure gallery: run every notebook of notebooks/ at full size and collect what they write.

Each notebook (`notebooks/NN_*.ipynb`, generated from its jupytext `.py`) runs top to bottom in a
fresh kernel (`pendjax.gallery.execute_notebook`), writing its figures (PNG) and tables (CSV) into
OUT; the executed notebooks, with their outputs, go to EXECUTED. OUT/index.md shows every figure,
by notebook. `--readme` also copies the README's figures into docs/img/ and prints Table III as
Markdown. A notebook that fails is reported and the others still run; the exit status is 1 then.

A persistent JAX compilation cache (`JAX_COMPILATION_CACHE_DIR`, default .jax_cache/) makes a
second run much faster: the hybrid tire's continuation and region kernels take tens of seconds
to compile cold.

Usage: python scripts/reproduce_figures.py [--out out/figures] [--executed out/notebooks]
                                          [--only 02_phase_portraits ...] [--size full|reduced]
                                          [--readme]
"""

from __future__ import annotations

import argparse
import csv
import os
import pathlib
import shutil
import sys
import time
import traceback

ROOT = pathlib.Path(__file__).resolve().parents[1]
NOTEBOOKS = ROOT / "notebooks"
README_FIGURES = ("fig04a_portrait", "fig04b_branches", "fig06_delta", "fig06_vx", "fig06_slip",
                  "fig06_load_shift", "stability_labels", "fig12_13_stability")
"""Figures the README shows (copied into docs/img/ by --readme)."""


def notebooks(only) -> list[pathlib.Path]:
    found = {p.stem: p for p in sorted(NOTEBOOKS.glob("*.ipynb"))}
    if not only:
        return list(found.values())
    unknown = [n for n in only if n not in found]
    if unknown:
        raise SystemExit(f"--only: no notebook {', '.join(map(repr, unknown))}; "
                         f"have {', '.join(found)}")
    return [found[n] for n in only]


def write_index(out: pathlib.Path, produced: dict[str, list[str]]) -> pathlib.Path:
    lines = ["# pendjax figure gallery", "",
             "Written by `scripts/reproduce_figures.py`; each section is one notebook of `notebooks/`.", ""]
    for name, files in produced.items():
        lines += [f"## {name}", ""]
        lines += [f"![{f}]({f})" for f in files if f.endswith(".png")]
        lines += [f"- table: [{f}]({f})" for f in files if f.endswith(".csv")]
        lines.append("")
    path = out / "index.md"
    path.write_text("\n".join(lines))
    return path


def table3_markdown(path: pathlib.Path) -> str:
    rows = list(csv.DictReader(path.open()))
    head = ("| driver | travel time [s] | J̄ [m/s³] | Ā [–] | max abs β_r [deg] | stable ○ | "
            "unstable, region exists ★ | no stable region △ | undecided |")
    lines = [head, "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {r['driver']} | {float(r['travel_time_s']):.2f} | {float(r['J_bar_m_s3']):.3f} | "
                     f"{float(r['A_bar']):.3f} | {float(r['max_abs_beta_r_deg']):.1f} | "
                     f"{float(r['frac_STABLE']):.1%} | {float(r['frac_UNSTABLE_REGION_EXISTS']):.1%} | "
                     f"{float(r['frac_NO_STABLE_REGION']):.1%} | {float(r['frac_UNDECIDED']):.1%} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=pathlib.Path, default=ROOT / "out" / "figures")
    ap.add_argument("--executed", type=pathlib.Path, default=ROOT / "out" / "notebooks",
                    help="folder for the executed notebooks (with outputs)")
    ap.add_argument("--only", nargs="+", metavar="NOTEBOOK", help="run only these (names without suffix)")
    ap.add_argument("--size", choices=("full", "reduced"), default="full")
    ap.add_argument("--readme", action="store_true",
                    help="copy the README's figures into docs/img/ and print Table III as Markdown")
    args = ap.parse_args(argv)
    os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", str(ROOT / ".jax_cache"))
    os.environ.setdefault("MPLBACKEND", "Agg")
    from pendjax import gallery

    args.out.mkdir(parents=True, exist_ok=True)
    produced, failed = {}, []
    for nb in notebooks(args.only):
        before = {p.name: p.stat().st_mtime for p in args.out.iterdir()}
        start = time.perf_counter()
        print(f"== {nb.name} ({args.size}) ...", flush=True)
        try:
            gallery.execute_notebook(nb, size=args.size, figures=args.out, executed=args.executed)
        except Exception:  # report it, run the others
            failed.append(nb.stem)
            traceback.print_exc(limit=1)
            print(f"   FAILED after {time.perf_counter() - start:.0f} s", flush=True)
            continue
        files = sorted(p.name for p in args.out.iterdir() if p.suffix in (".png", ".csv")
                       and before.get(p.name) != p.stat().st_mtime)
        produced[nb.stem] = files
        print(f"   {time.perf_counter() - start:.0f} s: {', '.join(files)}", flush=True)
    print(f"gallery: {write_index(args.out, produced)}; executed notebooks in {args.executed}")
    if args.readme:
        img = ROOT / "docs" / "img"
        img.mkdir(parents=True, exist_ok=True)
        for name in README_FIGURES:
            src = args.out / f"{name}.png"
            if src.exists():
                shutil.copyfile(src, img / src.name)
                print(f"copied {src.name} -> {img}")
        table3 = args.out / "table3.csv"
        if table3.exists():
            print("\nTable III (for the README):\n" + table3_markdown(table3))
    if failed:
        print(f"failed: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
