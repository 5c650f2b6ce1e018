"""Typed readers of an atlas spec's TOML values: each names the dotted key of the value it checks
and raises `SpecError` with the value and what is allowed (`pendjax.atlas.spec`).

`read_toml` parses TOML text, `read_text` reads a spec file as UTF-8; the `table`, `number`, ...
readers check one value each.
"""

from __future__ import annotations

import math
import pathlib
import tomllib
from collections.abc import Mapping

from .errors import SpecError


def show(value) -> str:
    """`value` as messages show it: its repr and its type."""
    return f"{value!r} ({type(value).__name__})"


def table(value, key: str) -> dict:
    """`value`, a TOML table, at `key`."""
    if not isinstance(value, dict):
        raise SpecError(f"{key}: expected a table, got {show(value)}")
    return value


def known(table: Mapping, key: str, allowed) -> None:
    """Refuse a key of `table` (at `key`) not in `allowed`."""
    for k in table:
        if k not in allowed:
            where = f"{key}.{k}" if key else k
            raise SpecError(f"unknown key {where!r}; allowed here: {', '.join(allowed)}")


def number(value, key: str) -> float:
    """`value`, a finite number (not a boolean), as a float."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SpecError(f"{key}: expected a number, got {show(value)}")
    if not math.isfinite(value):
        raise SpecError(f"{key}: expected a finite number, got {value!r}")
    return float(value)


def positive(value, key: str, unit: str = "") -> float:
    """`value`, a number > 0 (`unit` follows the bound in the message)."""
    x = number(value, key)
    if x <= 0:
        raise SpecError(f"{key}: must be > 0{unit}, got {value!r}")
    return x


def integer(value, key: str, minimum: int, maximum: int | None = None) -> int:
    """`value`, an integer in [`minimum`, `maximum`] (not a boolean)."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise SpecError(f"{key}: expected an integer, got {show(value)}")
    if value < minimum:
        raise SpecError(f"{key}: must be an integer >= {minimum}, got {value!r}")
    if maximum is not None and value > maximum:
        raise SpecError(f"{key}: must be an integer <= {maximum}, got {value!r}")
    return value


def choice(value, key: str, allowed) -> str:
    """`value`, one of the strings `allowed`."""
    if not isinstance(value, str) or value not in allowed:
        raise SpecError(f"{key}: must be one of {', '.join(map(repr, allowed))}, got {show(value)}")
    return value


def boolean(value, key: str) -> bool:
    """`value`, true or false."""
    if not isinstance(value, bool):
        raise SpecError(f"{key}: expected true or false, got {show(value)}")
    return value


def text(value, key: str) -> str:
    """`value`, a string."""
    if not isinstance(value, str):
        raise SpecError(f"{key}: expected a string, got {show(value)}")
    return value


def read_toml(text: str, source: str = "<string>") -> dict:
    """The table of TOML `text`; SpecError naming `source` for anything tomllib refuses: bad
    syntax (with line and column), nesting too deep for the parser, an integer too long to
    convert."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise SpecError(f"{source}: not valid TOML: {err}") from None
    except RecursionError:
        raise SpecError(f"{source}: not a usable spec: its arrays or tables are nested too deeply "
                        "for the TOML reader") from None
    except ValueError as err:  # e.g. an integer of more digits than Python converts
        raise SpecError(f"{source}: not a usable spec: {err}") from None


def read_text(path) -> str:
    """The text of the spec file at `path` (UTF-8); SpecError naming the file where it cannot be
    read or is not UTF-8 (with the line of the first bad byte)."""
    path = pathlib.Path(path)
    try:
        raw = path.read_bytes()
    except OSError as err:
        raise SpecError(f"cannot read spec {str(path)!r}: {err.strerror or err}") from err
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as err:
        line = raw[:err.start].count(b"\n") + 1
        raise SpecError(f"{path}: line {line}: byte {raw[err.start]:#04x} is not UTF-8 (a TOML "
                        "spec must be UTF-8 text; save it as UTF-8)") from None
