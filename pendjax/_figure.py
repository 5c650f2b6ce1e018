"""Writing a figure or a table to a file: never a partial file, the figure format from the suffix.

The one writer of the package's figures: the notebooks' (`pendjax.gallery.save_figure`) and
`pendjax atlas plot`'s (`pendjax.atlas.plot.plot_atlas`). Standard library only; matplotlib is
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
