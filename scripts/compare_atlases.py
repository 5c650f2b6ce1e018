"""Compare two atlas files dataset by dataset: the check behind "the default atlas is bit-identical".

    python scripts/compare_atlases.py BEFORE.h5 AFTER.h5

Every dataset of BEFORE must be in AFTER with the same dtype, shape and bytes (NaNs in the same
places); datasets only AFTER holds are listed as additions (a newer format may add some).
Attributes that differ are listed for information (versions, dates and format versions do).
Exits 1 when a dataset differs or is missing, else 0.
"""

from __future__ import annotations

import argparse
import sys

import h5py
import numpy as np


def datasets(path) -> dict[str, np.ndarray]:
    """Every dataset of the file `path`, by its full name."""
    found = {}
    with h5py.File(path, "r") as f:
        f.visititems(lambda name, obj: found.__setitem__(name, obj[()])
                     if isinstance(obj, h5py.Dataset) else None)
    return found


def attributes(path) -> dict[tuple[str, str], object]:
    """Every attribute of the file `path`, by (object name, attribute name)."""
    found = {}
    with h5py.File(path, "r") as f:
        for obj_name in ["/", *_names(f)]:
            for key, value in f[obj_name].attrs.items():
                found[obj_name, key] = value
    return found


def _names(f) -> list[str]:
    names = []
    f.visit(names.append)
    return names


def same(a: np.ndarray, b: np.ndarray) -> bool:
    """Same dtype, shape and bytes."""
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("before")
    parser.add_argument("after")
    args = parser.parse_args(argv)
    a, b = datasets(args.before), datasets(args.after)
    differ = sorted(k for k in a.keys() & b.keys() if not same(a[k], b[k]))
    missing, added = sorted(a.keys() - b.keys()), sorted(b.keys() - a.keys())
    print(f"{len(a)} datasets before, {len(b)} after: {len(a.keys() & b.keys()) - len(differ)} "
          f"identical, {len(differ)} differ, {len(missing)} missing, {len(added)} added")
    for name in differ:
        print(f"  differs: {name}")
    for name in missing:
        print(f"  missing: {name}")
    for name in added:
        print(f"  added:   {name}")
    ta, tb = attributes(args.before), attributes(args.after)
    changed = sorted(k for k in ta.keys() & tb.keys() if not same(np.asarray(ta[k]), np.asarray(tb[k])))
    print(f"attributes: {len(changed)} changed, {len(ta.keys() - tb.keys())} gone, "
          f"{len(tb.keys() - ta.keys())} added")
    for obj, key in changed:
        print(f"  changed: {obj}@{key}")
    return 1 if differ or missing else 0


if __name__ == "__main__":
    sys.exit(main())
