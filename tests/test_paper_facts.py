"""docs/paper.md §10, the paper's facts table: every row has a verdict from the fixed list and names
checks that exist (a test function in the named file, or an assert of the named notebook tagged
`[fact N]`); plus the checks of facts no other test covers (Remark 1)."""

from __future__ import annotations

import pathlib
import re

import jax.numpy as jnp
import numpy as np
import pytest

import pendjax as pj

ROOT = pathlib.Path(__file__).resolve().parents[1]
VERDICTS = ("reproduced", "partly", "not reproduced", "not reproducible", "matched by calibration")
"""The verdicts a row may carry (docs/paper.md §10 says what each means)."""
TEST_REF = re.compile(r"`(tests/[\w/]+\.py)::(\w+)`")
NOTEBOOK_REF = re.compile(r"`(notebooks/\w+\.py)`")


def facts_rows() -> list[dict]:
    """The rows of §10's table: number, verdict cell, checks cell."""
    text = (ROOT / "docs" / "paper.md").read_text()
    section = text[text.index("## 10. Paper facts"):]
    rows = []
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if line.startswith("|") and cells[0].isdigit():
            rows.append({"n": int(cells[0]), "statement": cells[2], "verdict": cells[3],
                         "checks": cells[4]})
    return rows


def _notebook_tagged(path: pathlib.Path, n: int) -> bool:
    """Whether an assert line of the notebook carries the tag `[fact n]` in its comment."""
    tag = re.compile(rf"^\s*(assert\b|np\.testing\.assert_).*#.*\[fact {n}\]", re.M)
    return bool(tag.search(path.read_text()))


def test_every_row_has_a_verdict_and_names_checks_that_exist():
    rows = facts_rows()
    assert len(rows) >= 40 and [r["n"] for r in rows] == list(range(1, len(rows) + 1))
    problems = []
    for row in rows:
        n, verdict = row["n"], row["verdict"]
        if not any(verdict.startswith(f"**{v}**") for v in VERDICTS):
            problems.append(f"row {n}: verdict {verdict[:40]!r} is not one of {VERDICTS}")
        tests = TEST_REF.findall(row["checks"])
        notebooks = NOTEBOOK_REF.findall(row["checks"])
        if not tests and not notebooks and not verdict.startswith("**not reproducible**"):
            problems.append(f"row {n}: no check named (only a 'not reproducible' row may lack one)")
        for file, name in tests:
            path = ROOT / file
            if not path.is_file() or not re.search(rf"^def {name}\(", path.read_text(), re.M):
                problems.append(f"row {n}: {file}::{name} does not exist")
        for file in notebooks:
            path = ROOT / file
            if not path.is_file() or not _notebook_tagged(path, n):
                problems.append(f"row {n}: {file} has no assert tagged [fact {n}]")
    assert not problems, "\n".join(problems)


def test_the_check_finder_rejects_a_missing_test_and_an_untagged_notebook():
    """The check above can fail: a made-up test name and a notebook without the tag are found."""
    assert not re.search(r"^def test_no_such_thing\(", (ROOT / "tests" / "test_brakes.py")
                         .read_text(), re.M)
    assert not _notebook_tagged(ROOT / "notebooks" / "05_pendulum_turn.py", 999)
    assert TEST_REF.findall("`tests/test_x.py::test_y`") == [("tests/test_x.py", "test_y")]


def test_remark_1_with_iz_equal_m_lf_lr_the_front_force_leaves_beta_r_dot_alone():
    """Remark 1: with I_z = m l_f l_r the front lateral force has no direct influence on β̇_r
    (it cancels between v̇_y and l_r ṙ), while it drives ṙ. Two cars differing only in the front
    tire give the same β̇_r and different ṙ; with another I_z they give different β̇_r."""
    m, lf, lr = 2000.0, 1.3, 1.5
    rear = pj.tires.MagicFormula(B=10.0, C=1.9, E=0.97, mu=1.0)
    fronts = (pj.tires.MagicFormula(B=10.0, C=1.9, E=0.97, mu=1.0),
              pj.tires.MagicFormula(B=7.0, C=1.6, E=0.5, mu=0.8))
    x = jnp.array([0.05, 0.3])
    cond = pj.Condition(delta=0.04, vx=20.0, slip_f=-0.05, slip_r=0.02)

    def rhs(Iz):
        return [np.asarray(pj.RearSlipModel(pj.Vehicle(m=m, Iz=Iz, lf=lf, lr=lr), f, rear)
                           .rhs(x, cond)) for f in fronts]

    a, b = rhs(m * lf * lr)
    assert a[0] == pytest.approx(b[0], abs=1e-12)  # β̇_r: the front force cancels
    assert abs(a[1] - b[1]) > 0.1  # ṙ: it does not
    c, d = rhs(1.3 * m * lf * lr)
    assert abs(c[0] - d[0]) > 0.01
