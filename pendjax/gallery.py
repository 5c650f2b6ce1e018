"""The paper's notebooks as a figure gallery: their size switch, where figures go, how they run.

The notebooks of `notebooks/` (jupytext percent `.py` files, each paired with a generated `.ipynb`)
read two environment variables, so one notebook serves three uses:

- `PENDJAX_SIZE`: "full" (default; the sizes of the figures in the README) or "reduced" (small
  grids and sweeps, for the test suite: every notebook runs top to bottom in minutes);
- `PENDJAX_FIGURES`: the folder the figures and tables are written to (default `figures/`, relative
  to the working directory).

`execute_notebook` runs one `.ipynb` in a fresh Jupyter kernel with those variables set; the test
suite runs each at "reduced", `scripts/reproduce_figures.py` at "full".
"""

from __future__ import annotations

import csv
import os
import pathlib

from ._outputs import atomic_write, write_figure

SIZES = ("full", "reduced")
SIZE_VARIABLE = "PENDJAX_SIZE"
FIGURES_VARIABLE = "PENDJAX_FIGURES"


def size() -> str:
    """The size the notebooks run at: `PENDJAX_SIZE`, "full" when unset."""
    value = os.environ.get(SIZE_VARIABLE, "full")
    if value not in SIZES:
        raise ValueError(f"{SIZE_VARIABLE} must be one of {', '.join(SIZES)}, got {value!r}")
    return value


def full_size() -> bool:
    """True unless `PENDJAX_SIZE` is "reduced"."""
    return size() == "full"


def figure_dir() -> pathlib.Path:
    """The folder of `PENDJAX_FIGURES` (default `figures`), created if missing."""
    path = pathlib.Path(os.environ.get(FIGURES_VARIABLE, "figures"))
    path.mkdir(parents=True, exist_ok=True)
    return path


def write_table(rows: list[dict], path) -> pathlib.Path:
    """Write dict rows (same keys) as a CSV file at `path` (never a partial file); return the path."""
    path = pathlib.Path(path)
    if not rows:
        raise ValueError(f"table {path.stem!r} has no rows")

    def write(tmp):
        with open(tmp, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)

    return atomic_write(path, write)


def save_figure(fig, name: str, *, dpi: int = 130) -> pathlib.Path:
    """`write_figure` to `<figure_dir>/<name>.png`.

    The figure stays open, so a notebook still shows it (the inline backend closes it after the cell).
    """
    return write_figure(fig, figure_dir() / f"{name}.png", dpi=dpi)


def save_table(rows: list[dict], name: str) -> pathlib.Path:
    """`write_table` to `<figure_dir>/<name>.csv`."""
    return write_table(rows, figure_dir() / f"{name}.csv")


def execute_notebook(path, *, size: str = "full", figures, executed=None, timeout: int | None = None):
    """Run the notebook `path` (.ipynb) top to bottom in a fresh kernel, in its own folder.

    **Arguments:**
    - `size`: "full" or "reduced" (`PENDJAX_SIZE` of the kernel).
    - `figures`: the folder its figures go to (`PENDJAX_FIGURES`, made absolute).
    - `executed`: if given, the executed notebook (with its outputs) is written there.
    - `timeout`: seconds allowed per cell (None: no limit).

    **Returns:** the executed `nbformat.NotebookNode`. A failing cell raises
    `nbclient.exceptions.CellExecutionError` naming the cell and the error.
    """
    import nbclient
    import nbformat

    if size not in SIZES:
        raise ValueError(f"size must be one of {', '.join(SIZES)}, got {size!r}")
    path = pathlib.Path(path)
    nb = nbformat.read(path, as_version=4)
    saved = {k: os.environ.get(k) for k in (SIZE_VARIABLE, FIGURES_VARIABLE)}
    os.environ[SIZE_VARIABLE] = size
    os.environ[FIGURES_VARIABLE] = str(pathlib.Path(figures).resolve())
    try:  # the kernel inherits this process's environment
        client = nbclient.NotebookClient(nb, timeout=timeout, kernel_name="python3",
                                         resources={"metadata": {"path": str(path.parent.resolve())}})
        client.execute()
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
    if executed is not None:
        out = pathlib.Path(executed)
        out.mkdir(parents=True, exist_ok=True)
        atomic_write(out / path.name, lambda tmp: nbformat.write(nb, tmp))
    return nb
