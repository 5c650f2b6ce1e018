"""The atlas explorer: the standalone page and the live app, checked in headless Chromium.

The browser tests open the page from disk and the live app on localhost, move the sliders through
the page's own widgets (arrow keys on the slider handles, the sweep selector's <select>), and
compare what the page shows (its map digest, its readout) with values computed here from the
file (h5py, independently of the page builder) and with `Lookup.classify` / `stable_region`.
Screenshots go to out/explorer.png and out/explorer_live.png, timings to out/explorer_timing.json.
"""

import concurrent.futures
import json
import math
import os
import pathlib
import re
import socket
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

import browser
from pendjax.explore import nodes, page as explore_page
from pendjax.atlas.lookup import Lookup
from pendjax.cli import main
from pendjax.conventions import Label

ROOT = pathlib.Path(__file__).resolve().parents[1]
TINY = ROOT / "atlas" / "tiny.toml"
OUT = ROOT / "out"
NO_BROWSER = browser.missing()
needs_browser = pytest.mark.skipif(NO_BROWSER is not None, reason=str(NO_BROWSER))
TIMINGS: dict = {}


@pytest.fixture(scope="module")
def atlas(tiny_copy):
    return tiny_copy  # atlas/tiny.toml built in this process (tests/conftest.py)


@pytest.fixture(scope="module")
def page(atlas):
    return explore_page.write_explorer(atlas, atlas.with_suffix(".html"))


driver = pytest.fixture(scope="module")(browser.driver)


@pytest.fixture(scope="module", autouse=True)
def timings():
    yield TIMINGS
    if TIMINGS:
        OUT.mkdir(exist_ok=True)
        (OUT / "explorer_timing.json").write_text(json.dumps(TIMINGS, indent=2))


# -- what the page must show, computed from the file here -------------------------------------------


def file_codes(path, sweep: str, index: dict, k: int = 1) -> np.ndarray:
    """Display codes of a node, read with h5py: 2 everywhere where no stable equilibrium exists,
    else slot >= 0 -> 0, -1 -> 1, else 3 (and -3, not computed, always 3)."""
    with h5py.File(path, "r") as f:
        g = f[sweep]
        at = tuple(index[d] for d in str(g.attrs["dims"]).split())
        labels, exists = g["labels"][at][::k, ::k], bool(g["exists"][at])
    codes = np.full(labels.shape, 3, np.uint8)
    codes[labels >= 0] = 0
    codes[labels == -1] = 1
    if not exists:  # no stable equilibrium: no state is in a stable region
        codes[labels != -3] = 2
    return codes


def grid_axes(path, sweep: str):
    with h5py.File(path, "r") as f:
        return f[sweep]["beta_r"][...], f[sweep]["r"][...]


def load(driver, url: str) -> float:
    """Open `url`, wait for the page's hooks; returns the seconds until they answered."""
    start = time.perf_counter()
    driver.get(url)
    assert browser.wait_for(lambda: browser.api(driver, "digest()"), 120), "the page never came up"
    return time.perf_counter() - start


def press(driver, css_class: str, key) -> None:
    """Focus the handle of the slider with class `css_class` and press `key`."""
    (host,) = browser.deep(driver, "." + css_class)
    (handle,) = browser.deep(driver, ".noUi-handle", inside=host)
    handle.send_keys(key)


def parse_readout(text: str):
    m = re.search(r"grid point \[(\d+), (\d+)\]: map (\w+)(?:; classifier (\w+), margin (\S+) rad/s)?",
                  text)
    assert m, text
    i, j, shown, label, margin = m.groups()
    return int(i), int(j), shown, label, (None if margin is None else float(margin))


# -- without a browser --------------------------------------------------------------------------------


def test_every_shown_label_has_a_colour_and_a_legend():
    from pendjax.conventions import LABEL_COLOURS, LABEL_LEGENDS

    assert set(nodes.DISPLAY) <= set(LABEL_COLOURS) == set(LABEL_LEGENDS)
    assert len(set(LABEL_COLOURS.values())) == len(LABEL_COLOURS)   # no two labels look alike


def test_display_codes_follow_the_labels_of_model_section_5():
    labels = np.array([[[0, 2, -1, -2, -3, -6]], [[-1, -1, -2, 1, -3, -6]]], np.int8)  # two conditions
    codes = nodes.display_codes(labels, np.array([True, False]))
    # no stable equilibrium at the second: NO_STABLE_REGION, an UNDECIDED point too (model.md §5)
    np.testing.assert_array_equal(codes, [[[0, 0, 1, 3, 3, 4]], [[2, 2, 2, 2, 3, 2]]])
    assert [nodes.DISPLAY[c] for c in (0, 1, 2, 3, 4)] == [
        Label.STABLE, Label.UNSTABLE_REGION_EXISTS, Label.NO_STABLE_REGION, Label.UNDECIDED,
        Label.LIMIT_CYCLE]


OUTCOME_LABELS = {  # (outcome, a stable equilibrium exists) -> Label, from docs/model.md §5
    (0, True): Label.STABLE, (3, True): Label.STABLE,
    (-1, True): Label.UNSTABLE_REGION_EXISTS, (-2, True): Label.UNDECIDED,
    (-3, True): Label.INVALID, (-3, False): Label.INVALID,
    (0, False): Label.NO_STABLE_REGION, (-1, False): Label.NO_STABLE_REGION,
    (-2, False): Label.NO_STABLE_REGION, (-6, True): Label.LIMIT_CYCLE,
    (-6, False): Label.NO_STABLE_REGION}


def test_one_rule_gives_the_label_of_an_outcome_to_the_library_the_xarray_and_the_page():
    from pendjax import _xarray
    from pendjax.conventions import outcome_labels

    outcome, exists = (np.array(v) for v in zip(*OUTCOME_LABELS))
    want = np.array([int(v) for v in OUTCOME_LABELS.values()], np.int8)
    got = outcome_labels(outcome, exists)
    assert got.dtype == np.int8
    np.testing.assert_array_equal(got, want)
    grid = _xarray.grid_labels(outcome[:, None, None], exists)  # one 1 x 1 grid per condition
    np.testing.assert_array_equal(grid[:, 0, 0], want)
    shown = nodes.display_codes(outcome[:, None, None], exists)[:, 0, 0]
    assert [nodes.DISPLAY[c] for c in shown] == [
        Label.UNDECIDED if v == Label.INVALID else v for v in OUTCOME_LABELS.values()]


def test_the_page_javascript_is_the_package_data_file(page):
    import importlib.resources
    import tomllib

    from pendjax.explore import figures

    data = importlib.resources.files("pendjax.explore").joinpath("explorer.js")
    code = data.read_text(encoding="utf-8")
    assert "function pjx_node(s, n)" in code and "function pjx_api(views, current)" in code
    assert "function pjx_node(s, n)" in page.read_text(encoding="utf-8")  # inlined in the page
    doc = explore_page.explorer_document(page.with_suffix(".h5"))
    callbacks = [m for m in doc.models if type(m).__name__ == "CustomJS"]
    assert callbacks and all(m.code.startswith(code) for m in callbacks)
    sources = [f.read_text() for f in pathlib.Path(figures.__file__).parent.glob("*.py")]
    assert not any("function pjx_" in text for text in sources)  # no JavaScript kept in Python
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert "explorer.js" in pyproject["tool"]["setuptools"]["package-data"]["pendjax.explore"]


def test_display_stride_keeps_both_budgets():
    assert nodes.display_stride(64, 64, 322) == 1  # the default atlas: full resolution
    assert nodes.display_stride(256, 256, 1) == 2  # 128² per node
    assert nodes.display_stride(128, 128, 1000) == 3  # 2²¹ points in all: 43² each
    assert nodes.display_stride(32, 32, 4, max_node_cells=256) == 2


def test_page_is_one_self_contained_file(page):
    html = page.read_text(encoding="utf-8")
    assert "<script src=" not in html and "<link" not in html  # Bokeh and the data inline
    assert "pendjaxExplorer" in html and "Bokeh" in html
    assert page.stat().st_size < 4e6


def test_cli_writes_the_page_and_prints_where(atlas, tmp_path, capsys):
    out = tmp_path / "sub" / "explorer.html"
    assert main(["atlas", "explore", str(atlas), "-o", str(out), "--sweep", "slip"]) == 0
    assert out.exists() and out.as_uri() in capsys.readouterr().out


@pytest.mark.parametrize("case", ["missing", "sweep", "not_atlas", "live_missing", "live_output",
                                  "page_port"])
def test_cli_user_errors_print_one_line_and_exit_2(case, atlas, tmp_path):
    bad = tmp_path / "bad.h5"
    bad.write_text("not hdf5")
    args = {"missing": [tmp_path / "nope.h5"], "sweep": [atlas, "--sweep", "nope"],
            "not_atlas": [bad], "live_missing": ["--live", tmp_path / "nope.toml"],
            "live_output": ["--live", atlas, "-o", tmp_path / "x.html"],
            "page_port": [atlas, "--port", "8000"]}[case]
    proc = subprocess.run([sys.executable, "-m", "pendjax.cli", "atlas", "explore",
                           *map(str, args)], capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.startswith("pendjax: error: ") and proc.stderr.count("\n") == 1, proc.stderr


def test_live_port_in_use_is_a_user_error(atlas):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        proc = subprocess.run([sys.executable, "-m", "pendjax.cli", "atlas", "explore", "--live",
                               str(atlas), "--port", str(port)], capture_output=True, text=True,
                              cwd=ROOT, timeout=300)
    assert proc.returncode == 2 and "cannot serve on 127.0.0.1" in proc.stderr, proc.stderr
    assert proc.stderr.count("\n") == 1, proc.stderr


# -- the standalone page in Chromium ----------------------------------------------------------------------


@needs_browser
def test_page_in_browser_shows_the_stored_labels_and_the_classifier(driver, atlas, page):
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.keys import Keys
    from selenium.webdriver.support.ui import Select

    TIMINGS["tiny_page"] = {"bytes": page.stat().st_size, "load_s": load(driver, page.as_uri())}
    assert browser.errors(driver) == []
    lookup = Lookup.open(atlas)
    with h5py.File(atlas, "r") as f:
        sweeps = str(f.attrs["sweeps"]).split()
    for position, name in enumerate(sweeps):
        (host,) = browser.deep(driver, ".pendjax-sweep")
        (element,) = browser.deep(driver, "select", inside=host)
        Select(element).select_by_index(position)
        assert browser.wait_for(lambda name=name: browser.api(driver, "sweep()") == name, 10)
        state = browser.api(driver, "state()")
        assert browser.api(driver, "digest()") == browser.digest(file_codes(atlas, name, state["index"]))
        with h5py.File(atlas, "r") as f:
            varying = [d for d in str(f[name].attrs["dims"]).split() if f[name][d].size > 1]
        for dim in varying:  # each slider: one step, then the map is that node's stored labels
            before, at = browser.api(driver, "digest()"), state["index"][dim]
            with h5py.File(atlas, "r") as f:
                last = f[name][dim].size - 1
            step = -1 if at == last else 1
            press(driver, f"pendjax-slider-{name}-{dim}", Keys.ARROW_LEFT if step < 0 else Keys.ARROW_RIGHT)
            target = {**state["index"], dim: at + step}
            assert browser.wait_for(lambda t=target: browser.api(driver, "state()")["index"] == t, 10)
            state = browser.api(driver, "state()")
            expected = browser.digest(file_codes(atlas, name, state["index"]))
            assert browser.api(driver, "digest()") == expected
            assert expected != before  # tiny.toml's two nodes of each sweep differ
        beta_r, r = grid_axes(atlas, name)
        (fig,) = browser.deep(driver, f".pendjax-map-{name}")
        codes = file_codes(atlas, name, state["index"])
        seen = set()
        for dx, dy in [(-250, -150), (-200, 0), (-120, 120), (-60, -60), (0, 200), (-300, 100)]:
            ActionChains(driver).move_to_element_with_offset(fig, dx, dy).click().perform()
            i, j, shown, label, margin = parse_readout(browser.api(driver, "readout()"))
            assert shown == nodes.DISPLAY[codes[i, j]].name
            want = lookup.classify(float(beta_r[i]), float(r[j]), group=name, **state["condition"])
            assert label == want.label.name
            if math.isfinite(want.margin):
                assert margin == pytest.approx(want.margin, rel=6e-4, abs=1e-9)
            else:  # -inf (no stable column) or NaN (no verdict)
                assert str(margin) == str(want.margin)
            seen.add(label)
        assert "STABLE" in seen and len(seen) >= 2, seen
    assert browser.errors(driver) == []
    browser.screenshot(driver, OUT / "explorer.png")


@needs_browser
def test_downsampled_page_shows_every_kth_point_and_says_so(driver, atlas, tmp_path):
    out = explore_page.write_explorer(atlas, tmp_path / "small.html", max_node_cells=256)
    load(driver, out.as_uri())
    state = browser.api(driver, "state()")
    assert browser.api(driver, "digest()") == browser.digest(
        file_codes(atlas, state["sweep"], state["index"], k=2))
    assert browser.api(driver, "digest()").startswith("16x16:")
    (note,) = browser.deep(driver, f".pendjax-note-{state['sweep']}")
    assert "downsampled: every 2-th grid point along β_r and r shown (16 × 16 of 32 × 32" in \
        browser.text(driver, note)
    assert browser.errors(driver) == []



SHOWN_OUTLINES = """const out = []
for (const m of Bokeh.documents[0].all_models)
  if (m.data && m.data.x !== undefined && m.data.y !== undefined && !("area" in m.data))
    out.push([Array.from(m.data.x), Array.from(m.data.y)])
return out"""
"""The (x, y) columns of every line and marker source of the page (the envelopes among them)."""


@needs_browser
def test_a_slider_move_shows_the_nodes_beal_gerdes_envelope(driver, atlas, tmp_path):
    """`pjx_node` copies the node's Beal–Gerdes rectangle (its "bg_x", "bg_y", checked against
    `limits` in test_envelope.py) into the map: after a move along the slip sweep, whose two nodes'
    rectangles differ, the slip map shows the new node's instead of the old one's (the delta
    sweep's hidden map still shows its own, which is the slip sweep's first: no slip)."""
    from selenium.webdriver.common.keys import Keys
    from selenium.webdriver.support.ui import Select

    from pendjax.atlas.store import open_atlas
    from pendjax.explore.nodes import SweepNodes
    from pendjax.atlas.tire_files import stored_spec

    with open_atlas(atlas) as f:
        shown = SweepNodes(f["slip"], Lookup.open(atlas), envelope=4,
                           model=stored_spec(f, atlas).model())
        rects = [(shown.columns(n)["bg_x"], shown.columns(n)["bg_y"]) for n in range(2)]
    assert rects[0] != rects[1] and all(len(x) == 5 for x, _ in rects)
    out = explore_page.write_explorer(atlas, tmp_path / "envelopes.html", envelope=4)
    load(driver, out.as_uri())
    (host,) = browser.deep(driver, ".pendjax-sweep")
    (element,) = browser.deep(driver, "select", inside=host)
    Select(element).select_by_visible_text(next(o.text for o in Select(element).options
                                                 if o.text.startswith("slip")))
    assert browser.wait_for(lambda: browser.api(driver, "sweep()") == "slip", 10)
    shows = lambda rect: sum(np.allclose(x, rect[0], rtol=1e-15) and np.allclose(y, rect[1], rtol=1e-15)
                             for x, y in driver.execute_script(SHOWN_OUTLINES) if len(x) == 5)
    assert browser.api(driver, "state()")["node"] == 0 and (shows(rects[0]), shows(rects[1])) == (2, 0)
    press(driver, "pendjax-slider-slip-slip_f", Keys.ARROW_RIGHT)
    assert browser.wait_for(lambda: browser.api(driver, "state()")["node"] == 1, 10)
    assert (shows(rects[0]), shows(rects[1])) == (1, 1)
    assert browser.errors(driver) == []


# -- the live app in Chromium -----------------------------------------------------------------------------


@needs_browser
def test_live_app_answers_a_slider_move_with_the_engine_labels(driver, atlas):
    import jax.numpy as jnp
    from selenium.webdriver.common.keys import Keys
    from selenium.webdriver.support.ui import Select

    import pendjax as pj
    from pendjax.atlas.spec import parse_spec
    from pendjax.atlas.store import open_atlas

    proc, url, _ = browser.start_live(atlas)
    try:
        load(driver, url)
        assert browser.errors(driver) == []
        with open_atlas(atlas) as f:
            spec = parse_spec(f.spec_text)
        model, n = spec.model(), 48
        window = spec.grid.window
        grid = pj.StateGrid((*window.beta_r, n), (*window.r, n))
        moves = []
        for _ in range(3):
            seq = browser.api(driver, "state()")["seq"]
            start = time.perf_counter()
            press(driver, "pendjax-slider-live-delta", Keys.ARROW_RIGHT)
            assert browser.wait_for(lambda seq=seq: browser.api(driver, "state()")["seq"] > seq, 60)
            moves.append(time.perf_counter() - start)
        state = browser.api(driver, "state()")
        cond = state["condition"]
        assert cond["delta"] == pytest.approx(3 * 0.04 / 100)
        reg = pj.stable_region(model, pj.Condition(**{k: jnp.asarray(v, jnp.float64)
                                                      for k, v in cond.items()}), grid,
                               options=spec.numerics.region)
        exists = bool(np.any(np.asarray(reg.equilibria.valid)
                             & (np.asarray(reg.equilibria.kind) == 0)))
        labels = np.asarray(reg.labels)
        codes = np.where(labels >= 0, 0, np.where(labels == -1, 1, 3)) if exists else \
            np.full(labels.shape, 2)
        assert browser.api(driver, "digest('live')") == browser.digest(codes)
        nearest = {"delta": 0, "vx": 0, "slip_f": 0, "slip_r": 0, "load_shift": 0}  # δ ∈ {0, 0.04}
        assert browser.api(driver, "digest('stored')") == browser.digest(file_codes(atlas, "delta", nearest))
        assert browser.errors(driver) == []
        browser.screenshot(driver, OUT / "explorer_live.png")
        seq = state["seq"]
        (host,) = browser.deep(driver, ".pendjax-sweep")
        (element,) = browser.deep(driver, "select", inside=host)
        Select(element).select_by_index(1)  # the tied slip sweep: s_r follows s_f
        assert browser.wait_for(lambda: browser.api(driver, "state()")["seq"] > seq, 60)
        switched = browser.api(driver, "state()")
        assert switched["sweep"] == "slip"
        assert switched["condition"]["slip_r"] == switched["condition"]["slip_f"]
        assert browser.api(driver, "digest('stored')") == browser.digest(file_codes(atlas, "slip", nearest))
        assert browser.errors(driver) == []
        TIMINGS["tiny_live"] = {"move_s": moves, "server_s": state["seconds"],
                                "load_average": os.getloadavg()}
    finally:
        proc.terminate()
        proc.wait(timeout=30)
    assert max(moves) < 20.0, moves


def test_live_source_from_a_spec_has_no_stored_nodes_and_computes_the_map():
    from pendjax.explore.live import LiveRegions, LiveSource

    source = LiveSource(TINY)
    assert source.nodes == {} and [s.name for s in source.spec.sweeps] == ["delta", "slip"]
    cond = {"delta": 0.02, "vx": 25.0, "slip_f": 0.05, "slip_r": 0.05, "load_shift": 0.0}
    columns = LiveRegions(source.spec).columns(cond, {"seq": 7})
    assert columns["image"].shape == (48, 48) and columns["c_label"].size == 0
    state = columns["state"]
    assert state["seq"] == 7 and state["condition"] == cond and state["seconds"] > 0
    assert "δ = 0.02 rad (1.15°)" in columns["readout"] and "undecided" in columns["readout"]


def test_the_live_map_draws_the_beal_gerdes_envelope_of_each_region():
    """Each region the live app computes carries the Beal–Gerdes rectangle of the spec's model at
    its condition (`limits`; μ = 1 without slip: r_max = g / v_x), the session's map draws it
    from its first node, and a node put into the live store reaches the dashed line's source
    through `pjx_node` (its `bg` argument)."""
    from bokeh.document import Document
    from bokeh.models import ColumnDataSource

    from helpers import check_rectangle
    from pendjax import Condition
    from pendjax.beal_gerdes import limits
    from pendjax.explore.live import LiveRegions, LiveSource, Session

    source = LiveSource(TINY)
    regions = LiveRegions(source.spec, 16)
    conds = [{"delta": 0.0, "vx": 25.0, "slip_f": 0.0, "slip_r": 0.0, "load_shift": 0.0},
             {"delta": 0.02, "vx": 15.0, "slip_f": 0.05, "slip_r": 0.05, "load_shift": 0.1}]
    cols = [regions.columns(c, {"sweep": "delta", "seq": q}) for q, c in enumerate(conds)]
    assert limits(regions.model, Condition(**conds[0])).r_max == pytest.approx(9.81 / 25.0, rel=1e-12)
    for c, col in zip(conds, cols):
        check_rectangle(col["bg_x"], col["bg_y"], limits(regions.model, Condition(**c)))
    assert cols[0]["bg_x"] != cols[1]["bg_x"]

    class NoWork(concurrent.futures.Executor):
        def submit(self, fn, *args, **kwargs):
            raise AssertionError("no region is computed here")

    doc = Document()
    session = Session(doc, source, regions, NoWork(), "delta", cols[0])
    (bg,) = [m for m in doc.models if isinstance(m, ColumnDataSource)
             and m.data.get("x") == cols[0]["bg_x"] and m.data.get("y") == cols[0]["bg_y"]]
    (callback,) = session.live_store.js_property_callbacks["change:data"]
    assert callback.args["s"]["bg"] is bg and "s.bg.data" in callback.code
    session._apply_columns(cols[1])
    assert session.live_store.data["bg_x"] == [cols[1]["bg_x"]]
