"""A CSV file of queries (a log: one state and condition per row, any other columns kept), as
`pendjax atlas query --csv` reads it (numpy only)."""

from __future__ import annotations

import csv
import math
import pathlib

import numpy as np


class SamplesError(ValueError):
    """A CSV file of queries that cannot be read: the message names the file, line and column."""


def read_samples(path: pathlib.Path, names: tuple[str, ...], reserved=frozenset()):
    """(header, rows, query column → float64 values) of a CSV file of queries.

    The header names each column once (a UTF-8 byte-order mark, as spreadsheet programs write,
    and blanks around names are dropped), beta_r and r among them; columns named in `names`
    are read, the others (a time, a note) are kept as text, but none may take a
    name in `reserved` (the output's). Every row has one cell per column; a query cell is a
    finite number, or empty or "nan" (a missing value: the query is labelled INVALID); blank
    lines are skipped. Raises `SamplesError` naming the file, the line and the column otherwise.
    """
    try:
        f = open(path, newline="", encoding="utf-8-sig")
    except OSError as err:
        raise SamplesError(f"--csv {path}: cannot read it: {err.strerror or err}") from None
    with f:
        reader = csv.reader(f)
        try:
            lines = [(reader.line_num, row) for row in reader if row]
        except UnicodeDecodeError as err:
            raise SamplesError(f"{path}: not UTF-8 text ({err}); save it as UTF-8 CSV") from None
        except csv.Error as err:
            raise SamplesError(f"{path} line {reader.line_num}: not CSV ({err})") from None
    if not lines:
        raise SamplesError(f"{path}: empty; the first line names the columns ({', '.join(names)})")
    (_, header), rows = lines[0], lines[1:]
    header = [c.strip() for c in header]
    for k, c in enumerate(header):
        if c in header[:k]:
            raise SamplesError(f"{path} line 1: column {c!r} appears twice")
        if c in reserved:
            raise SamplesError(f"{path} line 1: column {c!r} is a name the output adds; rename it")
    missing = [c for c in ("beta_r", "r") if c not in header]
    if missing:
        raise SamplesError(f"{path} line 1: no column {missing[0]!r}; beta_r and r are required")
    read = {k: c for k, c in enumerate(header) if c in names}
    values = {c: np.full(len(rows), np.nan) for c in read.values()}
    for i, (number, row) in enumerate(rows):
        if len(row) != len(header):
            where = (f"column {header[len(row)]} has no value" if len(row) < len(header) else
                     f"field {len(header) + 1} has no column")
            raise SamplesError(f"{path} line {number}: {len(row)} field(s), the header has "
                           f"{len(header)} ({', '.join(header)}): {where}")
        for k, c in read.items():
            text = row[k].strip()
            try:
                x = float(text) if text else math.nan
            except ValueError:
                raise SamplesError(f"{path} line {number}, column {c}: {row[k]!r} is not a "
                               "number") from None
            if math.isinf(x):
                raise SamplesError(f"{path} line {number}, column {c}: {row[k]!r} is not a "
                               "finite number")
            values[c][i] = x
    return header, [row for _, row in rows], values
