"""The paper's Fig. 6: stability surfaces r_lo(β_r; p) and r_hi(β_r; p) of a one-axis sweep.

Between the two surfaces lies the stable region; above the top one and below the bottom one the
motion is unstable. Where the window clips a condition's stable set (its record `edge_points`,
`pendjax.clipping`) the surfaces there are the window's edge, not the region's: those points are
marked × (`clip_marks`) and the title says at how many conditions. Three styles (`STYLES`), all
with constrained layout, the legend and colour bar outside the data and one title:

- "lines" (the default): r_hi (solid) and r_lo (dashed) against β_r, one pair per swept value p,
  coloured by p; the stable band of each p lies between its two curves.
- "map": r_lo and r_hi as two colour maps over (β_r, p), one shared colour bar.
- "surface": the paper's pair of 3-D surfaces over (β_r, p) (the top one can hide the bottom one).

`plot_sensitivity` draws, for a sweep with sensitivity datasets (format version 7), the map of
∂r_hi/∂p over (β_r, p) for each of its parameters, on a diverging scale centred on 0 (red: r_hi
rises with the parameter), grey where a column has no stable point.

`plot_atlas` writes the figures of an atlas file (`pendjax atlas plot`) with
`pendjax._outputs.write_figure`, which picks the format from the suffix (PNG, PDF, SVG). Axes are
labelled with the symbols and SI units of `pendjax.conventions.AXES`.
"""

from __future__ import annotations

import pathlib

import numpy as np

from .._outputs import FORMATS, figure_format, same_file, write_figure
from .._progress import progress_bar
from ..conventions import AXES, BETA_R, R
from .errors import AtlasError

STYLES = ("lines", "map", "surface")
DEFAULT_STYLE = "lines"

TOP, BOTTOM = "r_hi (top surface)", "r_lo (bottom surface)"
CLIPPED = "on the window's edge: the stable set goes on beyond it"
MARK = dict(marker="x", color="black", s=22, linewidths=1.0, zorder=5)
"""The matplotlib `scatter` arguments of the × marks of `clip_marks`."""


def clip_marks(beta_r, param, r_lo, r_hi, clipped, r_window):
    """(β_r, p, r, top) of the surface points that lie on a side of the window that clips the
    stable set of their condition: the end columns' r_lo and r_hi on a clipped β_r side, the
    columns whose r_lo (r_hi) is the window's r lo (hi) on a clipped r side; `top`: the point is
    on r_hi. `clipped`: (n_p, 4) bool per side of `pendjax.clipping.SIDES` (None: no marks);
    `r_window`: the window's (r lo, hi), rad/s."""
    if clipped is None:
        return tuple(np.zeros(0) for _ in range(4))
    clipped = np.asarray(clipped, bool)
    nb = beta_r.size
    on = np.zeros(r_lo.shape + (2,), bool)                    # (n_p, nβ, [lo, hi])
    for k, col in ((0, 0), (1, nb - 1)):
        on[:, col, :] |= clipped[:, k, None] & np.isfinite(r_lo[:, col, None])
    on[..., 0] |= clipped[:, 2, None] & (r_lo == r_window[0])
    on[..., 1] |= clipped[:, 3, None] & (r_hi == r_window[1])
    p, j, top = np.nonzero(on)
    return beta_r[j], param[p], np.where(top == 1, r_hi[p, j], r_lo[p, j]), top == 1


def _symbol(name: str) -> str:
    """The symbol of a condition axis; a parameter axis is named by its path."""
    return AXES[name].symbol if name in AXES else name


def _label(name: str, also=(), units: str | None = None) -> str:
    """Axis label "symbol [unit]" of axis `name`, with the symbols of the axes tied to it
    (`units`: a parameter axis's, as stored)."""
    sym = " = ".join(_symbol(n) for n in (name, *also))
    return f"{sym} [{AXES[name].units if units is None else units}]"


def _value(name: str, value: float, units: str | None = None) -> str:
    """"symbol = value unit" of a fixed axis (`units`: a parameter axis's, as stored)."""
    units = AXES[name].units if units is None else units
    unit = "" if units in ("1", "unknown") else f" {units}"
    return f"{_symbol(name)} = {value:.4g}{unit}"


def _lines(fig, beta_r, param, r_lo, r_hi, param_label, marks):
    from matplotlib import cm, colors
    from matplotlib.lines import Line2D

    ax = fig.subplots()
    hi_p = param.max() if param.max() > param.min() else param.min() + 1
    norm = colors.Normalize(param.min(), hi_p)
    cmap = colors.LinearSegmentedColormap.from_list(
        "sweep", ["#0b3d91", "#2a9d8f", "#e9c46a", "#c1121f"])
    for p, lo, hi in zip(param, r_lo, r_hi):
        ax.plot(beta_r, hi, color=cmap(norm(p)), lw=1.3)
        ax.plot(beta_r, lo, color=cmap(norm(p)), lw=1.3, ls=(0, (4, 2)))
    fig.colorbar(cm.ScalarMappable(norm=norm, cmap=cmap), ax=ax, label=param_label, pad=0.02)
    ax.set_xlabel(BETA_R.label)
    ax.set_ylabel(R.label)
    ax.axhline(0.0, color="0.75", lw=0.6, zorder=0)
    ax.grid(True, lw=0.4, alpha=0.5)
    handles = [Line2D([], [], color="0.2", lw=1.3), Line2D([], [], color="0.2", lw=1.3,
                                                          ls=(0, (4, 2)))]
    names = [TOP, BOTTOM]
    if marks[0].size:
        handles.append(ax.scatter(marks[0], marks[2], **MARK))
        names.append(CLIPPED)
    fig.legend(handles, names, loc="outside lower center", ncols=2, frameon=False)


def _map(fig, beta_r, param, r_lo, r_hi, param_label, marks):
    axes = fig.subplots(1, 2, sharey=True)
    finite = np.concatenate([r_lo[np.isfinite(r_lo)], r_hi[np.isfinite(r_hi)]])
    lim = float(np.abs(finite).max()) if finite.size else 1.0
    import matplotlib.pyplot as plt

    cmap = plt.get_cmap("RdBu_r").with_extremes(bad="0.45")  # grey: no stable point (not 0)
    for ax, data, name in zip(axes, (r_lo, r_hi), (BOTTOM, TOP)):
        mesh = ax.pcolormesh(beta_r, param, np.ma.masked_invalid(data), cmap=cmap,
                             vmin=-lim, vmax=lim, shading="nearest")
        ax.set_xlabel(BETA_R.label)
        ax.set_title(name, fontsize="medium")
        on = marks[3] == (name == TOP)
        if on.any():
            ax.scatter(marks[0][on], marks[1][on], **MARK)
    axes[0].set_ylabel(param_label)
    gaps = "   (grey: no stable point)" if not np.isfinite(r_lo).all() else ""
    fig.colorbar(mesh, ax=axes, label=R.label + gaps, pad=0.02)


def _surface(fig, beta_r, param, r_lo, r_hi, param_label, marks):
    from matplotlib.patches import Patch
    from matplotlib.ticker import MaxNLocator

    ax = fig.add_subplot(projection="3d")
    B, Pm = np.meshgrid(beta_r, param)
    ax.plot_surface(B, Pm, np.ma.masked_invalid(r_hi), color="tab:red", alpha=0.8, linewidth=0,
                    shade=True)
    ax.plot_surface(B, Pm, np.ma.masked_invalid(r_lo), color="tab:blue", alpha=0.8, linewidth=0,
                    shade=True)
    for axis in (ax.xaxis, ax.yaxis):
        axis.set_major_locator(MaxNLocator(5))
        axis.set_rotate_label(False)  # horizontal labels: clear of the slanted tick labels
    ax.set_xlabel(BETA_R.label, labelpad=14)
    ax.set_ylabel(param_label, labelpad=18)
    ax.set_zlabel(R.label, labelpad=14)
    ax.set_box_aspect(None, zoom=0.9)
    handles, names = [Patch(color="tab:red", alpha=0.8), Patch(color="tab:blue", alpha=0.8)], [TOP, BOTTOM]
    if marks[0].size:
        handles.append(ax.scatter(marks[0], marks[1], marks[2], **MARK))
        names.append(CLIPPED)
    fig.legend(handles, names, loc="outside lower center", ncols=2, frameon=False)


def plot_surfaces(beta_r, param, r_lo, r_hi, *, param_label: str = "p",
                  style: str = DEFAULT_STYLE, title: str | None = None, clipped=None,
                  r_window=None):
    """Figure of the two stability surfaces over (β_r, p).

    **Arguments:**
    - `beta_r`: (nβ,) rad; `param`: (n_p,) sweep values; `r_lo`, `r_hi`: (n_p, nβ) rad/s, NaN
      where a column holds no stable point.
    - `param_label`: axis label of p, with its unit.
    - `style`: "lines" (default), "map" or "surface" (see the module docstring).
    - `title`: the figure's title (one `suptitle`, never over the axes' own titles).
    - `clipped`: (n_p, 4) bool, where the window clips each condition's stable set (per side of
      `pendjax.clipping.SIDES`), with `r_window` the window's (r lo, hi) in rad/s (default: the
      range of r_lo and r_hi): the surface points on a clipped side are marked × (`clip_marks`).

    **Returns:** the matplotlib `Figure`.
    """
    import matplotlib.pyplot as plt

    if style not in STYLES:
        raise ValueError(f"style must be one of {', '.join(map(repr, STYLES))}, got {style!r}")
    beta_r, param = np.asarray(beta_r, float), np.asarray(param, float)
    r_lo, r_hi = np.asarray(r_lo, float), np.asarray(r_hi, float)
    if r_window is None and clipped is not None:
        r_window = (np.nanmin(r_lo, initial=np.inf), np.nanmax(r_hi, initial=-np.inf))
    marks = clip_marks(beta_r, param, r_lo, r_hi, clipped, r_window)
    size = {"lines": (7.5, 5.2), "map": (10, 4.6), "surface": (7.5, 6.5)}[style]
    fig = plt.figure(figsize=size, layout="constrained")
    {"lines": _lines, "map": _map, "surface": _surface}[style](fig, beta_r, param, r_lo, r_hi,
                                                                param_label, marks)
    if title:
        fig.suptitle(title)
    return fig


def _stored_units(sweep, name: str) -> str | None:
    """A parameter axis's units as `sweep` stores them; None for a condition axis (its own)."""
    return None if name in AXES else sweep.units(name)


def _one_axis(sweep):
    """(the one varying axis of `sweep`, name → that variable with the fixed condition dims
    dropped, the axes tied to it); AtlasError for a sweep along more or fewer axes."""
    varying = sweep.varying
    if len(varying) != 1:
        raise AtlasError(f"sweep {sweep.name!r} varies {len(varying)} axes "
                         f"({', '.join(varying) or 'none'}); plot needs a sweep along exactly one")
    axis = varying[0]
    k = sweep.dims.index(axis)
    squeeze = tuple(i for i in range(len(sweep.dims)) if i != k)
    followers = tuple(f for f, lead in sweep.ties.items() if lead == axis)
    return axis, lambda name: np.squeeze(sweep.read(name), axis=squeeze), followers


def plot_sweep(sweep, *, style: str = DEFAULT_STYLE):
    """`plot_surfaces` of a one-axis sweep of an open atlas (`pendjax.atlas.store.SweepData`)."""
    axis, along, followers = _one_axis(sweep)
    r_lo, r_hi = along("r_lo"), along("r_hi")
    clipped = along("edge_points") > 0
    fixed = [_value(d, sweep.axis(d)[0], _stored_units(sweep, d)) for d in sweep.dims if d != axis]
    n_clipped = int(np.any(clipped, axis=-1).sum())
    clip = (f"; the window clips it at {n_clipped} of {clipped.shape[0]} (×)" if n_clipped else
            "; the window encloses it")
    title = f"Sweep '{sweep.name}': stable between r_lo and r_hi{clip}\n" + ", ".join(fixed)
    r = sweep.axis("r")
    return plot_surfaces(sweep.axis("beta_r"), sweep.axis(axis), r_lo, r_hi,
                         param_label=_label(axis, followers, _stored_units(sweep, axis)),
                         style=style, title=title,
                         clipped=clipped, r_window=(float(r[0]), float(r[-1])))


def sensitivity_map(sweep, surface: str = "r_hi"):
    """(β_r (nβ,), swept values (n,), axis label, derivatives (P, n, nβ), parameters record) of
    `d_<surface>` of a one-axis sweep (`pendjax.atlas.store.SweepData`)."""
    record = sweep.sensitivity
    if not record:
        raise AtlasError(f"sweep {sweep.name!r} has no sensitivity datasets (its spec has no "
                         f"[sweep.{sweep.name}.sensitivity] table)")
    axis, along, followers = _one_axis(sweep)
    d = along(f"d_{surface}")                                          # (n, nβ, P)
    label = _label(axis, followers, _stored_units(sweep, axis))
    return sweep.axis("beta_r"), sweep.axis(axis), label, np.moveaxis(d, -1, 0), record


def plot_sensitivity(sweep, surface: str = "r_hi"):
    """Figure of ∂<surface>/∂p (default ∂r_hi/∂p) of a one-axis sweep, one panel per parameter;
    returns the matplotlib `Figure`."""
    import matplotlib.pyplot as plt

    beta_r, values, label, d, record = sensitivity_map(sweep, surface)
    fig, axes = plt.subplots(1, len(record), figsize=(4.2 * len(record) + 1.5, 4.4),
                             layout="constrained", squeeze=False)
    cmap = plt.get_cmap("RdBu_r").with_extremes(bad="0.45")
    for ax, data, p in zip(axes[0], d, record):
        finite = data[np.isfinite(data)]
        lim = float(np.abs(finite).max()) if finite.size and np.abs(finite).max() > 0 else 1.0
        mesh = ax.pcolormesh(beta_r, values, np.ma.masked_invalid(data), cmap=cmap, vmin=-lim,
                             vmax=lim, shading="nearest")
        ax.set_xlabel(BETA_R.label)
        ax.set_title(f"∂{surface}/∂{p['path']}", fontsize="medium")
        unit = "" if p["units"] == "1" else f" per {p['units']}"
        fig.colorbar(mesh, ax=ax, label=f"rad/s{unit}", pad=0.02)
    axes[0][0].set_ylabel(label)
    fig.suptitle(f"Sweep '{sweep.name}': sensitivity of {surface} (grey: no stable point)")
    return fig


def one_axis_sweeps(atlas) -> list[str]:
    """The sweeps of an open `AtlasFile` that vary exactly one axis (the plottable ones)."""
    return [name for name in atlas.sweeps if len(atlas[name].varying) == 1]


def plot_atlas(path, sweeps=None, *, output=None, fmt: str = "png", style: str = DEFAULT_STYLE,
               dpi: int = 150, progress: bool = False,
               sensitivity: bool = False) -> list[pathlib.Path]:
    """Write the figure of each sweep of the atlas file `path`; returns the files written.

    **Arguments:**
    - `sweeps`: sweep names (default: every sweep along exactly one axis).
    - `output`: a file (one sweep only; its suffix picks the format) or a folder for the default
      names `<atlas stem>_<sweep>.<fmt>`; default the working directory.
    - `fmt`: the format of the default names: "png", "pdf" or "svg".
    - `style`: see `plot_surfaces`; `dpi`: resolution of PNG files.
    - `progress`: a progress bar over the sweeps on stderr.
    - `sensitivity`: draw `plot_sensitivity` (∂r_hi/∂p) instead of the surfaces, for the sweeps
      with sensitivity datasets (default names `<atlas stem>_<sweep>_d_r_hi.<fmt>`).
    """
    from .store import open_atlas

    if fmt not in FORMATS:
        raise ValueError(f"format must be one of {', '.join(FORMATS)}, got {fmt!r}")
    path = pathlib.Path(path)
    with open_atlas(path) as atlas:
        names = list(sweeps) if sweeps else [n for n in one_axis_sweeps(atlas)
                                             if not sensitivity or atlas[n].sensitivity]
        if not names:
            what = " and has sensitivity datasets" if sensitivity else ""
            raise AtlasError(f"{path}: no sweep varies exactly one axis{what}; name one with "
                             "--sweep")
        out = pathlib.Path(output) if output is not None else pathlib.Path(".")
        if out.suffix and not out.is_dir():
            figure_format(out)
            if len(names) != 1:
                raise ValueError(f"-o {out} names one file, but {len(names)} sweeps are plotted "
                                 f"({', '.join(names)}); give one --sweep or a folder")
            targets = [out]
        else:
            if not out.is_dir():
                raise ValueError(f"{out}: no such folder (a file name needs a suffix: "
                                 f"{', '.join('.' + f for f in FORMATS)})")
            tail = "_d_r_hi" if sensitivity else ""
            targets = [out / f"{path.stem}_{name}{tail}.{fmt}" for name in names]
        for target in targets:  # a default name may be the atlas itself by another name (a link)
            if same_file(target, path):
                raise AtlasError(f"{target}: is the atlas {path} (a link to it); write the figure "
                                 "elsewhere")
        written = []
        with progress_bar(len(names), progress and len(names) > 1, f"plot {path.name}", "fig") as bar:
            for name, target in zip(names, targets):
                fig = (plot_sensitivity(atlas[name]) if sensitivity
                       else plot_sweep(atlas[name], style=style))
                written.append(write_figure(fig, target, dpi=dpi, close=True))
                bar.update(1)
    return written


def text_overlaps(fig) -> list[tuple[str, str]]:
    """Pairs of the texts drawn in a figure (titles, labels, tick labels, legend and colour-bar
    texts) whose rendered boxes overlap, and texts that stick out of the figure (paired with
    "<outside the figure>"); an empty list for a clean figure. Draws the figure (with its own
    canvas) and records the texts matplotlib actually draws (so hidden tick labels and ticks
    outside the view limits do not count)."""
    from matplotlib.text import Text

    drawn = []
    original = Text.draw

    def record(self, renderer):
        if self.get_visible() and self.get_text().strip():
            drawn.append(self)
        return original(self, renderer)

    Text.draw = record
    try:
        fig.canvas.draw()
    finally:
        Text.draw = original
    renderer = fig.canvas.get_renderer()
    frame = fig.bbox
    boxes = []
    for t in drawn:
        box = t.get_window_extent(renderer)
        if box.width > 0 and box.height > 0:
            boxes.append((t.get_text(), box))
    out = [(name, "<outside the figure>") for name, box in boxes
           if box.x0 < frame.x0 - 1 or box.y0 < frame.y0 - 1 or box.x1 > frame.x1 + 1
           or box.y1 > frame.y1 + 1]
    for i, (a, box_a) in enumerate(boxes):
        for b, box_b in boxes[i + 1:]:
            width = min(box_a.x1, box_b.x1) - max(box_a.x0, box_b.x0)
            height = min(box_a.y1, box_b.y1) - max(box_a.y0, box_b.y0)
            if width > 0.5 and height > 0.5:  # touching edges are fine
                out.append((a, b))
    return out
