"""From a parsed .tir file to the parameters of pendjax's `MagicFormula` (MF 5.x / 6.x pure and
combined slip at zero camber), with every check and every sign convention in one place.

`magic_formula_parameters` returns plain numbers; `pendjax.tires.magic` builds the pytree from them
(`MagicFormula.from_tir`), so this module imports only the parser and the physical bounds.

**Read** (defaults in parentheses; a key written with no value counts as absent):
- [MODEL] FITTYP (5: MF-Tyre 5.0/5.1, 6 or 21: MF 5.2, 61: MF 6.1, 62: MF 6.2; anything else
  raises) or, without FITTYP, PROPERTY_FILE_FORMAT ('PAC2002', 'MF_05', 'MF-TYRE 5.x', 'MF61',
  'MF62', ...) or, without either, the P-coefficients present (read as MF 5.2, with a warning);
  TYRESIDE; USE_MODE (< 0: mirrored characteristics, as in Adams); FE_METHOD ('YES': the file asks
  for a friction-ellipse combination, so pendjax's similarity method is used).
- [UNITS] FORCE (FNOMIN is converted; angles must be radians); [VERTICAL] FNOMIN.
- [SCALING_COEFFICIENTS] LFZO, LCX, LMUX, LEX, LKX, LHX, LVX, LCY, LMUY, LEY, LKY, LHY, LVY,
  LXAL, LYKA, LVYKA (1).
- [LONGITUDINAL_COEFFICIENTS] PCX1, PDX1, PKX1 (required), PDX2, PEX1–PEX4, PKX2, PKX3, PHX1,
  PHX2, PVX1, PVX2, RBX1, RBX2, RCX1, REX1, REX2, RHX1 (0).
- [LATERAL_COEFFICIENTS] PCY1, PDY1, PKY1, PKY2 (required), PKY4 (2, its MF 5.2 value), PDY2,
  PEY1–PEY3, PHY1, PHY2, PVY1, PVY2, RBY1–RBY3, RCY1, REY1, REY2, RHY1, RHY2, RVY1, RVY2,
  RVY4–RVY6 (0).

**Equations** (Pacejka, *Tire and Vehicle Dynamics*, 2nd/3rd ed., §4.3.2, eqs. 4.E1–4.E67 at zero
camber, nominal inflation pressure, no turn slip; identical in MF 5.2, 6.1 and 6.2 there), with
F'_z0 = LFZO·FNOMIN and dfz = (F_z − F'_z0)/F'_z0:

    F_x0 = D_x sin(C_x atan(B_x κ_x − E_x (B_x κ_x − atan(B_x κ_x)))) + S_Vx,   κ_x = κ + S_Hx
    C_x = PCX1 LCX,  D_x = (PDX1 + PDX2 dfz) LMUX F_z,  K_x = F_z (PKX1 + PKX2 dfz) e^{PKX3 dfz} LKX
    E_x = (PEX1 + PEX2 dfz + PEX3 dfz²)(1 − PEX4 sgn κ_x) LEX,  B_x = K_x/(C_x D_x)
    S_Hx = (PHX1 + PHX2 dfz) LHX,  S_Vx = F_z (PVX1 + PVX2 dfz) LVX LMUX
    F_y0 = D_y sin(C_y atan(B_y α_y − E_y (B_y α_y − atan(B_y α_y)))) + S_Vy,   α_y = α* + S_Hy
    C_y = PCY1 LCY,  D_y = (PDY1 + PDY2 dfz) LMUY F_z,
    K_y = PKY1 F'_z0 sin(PKY4 atan(F_z/(PKY2 F'_z0))) LKY
    E_y = (PEY1 + PEY2 dfz)(1 − PEY3 sgn α_y) LEY,  B_y = K_y/(C_y D_y)
    S_Hy = (PHY1 + PHY2 dfz) LHY,  S_Vy = F_z (PVY1 + PVY2 dfz) LVY LMUY
    F_x = G_xα F_x0,  G_xα = cos(C_xα atan(B_xα α_S − E_xα(B_xα α_S − atan(B_xα α_S))))
                             / (the same at α_S = S_Hxα)
    B_xα = RBX1 cos(atan(RBX2 κ)) LXAL, C_xα = RCX1, E_xα = REX1 + REX2 dfz,
    α_S = α* + S_Hxα, S_Hxα = RHX1
    F_y = G_yκ F_y0 + S_Vyκ,  G_yκ = cos(C_yκ atan(B_yκ κ_S − E_yκ(B_yκ κ_S − atan(B_yκ κ_S))))
                                    / (the same at κ_S = S_Hyκ)
    B_yκ = RBY1 cos(atan(RBY2 (α* − RBY3))) LYKA, C_yκ = RCY1, E_yκ = REY1 + REY2 dfz,
    κ_S = κ + S_Hyκ, S_Hyκ = RHY1 + RHY2 dfz,
    S_Vyκ = μ_y F_z (RVY1 + RVY2 dfz) cos(atan(RVY4 α*)) sin(RVY5 atan(RVY6 κ)) LVYKA

with α* = tan α and κ MF's practical slip (see `MagicFormula`: κ = s/(1 − s) in traction, s under
braking), and every curvature factor E clipped to ≤ 1 (Pacejka's bound). FITTYP 5 (MF-Tyre
5.0/5.1) is read with these MF 5.2 equations, whose coefficients it shares. LMUY and LMUX enter
the shifts as given (MF 6.x's digressive λ'_μ = 10λ/(1 + 9λ) is not applied; the same at λ = 1).
A set of weighting
functions counts as given when its RB·1 and RC·1 are both non-zero; otherwise (and with
FE_METHOD = 'YES') that force component uses pendjax's similarity method (`MagicFormula`).

**Signs.** pendjax wants F_y > 0 for α > 0. The files are ISO/TYDEX (W-axis: α > 0 when the wheel
moves towards +y, which gives F_y < 0, so K_y < 0): a file with K_y(F'_z0) < 0 is read with its
slip angle mirrored, α_file = −α, and one with K_y > 0 (Pacejka's adapted-SAE signs) as it is. The
sign of D_y (PDY1 < 0 in some MF-Tyre 5.0 files) does not change the curve (B_y = K_y/(C_y D_y)
flips with it), so μ_y is taken as |PDY1 + PDY2 dfz| LMUY and the terms scaled by μ_y (S_Vyκ) keep
the file's sign. Likewise for D_x; K_x must be > 0 (F_x > 0 in traction).

**Sides** (`side`): None keeps the tire as the file describes it (mirrored when USE_MODE < 0;
made symmetric when TYRESIDE = 'SYMMETRIC'); 'left' / 'right' mirror it (F_y(α) → −F_y(−α),
F_x(α) → F_x(−α)) when the file's TYRESIDE is the other side; 'symmetric' drops the terms that
make it differ from its mirror image (S_Hy, S_Vy, PEY3, RBY3, RHX1, RVY1, RVY2), as Adams does
for TYRESIDE = 'SYMMETRIC'.

**Repeats.** A section or key written more than once (`TirFile.repeats`) is refused (ValueError
naming it and the lines of every copy) when it is read for the tire, since the copies may
disagree; otherwise a UserWarning names it and its lines, and the file is read (Project Chrono's
FED tires write [DEFLECTION_LOAD_CURVE], a vertical table not read here, twice).

**Not read:** camber (γ = 0: PDX3, PDY3, PEY4, PKY3, PHY3, PVY3, PVY4, RBX3, RBY4, RVY3, ...),
inflation pressure (PPX*, PPY*: evaluated at NOMPRES, a warning when INFLPRES differs), turn slip,
the moments (Mx, My, Mz), speed effects (LMUV, LONGVL), the transient and relaxation behaviour
(PTX*, PTY*), the low-speed and limit handling (VXLOW, the *_RANGE sections), the ε terms of the
denominators, the vertical and structural model (its load is an input), and the other scaling
factors.
"""

from __future__ import annotations

import math as _m
import re
import warnings

from .._validate import PHYSICAL_BOUNDS
from .tir import TirFile, unit_factors

_LOAD, _FRICTION = PHYSICAL_BOUNDS["load"], PHYSICAL_BOUNDS["friction"]

MF_VERSIONS = {5: "5.0", 6: "5.2", 21: "5.2", 61: "6.1", 62: "6.2"}
"""FITTYP values read, and the MF-Tyre version each denotes (21: MF-Swift 1.x, based on 5.2)."""

_FORMATS = (
    (r"PAC2002", "5.2"),
    (r"MF[-_ ]?TYRE[-_ ]*5|MF[-_ ]?0?5\b", "5.x"),
    (r"MF[-_ ]?TYRE[-_ ]*6\.?1|MF[-_ ]?61\b", "6.1"),
    (r"MF[-_ ]?TYRE[-_ ]*6\.?2|MF[-_ ]?62\b", "6.2"),
)
"""PROPERTY_FILE_FORMAT patterns read when FITTYP is absent, and the version each denotes."""

_LON, _LAT, _SCALE = "LONGITUDINAL_COEFFICIENTS", "LATERAL_COEFFICIENTS", "SCALING_COEFFICIENTS"


class _ReadLog:
    """A `TirFile` seen through `get` (as `TirFile.get`), recording in `read` each (SECTION, KEY)
    looked up, found or not."""

    def __init__(self, tir: TirFile):
        self.tir, self.path, self.read = tir, tir.path, set()

    def get(self, section: str, key: str, default=None):
        self.read.add((section.upper(), key.upper()))
        return self.tir.get(section, key, default)


def _lines(lines) -> str:
    return ", ".join(map(str, lines[:-1])) + f" and {lines[-1]}"


def _check_repeats(tir: TirFile, read: set) -> None:
    """Refuse a repeated section or key among those `read`; warn about the other repeats."""
    sections_read = {section for section, _ in read}
    unread = []
    for what, lines in sorted(tir.repeats.items(), key=lambda item: item[1][1]):
        if isinstance(what, tuple):
            name, used = f"[{what[0]}] {what[1]}", what in read
        else:
            name, used = f"[{what}]", what in sections_read
        times = "twice" if len(lines) == 2 else f"{len(lines)} times"
        place = f"{tir.path}: {name} is written {times} (lines {_lines(lines)})"
        if used:
            raise ValueError(f"{place}; the Magic Formula reads it and the copies may differ: keep "
                             "one")
        unread.append(place)
    for place in unread:
        warnings.warn(f"{place}; pendjax does not read it, so only the first copy is kept",
                      UserWarning, stacklevel=4)


class _Reader:
    """Numbers of one file, each fetched with the file, section and key named in any error."""

    def __init__(self, tir: _ReadLog):
        self.tir = tir

    def where(self, section, key, value):
        return f"{self.tir.path}: [{section}] {key} = {value!r}"

    def number(self, section, key, default=None):
        """The finite float at `section`/`key`; `default` when absent (None: required)."""
        value = self.tir.get(section, key)
        if value is None:
            if default is None:
                raise ValueError(f"{self.tir.path}: [{section}] {key} is missing (a required "
                                 "Magic Formula coefficient)")
            return default
        if isinstance(value, str):
            raise ValueError(f"{self.where(section, key, value)}: must be a number")
        if not _m.isfinite(value):
            raise ValueError(f"{self.where(section, key, value)}: must be a finite number")
        return value

    def scale(self, key):
        return self.number(_SCALE, key, 1.0)

    def require(self, ok, section, key, reason, scale_key=None):
        """Raise naming `section`/`key` (and its scaling factor, if not 1) unless `ok`."""
        if ok:
            return
        value = self.tir.get(section, key)
        extra = ""
        if scale_key is not None and self.scale(scale_key) != 1.0:
            extra = f" (with [{_SCALE}] {scale_key} = {self.scale(scale_key)!r})"
        raise ValueError(f"{self.where(section, key, value)}{extra}: {reason}")


def mf_version(tir: TirFile) -> str:
    """The MF-Tyre version of a parsed file ('5.0', '5.2', '5.x', '6.1', '6.2').

    **Arguments:** `tir` a `TirFile`.

    **Returns:** the version, from [MODEL] FITTYP, else PROPERTY_FILE_FORMAT, else '5.2' when the
    MF 5.x P-coefficients are present (with a UserWarning).

    **Raises** ValueError naming the file, [MODEL], the key and its value for a FITTYP or
    PROPERTY_FILE_FORMAT that is not a Magic Formula 5.x/6.x car tire, or a file with neither
    and no P-coefficients.
    """
    fittyp = tir.get("MODEL", "FITTYP")
    if fittyp is not None:
        if isinstance(fittyp, float) and fittyp in MF_VERSIONS:
            return MF_VERSIONS[int(fittyp)]
        known = ", ".join(f"{k} (MF {v})" for k, v in MF_VERSIONS.items())
        raise ValueError(f"{tir.path}: [MODEL] FITTYP = {fittyp!r}: not a Magic Formula version "
                         f"read here (read: {known})")
    fmt = tir.get("MODEL", "PROPERTY_FILE_FORMAT")
    if fmt is not None:
        text = str(fmt).strip().upper()
        for pattern, version in _FORMATS:
            if re.search(pattern, text):
                return version
        if not re.fullmatch(r"MF[-_ ]?(TYRE|SWIFT)", text):
            raise ValueError(f"{tir.path}: [MODEL] PROPERTY_FILE_FORMAT = {fmt!r}: not a Magic "
                             "Formula 5.x/6.x tire (read: 'PAC2002', 'MF_05', 'MF-TYRE 5.x', "
                             "'MF61', 'MF62', or any with FITTYP)")
    if tir.get(_LAT, "PCY1") is None:
        raise ValueError(f"{tir.path}: no [MODEL] FITTYP or PROPERTY_FILE_FORMAT naming the "
                         f"Magic Formula version, and no [{_LAT}] PCY1: not an MF 5.x/6.x file")
    warnings.warn(f"{tir.path}: no [MODEL] FITTYP names the Magic Formula version; read as "
                  "MF 5.2 from its P-coefficients", UserWarning, stacklevel=5)
    return "5.2"


def _side_transform(tir: _ReadLog, side) -> str | None:
    """None, 'mirror' or 'symmetric': what turns the file's tire into the one mounted on `side`."""
    if side is not None and (not isinstance(side, str)
                             or side.lower() not in ("left", "right", "symmetric")):
        raise ValueError(f"side must be None, 'left', 'right' or 'symmetric', got {side!r}")
    raw = tir.get("MODEL", "TYRESIDE")
    file_side = str(raw).strip().upper() if raw is not None else None
    use_mode = tir.get("MODEL", "USE_MODE")
    mirrored = isinstance(use_mode, float) and use_mode < 0
    if file_side == "SYMMETRIC" or (side is not None and side.lower() == "symmetric"):
        return "symmetric"
    if side is not None and file_side != side.upper():
        if file_side not in ("LEFT", "RIGHT"):
            raise ValueError(f"{tir.path}: [MODEL] TYRESIDE = {raw!r}: cannot tell whether the "
                             f"tire must be mirrored for side={side!r} (need 'LEFT', 'RIGHT' or "
                             "'SYMMETRIC')")
        mirrored = not mirrored
    return "mirror" if mirrored else None


def _weighting_given(r: _Reader, section, b_key, c_key) -> bool:
    return r.number(section, b_key, 0.0) != 0.0 and r.number(section, c_key, 0.0) != 0.0


def magic_formula_parameters(tir: TirFile, side=None) -> dict:
    """The `MagicFormula` parameters of a parsed .tir file, in pendjax's sign convention.

    **Arguments:**
    - `tir`: a `TirFile` (`read_tir`).
    - `side`: None, 'left', 'right' or 'symmetric' (see the module docstring).

    **Returns:** a dict with the `MagicFormula` keywords `B`, `C`, `E`, `mu`, `Bx`, `Cx`, `Ex`,
    `mf_slips` (True) and `load` (the `MF52Load` keywords), `gx` and `gy` (the `MFCombinedX` /
    `MFCombinedY` keywords, or None: similarity method), plus `transform`: None, 'mirror' or
    'symmetric', to apply to the tire built from the rest. All values are SI floats.

    **Raises** ValueError naming the file, the section, the key and its value for an unknown
    version, an unconvertible unit, a missing, non-numeric or non-finite required coefficient,
    or coefficients that give no valid Magic Formula; naming the section or key and its lines for
    a repeat of one that is read (module docstring, "Repeats"; other repeats: a UserWarning).
    """
    log = _ReadLog(tir)
    try:
        return _parameters(log, side)
    finally:
        _check_repeats(tir, log.read)


def _parameters(tir: _ReadLog, side) -> dict:
    """`magic_formula_parameters` of the file seen through `tir`, which records the keys read."""
    r = _Reader(tir)
    version = mf_version(tir)
    units = unit_factors(tir)
    transform = _side_transform(tir, side)

    fnomin = r.number("VERTICAL", "FNOMIN")
    r.require(bool(_LOAD.contains(fnomin * units["FORCE"])), "VERTICAL", "FNOMIN",
              f"nominal load must be {_LOAD.allowed}")
    r.require(r.scale("LFZO") > 0, _SCALE, "LFZO", "nominal-load scale factor must be > 0")
    Fz0 = fnomin * units["FORCE"] * r.scale("LFZO")
    lon = lambda key, default=0.0: r.number(_LON, key, default)
    lat = lambda key, default=0.0: r.number(_LAT, key, default)

    # longitudinal pure slip
    Cx = lon("PCX1", None) * r.scale("LCX")
    r.require(Cx > 0, _LON, "PCX1", "shape factor C_x = PCX1·LCX must be > 0", "LCX")
    Dx0 = lon("PDX1", None) * r.scale("LMUX")
    r.require(Dx0 != 0, _LON, "PDX1", "peak factor D_x = PDX1·LMUX must not be 0", "LMUX")
    r.require(abs(Dx0) <= _FRICTION.hi, _LON, "PDX1",
              f"peak friction |D_x| = |PDX1·LMUX| must be <= {_FRICTION.hi:g}", "LMUX")
    sgn_dx = _m.copysign(1.0, Dx0)
    Kx1 = lon("PKX1", None)
    r.require(Kx1 * r.scale("LKX") > 0, _LON, "PKX1",
              "slip stiffness K_x = PKX1·LKX·F_z must be > 0 (F_x > 0 in traction)", "LKX")
    Ex = lon("PEX1") * r.scale("LEX")
    r.require(Ex <= 1, _LON, "PEX1", "curvature factor E_x = PEX1·LEX must be <= 1", "LEX")

    # lateral pure slip
    C = lat("PCY1", None) * r.scale("LCY")
    r.require(C > 0, _LAT, "PCY1", "shape factor C_y = PCY1·LCY must be > 0", "LCY")
    D0 = lat("PDY1", None) * r.scale("LMUY")
    r.require(D0 != 0, _LAT, "PDY1", "peak factor D_y = PDY1·LMUY must not be 0", "LMUY")
    r.require(abs(D0) <= _FRICTION.hi, _LAT, "PDY1",
              f"peak friction |D_y| = |PDY1·LMUY| must be <= {_FRICTION.hi:g}", "LMUY")
    sgn_d = _m.copysign(1.0, D0)
    Ky2, Ky4 = lat("PKY2", None), lat("PKY4", 2.0)
    r.require(Ky2 != 0, _LAT, "PKY2",
              "must not be 0 (K_y = PKY1 F'z0 sin(PKY4 atan(F_z/(PKY2 F'z0))))")
    Ky0 = lat("PKY1", None) * _m.sin(Ky4 * _m.atan(1.0 / Ky2)) * r.scale("LKY")
    r.require(Ky0 != 0, _LAT, "PKY1", "cornering stiffness K_y(F'z0) must not be 0", "LKY")
    sigma = _m.copysign(1.0, Ky0)  # α_file = σ α: ISO files (K_y < 0) mirror the slip angle
    E = lat("PEY1") * r.scale("LEY")
    r.require(E <= 1, _LAT, "PEY1", "curvature factor E_y = PEY1·LEY must be <= 1", "LEY")

    LHX, LVX, LHY, LVY = (r.scale(k) for k in ("LHX", "LVX", "LHY", "LVY"))
    load = dict(
        Fz0=Fz0,
        mu_dfz=sgn_d * lat("PDY2") * r.scale("LMUY"),
        E_dfz=lat("PEY2") * r.scale("LEY"),
        E_sgn=sigma * lat("PEY3"),
        Ky2=Ky2, Ky4=Ky4,
        SHy=sigma * lat("PHY1") * LHY, SHy_dfz=sigma * lat("PHY2") * LHY,
        SVy=lat("PVY1") * LVY * r.scale("LMUY"), SVy_dfz=lat("PVY2") * LVY * r.scale("LMUY"),
        mux=abs(Dx0),
        mux_dfz=sgn_dx * lon("PDX2") * r.scale("LMUX"),
        Ex_dfz=lon("PEX2") * r.scale("LEX"),
        Ex_dfz2=lon("PEX3") * r.scale("LEX"),
        Ex_sgn=lon("PEX4"),
        Kx_dfz=lon("PKX2") / Kx1,
        Kx_exp=lon("PKX3"),
        SHx=lon("PHX1") * LHX, SHx_dfz=lon("PHX2") * LHX,
        SVx=lon("PVX1") * LVX * r.scale("LMUX"), SVx_dfz=lon("PVX2") * LVX * r.scale("LMUX"),
    )

    ellipse = str(tir.get("MODEL", "FE_METHOD", "NO")).strip().upper() == "YES"
    gx = gy = None
    if not ellipse and _weighting_given(r, _LON, "RBX1", "RCX1"):
        gx = dict(B1=lon("RBX1") * r.scale("LXAL"), B2=lon("RBX2"), C=lon("RCX1"),
                  E=lon("REX1"), E_dfz=lon("REX2"), SH=sigma * lon("RHX1"))
        r.require(gx["B1"] > 0, _LON, "RBX1", "slope factor B_xα = RBX1·LXAL must be > 0", "LXAL")
    if not ellipse and _weighting_given(r, _LAT, "RBY1", "RCY1"):
        lvyka = r.scale("LVYKA")
        gy = dict(B1=lat("RBY1") * r.scale("LYKA"), B2=lat("RBY2"), B3=sigma * lat("RBY3"),
                  C=lat("RCY1"), E=lat("REY1"), E_dfz=lat("REY2"), SH=lat("RHY1"),
                  SH_dfz=lat("RHY2"), V1=sgn_d * lat("RVY1") * lvyka,
                  V2=sgn_d * lat("RVY2") * lvyka, V4=lat("RVY4"), V5=lat("RVY5"), V6=lat("RVY6"))
        r.require(gy["B1"] > 0, _LAT, "RBY1", "slope factor B_yκ = RBY1·LYKA must be > 0", "LYKA")

    _warn_pressure(tir, version)
    return dict(B=abs(Ky0) / (C * abs(D0)), C=C, E=E, mu=abs(D0),
                Bx=Kx1 * r.scale("LKX") / (Cx * abs(Dx0)), Cx=Cx, Ex=Ex, mf_slips=True,
                load=load, gx=gx, gy=gy, transform=transform)


SCALING_KEYS = ("LFZO", "LCX", "LMUX", "LEX", "LKX", "LHX", "LVX", "LCY", "LMUY", "LEY", "LKY",
                "LHY", "LVY", "LXAL", "LYKA", "LVYKA")
"""The [SCALING_COEFFICIENTS] read (the module docstring's equations say what each scales)."""


def scaling_factors(tir: TirFile) -> dict:
    """Key → the value of each of `SCALING_KEYS` in the file (1 where absent); ValueError naming
    the file and key for one that is not a finite number."""
    r = _Reader(_ReadLog(tir))
    return {key: r.scale(key) for key in SCALING_KEYS}


def unscaled(tir: TirFile) -> TirFile:
    """The file without its [SCALING_COEFFICIENTS] (every factor 1), repeats not recorded."""
    return TirFile(tir.path, {k: v for k, v in tir.sections.items() if k != _SCALE}, tir.tables)


def _warn_pressure(tir: _ReadLog, version: str) -> None:
    """Warn when an MF 6.x file's inflation pressure differs from its nominal one (not modelled)."""
    if not version.startswith("6"):
        return
    p, p0 = tir.get("OPERATING_CONDITIONS", "INFLPRES"), tir.get("OPERATING_CONDITIONS", "NOMPRES")
    if isinstance(p, float) and isinstance(p0, float) and p != p0:
        warnings.warn(f"{tir.path}: [OPERATING_CONDITIONS] INFLPRES = {p!r} differs from NOMPRES = "
                      f"{p0!r}; pressure effects (PPX*, PPY*) are not modelled: the tire is "
                      "evaluated at its nominal pressure", UserWarning, stacklevel=5)
