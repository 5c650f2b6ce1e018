"""The paper's plotting conventions: markers and colours of equilibria and of stability labels.

- Equilibria (Fig. 4b): stable ● (solid circle), saddle □ (empty square), unstable ■ (solid square).
- Stability label of a state at its condition (Figs. 11–13): STABLE ○ (empty circle),
  UNSTABLE_REGION_EXISTS ★ (solid star), NO_STABLE_REGION △ (empty triangle); the text copy of the
  paper loses its colours, so ours are green, red and blue. UNDECIDED states (no verdict within
  the horizon) are grey thin diamonds, LIMIT_CYCLE states (found on a closed orbit, which the
  paper does not label) purple hexagons.
"""

from __future__ import annotations

import numpy as np

from ..conventions import LABEL_COLOURS, LABEL_LEGENDS, EquilibriumKind, Label

EQUILIBRIUM_STYLES = {
    EquilibriumKind.STABLE: dict(marker="o", mfc="k", mec="k", ls="none", label="stable equilibrium"),
    EquilibriumKind.SADDLE: dict(marker="s", mfc="none", mec="k", ls="none", label="saddle"),
    EquilibriumKind.UNSTABLE: dict(marker="s", mfc="k", mec="k", ls="none",
                                   label="unstable equilibrium"),
}
"""Equilibrium kind → `Axes.plot` keyword arguments (paper Fig. 4b)."""

_FILLED = (Label.UNSTABLE_REGION_EXISTS,)
LABEL_STYLES = {
    label: dict(marker=marker, edgecolors=LABEL_COLOURS[label], label=LABEL_LEGENDS[label],
                facecolors=LABEL_COLOURS[label] if label in _FILLED else "none")
    for label, marker in ((Label.STABLE, "o"), (Label.UNSTABLE_REGION_EXISTS, "*"),
                          (Label.NO_STABLE_REGION, "^"), (Label.UNDECIDED, "d"),
                          (Label.LIMIT_CYCLE, "h"))
}
"""Stability label → `Axes.scatter` keyword arguments (paper Figs. 11–13)."""


def plot_equilibria(ax, x, y, kinds, **kw):
    """Plot points (x, y) with the marker of each one's equilibrium kind; NaN points are skipped."""
    x, y, kinds = np.asarray(x), np.asarray(y), np.asarray(kinds)
    ok = np.isfinite(x) & np.isfinite(y)
    for kind, style in EQUILIBRIUM_STYLES.items():
        sel = ok & (kinds == kind)
        if np.any(sel):
            ax.plot(x[sel], y[sel], **{**style, **kw})


def labelled_scatter(ax, x, y, labels, *args, s: float = 28, **kw):
    """Scatter (x, y) (or (x, y, z) on 3-D axes: pass z in `args`) with each label's marker."""
    x, y, labels = np.asarray(x), np.asarray(y), np.asarray(labels)
    extra = [np.asarray(a) for a in args]
    for value, style in LABEL_STYLES.items():
        sel = labels == value
        if np.any(sel):
            ax.scatter(x[sel], y[sel], *(a[sel] for a in extra), s=s, linewidths=0.9,
                       **{**style, **kw})
