"""The paper's plotting conventions (pendjax.plot.styles): equilibria ● □ ■, labels ○ ★ △."""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import pendjax as pj  # noqa: E402
from pendjax.plot import labelled_scatter, plot_equilibria  # noqa: E402


def _marker_of(collection):
    """The matplotlib marker name whose path a scatter collection uses."""
    from matplotlib.markers import MarkerStyle

    path = collection.get_paths()[0]
    for name in ("o", "*", "^", "d", "s"):
        ref = MarkerStyle(name).get_path().transformed(MarkerStyle(name).get_transform())
        if len(ref.vertices) == len(path.vertices) and np.allclose(ref.vertices, path.vertices):
            return name
    return None


def test_stability_labels_use_the_papers_three_markers():
    fig, ax = plt.subplots()
    labels = np.array([pj.STABLE_STATE, pj.UNSTABLE_REGION_EXISTS, pj.NO_STABLE_REGION, pj.UNDECIDED])
    labelled_scatter(ax, np.arange(4.0), np.zeros(4), labels)
    got = {c.get_label(): c for c in ax.collections}
    assert len(got) == 4
    stable, star, triangle = (next(c for n, c in got.items() if key in n)
                              for key in ("stable ○", "★", "△"))
    assert _marker_of(stable) == "o" and _empty(stable)              # empty circle
    assert _marker_of(star) == "*" and not _empty(star)               # solid star
    assert _marker_of(triangle) == "^" and _empty(triangle)           # empty triangle
    plt.close(fig)


def _empty(collection) -> bool:
    """The markers have no fill (facecolors "none": no colour, or fully transparent)."""
    face = collection.get_facecolor()
    return face.size == 0 or bool(np.all(face[:, 3] == 0))


def test_equilibria_markers_and_nan_points_skipped():
    fig, ax = plt.subplots()
    kinds = np.array([pj.STABLE, pj.SADDLE, pj.UNSTABLE, pj.STABLE])
    plot_equilibria(ax, np.array([0.0, 1.0, 2.0, np.nan]), np.zeros(4), kinds)
    lines = {line.get_label(): line for line in ax.get_lines()}
    assert len(lines) == 3
    stable = next(v for k, v in lines.items() if k.startswith("stable"))
    assert stable.get_marker() == "o" and len(stable.get_xdata()) == 1      # the NaN point is skipped
    saddle = lines["saddle"]
    assert saddle.get_marker() == "s" and saddle.get_markerfacecolor() == "none"
    unstable = next(v for k, v in lines.items() if k.startswith("unstable"))
    assert unstable.get_marker() == "s" and unstable.get_markerfacecolor() != "none"
    plt.close(fig)
