"""Adaptive sweeps (issue 31, item 3): nodes go where the surfaces need them, the rounds end at
the tolerance or the budget, the sweep stays a tensor product, and a build killed in a round
resumes to the file of an uninterrupted one.

The node choice is checked against surfaces whose leave-one-out residuals are known in closed
form (a parabola, a kink); the real builds against a plain build on the same nodes."""

import itertools
import json
import os
import signal
import subprocess
import sys

import numpy as np
import pytest

from pendjax.atlas import build as atlas_build
from pendjax.atlas import refinement, store
from pendjax.atlas.spec import SpecError, parse_spec
from atlas_files import assert_same_contents, contents
from helpers import BASE, ROOT, TINY

R_STEP = 0.05


def surfaces(f, x, columns: int = 2):
    """(lo, hi) of one stable interval per node of a 1-axis sweep: hi = f(x), lo = −1 (rad/s)."""
    hi = np.repeat(np.asarray(f(np.asarray(x)), np.float64)[:, None, None], columns, axis=1)
    return np.full_like(hi, -1.0), hi


def refine_1d(f, x, tolerance: float, budget: int):
    """Round by round as the build does: insert, re-sample f at the new nodes, until none."""
    x, rounds = np.asarray(x, np.float64), []
    while True:
        lo, hi = surfaces(f, x)
        errors = refinement.cell_errors(lo, hi, [x, np.arange(2.0)], 0)
        new = refinement.insertions(errors, x, tolerance, budget - (x.size - 3))
        if not new.size:
            return x, rounds, errors
        rounds.append(new)
        x = refinement.merge(x, new)


def test_cell_error_of_a_parabola_is_its_leave_one_out_residual():
    """f = c·x²: at an interior node of a uniform axis of spacing h, f − (f₋ + f₊)/2 = −c·h²,
    so both cells next to it carry c·h² (and only the interval edge that moves counts)."""
    c, x = 3.0, np.array([0.0, 0.5, 1.0, 1.5])
    lo, hi = surfaces(lambda v: c * v**2, x)
    np.testing.assert_allclose(refinement.cell_errors(lo, hi, [x, np.arange(2.0)], 0),
                               [c * 0.25] * 3)
    lo, hi = surfaces(lambda v: 2.0 * v - 1.0, x)  # a straight line interpolates exactly
    np.testing.assert_allclose(refinement.cell_errors(lo, hi, [x, np.arange(2.0)], 0), 0.0,
                               atol=1e-12)


def test_parabola_is_refined_to_the_tolerance_in_halving_rounds():
    c = 1.0
    x, rounds, errors = refine_1d(lambda v: c * v**2, [0.0, 0.5, 1.0], tolerance=0.02, budget=16)
    # h = 0.5 → residual c·h² = 0.25; h = 0.25 → 0.0625; h = 0.125 → 0.0156 ≤ 0.02: two rounds
    assert [r.tolist() for r in rounds] == [[0.25, 0.75], [0.125, 0.375, 0.625, 0.875]]
    np.testing.assert_allclose(x, np.linspace(0, 1, 9))
    assert np.all(errors <= 0.02) and np.allclose(errors, c * 0.125**2)


def test_kink_draws_the_nodes_to_it_and_the_budget_caps_them():
    """f = 2·|x − 0.3|: the residual is nonzero only at a node whose two cells straddle the kink."""
    kink = 0.3
    f = lambda v: 2.0 * np.abs(v - kink)
    x, rounds, errors = refine_1d(f, [0.0, 0.5, 1.0], tolerance=1e-3, budget=5)
    assert x.size == 3 + 5 and sum(r.size for r in rounds) == 5
    inserted = np.setdiff1d(x, [0.0, 0.5, 1.0])
    assert np.all(np.abs(inserted - kink) < 0.5)   # none in the straight cell [0.5, 1]
    near = np.sort(np.abs(inserted - kink))
    assert near[0] < 0.05                          # halvings close in on the kink
    cell = np.searchsorted(x, kink) - 1
    assert errors[cell] == errors.max() > 1e-3     # still above: the budget stopped it
    # the cells of the straight pieces never exceed the tolerance
    straight = (x[1:] <= kink - 1e-9) | (x[:-1] >= kink + 1e-9)
    assert np.all(errors[straight & (np.arange(errors.size) != cell - 1)
                         & (np.arange(errors.size) != cell + 1)] <= 1e-3)


def test_insertions_are_worst_first_and_deterministic():
    errors, x = np.array([0.5, 2.0, 2.0, 0.1]), np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    assert refinement.insertions(errors, x, 0.3, 1).tolist() == [1.5]   # tie: the lower cell
    assert refinement.insertions(errors, x, 0.3, 2).tolist() == [1.5, 2.5]
    assert refinement.insertions(errors, x, 0.3, 9).tolist() == [0.5, 1.5, 2.5]
    assert refinement.insertions(errors, x, 0.3, 0).size == 0
    # a tie of errors goes to the cell across which the edges change most
    assert refinement.insertions(errors, x, 0.3, 1, changes=[0, 0.1, 0.7, 0]).tolist() == [2.5]
    lo, hi = surfaces(lambda v: np.where(v > 0, 3.0 * v, 0.5 * v), [-1.0, 0.0, 1.0])
    np.testing.assert_allclose(refinement.cell_changes(lo, hi, 0), [0.5, 3.0])
    assert refinement.insertions(errors, x, 5.0, 9).size == 0


def test_a_rounds_blocks_are_the_new_grid_less_the_old_once_each():
    dims = ("delta", "vx", "load_shift")
    old = {"delta": np.array([0.0, 0.1]), "vx": np.array([10.0, 20.0, 30.0]),
           "load_shift": np.array([-0.1, 0.1])}
    new = {"delta": np.array([0.0, 0.05, 0.1]), "vx": old["vx"],
           "load_shift": np.array([-0.1, 0.0, 0.1])}
    blocks = refinement.blocks(dims, old, new)
    assert [axis for axis, _ in blocks] == ["delta", "load_shift"]
    points = [p for _, values in blocks for p in itertools.product(*(values[d] for d in dims))]
    expected = set(itertools.product(*(new[d] for d in dims))) - set(
        itertools.product(*(old[d] for d in dims)))
    assert len(points) == len(set(points)) and set(points) == expected
    # and the assembly puts every block's values at their nodes
    value = lambda g: np.add.outer(np.add.outer(g["delta"], g["vx"]), g["load_shift"])
    pieces = [(old, value(old))] + [(v, value(v)) for _, v in blocks]
    np.testing.assert_array_equal(refinement.assemble(new, pieces, dims, np.nan), value(new))


REFINE_BASE = BASE + """
[sweep.a]
delta = [0.0, 0.04]
vx = [20.0, 30.0]
slip_f = [0.0, 0.1]
slip_r = "slip_f"
"""


@pytest.mark.parametrize("table, match", [
    ('axes = ["vx"]\ntolerance = 0.1\nmax_nodes = 2\ncolour = 1',
     r"unknown key 'sweep\.a\.refine\.colour'; allowed here: axes, tolerance, max_nodes"),
    ('axes = ["vx"]\nmax_nodes = 2', r"sweep\.a\.refine: .*'tolerance' is missing"),
    ('axes = ["load_shift"]\ntolerance = 0.1\nmax_nodes = 2',
     r"sweep\.a\.refine\.axes: 'load_shift' is not an axis this sweep varies"),
    ('axes = ["slip_r"]\ntolerance = 0.1\nmax_nodes = 2',
     r"sweep\.a\.refine\.axes: 'slip_r' is tied to 'slip_f'; refine 'slip_f' instead"),
    ('axes = "vx"\ntolerance = 0.1\nmax_nodes = 2',
     r"sweep\.a\.refine\.axes: expected a non-empty list of axis names, got 'vx' \(str\)"),
    ('axes = ["vx", "vx"]\ntolerance = 0.1\nmax_nodes = 2', r"names an axis twice"),
    ('axes = ["vx"]\ntolerance = -0.1\nmax_nodes = 2',
     r"sweep\.a\.refine\.tolerance: must be > 0 rad/s, got -0\.1"),
    ('axes = ["vx"]\ntolerance = 0.1\nmax_nodes = 0',
     r"sweep\.a\.refine\.max_nodes: must be an integer >= 1, got 0"),
    ('axes = ["vx", "delta"]\ntolerance = 0.1\nmax_nodes = { vx = 1 }',
     r"sweep\.a\.refine\.max_nodes: a table needs a budget for every refined axis; 'delta' is "
     "missing"),
    ('axes = ["vx"]\ntolerance = 0.1\nmax_nodes = { vx = 1, slip_f = 2 }',
     r"unknown key 'sweep\.a\.refine\.max_nodes\.slip_f'; allowed here: vx"),
    ('axes = ["vx"]\ntolerance = 0.1\nmax_nodes = { vx = 1.5 }',
     r"sweep\.a\.refine\.max_nodes\.vx: expected an integer, got 1\.5 \(float\)"),
])
def test_a_bad_refine_table_is_refused_naming_key_and_value(table, match):
    with pytest.raises(SpecError, match=match):
        parse_spec(REFINE_BASE + "\n[sweep.a.refine]\n" + table + "\n", "test.toml")


def test_a_refine_table_parses_in_the_sweeps_axis_order_and_bounds_the_estimate():
    spec = parse_spec(REFINE_BASE + '\n[sweep.a.refine]\naxes = ["vx", "delta"]\n'
                      "tolerance = 0.1\nmax_nodes = 3\n", "test.toml")
    s = spec.sweep("a")
    assert s.refine == refinement.Refinement(("delta", "vx"), 0.1, (("delta", 3), ("vx", 3)))
    assert s.size == 8 and s.most == 5 * 5 * 2
    table = parse_spec(REFINE_BASE + '\n[sweep.a.refine]\naxes = ["vx", "delta"]\n'
                       "tolerance = 0.1\nmax_nodes = { vx = 1, delta = 4 }\n", "test.toml")
    assert table.sweep("a").refine.max_nodes == (("delta", 4), ("vx", 1))
    assert table.sweep("a").most == 6 * 3 * 2


# -- real builds ---------------------------------------------------------------------------------

ADAPTIVE = (TINY.replace("num = 32", "num = 16").replace("chunk = 2", "chunk = 1")
            .replace("critical = true", "critical = false")
            .replace('delta = [0.0, 0.04]', 'delta = [0.0, 0.06]\n\n[sweep.delta.refine]\n'
                     'axes = ["delta"]\ntolerance = 0.001\nmax_nodes = 2'))
"""atlas/tiny.toml on a 16 × 16 grid without δ_c, chunks of one condition, its steering sweep
adaptive along δ: round 1 adds 0.03, round 2 one more node (the budget is 2). The programs of
`helpers.FAULT`'s build: tests/suite_order.py runs test_faults beside this file, compiling them once."""


@pytest.fixture(scope="module")
def adaptive(tmp_path_factory):
    """(spec path, an uninterrupted build of ADAPTIVE)."""
    d = tmp_path_factory.mktemp("adaptive")
    spec = d / "adaptive.toml"
    spec.write_text(ADAPTIVE)
    atlas_build.build_atlas(spec, d / "ref.h5", progress=False)
    return spec, d / "ref.h5"


@pytest.mark.slow
def test_an_adaptive_sweep_is_the_plain_sweep_on_its_final_nodes(adaptive, tmp_path):
    """The merged group holds, bit for bit, what a plain build of the final nodes holds, and
    its record says which round inserted each node; `atlas info` says where."""
    spec, out = adaptive
    with store.open_atlas(out) as atlas:
        s = atlas["delta"]
        delta, record = s.axis("delta"), s.refinement
        assert atlas["slip"].refinement is None
    assert delta.size == 4 and delta[0] == 0.0 and delta[-1] == 0.06 and 0.03 in delta
    assert record["node_round"]["delta"] == [0 if v in (0.0, 0.06) else (1 if v == 0.03 else 2)
                                             for v in delta]
    assert record["stopped"]["delta"] == "budget" and record["rounds"] == 2
    plain = tmp_path / "plain.toml"
    plain.write_text(ADAPTIVE.split("[sweep.delta.refine]")[0].replace(
        "delta = [0.0, 0.06]", f"delta = {json.dumps(delta.tolist())}")
        + ADAPTIVE.split("max_nodes = 2")[1])
    atlas_build.build_atlas(plain, tmp_path / "plain.h5", progress=False)
    a, b = contents(out), contents(tmp_path / "plain.h5")
    assert {k for k in a if k != "/"} == {k for k in b if k != "/"}
    for k in a:
        if k != "/":
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    from pendjax.cli import main
    import contextlib
    import io

    text = io.StringIO()
    with contextlib.redirect_stdout(text):
        assert main(["atlas", "info", str(out)]) in (0, None)
    added = [v for v in delta if v not in (0.0, 0.06)]
    line = next(ln for ln in text.getvalue().splitlines() if ln.strip().startswith("delta: 2 node"))
    assert all(f"{v:.4g} (round" in line for v in added) and "stopped by budget" in line


@pytest.mark.slow
@pytest.mark.parametrize("point", ["chunk:3", "stages:1", "stages:8"])
def test_a_build_killed_in_a_round_resumes_to_the_same_file(adaptive, tmp_path, point):
    """Killed after round 1's chunk (`chunk:3`), while round 1's block is being added
    (`stages:1`), or while the sweep is merged (`stages:8`, after the 3 + 4 groups of the two
    rounds' rewrites): the resume inserts the same nodes."""
    spec, reference = adaptive
    out = tmp_path / "a.h5"
    proc = subprocess.run([sys.executable, str(ROOT / "tests" / "faults.py"), point, "atlas",
                           "build", str(spec), "-o", str(out), "-q"], cwd=ROOT,
                          capture_output=True, text=True,
                          env={**os.environ, "JAX_NUM_CPU_DEVICES": "2"})
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    assert not out.exists()
    atlas_build.build_atlas(spec, out, resume=True, progress=False)
    assert_same_contents(out, reference)


@pytest.mark.slow
def test_every_rounds_delta_c_is_the_plain_sweeps_on_the_final_nodes(tmp_path):
    """δ_c of round 0 and of the blocks the rounds add are computed, each point once, and the
    file is, bit for bit, a plain build's on the final nodes."""
    base = (TINY.replace("num = 32", "num = 16").replace("chunk = 2", "chunk = 1"))
    spec = tmp_path / "adaptive_dc.toml"
    spec.write_text(base + '\n[sweep.slip.refine]\naxes = ["slip_f"]\ntolerance = 1e-6\n'
                    "max_nodes = 1\n")
    report = atlas_build.build_atlas(spec, tmp_path / "adaptive.h5", progress=False)
    # the steering sweep's one (δ_c does not depend on δ), round 0's two slips, round 1's one
    assert report.delta_c == 1 + 2 + 1
    with store.open_atlas(tmp_path / "adaptive.h5") as atlas:
        slips = atlas["slip"].axis("slip_f")
    assert slips.size == 3 and slips[0] == 0.0 and slips[-1] == 0.1
    plain = tmp_path / "plain.toml"
    plain.write_text(base.replace("slip_f = [0.0, 0.1]", f"slip_f = {json.dumps(slips.tolist())}"))
    atlas_build.build_atlas(plain, tmp_path / "plain.h5", progress=False)
    a, b = contents(tmp_path / "adaptive.h5"), contents(tmp_path / "plain.h5")
    assert {k for k in a if k != "/"} == {k for k in b if k != "/"}
    assert any("delta_c" in k for k in a)
    for k in a:
        if k != "/":
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def test_check_classifier_measures_cells_with_the_specs_nodes():
    """scripts/check_classifier.py: one cell along a refined axis is the spacing of the
    round-0 nodes at the query, the same as for the plain sweep on those nodes."""
    import importlib.util
    from types import SimpleNamespace

    path = ROOT / "scripts" / "check_classifier.py"
    loader = importlib.util.spec_from_file_location("check_classifier", path)
    cc = importlib.util.module_from_spec(loader)
    loader.loader.exec_module(cc)
    refined = np.array([-0.1, -0.05, 0.0, 0.05, 0.075, 0.1])
    meta = SimpleNamespace(varying=("vx", "load_shift"), axes=[np.array([15.0, 25.0, 35.0]),
                                                             refined],
                           r_step=0.05, beta_r=np.array([-0.5, -0.4]))
    sweep = SimpleNamespace(refinement={"node_round": {"load_shift": [0, 1, 0, 1, 2, 0]}})
    base = cc.base_axes(sweep, meta)
    np.testing.assert_array_equal(base[1], [-0.1, 0.0, 0.1])
    np.testing.assert_array_equal(base[0], [15.0, 25.0, 35.0])
    q = {"r": np.zeros(3), "vx": np.array([16.0, 30.0, 35.0]),
         "load_shift": np.array([-0.07, 0.06, 0.09])}
    step = cc.steps(meta, base, q)
    np.testing.assert_allclose(step["load_shift"], [0.1, 0.1, 0.1])   # not 0.05, 0.025, 0.025
    np.testing.assert_allclose(step["vx"], [10.0, 10.0, 10.0])
    plain = cc.base_axes(SimpleNamespace(refinement=None), meta)
    np.testing.assert_array_equal(plain[1], refined)                  # a plain sweep: every node
    np.testing.assert_allclose(cc.steps(meta, plain, q)["load_shift"], [0.05, 0.025, 0.025])
