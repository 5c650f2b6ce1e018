"""Pacejka's Magic Formula written out in numpy, independent of pendjax: the reference the .tir
tests check pendjax's tires against, and a hand-written MF 5.2 property file.

Reference: H. B. Pacejka, *Tire and Vehicle Dynamics*, 2nd/3rd ed., §4.3.2, MF 5.2 / 6.1 at zero
camber and nominal pressure: pure slip 4.E9–4.E30 (with α* = tan α, eq. 4.E3) and combined slip
4.E50–4.E67. The reference works in the file's own (ISO) axes.
"""

import pathlib
import re

import numpy as np

TIR_DATA = pathlib.Path(__file__).parent / "data" / "tir"
"""The vendored .tir files (sources and licences in its README.md)."""


def file_keys(path) -> dict:
    """KEY → value of every `KEY = value` line (first occurrence), numbers as floats."""
    keys = {}
    for line in pathlib.Path(path).read_text(encoding="latin-1").splitlines():
        m = re.match(r"\s*([A-Za-z_]\w*)\s*=\s*('[^']*'|[^\s$!]+)", line)
        if m:
            name, text = m.group(1).upper(), m.group(2).strip("'")
            try:
                keys.setdefault(name, float(text.replace("D", "e").replace("d", "e")))
            except ValueError:
                keys.setdefault(name, text)
    return keys


def _get(p, default):
    return lambda name: p[name] if isinstance(p.get(name), float) else default


def _mf(x, B, C, E):
    return C * np.arctan(B * x - E * (B * x - np.arctan(B * x)))


def mf_pure(p, alpha, kappa, Fz, Ky=None):
    """(F_x0(κ), F_y0(α), μ_y) in the file's axes, α in rad (α* = tan α), κ MF's practical slip;
    `Ky` replaces MF 5.2's cornering stiffness K_y(F_z) when given."""
    P, L = _get(p, 0.0), _get(p, 1.0)
    Fz0 = p["FNOMIN"] * L("LFZO")
    dfz = (Fz - Fz0) / Fz0
    # longitudinal, 4.E9–4.E18
    kx = kappa + (P("PHX1") + P("PHX2") * dfz) * L("LHX")
    Cx = p["PCX1"] * L("LCX")
    Dx = (p["PDX1"] + P("PDX2") * dfz) * L("LMUX") * Fz
    Ex = np.minimum(1.0, (P("PEX1") + P("PEX2") * dfz + P("PEX3") * dfz**2)
                    * (1 - P("PEX4") * np.sign(kx)) * L("LEX"))
    Kx = Fz * (p["PKX1"] + P("PKX2") * dfz) * np.exp(P("PKX3") * dfz) * L("LKX")
    SVx = Fz * (P("PVX1") + P("PVX2") * dfz) * L("LVX") * L("LMUX")
    Fx0 = Dx * np.sin(_mf(kx, Kx / (Cx * Dx), Cx, Ex)) + SVx
    # lateral, 4.E19–4.E30
    ay = np.tan(alpha) + (P("PHY1") + P("PHY2") * dfz) * L("LHY")
    Cy = p["PCY1"] * L("LCY")
    muy = (p["PDY1"] + P("PDY2") * dfz) * L("LMUY")
    Ey = np.minimum(1.0, (P("PEY1") + P("PEY2") * dfz) * (1 - P("PEY3") * np.sign(ay)) * L("LEY"))
    pky4 = p.get("PKY4", 2.0)
    if Ky is None:
        Ky = p["PKY1"] * Fz0 * np.sin(pky4 * np.arctan(Fz / (p["PKY2"] * Fz0))) * L("LKY")
    SVy = Fz * (P("PVY1") + P("PVY2") * dfz) * L("LVY") * L("LMUY")
    Fy0 = muy * Fz * np.sin(_mf(ay, Ky / (Cy * muy * Fz), Cy, Ey)) + SVy
    return Fx0, Fy0, muy


def mf_combined(p, alpha, kappa, Fz, Ky=None):
    """(F_x, F_y) with the weighting functions G_xα, G_yκ and S_Vyκ, 4.E50–4.E67."""
    P, L = _get(p, 0.0), _get(p, 1.0)
    Fx0, Fy0, muy = mf_pure(p, alpha, kappa, Fz, Ky)
    Fz0 = p["FNOMIN"] * L("LFZO")
    dfz = (Fz - Fz0) / Fz0
    ta = np.tan(alpha)
    Bxa = P("RBX1") * np.cos(np.arctan(P("RBX2") * kappa)) * L("LXAL")
    Exa = np.minimum(1.0, P("REX1") + P("REX2") * dfz)
    G = lambda x, B, C, E: np.cos(_mf(x, B, C, E))
    Gxa = G(ta + P("RHX1"), Bxa, P("RCX1"), Exa) / G(P("RHX1"), Bxa, P("RCX1"), Exa)
    Byk = P("RBY1") * np.cos(np.arctan(P("RBY2") * (ta - P("RBY3")))) * L("LYKA")
    Eyk = np.minimum(1.0, P("REY1") + P("REY2") * dfz)
    SHyk = P("RHY1") + P("RHY2") * dfz
    Gyk = G(kappa + SHyk, Byk, P("RCY1"), Eyk) / G(SHyk, Byk, P("RCY1"), Eyk)
    DVyk = muy * Fz * (P("RVY1") + P("RVY2") * dfz) * np.cos(np.arctan(P("RVY4") * ta))
    SVyk = DVyk * np.sin(P("RVY5") * np.arctan(P("RVY6") * kappa)) * L("LVYKA")
    return Gxa * Fx0, Gyk * Fy0 + SVyk


def iso_sign(p):
    """σ with α_file = σ α: the sign of K_y(F_z0)."""
    k = p["PKY1"] * np.sin(p.get("PKY4", 2.0) * np.arctan(1 / p["PKY2"])) * p.get("LKY", 1.0)
    return np.sign(k)


def slip_ratio(kappa):
    """pendjax's s for MF's κ: s = κ under braking, κ/(1 + κ) in traction."""
    return np.where(kappa > 0, kappa / (1 + kappa), kappa)


def nominal(p):
    return p["FNOMIN"] * (p["LFZO"] if isinstance(p.get("LFZO"), float) else 1.0)


def combined_given(p, b, c):
    return bool(p.get(b)) and bool(p.get(c)) and str(p.get("FE_METHOD", "NO")).upper() != "YES"


MF52 = """\
[MDI_HEADER]
FILE_TYPE                ='tir'
FILE_VERSION             =3.0
FILE_FORMAT              ='ASCII'
! : TIRE_VERSION :      PAC2002
! : COMMENT :           test tyre, values of the usual size
$---------------------------------------------------------------------units
[UNITS]
LENGTH                   ='meter'
FORCE                    ='newton'
ANGLE                    ='radians'
MASS                     ='kg'
TIME                     ='second'
$---------------------------------------------------------------------model
[MODEL]
PROPERTY_FILE_FORMAT     ='PAC2002'
FITTYP                   = 6                 $Magic Formula Version number
TYRESIDE                 ='LEFT'   ! position of the tyre during measurements
LONGVL                   = 16.7              $Nominal speed
VXLOW                    = 1
$------------------------------------------------------------------dimension
[DIMENSION]
UNLOADED_RADIUS          = 0.3135            $Free tyre radius
WIDTH                    = 0.205
$------------------------------------------------------------------shape
[SHAPE]
{radial width}
 1.0    0.0
 1.0    0.4
 0.9    0.9
$-------------------------------------------------------------------vertical
[VERTICAL]
FNOMIN                   = 4000              $Nominal wheel load
VERTICAL_STIFFNESS       = 2.1e+05
$------------------------------------------------------------------scaling
[SCALING_COEFFICIENTS]
LFZO                     = 1
LMUY                     = 0.95              $Scale factor of Fy peak friction
$-------------------------------------------------------------longitudinal
[LONGITUDINAL_COEFFICIENTS]
PCX1                     = 1.65              $Shape factor Cfx
PDX1                     = 1.21
PDX2                     = -0.037
PDX3                     = 0
PEX1                     = 0.344
PEX2                     = 0.095
PEX3                     = -0.02
PEX4                     = 0.05
PKX1                     = 21.51
PKX2                     = 13.90
PKX3                     = -0.4098
PHX1                     = 0
PHX2                     = 0
PVX1                     = 0
PVX2                     = 0
$------------------------------------------------------------------lateral
[LATERAL_COEFFICIENTS]
PCY1                     = 1.193             $Shape factor Cfy
PDY1                     = 0.99
PDY2                     = -0.145
PDY3                     = 11.1              $ camber: not used at zero camber
PEY1                     = -1.003
PEY2                     = -0.537
PEY3                     = 0.083
PEY4                     = -4.787
PKY1                     = -14.95            $Maximum value of stiffness Kfy/Fznom
PKY2                     = 2.13
PKY3                     = -0.028
PHY1                     = 0
PHY2                     = 0
PVY1                     = 0
PVY2                     = 0
"""
"""A small MF 5.2 property file (pure-slip coefficients, a few shifts), written by hand."""


def write_tir(tmp_path, text, name="tyre.tir", crlf=True):
    """Write `text` to `tmp_path/name` with CRLF (default) or LF line endings; return the path."""
    path = tmp_path / name
    path.write_bytes(text.replace("\n", "\r\n" if crlf else "\n").encode())
    return path
