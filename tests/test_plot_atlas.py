"""`pendjax atlas plot` and `pendjax.atlas.plot`: figures go to the working directory or `-o`,
whose suffix picks PNG, PDF or SVG (anything else is a one-line error); the default style is 2-D;
no figure has overlapping or clipped text, and legends and colour bars sit outside the data; the
progress helper is silent unless asked."""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from pendjax._progress import progress_bar  # noqa: E402
from pendjax.atlas import plot  # noqa: E402
from pendjax.atlas.store import open_atlas  # noqa: E402
from pendjax.cli import main  # noqa: E402
from helpers import write_synthetic  # noqa: E402

MAGIC = {"png": b"\x89PNG\r\n\x1a\n", "pdf": b"%PDF", "svg": b"<?xml"}


@pytest.fixture(scope="module")
def atlas(tmp_path_factory):
    return write_synthetic(tmp_path_factory.mktemp("plot") / "synthetic.h5")


def test_default_output_is_the_working_directory(atlas, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["atlas", "plot", str(atlas), "-q"]) == 0
    written = sorted(p.name for p in tmp_path.iterdir())
    assert written == ["synthetic_slip.png", "synthetic_vx.png"]  # every one-axis sweep
    assert not list(atlas.parent.glob("*.png"))                    # nothing beside the data
    assert capsys.readouterr().out.split() == ["synthetic_vx.png", "synthetic_slip.png"]
    assert (tmp_path / "synthetic_vx.png").read_bytes()[:8] == MAGIC["png"]


@pytest.mark.parametrize("suffix", ["png", "pdf", "svg", "PDF"])
def test_the_suffix_of_o_picks_the_format(atlas, tmp_path, suffix):
    out = tmp_path / f"fig.{suffix}"
    assert main(["atlas", "plot", str(atlas), "--sweep", "vx", "-o", str(out)]) == 0
    assert out.read_bytes().startswith(MAGIC[suffix.lower()])


def test_format_and_folder_for_the_default_names(atlas, tmp_path):
    assert main(["atlas", "plot", str(atlas), "--format", "svg", "-o", str(tmp_path), "-q",
                 "--sweep", "slip", "--sweep", "vx"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["synthetic_slip.svg", "synthetic_vx.svg"]


@pytest.mark.parametrize("args, message", [
    (["--sweep", "vx", "-o", "fig.jpg"], "fig.jpg: the suffix picks the figure format; use .png, "
     ".pdf, .svg"),
    (["-o", "fig.pdf"], "-o fig.pdf names one file, but 2 sweeps are plotted (vx, slip)"),
    (["--sweep", "vx", "-o", "no/such/folder"], "no/such/folder: no such folder"),
    (["--sweep", "full"], "sweep 'full' varies 5 axes"),
    (["--sweep", "nope"], "no sweep 'nope'; it has vx, slip, full"),
])
def test_refusals_are_one_line(atlas, tmp_path, monkeypatch, capsys, args, message):
    monkeypatch.chdir(tmp_path)
    assert main(["atlas", "plot", str(atlas), *args]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("pendjax: error: ") and message in err, err
    assert not list(tmp_path.iterdir())


def _main_axes(fig):
    return [ax for ax in fig.axes if ax.get_label() != "<colorbar>"]


@pytest.mark.parametrize("style", plot.STYLES)
@pytest.mark.parametrize("sweep", ["vx", "slip"])
def test_no_text_overlaps_and_nothing_over_the_data(atlas, style, sweep):
    with open_atlas(atlas) as f:
        fig = plot.plot_sweep(f[sweep], style=style)
    assert plot.text_overlaps(fig) == []
    renderer = fig.canvas.get_renderer()
    data = [ax.get_window_extent(renderer) for ax in _main_axes(fig)]
    others = [leg.get_window_extent(renderer) for leg in fig.legends]
    others += [ax.get_window_extent(renderer) for ax in fig.axes if ax.get_label() == "<colorbar>"]
    for box in others:
        assert not any(box.overlaps(d) for d in data)
    assert fig.get_suptitle().startswith(f"Sweep '{sweep}'") and " rad" in fig.get_suptitle()
    plt.close(fig)


def test_the_default_style_is_two_dimensional_lines(atlas):
    assert plot.DEFAULT_STYLE == "lines"
    with open_atlas(atlas) as f:
        fig = plot.plot_sweep(f["vx"])
    (ax,) = _main_axes(fig)
    assert ax.name == "rectilinear" and len(ax.get_lines()) == 2 * 4 + 1  # r_hi, r_lo per v_x, r = 0
    assert ax.get_xlabel() == "β_r [rad]" and ax.get_ylabel() == "r [rad/s]"
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert labels == [plot.TOP, plot.BOTTOM, plot.CLIPPED]  # the synthetic β_r = −0.5 columns are stable
    plt.close(fig)


def test_text_overlaps_finds_overlapping_text():
    fig, ax = plt.subplots()
    ax.set_title("a long title that sits here")
    fig.text(0.5, 0.885, "another text on top of it", ha="center")
    assert plot.text_overlaps(fig)
    plt.close(fig)


def test_plot_surfaces_refuses_an_unknown_style():
    with pytest.raises(ValueError, match="style must be one of 'lines', 'map', 'surface'"):
        plot.plot_surfaces(np.zeros(2), np.zeros(2), np.zeros((2, 2)), np.zeros((2, 2)),
                           style="bars")


def test_progress_is_off_in_library_calls_and_on_when_asked(atlas, tmp_path, capsys):
    plot.plot_atlas(atlas, output=tmp_path)
    assert capsys.readouterr().err == ""
    plot.plot_atlas(atlas, output=tmp_path, progress=True)
    err = capsys.readouterr().err
    assert "plot synthetic.h5" in err and "2/2" in err
    with progress_bar(3, False) as bar:
        bar.update(2)
        bar.set_postfix_str("x")
    assert bar.n == 2 and capsys.readouterr().err == ""
    with progress_bar(3, True, "steps") as bar:
        for _ in range(3):
            bar.update(1)
    assert "steps" in capsys.readouterr().err


def test_a_default_name_that_is_the_atlas_by_a_link_is_refused(atlas, tmp_path, capsys):
    """No command writes over its input: a figure's default name that is a hard link to the atlas
    is refused in one line, and the atlas is left as it was."""
    folder = tmp_path / "figs"
    folder.mkdir()
    before = atlas.read_bytes()
    with open_atlas(atlas) as f:
        name = plot.one_axis_sweeps(f)[0]
    (folder / f"{atlas.stem}_{name}.png").hardlink_to(atlas)
    assert main(["atlas", "plot", str(atlas), "--sweep", name, "-o", str(folder)]) == 2
    assert "is the atlas" in capsys.readouterr().err
    assert atlas.read_bytes() == before
