"""Concepts written once (issue 30, item 6): the tracer test, the batch bucket, the load-shift rule's
words, the output writer and its "is an input" test each have one definition; a sweep's varying axes are named `varying`
wherever they are meant; a `Region` is its labels, equilibria and three parts (`RegionSummary`,
`LabelStats`, `Separatrix`), which its repr and `to_xarray` read."""

import os
import pathlib
import re

import matplotlib

matplotlib.use("Agg")
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

import pendjax as pj  # noqa: E402
from pendjax import _outputs  # noqa: E402
from pendjax.atlas import plot  # noqa: E402
from pendjax.equilibrium import Equilibria  # noqa: E402
from pendjax.region import LabelStats, Region, RegionSummary  # noqa: E402
from helpers import write_synthetic  # noqa: E402

PACKAGE = pathlib.Path(pj.__file__).parent


def _sources() -> dict[str, str]:
    return {str(p.relative_to(PACKAGE)): p.read_text(encoding="utf-8") for p in PACKAGE.rglob("*.py")}


@pytest.mark.parametrize("pattern, home", [
    (r"core\.Tracer\b", "_validate.py"),                  # is_traced
    (r"^def _?bucket\(", "budget.py"),                     # the next power of two
    (r"unload an axle", "conventions.py"),                 # load_shift_allowed
    (r"\.savefig\(", "_outputs.py"),                      # write_figure, the one figure writer
    (r"\.samefile\(", "_outputs.py"),                     # same_file, the one "is an input" test
    (r"^def save_figure\(", "gallery.py"),                 # the notebooks' name for it
])
def test_a_concept_is_written_in_one_module(pattern, home):
    where = sorted(name for name, text in _sources().items() if re.search(pattern, text, re.M))
    assert where == [home]


@pytest.fixture(scope="module")
def atlas(tmp_path_factory):
    return write_synthetic(tmp_path_factory.mktemp("once") / "synthetic.h5")


def test_plot_atlas_leaves_no_partial_figure(atlas, tmp_path, monkeypatch):
    """A figure that fails while it is written leaves no file (the writer is `_outputs`'s)."""

    class Broken(Figure):
        def savefig(self, path, **kw):
            pathlib.Path(path).write_bytes(b"partial")
            raise RuntimeError("render failed")

    monkeypatch.setattr(plot, "plot_sweep", lambda sweep, style: Broken())
    with pytest.raises(RuntimeError, match="render failed"):
        plot.plot_atlas(atlas, output=tmp_path)
    assert list(tmp_path.iterdir()) == []


def test_same_file_sees_every_name_of_a_file(tmp_path):
    a, other = tmp_path / "a.h5", tmp_path / "b.h5"
    a.write_bytes(b"x")
    other.write_bytes(b"x")                             # equal contents, another file
    (tmp_path / "soft").symlink_to(a)
    os.link(a, tmp_path / "hard")
    assert _outputs.same_file(a, tmp_path / "soft") and _outputs.same_file(tmp_path / "hard", a)
    assert _outputs.same_file(tmp_path / "." / "a.h5", a)
    assert not _outputs.same_file(a, other)
    assert not _outputs.same_file(tmp_path / "missing", a) and not _outputs.same_file(a, tmp_path / "x")


def test_an_explorer_page_cut_off_while_written_keeps_the_old_page(atlas, tmp_path, monkeypatch):
    pytest.importorskip("bokeh")
    from pendjax.explore import page

    out = tmp_path / "page.html"
    out.write_text("the old page")

    def disk_full(self, text, **kw):                 # half the page written, then the disk is full
        with open(self, "w", encoding="utf-8") as f:
            f.write(text[: len(text) // 2])
        raise OSError("No space left on device")

    monkeypatch.setattr(pathlib.Path, "write_text", disk_full)
    with pytest.raises(OSError, match="No space"):
        page.write_explorer(atlas, out)
    monkeypatch.undo()
    assert out.read_text() == "the old page" and sorted(p.name for p in tmp_path.iterdir()) == ["page.html"]


def test_the_varying_axes_of_a_sweep_are_named_varying(atlas):
    lookup = pj.lookup.Lookup.open(atlas)
    with pj.atlas.open_atlas(atlas) as f:
        for name, meta in lookup.metas.items():
            assert meta.varying == f[name].varying           # the same word, the same axes
            assert not hasattr(meta, "dims")                 # `dims` is the stored axes only


def _region(method_separatrix: bool = False) -> Region:
    """One hand-made condition on a 3 × 4 grid: column β_r[1] stable at r[1:3], one stable
    equilibrium in slot 0 (the primary) and an empty slot."""
    grid = pj.StateGrid(beta_r=(-0.5, 0.5, 3), r=(-1.5, 1.5, 4))
    eq = Equilibria(points=np.array([[0.0, 0.0], [np.nan, np.nan]]), kind=np.array([0, -4], np.int8),
                    eigvals=np.array([[-1.0 + 0j, -2.0 + 0j], [np.nan, np.nan]]),
                    valid=np.array([True, False]))
    if method_separatrix:
        return Region(labels=None, equilibria=eq, primary=np.int32(0), grid=grid)
    labels = np.full((3, 4), -1, np.int8)
    labels[1, 1:3] = 0
    labels[2, 0] = -2                                                    # one UNDECIDED point
    nan = np.full(3, np.nan)
    summary = RegionSummary(r_lo=np.where([False, True, False], -0.75, nan),
                            r_hi=np.where([False, True, False], 0.75, nan),
                            intervals=np.full((3, 2, 2), np.nan), n_intervals=np.array([0, 1, 0]),
                            multi_interval=np.zeros(3, bool), area=np.float64(0.75),
                            counts=np.array([2, 9, 1, 0], np.int32))
    stats = LabelStats(reasons=np.array([0, 1, 0], np.int32), integrated=np.int32(12),
                       certified=np.int32(3))
    return Region(labels=labels, equilibria=eq, primary=np.int32(0), grid=grid, summary=summary,
                  stats=stats)


def test_a_region_is_labels_equilibria_and_its_parts():
    region = _region()
    np.testing.assert_array_equal(region.stable, region.labels >= 0)
    lines = repr(region).splitlines()
    assert lines[0].startswith("Region(one condition; grid β_r 3 × r 4 over")
    assert "stable: 2 of 12 grid points" in lines[1] and "area 0.75 rad²/s" in lines[1]
    assert "undecided: 1 grid points; diverged: 9" in repr(region)
    labels_only = _region(method_separatrix=True)
    assert labels_only.stable is None and labels_only.summary is None and labels_only.stats is None
    assert "method 'separatrix': no grid labels" in repr(labels_only)


def test_to_xarray_reads_the_parts():
    pytest.importorskip("xarray")
    ds = _region().to_xarray()
    assert float(ds.area) == 0.75 and int(ds.n_undecided) == 1 and int(ds.n_stable) == 2
    np.testing.assert_array_equal(ds.r_lo.values, [np.nan, -0.75, np.nan])
    assert "area" not in _region(method_separatrix=True).to_xarray()


def test_no_module_is_over_600_lines():
    """Issue 30's house rule: one concept per module, none over 600 lines."""
    long = {name: text.count("\n") for name, text in _sources().items() if text.count("\n") > 600}
    assert not long, long
