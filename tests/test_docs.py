"""The docs say what the tree holds: every module of pendjax is in docs/design.md's layout, every
`pendjax/…` path the docs name exists, the README stays short, and its command-line lines run as
written."""

import pathlib
import re
import shlex
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
PATH = re.compile(r"(?<![\w/.~-])pendjax/[\w/.]*\w")


def _layout() -> str:
    text = (ROOT / "docs" / "design.md").read_text()
    section = text[text.index("## Layout"):]
    return re.search(r"```\n(pendjax/\n.*?)```", section, re.S).group(1)


def _entries(layout: str) -> dict[str, str]:
    """Each top-level entry of the layout (`name.py` or `sub/`) → its text (continuation lines
    included)."""
    entries, name = {}, None
    for line in layout.splitlines()[1:]:
        if re.match(r"^  \S", line):
            name = line.split()[0]
            entries[name] = line
        elif re.match(r"^ {3,}\S", line) and name is not None:
            entries[name] += "\n" + line
        else:
            name = None
    return entries


def test_every_module_is_in_the_layout():
    entries = _entries(_layout())
    missing = []
    for path in sorted((ROOT / "pendjax").rglob("*.py")):
        rel = path.relative_to(ROOT / "pendjax")
        if len(rel.parts) == 1:
            if rel.name not in entries:
                missing.append(str(rel))
        elif rel.name != "__init__.py":
            text = entries.get(rel.parts[0] + "/", "")
            if not re.search(rf"\b{re.escape(rel.stem)}\b", text):
                missing.append(str(rel))
    assert not missing, f"modules missing from docs/design.md's layout: {missing}"


def test_every_pendjax_path_the_docs_name_exists():
    broken = []
    for doc in DOCS:
        for n, line in enumerate(doc.read_text().splitlines(), 1):
            for found in PATH.findall(line):
                if not (ROOT / found).exists():
                    broken.append(f"{doc.relative_to(ROOT)}:{n}: {found}")
    assert not broken, broken


def test_the_readme_is_short():
    assert len((ROOT / "README.md").read_text().splitlines()) <= 200


def _command_lines() -> list[str]:
    text = (ROOT / "README.md").read_text()
    section = text[text.index("## Command line"):]
    block = re.search(r"```sh\n(.*?)```", section, re.S).group(1)
    return [line for line in block.splitlines() if line.strip()]


def test_the_readme_command_lines_are_commands():
    lines = _command_lines()
    assert lines[0] == ". .venv/bin/activate"        # pendjax is on PATH only in the venv
    assert all(shlex.split(line)[0] == "pendjax" for line in lines[1:])


@pytest.mark.slow
def test_the_readme_command_lines_run(tmp_path):
    """Each `pendjax …` line of the README's command-line block, run as written (the venv's
    `pendjax` is this interpreter's `-m pendjax.cli`) in a folder shaped like the root."""
    (tmp_path / "atlas").mkdir()
    for spec in (ROOT / "atlas").glob("*.toml"):
        (tmp_path / "atlas" / spec.name).symlink_to(spec)
    (tmp_path / "out").mkdir()
    for line in _command_lines()[1:]:
        args = shlex.split(line, comments=True)[1:]
        done = subprocess.run([sys.executable, "-m", "pendjax.cli", *args], cwd=tmp_path,
                              capture_output=True, text=True)
        assert done.returncode == 0, f"{line!r} failed: {done.stderr[-2000:]}"
        assert "Traceback" not in done.stderr
    assert (tmp_path / "atlas" / "tiny.h5").exists() and (tmp_path / "out" / "tiny.html").exists()
    assert (tmp_path / "out" / "c" / "pjx_atlas.h").exists() and (tmp_path / "out" / "c" / "pjx_atlas.c").exists()
