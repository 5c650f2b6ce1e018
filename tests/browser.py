"""Headless Chromium for the explorer's browser tests (Debian's `chromium` and `chromium-driver`,
driven by selenium with the chromedriver on PATH; never a downloaded driver).

`browser()` starts one; `deep(driver, css)` finds elements through Bokeh's shadow roots; `errors`
reads the console's errors; `digest(codes)` is the page's map digest, written independently of
the page (FNV-1a, 32 bit, over the display codes in [i, j] order); `start_live(source)` runs
`pendjax atlas explore --live` for a test.
"""

from __future__ import annotations

import os
import pathlib
import re
import selectors
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

CHROMIUM = ("chromium", "chromium-browser", "google-chrome")


def missing() -> str | None:
    """Why the browser tests cannot run here (None: they can)."""
    try:
        import selenium  # noqa: F401
    except ImportError:
        return "selenium is not installed (pip install -e '.[test]')"
    if shutil.which("chromedriver") is None or not any(shutil.which(c) for c in CHROMIUM):
        return "chromium and chromedriver are not installed (make test installs them as root)"
    return None


def browser(width: int = 1400, height: int = 1000):
    """A headless Chromium (selenium `WebDriver`) with the console log enabled."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    binary = next(shutil.which(c) for c in CHROMIUM if shutil.which(c))
    options.binary_location = binary
    for flag in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync",
                 "--no-first-run", f"--user-data-dir={tempfile.mkdtemp(prefix='pendjax-chromium-')}",
                 f"--window-size={width},{height}"):
        options.add_argument(flag)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(service=Service(shutil.which("chromedriver")), options=options)


def driver():
    """A test fixture's body: one headless Chromium for the tests of a module, quit after them;
    skips them, saying why, where the browser is missing (`missing`)."""
    import pytest

    why = missing()
    if why:
        pytest.skip(why)
    d = browser()
    yield d
    d.quit()


DEEP_QUERY = """
const css = arguments[0], out = []
function walk(root) {
  for (const el of root.querySelectorAll(css)) out.push(el)
  for (const el of root.querySelectorAll("*")) if (el.shadowRoot) walk(el.shadowRoot)
}
walk(document)
return out.filter(el => { const r = el.getBoundingClientRect(); return r.width > 0 && r.height > 0 })
"""


def deep(driver, css: str, inside=None) -> list:
    """The visible elements matching `css`, in the document and every shadow root below it (or
    below the element `inside`)."""
    if inside is None:
        return driver.execute_script(DEEP_QUERY, css)
    return driver.execute_script(DEEP_QUERY.replace("walk(document)", "walk(arguments[1].shadowRoot ?? "
                                                    "arguments[1])"), css, inside)


def text(driver, element) -> str:
    """The text an element shows (inside its shadow root, where it has one)."""
    return driver.execute_script("const e = arguments[0]; return (e.shadowRoot ?? e).textContent",
                                 element)


def errors(driver) -> list[str]:
    """The console's error entries so far (level SEVERE)."""
    return [e["message"] for e in driver.get_log("browser") if e["level"] == "SEVERE"]


def wait_for(predicate, timeout: float = 30.0, every: float = 0.05):
    """Poll `predicate()` until it returns a truthy value (returned) or `timeout` s pass."""
    end = time.monotonic() + timeout
    while True:
        value = predicate()
        if value or time.monotonic() > end:
            return value
        time.sleep(every)


def api(driver, call: str):
    """`window.pendjaxExplorer.<call>` on the page (None before the page defined it)."""
    return driver.execute_script(f"return window.pendjaxExplorer ? window.pendjaxExplorer.{call} : null")


def digest(codes) -> str:
    """`"<nβ>x<nr>:<hex>"`: FNV-1a (32 bit) over display codes (nβ, nr), in [i, j] order."""
    codes = np.asarray(codes, np.uint8)
    h = 0x811C9DC5
    for byte in codes.tobytes(order="C"):
        h = ((h ^ byte) * 0x01000193) & 0xFFFFFFFF
    return f"{codes.shape[0]}x{codes.shape[1]}:{h:08x}"


def screenshot(driver, path) -> pathlib.Path:
    """Save a PNG of the page (creating the folder)."""
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    driver.save_screenshot(str(path))
    return path


def start_live(source, timeout: float = 420.0):
    """`pendjax atlas explore --live SOURCE` in a subprocess on a free port, once it printed its
    URL: (process, URL, the lines it printed up to the URL's, stdout and stderr together)."""
    proc = subprocess.Popen([sys.executable, "-m", "pendjax.cli", "atlas", "explore", "--live",
                             str(source), "--port", "0"], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True,
                            cwd=pathlib.Path(__file__).resolve().parents[1], env=os.environ.copy())
    sel = selectors.DefaultSelector()
    sel.register(proc.stdout, selectors.EVENT_READ)
    end, lines = time.monotonic() + timeout, []
    while time.monotonic() < end and proc.poll() is None:
        if sel.select(timeout=1.0):
            line = proc.stdout.readline()
            lines.append(line)
            m = re.search(r"at (http://127\.0\.0\.1:\d+/)", line)
            if m:
                return proc, m.group(1), lines
    proc.kill()
    raise AssertionError("the live server did not start:\n" + "".join(lines))
