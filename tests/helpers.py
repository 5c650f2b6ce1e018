"""Shared test fixtures: the reference vehicle A of ../shared/data and small utilities."""

from __future__ import annotations

import json
import pathlib

import pendjax as pj

SHARED = pathlib.Path(__file__).resolve().parents[2] / "shared"
REFERENCE_A = SHARED / "data" / "reference_vehicle_A.json"


def reference_a():
    """The reference JSON (independent numpy/scipy implementation of spec/model.md §3)."""
    return json.loads(REFERENCE_A.read_text())


def model_a() -> pj.RearSlipModel:
    """Reference vehicle A: Magic Formula (pure lateral slip) on both axles."""
    ref = reference_a()
    t = ref["tire"]
    tire = pj.tires.MagicFormula(B=t["B"], C=t["C"], E=t["E"], mu=t["mu"])
    return pj.RearSlipModel(vehicle=pj.Vehicle(**ref["vehicle"]), front=tire, rear=tire)
