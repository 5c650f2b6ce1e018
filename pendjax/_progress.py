"""One progress bar for the long Python-level loops (chunks of a batch, sweeps of an atlas).

`progress_bar(total, enabled, desc)` is a tqdm bar on stderr, or a no-op object with the same
methods when `enabled` is False, so a loop calls `bar.update(n)` either way:

    with progress_bar(len(chunks), progress, "region") as bar:
        for chunk in chunks:
            ...
            bar.update(1)

Library functions take `progress: bool = False` (quiet by default: a library call in a notebook
or a test prints nothing); the command line and the scripts pass True. Before work whose first
step compiles, `compile_note()` is the line to print (it says whether the compilation cache is
cold). numpy-free, JAX-free.
"""

from __future__ import annotations

import sys


class _Quiet:
    """A disabled bar: the methods of tqdm the loops use, doing nothing."""

    n = 0

    def update(self, n: int = 1) -> None:
        self.n += n

    def set_postfix_str(self, text: str = "", refresh: bool = True) -> None:
        pass

    def set_description_str(self, text: str = "", refresh: bool = True) -> None:
        pass

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def progress_bar(total: int | None, enabled: bool = False, desc: str = "", unit: str = "it"):
    """A tqdm progress bar on stderr over `total` steps (`unit` each), or a silent stand-in when
    not `enabled`. Use it as a context manager and call `update(n)` after each step."""
    if not enabled:
        return _Quiet()
    from tqdm import tqdm

    return tqdm(total=total, desc=desc or None, unit=unit, file=sys.stderr, dynamic_ncols=True,
                smoothing=0.1, leave=True)


def compile_note() -> str:
    """A line for the silent minutes before the first result: the programs compile, or load from
    the persistent compilation cache (`pendjax.cache.cache_dir()`) when it holds any file (a
    program; its lock is hidden, its `traces/` a folder): an empty cache, or none, is cold."""
    from .cache import cache_dir

    path = cache_dir()
    if path is None:
        return "compiling (the compilation cache is off: this takes a minute or more every run)"
    if not path.is_dir() or not any(p.is_file() and not p.name.startswith(".")
                                    for p in path.iterdir()):
        return "compiling (a first run with a cold cache takes a minute or more)"
    return "compiling, or loading from the compilation cache"
