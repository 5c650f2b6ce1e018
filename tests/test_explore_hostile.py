"""The explorer against what a file may hold, and the commands against outputs that are inputs.

One small atlas is built from a spec whose title and sweep description are script, with its tire
from a .tir file, into a file whose name is script too. Its page is inspected as HTML and opened
in headless Chromium (where a sweep name from a forged file is script as well): no text from the
file may run (`window.__pwned` stays undefined) and each shows as the text it is. The live
explorer must refuse the atlas once its .tir file changed, say that it compiles before it does,
and build a page without computing a region. Every command that writes a file must refuse to
write it over one of its inputs, by any name (the same path, a symbolic or a hard link).
"""

import concurrent.futures
import hashlib
import os
import pathlib
import shutil
import subprocess
import sys

import pytest

import browser
from helpers import tir_car_spec
from pendjax.atlas import build as atlas_build
from pendjax.explore import figures, nodes, page as explore_page
from pendjax.atlas.errors import AtlasError
from pendjax.cli import main

ROOT = pathlib.Path(__file__).resolve().parents[1]
TIR = ROOT / "tests" / "data" / "tir" / "externdata_sample.tir"
NO_BROWSER = browser.missing()
needs_browser = pytest.mark.skipif(NO_BROWSER is not None, reason=str(NO_BROWSER))

HOSTILE = ('</script><script>window.__pwned=1</script><img src=x onerror="window.__pwned=1">'
           '<!--$$x$$')
"""Script (and TeX), as a spec's text, an HDF5 group name or a file name may hold it (no "/", no "'")."""

FILE_NAME = '<img src=x onerror="window.__pwned=1">.h5'

SPEC = tir_car_spec(HOSTILE, HOSTILE)


@pytest.fixture(scope="module")
def atlas(tmp_path_factory):
    folder = tmp_path_factory.mktemp("hostile")
    shutil.copy(TIR, folder / "front.tir")
    (folder / "car.toml").write_text(SPEC)
    out = folder / FILE_NAME
    atlas_build.build_atlas(folder / "car.toml", out, progress=False)
    return out


@pytest.fixture(scope="module")
def page(atlas, tmp_path_factory):
    return explore_page.write_explorer(atlas, tmp_path_factory.mktemp("page") / "page.html")


driver = pytest.fixture(scope="module")(browser.driver)


class RenamedNodes(nodes.SweepNodes):
    """A sweep shown under a hostile name, as a forged file's group name would give it (the
    classifier still reads the stored group)."""

    def __init__(self, sweep, lookup, k=1, *envelopes):
        super().__init__(sweep, lookup, k, *envelopes)
        self.stored, self.name = self.name, HOSTILE + self.name

    def classified(self, n):
        shown, self.name = self.name, self.stored
        try:
            return super().classified(n)
        finally:
            self.name = shown


def sha256(path) -> str:
    return hashlib.sha256(pathlib.Path(path).read_bytes()).hexdigest()


# -- the page as HTML -----------------------------------------------------------------------------


def div_texts(doc) -> list[str]:
    """The HTML of every `Div` of a Bokeh document (what the browser parses as markup), each
    checked to show TeX delimiters as typed."""
    from bokeh.models import Div

    divs = [m for m in doc.models if isinstance(m, Div)]
    assert all(m.disable_math for m in divs)
    return [m.text for m in divs]


def test_every_text_from_the_file_is_escaped_in_the_page_html(atlas, page, monkeypatch):
    from bokeh.models import PlainText, Title

    text = page.read_text(encoding="utf-8")
    for fragment in (HOSTILE, "<img src=x", "<script>window"):
        assert fragment not in text, fragment
    assert text.count("<script") == text.count("</script>")  # no tag opened or closed by data
    monkeypatch.setattr(explore_page, "SweepNodes", RenamedNodes)
    doc = explore_page.explorer_document(atlas)
    shown = [t for t in div_texts(doc) if "pwned" in t]
    assert len(shown) >= 2  # the title, the sweep's name and its description
    for html in shown:
        assert "<img" not in html and "<script" not in html and "</script" not in html, html
        assert "&lt;img src=x onerror=&quot;window.__pwned=1&quot;&gt;" in html, html
    titles = [m.text for m in doc.models if isinstance(m, Title) and m.text]
    assert titles and all(isinstance(t, PlainText) for t in titles)  # "$$…$$" would be TeX
    classes = [c for m in doc.models for c in getattr(m, "css_classes", [])]
    assert classes and all(c.replace("-", "").replace("_", "").isalnum() for c in classes), classes


def test_a_css_class_of_a_sweep_name_is_one_token_and_keeps_a_plain_name():
    assert figures.css_name("slip_f") == "slip_f"
    names = [HOSTILE, HOSTILE + "a", "a b", "é"]
    tokens = [figures.css_name(n) for n in names]
    assert len(set(tokens)) == len(names)
    assert all(t.replace("-", "").isalnum() for t in tokens), tokens


def test_a_parameter_path_is_a_readable_css_token_without_dots():
    # a "." in a class name is read by a CSS selector as the start of another class
    assert figures.css_name("tires.rear.mu") == "tires--rear--mu"
    assert figures.css_name("vehicle.lf") == "vehicle--lf"
    names = ["tires.rear.mu", "tires--rear--mu", "tires-rear-mu", "x-61", "a", "a.b.", ".a", "a..b"]
    tokens = [figures.css_name(n) for n in names]
    assert len(set(tokens)) == len(names), tokens
    assert all("." not in t and t.replace("-", "").replace("_", "").isalnum() for t in tokens), tokens


# -- the page in Chromium -------------------------------------------------------------------------


def pwned(driver):
    return driver.execute_script("return typeof window.__pwned")


def load(driver, url: str) -> None:
    driver.get(url)
    assert browser.wait_for(lambda: browser.api(driver, "digest()"), 120), "the page never came up"


@needs_browser
def test_page_in_browser_runs_no_text_of_the_file_and_shows_it_as_text(driver, atlas, page):
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.keys import Keys

    load(driver, page.as_uri())
    assert pwned(driver) == "undefined"
    (intro,) = browser.deep(driver, ".pendjax-intro")
    assert FILE_NAME in browser.text(driver, intro) and HOSTILE in browser.text(driver, intro)
    (note,) = browser.deep(driver, ".pendjax-note-delta")
    assert HOSTILE in browser.text(driver, note)
    (host,) = browser.deep(driver, ".pendjax-sweep")
    (select,) = browser.deep(driver, "select", inside=host)
    options = driver.execute_script("return [...arguments[0].options].map(o => o.textContent)", select)
    assert options == [f"delta: {HOSTILE}"]
    (handle,) = browser.deep(driver, ".noUi-handle", inside=browser.deep(
        driver, ".pendjax-slider-delta-delta")[0])
    handle.send_keys(Keys.ARROW_RIGHT)  # the page's callbacks rewrite the readouts
    assert browser.wait_for(lambda: browser.api(driver, "state()")["index"]["delta"] == 1, 10)
    (fig,) = browser.deep(driver, ".pendjax-map-delta")
    ActionChains(driver).move_to_element_with_offset(fig, -100, 0).click().perform()
    assert "grid point" in browser.api(driver, "readout()")
    assert pwned(driver) == "undefined" and browser.errors(driver) == []
    assert driver.title == f"pendjax explorer: {FILE_NAME}"


@needs_browser
def test_a_sweep_named_with_script_runs_nothing_and_its_page_works(driver, atlas, tmp_path,
                                                                   monkeypatch):
    monkeypatch.setattr(explore_page, "SweepNodes", RenamedNodes)
    out = explore_page.write_explorer(atlas, tmp_path / "renamed.html")
    load(driver, out.as_uri())
    assert pwned(driver) == "undefined" and browser.errors(driver) == []
    assert browser.api(driver, "sweep()") == HOSTILE + "delta"
    assert browser.api(driver, "state()")["sweep"] == HOSTILE + "delta"
    css = figures.css_name(HOSTILE + "delta")
    (note,) = browser.deep(driver, f".pendjax-note-{css}")
    assert HOSTILE + "delta" in browser.text(driver, note)
    assert browser.deep(driver, f".pendjax-map-{css}") and browser.deep(driver, f".pendjax-slider-{css}-delta")


@needs_browser
def test_live_page_runs_no_text_of_the_file_and_says_it_compiles_first(driver, atlas):
    from selenium.webdriver.common.keys import Keys

    proc, url, lines = browser.start_live(atlas)
    try:
        assert any("compiling the live explorer" in line for line in lines[:-1]), lines
        load(driver, url)
        assert pwned(driver) == "undefined" and browser.errors(driver) == []
        assert driver.title == f"pendjax live explorer: {FILE_NAME}"
        seq = browser.api(driver, "state()")["seq"]
        (host,) = browser.deep(driver, ".pendjax-slider-live-delta")
        (handle,) = browser.deep(driver, ".noUi-handle", inside=host)
        handle.send_keys(Keys.ARROW_RIGHT)
        assert browser.wait_for(lambda: browser.api(driver, "state()")["seq"] > seq, 60)
        assert pwned(driver) == "undefined" and browser.errors(driver) == []
    finally:
        proc.terminate()
        proc.wait(timeout=30)


# -- the live explorer's source ---------------------------------------------------------------------


def test_an_atlas_whose_tir_file_changed_is_refused_by_the_live_explorer_and_the_envelopes(atlas, tmp_path, capsys):
    from pendjax.explore.live import LiveSource

    copy = tmp_path / "car.h5"
    shutil.copy(atlas, copy)
    shutil.copy(TIR, tmp_path / "front.tir")
    assert set(LiveSource(copy).nodes) == {"delta"}  # the file it was built from: accepted
    with open(tmp_path / "front.tir", "ab") as f:
        f.write(b"\n$ edited after the build\n")
    with pytest.raises(AtlasError, match=r"front\.tir.* is not the one the atlas was built from"):
        LiveSource(copy)
    assert main(["atlas", "explore", "--live", str(copy), "--port", "0"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("pendjax: error: ") and err.count("\n") == 1 and "front.tir" in err, err
    # the Beal–Gerdes envelopes are computed from the model again: refused the same way
    assert main(["atlas", "envelope", str(copy)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("pendjax: error: ") and err.count("\n") == 1 and "front.tir" in err, err


def test_a_live_page_request_computes_no_region(atlas):
    from bokeh.document import Document

    from pendjax.explore.live import LiveRegions, LiveSource, Session

    class NoWork(concurrent.futures.Executor):
        def submit(self, fn, *args, **kwargs):
            raise AssertionError("a page request queued a region computation")

    source = LiveSource(atlas)
    stored = source.nodes["delta"]
    first = stored.columns(0)  # stands for the map make_server computes at start
    first["state"] = {"sweep": "delta", "seq": 0, "seconds": 0.5, "condition": stored.condition(0)}
    doc = Document()
    Session(doc, source, LiveRegions(source.spec, stored.beta_r.size), NoWork(), "delta", first)
    assert doc.roots and doc.title.startswith("pendjax live explorer")


# -- no command writes over its inputs ------------------------------------------------------------


def same_file(kind: str, target: pathlib.Path, path: pathlib.Path) -> pathlib.Path:
    """`path`, made another name of `target` ("link": symbolic, "hard": hard link), or `target`
    itself ("same")."""
    if kind == "same":
        return target
    (os.symlink if kind == "link" else os.link)(target, path)
    return path


@pytest.mark.parametrize("kind", ["same", "link", "hard"])
def test_explore_refuses_to_write_its_page_over_the_atlas(atlas, tmp_path, kind, capsys):
    source = tmp_path / "a.h5"
    shutil.copy(atlas, source)
    before = sha256(source)
    out = same_file(kind, source, tmp_path / "page.html")
    assert main(["atlas", "explore", str(source), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "is the input" in err and err.count("\n") == 1, err
    with pytest.raises(AtlasError, match="is the atlas"):
        explore_page.write_explorer(source, out)
    assert sha256(source) == before


def test_explore_refuses_its_default_page_name_when_that_is_the_atlas(atlas, tmp_path, capsys):
    source = tmp_path / "atlas.html"  # an atlas named .html: SOURCE.html is SOURCE
    shutil.copy(atlas, source)
    before = sha256(source)
    assert main(["atlas", "explore", str(source)]) == 2
    assert "is the input" in capsys.readouterr().err
    assert sha256(source) == before


@pytest.mark.parametrize("kind", ["link", "hard"])
def test_plot_and_query_refuse_an_output_that_is_an_input_by_another_name(atlas, tmp_path, kind,
                                                                          capsys):
    source = tmp_path / "a.h5"
    shutil.copy(atlas, source)
    samples = tmp_path / "samples.csv"
    samples.write_text("beta_r,r\n0,0\n")
    before = sha256(source), sha256(samples)
    commands = [["plot", source, "-o", same_file(kind, source, tmp_path / "fig.png")],
                ["query", source, "--csv", samples, "--out",
                 same_file(kind, samples, tmp_path / "out.csv")],
                ["query", source, "--csv", samples, "--out",
                 same_file(kind, source, tmp_path / "out2.csv")]]
    for argv in commands:
        assert main(["atlas", *map(str, argv)]) == 2, argv
        assert "is the input" in capsys.readouterr().err, argv
    assert (sha256(source), sha256(samples)) == before


@pytest.mark.parametrize("output", ["front.tir", "car.h5 (lock: the spec)"])
def test_build_refuses_an_output_that_would_replace_or_delete_an_input(tmp_path, output, capsys):
    shutil.copy(TIR, tmp_path / "front.tir")
    spec = tmp_path / "car.toml"
    spec.write_text(SPEC)
    if output == "front.tir":
        out = tmp_path / "front.tir"
    else:  # the build's lock file, deleted at its end, would be the spec
        out = tmp_path / "car.h5"
        spec = spec.rename(tmp_path / "car.h5.lock")
    before = sha256(spec), sha256(tmp_path / "front.tir")
    assert main(["atlas", "build", str(spec), "-o", str(out), "--overwrite", "-q"]) == 2
    err = capsys.readouterr().err
    assert "is the input" in err and err.count("\n") == 1, err
    assert (sha256(spec), sha256(tmp_path / "front.tir")) == before
    assert not out.with_name(out.name + ".part").exists()


@pytest.mark.parametrize("port", ["70000", "-1", "99999999999999999999"])
def test_an_invalid_port_is_one_line_naming_the_range(atlas, port):
    proc = subprocess.run([sys.executable, "-m", "pendjax.cli", "atlas", "explore", "--live",
                           str(atlas), "--port", port], capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.startswith("pendjax: error: argument --port: must be a port from 0 to "
                                  "65535") and proc.stderr.count("\n") == 1, proc.stderr
