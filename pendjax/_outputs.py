"""Writing an output file: never a partial file, never over one of the command's inputs.

`atomic_write` is the one way the package writes a figure, a table, a notebook or a page
(`write_figure`: the notebooks' `pendjax.gallery.save_figure` and `pendjax atlas plot`; the
explorer's page); `same_file` is the one test that an output is an input by another name (the
CLI's outputs, the atlas build, `atlas plot`, the explorer). Standard library only; matplotlib is
imported where a figure is closed.
"""

from __future__ import annotations

import os
import pathlib
import tempfile

FORMATS = ("png", "pdf", "svg")
"""The figure formats `write_figure` writes, chosen by the file's suffix."""


def figure_format(path) -> str:
    """The format ("png", "pdf", "svg") a file name's suffix asks for; a `ValueError` otherwise."""
    suffix = pathlib.Path(path).suffix.lower().lstrip(".")
    if suffix not in FORMATS:
        raise ValueError(f"{path}: the suffix picks the figure format; use "
                         f"{', '.join('.' + f for f in FORMATS)}")
    return suffix


def same_file(a, b) -> bool:
    """Whether paths `a` and `b` name one existing file (by any name: a symbolic or a hard link
    counts); False where either does not exist."""
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def atomic_write(path, write) -> pathlib.Path:
    """Call `write(tmp_path)` on a temporary file beside `path`, then rename it over `path` (on an
    error the temporary file is removed and `path` is left as it was); return the path."""
    path = pathlib.Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=path.suffix)
    os.close(fd)
    try:
        write(tmp)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp's 0600 would make the figures private
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise
    return path


def write_figure(fig, path, *, dpi: int = 130, close: bool = False) -> pathlib.Path:
    """Write `fig` to `path` in the format of its suffix (`figure_format`; `dpi` for PNG), cropped
    to its drawn content, never as a partial file; close it afterwards (also on an error) where
    `close`. Returns the path."""
    try:
        fmt = figure_format(path)
        return atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=dpi, bbox_inches="tight",
                                                          format=fmt))
    finally:
        if close:
            import matplotlib.pyplot as plt

            plt.close(fig)
