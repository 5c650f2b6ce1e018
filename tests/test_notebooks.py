"""The paper's notebooks: each `.ipynb` is the jupytext image of its `.py`, and each runs top to
bottom at reduced size (`pendjax.gallery`), writing the figures and tables listed here."""

from __future__ import annotations

import pathlib

import pytest

jupytext = pytest.importorskip("jupytext")
nbformat = pytest.importorskip("nbformat")
pytest.importorskip("nbclient")

from pendjax import gallery  # noqa: E402

NOTEBOOKS = pathlib.Path(__file__).resolve().parents[1] / "notebooks"

EXPECTED = {
    "01_tires": ["fig03_fx.png", "fig03_fy.png", "remark2_combined.png", "tire_peaks.csv"],
    "02_phase_portraits": ["fig04a_portrait.png", "fig04b_branches.png", "fig05_slip.png",
                           "beta_vs_beta_r.png", "stability_labels.png"],
    "03_stability_surfaces": ["fig06_delta.png", "fig06_vx.png", "fig06_slip.png",
                              "fig06_load_shift.png", "fig06_surfaces.csv", "fig06_envelopes.png"],
    "04_sensitivity": ["sensitivity_elasticities.png", "calibration.csv", "robust_atlas_mu.png",
                       "sensitivity_atlas_d_r_hi.png"],
    "05_pendulum_turn": ["fig11_comparison.png", "fig12_13_stability.png", "fig14_agility.png",
                         "table3.csv"],
}
"""Notebook → the files it must write (the issue's list of reproduced figures and tables)."""

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def test_every_notebook_is_listed():
    assert sorted(p.stem for p in NOTEBOOKS.glob("*.py")) == sorted(EXPECTED)


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_ipynb_is_generated_from_py(name):
    """Same cells, same sources: regenerate with `make notebooks` after editing the `.py`."""
    source = jupytext.read(NOTEBOOKS / f"{name}.py")
    stored = nbformat.read(NOTEBOOKS / f"{name}.ipynb", as_version=4)
    assert [(c.cell_type, c.source) for c in stored.cells] == \
        [(c.cell_type, c.source) for c in source.cells], f"run `make notebooks` ({name})"
    assert all(not c.get("outputs") for c in stored.cells if c.cell_type == "code")
    assert stored.cells[0].cell_type == "markdown" and "substitute" in stored.cells[0].source.lower()


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_notebook_runs_at_reduced_size(name, tmp_path):
    gallery.execute_notebook(NOTEBOOKS / f"{name}.ipynb", size="reduced", figures=tmp_path)
    for fname in EXPECTED[name]:
        path = tmp_path / fname
        assert path.is_file() and path.stat().st_size > 0, f"{name} did not write {fname}"
        if fname.endswith(".png"):
            assert path.read_bytes()[:8] == PNG_MAGIC
        else:
            assert len(path.read_text().splitlines()) >= 2       # a header and a row
    assert not list(tmp_path.glob(".*")), "a temporary file was left behind"


def test_size_switch_names_the_bad_value(monkeypatch):
    monkeypatch.setenv(gallery.SIZE_VARIABLE, "huge")
    with pytest.raises(ValueError, match="huge"):
        gallery.size()
    monkeypatch.setenv(gallery.SIZE_VARIABLE, "reduced")
    assert not gallery.full_size()
    monkeypatch.delenv(gallery.SIZE_VARIABLE)
    assert gallery.full_size()


def test_saved_files_are_complete_or_absent(monkeypatch, tmp_path):
    """A figure that fails to render leaves no file, neither partial nor temporary."""
    import matplotlib.pyplot as plt

    monkeypatch.setenv(gallery.FIGURES_VARIABLE, str(tmp_path))
    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    assert gallery.save_figure(fig, "ok").read_bytes()[:8] == PNG_MAGIC

    class Broken:
        def savefig(self, path, **kw):
            pathlib.Path(path).write_bytes(b"partial")
            raise RuntimeError("render failed")

    with pytest.raises(RuntimeError, match="render failed"):
        gallery.save_figure(Broken(), "broken")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ok.png"]
    with pytest.raises(ValueError, match="empty"):
        gallery.save_table([], "empty")
    plt.close(fig)
