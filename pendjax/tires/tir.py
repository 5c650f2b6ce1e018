"""TeimOrbit tire property files (.tir): parsing and units, nothing else.

`read_tir` reads a file into sections of KEY = VALUE pairs (numbers or quoted strings) and keeps
tabular blocks (e.g. [SHAPE]) as raw rows, without interpreting them; `unit_factors` gives the SI
factors of its [UNITS]. The Magic Formula built from a parsed file is in `pendjax.tires.magic`
(`MagicFormula.from_tir`), the coefficient mapping in `pendjax.tires.mf_from_tir`.
"""

from __future__ import annotations

import dataclasses
import os
import re

_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
_SECTION = re.compile(r"\[\s*([A-Za-z_][A-Za-z0-9_]*)\s*\]\Z")
_NUMBER = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eEdD][+-]?\d+)?\Z")


@dataclasses.dataclass(frozen=True)
class TirFile:
    """A parsed .tir file.

    **Fields:**
    - `path`: the file it came from (or a label, for a `TirFile` built in code).
    - `sections`: `sections[SECTION][KEY]`, a float, a str (quotes removed) or None (a key written
      with no value, `KEY =`); section names and keys upper case. No unit conversion is applied.
    - `tables`: `tables[SECTION]`, the raw rows (str) of tabular blocks: rows of numbers with no
      KEY = VALUE (e.g. [SHAPE]), with the `{header}` or `(NAME)` line that opens a block if any.
    - `repeats`: what the file writes more than once, and the lines (1-based) where: `SECTION` →
      the lines of each `[SECTION]` header, `(SECTION, KEY)` → the lines of each `KEY =` in one
      copy of the section. `sections` and `tables` keep the first copy (Chrono's reader, too,
      reads a section's first copy); whoever reads the file decides whether a repeat matters
      (`from_tir` refuses a repeat of what it reads and warns about the rest).
    """

    path: str
    sections: dict
    tables: dict
    repeats: dict = dataclasses.field(default_factory=dict)

    def get(self, section: str, key: str, default=None):
        """The value of `key` in `section` (case-insensitive); `default` if absent or empty."""
        value = self.sections.get(section.upper(), {}).get(key.upper())
        return default if value is None else value


def _strip_comment(line: str) -> str:
    """The line up to the first `$` or `!` outside single or double quotes."""
    quote = None
    for i, ch in enumerate(line):
        if quote:
            if ch == quote:
                quote = None
        elif ch in "'\"":
            quote = ch
        elif ch in "$!":
            return line[:i]
    return line


def _value(text: str, where: str):
    """A float, a str (quotes removed) or None (empty) from the text right of `=`."""
    text = text.strip()
    if not text:
        return None
    if len(text) >= 2 and text[0] == text[-1] and text[0] in "'\"":
        return text[1:-1]
    if _NUMBER.match(text):
        return float(text.replace("d", "e").replace("D", "e"))
    raise ValueError(f"{where}: malformed value {text!r} (expected a number or a quoted string)")


def _is_numeric_row(body: str) -> bool:
    return all(_NUMBER.match(token) for token in body.split())


def read_tir(path) -> TirFile:
    """Read and parse a TeimOrbit (.tir) tire property file (see `parse_tir` for the layout).

    **Arguments:** `path` the file, str or path-like. **Returns:** a `TirFile`.
    """
    path = os.fspath(path)
    with open(path, "rb") as fh:
        return parse_tir(decode_tir(fh.read()), path)


def decode_tir(raw: bytes) -> str:
    """The text of a .tir file's bytes: UTF-8, else Latin-1."""
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        return raw.decode("latin-1")


def parse_tir(text: str, path: str = "<text>") -> TirFile:
    """Parse the text of a TeimOrbit (.tir) tire property file; `path` names it in messages.

    Accepted layout: `[SECTION]` headers; `KEY = VALUE` lines where VALUE is a number (Fortran
    `D` exponents allowed), a quoted string or nothing; comments from `$` or `!` (outside quotes)
    to the end of the line; blank lines; LF or CRLF endings; UTF-8 or Latin-1 text. Table rows are
    kept in `TirFile.tables`: rows of numbers anywhere in a section (the [SHAPE] of MF-Tyre 5.x
    files has no header), and any row after a `{...}` header or a `(NAME)` line.

    A section or a key written twice is no error here: the first copy is kept and the lines of
    every copy are recorded in `TirFile.repeats` (a later copy of a section is still checked line
    by line).

    **Returns:** a `TirFile`.

    **Raises** ValueError naming the file and line for anything else: a line that fits none of
    these (malformed line), a malformed value, a key outside any section.
    """
    sections: dict = {}
    tables: dict = {}
    repeats: dict = {}
    header_line: dict = {}  # SECTION → line of its first header
    key_line: dict = {}  # (SECTION, KEY) → line of its first KEY = in this copy of the section
    current, in_table = None, False
    keys, rows = {}, []  # where the current copy's keys and table rows go
    for lineno, line in enumerate(text.splitlines(), start=1):
        where = f"{path}:{lineno}"
        body = _strip_comment(line).strip()
        if not body:
            continue
        head = _SECTION.match(body)
        if head:
            current, in_table = head.group(1).upper(), False
            if current in header_line:  # a later copy: checked, recorded, not kept
                repeats.setdefault(current, [header_line[current]]).append(lineno)
                keys, rows = {}, []
                key_line = {k: v for k, v in key_line.items() if k[0] != current}
            else:
                header_line[current] = lineno
                keys = sections[current] = {}
                rows = tables.setdefault(current, [])
            continue
        if body.startswith("[") or body.endswith("]"):
            raise ValueError(f"{where}: malformed section header {line.strip()!r}")
        if current is None:
            raise ValueError(f"{where}: {line.strip()!r} is outside any [SECTION]")
        key, eq, val = body.partition("=")
        key = key.strip().upper()
        if eq and _NAME.match(key):
            value = _value(val, f"{where}: [{current}] {key}")
            if (current, key) in key_line:
                repeats.setdefault((current, key), [key_line[current, key]]).append(lineno)
            else:
                key_line[current, key] = lineno
                keys[key] = value
            continue
        if (body.startswith("{") and body.endswith("}")) or (
                body.startswith("(") and body.endswith(")")):
            in_table = True
            rows.append(body)
            continue
        if in_table or _is_numeric_row(body):
            rows.append(body)
            continue
        hint = f" (bad key {key!r})" if eq else ""
        raise ValueError(f"{where}: [{current}] malformed line {line.strip()!r}{hint} (expected "
                         "KEY = VALUE, "
                         f"[SECTION], a row of numbers, or a table row after a {{header}})")
    tables = {k: v for k, v in tables.items() if v}
    return TirFile(path, sections, tables, {k: tuple(v) for k, v in repeats.items()})


# -- units -----------------------------------------------------------------------------------------

_UNITS = {
    "LENGTH": {"meter": 1.0, "metre": 1.0, "m": 1.0, "meters": 1.0, "millimeter": 1e-3,
               "millimetre": 1e-3, "mm": 1e-3, "centimeter": 1e-2, "cm": 1e-2, "kilometer": 1e3,
               "km": 1e3, "inch": 0.0254, "in": 0.0254, "foot": 0.3048, "ft": 0.3048},
    "FORCE": {"newton": 1.0, "n": 1.0, "newtons": 1.0, "kilonewton": 1e3, "kn": 1e3,
              "pound_force": 4.4482216152605, "lbf": 4.4482216152605},
    "ANGLE": {"radian": 1.0, "radians": 1.0, "rad": 1.0},
    "MASS": {"kg": 1.0, "kilogram": 1.0, "gram": 1e-3, "g": 1e-3, "tonne": 1e3,
             "pound_mass": 0.45359237, "lbm": 0.45359237},
    "TIME": {"second": 1.0, "sec": 1.0, "s": 1.0, "seconds": 1.0, "millisecond": 1e-3,
             "ms": 1e-3, "minute": 60.0, "min": 60.0, "hour": 3600.0, "h": 3600.0},
    "PRESSURE": {"pascal": 1.0, "pa": 1.0, "kpa": 1e3, "kilopascal": 1e3, "mpa": 1e6,
                 "bar": 1e5, "psi": 6894.757293168, "n/m^2": 1.0, "n/m2": 1.0},
}


def unit_factors(tir: TirFile) -> dict:
    """SI factor of each [UNITS] entry (LENGTH, FORCE, ANGLE, MASS, TIME, PRESSURE).

    Missing entries (or a missing [UNITS]) are SI. Angles must be radians: the Magic Formula
    coefficients take slip angles in rad.

    **Arguments:** `tir` a `TirFile`.

    **Returns:** dict quantity → factor to SI.

    **Raises** ValueError naming the file, [UNITS], the entry and its value for a unit that
    cannot be converted.
    """
    out = {}
    for quantity, table in _UNITS.items():
        name = tir.get("UNITS", quantity)
        if name is None:
            out[quantity] = 1.0
            continue
        factor = table.get(str(name).strip().lower())
        if factor is None:
            hint = (" (only radians are supported: the coefficients take α in rad)"
                    if quantity == "ANGLE" else f" (known: {', '.join(sorted(table))})")
            raise ValueError(f"{tir.path}: [UNITS] {quantity} = {name!r} cannot be converted to "
                             f"SI{hint}")
        out[quantity] = factor
    return out
