"""The resolved model of an atlas as file attributes: every number of the vehicle and its tires,
with its unit (numpy only; it reads the equinox modules' dataclass fields, never imports JAX).

`model_attributes(model)` gives the root attributes `vehicle`, `tire_front` and `tire_rear` that
`pendjax.atlas.store.AtlasWriter.create` writes: each a JSON object

    {"class": "pendjax.params.Vehicle",
     "parameters": {"m": {"value": 2000.0, "units": "kg"}, ...}}

with every dataclass field of the module (a nested module, e.g. a Magic Formula's `load`, is a
nested object of the same form; an unset optional field is `null`). `UNITS` is the one table of
the units, read from the classes' docstrings; `parameters(text)` reads such an attribute back.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np

PARTS = {"vehicle": "vehicle", "tire_front": "front", "tire_rear": "rear"}
"""Root attribute → the `RearSlipModel` field it records."""

UNITS = {
    "Vehicle": {"m": "kg", "Iz": "kg m2", "lf": "m", "lr": "m", "h": "m", "T": "m", "Rw": "m",
                "Iw": "kg m2"},
    "HybridLuGre": {"sigma0x": "1/m", "sigma0y": "1/m", "sigma2x": "s/m", "sigma2y": "s/m",
                    "mu_s": "1", "mu_c": "1", "v_s": "m/s", "L": "m", "W": "m", "Fn0": "N",
                    "stribeck_exponent": "1", "patch_exponent": "1", "mu_load": "1"},
    "MagicFormula": {"B": "1/rad", "C": "1", "E": "1", "mu": "1", "Bx": "1", "Cx": "1", "Ex": "1",
                     "load": "1", "gx": "1", "gy": "1", "scaling": "1", "mf_slips": "1"},
    "MFScaling": dict.fromkeys(("LFZO", "LCX", "LMUX", "LEX", "LKX", "LHX", "LVX", "LCY", "LMUY",
                                "LEY", "LKY", "LHY", "LVY", "LXAL", "LYKA", "LVYKA"), "1"),
    "MF52Load": {"Fz0": "N", "mu_dfz": "1", "E_dfz": "1", "E_sgn": "1", "Ky2": "1", "Ky4": "1",
                 "SHy": "rad", "SHy_dfz": "rad", "SVy": "1", "SVy_dfz": "1",
                 "mux": "1", "mux_dfz": "1", "Ex_dfz": "1", "Ex_dfz2": "1", "Ex_sgn": "1",
                 "Kx_dfz": "1", "Kx_exp": "1", "SHx": "1", "SHx_dfz": "1", "SVx": "1",
                 "SVx_dfz": "1"},
    "MFCombinedX": {"B1": "1/rad", "C": "1", "B2": "1", "E": "1", "E_dfz": "1", "SH": "rad"},
    "MFCombinedY": {"B1": "1", "C": "1", "B2": "1/rad", "B3": "rad", "E": "1", "E_dfz": "1",
                    "SH": "1", "SH_dfz": "1", "V1": "1", "V2": "1", "V4": "1", "V5": "1",
                    "V6": "1"},
    "Fiala": {"C_alpha": "N/rad", "mu": "1", "C_s": "N", "Fz0": "N"},
    "Linear": {"C_alpha": "N/rad", "C_s": "N", "Fz0": "N"},
}
"""Class name → field → CF unit ("1": dimensionless; a slip ratio is dimensionless, an angle in
rad). A field of a nested module (`MagicFormula.load`) is listed as "1" and described by the
nested object."""


def describe(module) -> dict:
    """The JSON-ready record of one parameter module: class and each field's value and unit.

    Raises `KeyError` for a class or field without a unit in `UNITS` (so a new parameter cannot
    be stored without one).
    """
    cls = type(module)
    units = UNITS[cls.__name__]
    out = {}
    for field in dataclasses.fields(module):
        value = getattr(module, field.name)
        if dataclasses.is_dataclass(value):
            out[field.name] = {"value": describe(value), "units": units[field.name]}
        else:
            out[field.name] = {"value": None if value is None else np.asarray(value).tolist(),
                               "units": units[field.name]}
    return {"class": f"{cls.__module__}.{cls.__name__}", "parameters": out}


def model_attributes(model) -> dict[str, str]:
    """The root attributes recording a `RearSlipModel`'s vehicle and tires (JSON text each)."""
    return {attr: json.dumps(describe(getattr(model, part)), sort_keys=True)
            for attr, part in PARTS.items()}


def parameters(record) -> dict:
    """Field → value of one such attribute (its JSON text, or the parsed object); a nested module
    gives a nested dict of the same form."""
    record = json.loads(record) if isinstance(record, str) else record
    return {k: parameters(v["value"]) if isinstance(v["value"], dict) else v["value"]
            for k, v in record["parameters"].items()}
