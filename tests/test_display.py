"""Readable results at the prompt: `Region` and the atlas `Classification`/`Assessment` name
kinds and labels, give units, hide empty slots, summarise batches cheaply and fall back to
equinox's repr under `jit`; `conventions.label_names` names codes of any shape."""

import time

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import pendjax as pj
from helpers import model_a
from pendjax import conventions as cv
from pendjax.atlas.interp import Assessment, Classification
from pendjax.conventions import EquilibriumKind, Label

GRID = pj.StateGrid(beta_r=(-0.5, 0.5, 24), r=(-1.5, 1.5, 24))


@pytest.fixture(scope="module")
def region():
    return pj.stable_region(model_a(), pj.Condition(vx=25.0), GRID, method="both")


@pytest.fixture(scope="module")
def batch():
    cond = pj.Condition(vx=jnp.array([15.0, 25.0, 35.0]), delta=0.01)
    return cond, pj.stable_region(model_a(), cond, GRID)


def test_region_of_one_condition_reads_with_units_and_names(region):
    text = repr(region)
    lines = text.splitlines()
    assert lines[0] == ("Region(one condition; grid β_r 24 × r 24 over [-0.5, +0.5] rad × "
                        "[-1.5, +1.5] rad/s)")
    stable, diverged, undecided, _ = (int(v) for v in region.summary.counts)
    assert f"stable: {stable} of 576 grid points" in text
    assert f"area {float(region.summary.area):.4g} rad²/s" in text
    assert f"undecided: {undecided} grid points; diverged: {diverged}" in text
    # equilibria by kind, one line per valid slot only (no NaN padding), the primary marked
    eq = region.equilibria
    n_valid = int(np.asarray(eq.valid).sum())
    assert len([line for line in lines if " slot " in line and "β_r =" in line]) == n_valid
    assert "1 stable, 2 saddle" in text and "primary (*): slot" in text
    assert "nan" not in text.lower() and "f64[" not in text and "int8" not in text
    primary = int(region.primary)
    assert any(line.lstrip().startswith(f"* slot {primary}: stable") for line in lines)
    # the columns' intervals summarised, the separatrix cross-check named
    assert "columns: 24 of 24 hold stable points" in text and "r_lo" in text and "rad/s" in text
    assert "separatrix: 2 saddle(s) traced" in text and "disagree" in text


def test_region_batch_shows_shape_and_ranges(batch):
    _, region = batch
    text = repr(region)
    assert text.startswith("Region(batch of 3 conditions, shape (3,); grid β_r 24 × r 24")
    assert "area" in text and "rad²/s" in text and "a stable equilibrium at 3 of 3" in text
    assert "undecided" in text and "slot" not in text and "f64[" not in text


def test_batch_repr_is_cheap_for_big_batches(batch):
    _, region = batch
    big = jax.tree.map(lambda a: np.broadcast_to(np.asarray(a)[:1], (20_000, *a.shape[1:])), region)
    start = time.perf_counter()
    text = repr(big)
    assert time.perf_counter() - start < 2.0
    assert text.startswith("Region(batch of 20000 conditions, shape (20000,)")


def test_separatrix_only_region_says_it_has_no_labels():
    region = pj.stable_region(model_a(), pj.Condition(vx=25.0), GRID, method="separatrix")
    text = repr(region)
    assert "no grid labels" in text and "saddle" in text and "rad²/s" not in text


def test_reprs_fall_back_to_equinox_under_jit(region):
    seen = []

    @jax.jit
    def f(r):
        seen.append(repr(r))
        seen.append(repr(Classification(r.primary, r.summary.area)))
        return r.summary.area

    f(region)
    assert seen[0].startswith("Region(") and "labels=i8[24,24]" in seen[0]  # structural, no crash
    assert seen[1].startswith("Classification(label=") and "Tracer" in seen[1]


def test_scalar_classification_names_its_label_and_unit():
    assert repr(Classification(Label.STABLE, 0.123)) == "Classification(STABLE, margin +0.123 rad/s)"
    assert repr(Classification(np.int8(1), -0.5)) == \
        "Classification(UNSTABLE_REGION_EXISTS, margin -0.5 rad/s)"
    assert repr(Classification(jnp.int8(-2), jnp.nan)) == "Classification(UNDECIDED, margin nan)"
    assert repr(Classification(np.int8(2), -np.inf)) == \
        "Classification(NO_STABLE_REGION, margin -inf rad/s)"
    assert repr(Assessment(Label.STABLE, 0.25, 0.02)) == \
        "Assessment(STABLE, margin +0.25 rad/s, undecided 2.0 %)"
    label, margin = Classification(Label.STABLE, 0.123)  # still a (label, margin) tuple
    assert label is Label.STABLE and margin == 0.123


def test_array_classification_counts_labels_by_name():
    labels = np.array([0, 0, 1, 2, -2, -5, 0], np.int8)
    margins = np.array([0.1, 0.2, -0.3, -np.inf, np.nan, np.nan, 0.05])
    c = Classification(labels, margins)
    assert repr(c) == ("Classification(7 queries, shape (7,): STABLE 3, UNSTABLE_REGION_EXISTS 1, "
                       "NO_STABLE_REGION 1, UNDECIDED 1, INVALID 1; margin -0.3…+0.2 rad/s)")
    assert c.counts() == {"STABLE": 3, "UNSTABLE_REGION_EXISTS": 1, "NO_STABLE_REGION": 1,
                          "UNDECIDED": 1, "INVALID": 1}
    names = c.names()
    assert names.shape == (7,) and list(names[:3]) == ["STABLE", "STABLE", "UNSTABLE_REGION_EXISTS"]
    assert [Label[n] for n in names] == [Label(v) for v in labels]
    assert Classification(Label.STABLE, 0.1).names() == "STABLE"


def test_label_names_of_any_shape_and_enumeration():
    codes = np.array([[0, 1], [2, -2]], np.int8)
    names = cv.label_names(codes)
    assert names.shape == (2, 2) and names[1, 1] == "UNDECIDED"
    assert cv.label_names(np.int8(-5)) == "INVALID"
    assert list(cv.label_names([0, 1, 2, -4, 7], EquilibriumKind)) == \
        ["STABLE", "SADDLE", "UNSTABLE", "NONE", "?"]
    assert cv.label_names(jnp.array([0, 1], jnp.int8)).tolist() == ["STABLE",
                                                                    "UNSTABLE_REGION_EXISTS"]
