"""TeimOrbit tire property files (.tir, MF-Tyre 5.2 / 6.1 / 6.2) and their Magic Formula.

`read_tir` parses a file into sections of KEY = VALUE pairs (numbers or quoted strings) without
interpreting them; `magic_formula_from_tir` maps the pure-slip coefficients at zero camber to a
`MagicFormula` with an `MF52Load` (load dependence). Values are SI after the [UNITS] conversion.
"""

from __future__ import annotations

import dataclasses
import math as _m
import os
import re
import warnings

import equinox as eqx
import jax
import jax.numpy as jnp

from .._validate import check

# -- load dependence of the Magic Formula coefficients ---------------------------------------------


def _stiffness_shape(x, p4):
    """sin(p4·atan x)/x (value p4 at x = 0): K_y(F_z)/F_z up to a constant, x = F_z/(PKY2 F_z0)."""
    nz = x != 0
    xs = jnp.where(nz, x, 1.0)
    return jnp.where(nz, jnp.sin(p4 * jnp.arctan(xs)) / xs, p4)


class MF52Load(eqx.Module):
    """Load dependence (and the sign asymmetry of E) of the Magic Formula, MF 5.2 pure slip.

    Used as `MagicFormula(..., load=MF52Load(...))`; the MagicFormula's `B`, `E`, `mu` (lateral) and
    `Bx`, `Ex` (longitudinal) are then the values at the nominal load `Fz0`. With
    dfz = (F_z − F_z0)/F_z0 (Pacejka, *Tire and Vehicle Dynamics*, 2002, §4.3.2, eqs. 4.E1–4.E30):

        mu_y(F_z) = mu + mu_dfz·dfz                              (PDY1, PDY2)
        E_y(F_z)  = (E + E_dfz·dfz)·(1 − E_sgn·sgn α)             (PEY1, PEY2, PEY3)
        K_y(F_z)  ∝ sin(Ky4·atan(F_z/(Ky2·F_z0)))                 (PKY2, PKY4; PKY4 = 2 in MF 5.2)
        B_y(F_z)  = K_y/(C·mu_y·F_z)
        mu_x(F_z) = mux + mux_dfz·dfz                            (PDX1, PDX2)
        E_x(F_z)  = (Ex + Ex_dfz·dfz + Ex_dfz2·dfz²)(1 − Ex_sgn·sgn s)   (PEX1..PEX4)
        K_x(F_z)  ∝ F_z (1 + Kx_dfz·dfz)·exp(Kx_exp·dfz)          (PKX2/PKX1, PKX3)
        B_x(F_z)  = K_x/(C_x·mu_x·F_z)

    **Arguments:** `Fz0` nominal load, N (> 0); the others as above (defaults: no dependence;
    `Ky2 = None` keeps B_y fixed; `mux = None` takes the MagicFormula's `mu`).
    """

    Fz0: jax.Array | float
    mu_dfz: jax.Array | float = 0.0
    E_dfz: jax.Array | float = 0.0
    E_sgn: jax.Array | float = 0.0
    Ky2: jax.Array | float | None = None
    Ky4: jax.Array | float = 2.0
    mux: jax.Array | float | None = None
    mux_dfz: jax.Array | float = 0.0
    Ex_dfz: jax.Array | float = 0.0
    Ex_dfz2: jax.Array | float = 0.0
    Ex_sgn: jax.Array | float = 0.0
    Kx_dfz: jax.Array | float = 0.0
    Kx_exp: jax.Array | float = 0.0

    def __check_init__(self):
        check("MF52Load", "Fz0", self.Fz0, lambda a: a > 0, "> 0 N")
        if self.Ky2 is not None:
            check("MF52Load", "Ky2", self.Ky2, lambda a: a != 0, "!= 0")
        if self.mux is not None:
            check("MF52Load", "mux", self.mux, lambda a: a > 0, "> 0")

    def _dfz(self, Fz):
        return (Fz - self.Fz0) / self.Fz0

    def lateral(self, mf, alpha, Fz):
        """(B_y, C_y, E_y, mu_y) of MagicFormula `mf` at load `Fz` and slip angle `alpha`."""
        dfz = self._dfz(Fz)
        mu = mf.mu + self.mu_dfz * dfz
        E = (mf.E + self.E_dfz * dfz) * (1.0 - self.E_sgn * jnp.sign(alpha))
        B = mf.B
        if self.Ky2 is not None:  # B_y ∝ K_y/(mu_y F_z), relative to its value at F_z0
            shape = _stiffness_shape(Fz / (self.Ky2 * self.Fz0), self.Ky4)
            B = B * shape / _stiffness_shape(1.0 / self.Ky2, self.Ky4) * mf.mu / mu
        return B, mf.C, E, mu

    def longitudinal(self, mf, slip, Fz):
        """(B_x, C_x, E_x, mu_x) of MagicFormula `mf` at load `Fz` and slip ratio `slip`."""
        Bx, Cx, Ex = mf._long()
        dfz = self._dfz(Fz)
        mux0 = mf.mu if self.mux is None else self.mux
        mux = mux0 + self.mux_dfz * dfz
        Ex = (Ex + self.Ex_dfz * dfz + self.Ex_dfz2 * dfz * dfz) * (
            1.0 - self.Ex_sgn * jnp.sign(slip))
        Bx = Bx * (1.0 + self.Kx_dfz * dfz) * jnp.exp(self.Kx_exp * dfz) * mux0 / mux
        return Bx, Cx, Ex, mux


# -- the file format -------------------------------------------------------------------------------

_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
_SECTION = re.compile(r"\[\s*([A-Za-z_][A-Za-z0-9_]*)\s*\]\Z")
_NUMBER = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eEdD][+-]?\d+)?\Z")


@dataclasses.dataclass(frozen=True)
class TirFile:
    """A parsed .tir file: `sections[SECTION][KEY]` is a float or a str (quotes removed); keys and
    section names are upper case. `tables[SECTION]` holds the raw rows of tabular blocks (after a
    `{header}` line, e.g. [SHAPE]) and of `(SUBBLOCK)` lists. No unit conversion is applied here."""

    path: str
    sections: dict
    tables: dict

    def get(self, section: str, key: str, default=None):
        return self.sections.get(section.upper(), {}).get(key.upper(), default)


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
    text = text.strip()
    if len(text) >= 2 and text[0] == text[-1] and text[0] in "'\"":
        return text[1:-1]
    if _NUMBER.match(text):
        return float(text.replace("d", "e").replace("D", "e"))
    raise ValueError(f"{where}: malformed value {text!r} (expected a number or a quoted string)")


def read_tir(path) -> TirFile:
    """Parse a TeimOrbit (.tir) tire property file.

    Accepted layout: `[SECTION]` headers; `KEY = VALUE` lines where VALUE is a number (Fortran
    `D` exponents allowed) or a quoted string; comments from `$` or `!` (outside quotes) to the end
    of the line; blank lines; LF or CRLF endings; in a section, a `{...}` header line or a `(NAME)`
    line starts a block of table rows. Raises ValueError naming the file and line for anything else:
    a line that fits none of these (malformed line), a key outside any section, a repeated key.
    """
    path = os.fspath(path)
    with open(path, "rb") as fh:
        raw = fh.read()
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")
    sections: dict = {}
    tables: dict = {}
    current, in_table = None, False
    for lineno, line in enumerate(text.splitlines(), start=1):
        where = f"{path}:{lineno}"
        body = _strip_comment(line).strip()
        if not body:
            continue
        head = _SECTION.match(body)
        if head:
            current, in_table = head.group(1).upper(), False
            if current in sections:
                raise ValueError(f"{where}: section [{current}] appears twice")
            sections[current] = {}
            continue
        if body.startswith("[") or body.endswith("]"):
            raise ValueError(f"{where}: malformed section header {line.strip()!r}")
        if current is None:
            raise ValueError(f"{where}: {line.strip()!r} is outside any [SECTION]")
        if (body.startswith("{") and body.endswith("}")) or (
                body.startswith("(") and body.endswith(")")):
            in_table = True
            tables.setdefault(current, []).append(body)
            continue
        if "=" in body and not in_table:
            key, _, val = body.partition("=")
            key = key.strip().upper()
            if not _NAME.match(key):
                raise ValueError(f"{where}: malformed line {line.strip()!r} (bad key {key!r})")
            if key in sections[current]:
                raise ValueError(f"{where}: {key} given twice in [{current}]")
            sections[current][key] = _value(val, f"{where}: {key}")
            continue
        if in_table:
            tables[current].append(body)
            continue
        raise ValueError(f"{where}: malformed line {line.strip()!r} (expected KEY = VALUE, "
                         f"[SECTION] or a table row after a {{header}})")
    return TirFile(path, sections, tables)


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
    coefficients take slip angles in rad. An unknown unit raises ValueError naming it.
    """
    given = tir.sections.get("UNITS", {})
    out = {}
    for quantity, table in _UNITS.items():
        name = given.get(quantity, None)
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


# -- the mapping to MagicFormula -------------------------------------------------------------------

MF_VERSIONS = {6: "5.2", 21: "5.2", 61: "6.1", 62: "6.2"}
"""FITTYP values read, and the MF-Tyre version each denotes."""

_SCALING = ("LFZO", "LCX", "LMUX", "LEX", "LKX", "LCY", "LMUY", "LEY", "LKY")
_IGNORED_SHIFTS = ("PHX1", "PHX2", "PVX1", "PVX2", "PHY1", "PHY2", "PVY1", "PVY2")


def _required(tir: TirFile, section: str, key: str) -> float:
    value = tir.get(section, key)
    if value is None:
        raise ValueError(f"{tir.path}: required coefficient {key} missing from [{section}]")
    if isinstance(value, str):
        raise ValueError(f"{tir.path}: [{section}] {key} must be a number, got {value!r}")
    return value


def _optional(tir: TirFile, section: str, key: str, default: float) -> float:
    value = tir.get(section, key, default)
    if isinstance(value, str):
        raise ValueError(f"{tir.path}: [{section}] {key} must be a number, got {value!r}")
    return value


def magic_formula_from_tir(source):
    """A `MagicFormula` (with `MF52Load`) from a .tir file path or a `TirFile`.

    **Read:** [MODEL] FITTYP (6 or 21: MF 5.2; 61: MF 6.1; 62: MF 6.2; anything else raises);
    [VERTICAL] FNOMIN (converted by [UNITS] FORCE); [LONGITUDINAL_COEFFICIENTS] PCX1, PDX1, PDX2,
    PEX1–PEX4, PKX1–PKX3; [LATERAL_COEFFICIENTS] PCY1, PDY1, PDY2, PEY1–PEY3, PKY1, PKY2, PKY4
    (default 2, as in MF 5.2); [SCALING_COEFFICIENTS] LFZO, LCX, LMUX, LEX, LKX, LCY, LMUY, LEY,
    LKY (default 1). Required: FITTYP, FNOMIN, PCX1, PDX1, PEX1, PKX1, PCY1, PDY1, PEY1, PKY1, PKY2;
    the others default to 0.

    **Mapping:** the MF 5.2 pure-slip formulas at zero camber and nominal inflation pressure
    (identical to MF 6.1/6.2 there), F_z0 = LFZO·FNOMIN, dfz = (F_z − F_z0)/F_z0:
    C_y = PCY1·LCY, mu_y = (PDY1 + PDY2 dfz)·LMUY, E_y = (PEY1 + PEY2 dfz)(1 − PEY3 sgn α_y)·LEY,
    K_y = PKY1 F_z0 sin(PKY4 atan(F_z/(PKY2 F_z0)))·LKY, B_y = K_y/(C_y mu_y F_z); and
    C_x = PCX1·LCX, mu_x = (PDX1 + PDX2 dfz)·LMUX, E_x = (PEX1 + PEX2 dfz + PEX3 dfz²)
    (1 − PEX4 sgn κ)·LEX, K_x = F_z (PKX1 + PKX2 dfz) exp(PKX3 dfz)·LKX, B_x = K_x/(C_x mu_x F_z).
    Pendjax's slip ratio s is used as MF's κ (identical under braking; in traction MF's
    κ = s/(1 − s), so the two differ at second order in s). Sign convention: pendjax wants
    F_y > 0 for α > 0; a file with K_y < 0 (ISO/TYDEX W-axis, α_ISO = −α) is read with its slip
    angle mirrored, α_file = −α (so PEY3's asymmetry flips sign). Combined slip is pendjax's
    similarity method (`MagicFormula`), not the file's G-functions (RBX, RCX, ... are not read).

    **Not mapped:** horizontal and vertical shifts (PHX*, PVX*, PHY*, PVY*: a UserWarning lists
    the non-zero ones), camber terms, inflation pressure (PPX*, PPY*), speed (LONGVL), turn slip,
    moments, TYRESIDE, and the other scaling factors.

    **Raises** ValueError naming the file and the problem: unknown FITTYP, a unit that cannot be
    converted, a missing or non-numeric required coefficient, a malformed line (see `read_tir`),
    or coefficients that give no valid MagicFormula (PDX1·LMUX ≤ 0, PDY1·LMUY ≤ 0, PKX1 ≤ 0, ...).
    """
    from .magic import MagicFormula

    tir = source if isinstance(source, TirFile) else read_tir(source)
    fittyp = _required(tir, "MODEL", "FITTYP")
    if fittyp not in MF_VERSIONS:
        raise ValueError(f"{tir.path}: unknown FITTYP = {fittyp:g} (read: "
                         f"{', '.join(f'{k} (MF {v})' for k, v in MF_VERSIONS.items())})")
    units = unit_factors(tir)
    scale = {k: _optional(tir, "SCALING_COEFFICIENTS", k, 1.0) for k in _SCALING}
    Fz0 = _required(tir, "VERTICAL", "FNOMIN") * units["FORCE"] * scale["LFZO"]
    if not Fz0 > 0:
        raise ValueError(f"{tir.path}: FNOMIN·LFZO must be > 0 N, got {Fz0!r}")
    lon = lambda k, d=None: (_required(tir, "LONGITUDINAL_COEFFICIENTS", k) if d is None
                             else _optional(tir, "LONGITUDINAL_COEFFICIENTS", k, d))
    lat = lambda k, d=None: (_required(tir, "LATERAL_COEFFICIENTS", k) if d is None
                             else _optional(tir, "LATERAL_COEFFICIENTS", k, d))
    ignored = [f"{k} = {v:g}" for k in _IGNORED_SHIFTS
               for v in [tir.get("LONGITUDINAL_COEFFICIENTS" if k[2] == "X" else
                                 "LATERAL_COEFFICIENTS", k, 0.0)]
               if isinstance(v, float) and v != 0.0]
    if ignored:
        warnings.warn(f"{tir.path}: shifts not mapped to pendjax's MagicFormula (taken as 0): "
                      f"{', '.join(ignored)}", UserWarning, stacklevel=3)

    # lateral
    C = lat("PCY1") * scale["LCY"]
    mu = lat("PDY1") * scale["LMUY"]
    Ky2, Ky4 = lat("PKY2"), lat("PKY4", 2.0)
    Ky0 = lat("PKY1") * Fz0 * _m.sin(Ky4 * _m.atan(1.0 / Ky2)) * scale["LKY"] if Ky2 else 0.0
    if not (mu > 0 and C > 0 and Ky0 != 0):
        raise ValueError(f"{tir.path}: lateral coefficients give no valid Magic Formula "
                         f"(need PDY1·LMUY > 0, PCY1·LCY > 0, K_y(FNOMIN) != 0; got "
                         f"{mu:g}, {C:g}, {Ky0:g})")
    mirror = -1.0 if Ky0 < 0 else 1.0
    # longitudinal
    Cx = lon("PCX1") * scale["LCX"]
    mux = lon("PDX1") * scale["LMUX"]
    Kx1 = lon("PKX1")
    if not (mux > 0 and Cx > 0 and Kx1 * scale["LKX"] > 0):
        raise ValueError(f"{tir.path}: longitudinal coefficients give no valid Magic Formula "
                         f"(need PDX1·LMUX > 0, PCX1·LCX > 0, PKX1·LKX > 0; got "
                         f"{mux:g}, {Cx:g}, {Kx1 * scale['LKX']:g})")
    load = MF52Load(
        Fz0=Fz0,
        mu_dfz=lat("PDY2", 0.0) * scale["LMUY"],
        E_dfz=lat("PEY2", 0.0) * scale["LEY"],
        E_sgn=mirror * lat("PEY3", 0.0),
        Ky2=Ky2, Ky4=Ky4,
        mux=mux,
        mux_dfz=lon("PDX2", 0.0) * scale["LMUX"],
        Ex_dfz=lon("PEX2", 0.0) * scale["LEX"],
        Ex_dfz2=lon("PEX3", 0.0) * scale["LEX"],
        Ex_sgn=lon("PEX4", 0.0),
        Kx_dfz=lon("PKX2", 0.0) / Kx1,
        Kx_exp=lon("PKX3", 0.0),
    )
    return MagicFormula(
        B=mirror * Ky0 / (C * mu * Fz0), C=C, E=lat("PEY1") * scale["LEY"], mu=mu,
        Bx=Kx1 * scale["LKX"] / (Cx * mux), Cx=Cx, Ex=lon("PEX1") * scale["LEX"], load=load)
