"""TeimOrbit .tir import: exact parsing, MF 5.2 pure-slip forces, and named errors."""

import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import pendjax as pj
from pendjax.tires import MagicFormula, read_tir

# An MF 5.2 file in the documented TeimOrbit layout (ISO W-axis: PKY1 < 0), CRLF line endings.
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

COEFFS = {
    "PCX1": 1.65, "PDX1": 1.21, "PDX2": -0.037, "PEX1": 0.344, "PEX2": 0.095, "PEX3": -0.02,
    "PEX4": 0.05, "PKX1": 21.51, "PKX2": 13.90, "PKX3": -0.4098,
    "PCY1": 1.193, "PDY1": 0.99, "PDY2": -0.145, "PEY1": -1.003, "PEY2": -0.537, "PEY3": 0.083,
    "PKY1": -14.95, "PKY2": 2.13,
}


def write(tmp_path, text, name="tyre.tir", crlf=True):
    path = tmp_path / name
    path.write_bytes(text.replace("\n", "\r\n" if crlf else "\n").encode())
    return path


def mf52_fy(alpha_file, Fz, p, FNOMIN, LMUY=1.0, PKY4=2.0):
    """MF 5.2 pure lateral force at zero camber, no shifts (Pacejka 2002, 4.E19–4.E30)."""
    dfz = (Fz - FNOMIN) / FNOMIN
    C = p["PCY1"]
    D = (p["PDY1"] + p["PDY2"] * dfz) * LMUY * Fz
    E = (p["PEY1"] + p["PEY2"] * dfz) * (1 - p["PEY3"] * np.sign(alpha_file))
    K = p["PKY1"] * FNOMIN * np.sin(PKY4 * np.arctan(Fz / (p["PKY2"] * FNOMIN)))
    B = K / (C * D)
    Ba = B * alpha_file
    return D * np.sin(C * np.arctan(Ba - E * (Ba - np.arctan(Ba))))


def mf52_fx(kappa, Fz, p, FNOMIN):
    """MF 5.2 pure longitudinal force, no shifts (Pacejka 2002, 4.E9–4.E18)."""
    dfz = (Fz - FNOMIN) / FNOMIN
    C = p["PCX1"]
    D = (p["PDX1"] + p["PDX2"] * dfz) * Fz
    E = (p["PEX1"] + p["PEX2"] * dfz + p["PEX3"] * dfz**2) * (1 - p["PEX4"] * np.sign(kappa))
    K = Fz * (p["PKX1"] + p["PKX2"] * dfz) * np.exp(p["PKX3"] * dfz)
    B = K / (C * D)
    Bk = B * kappa
    return D * np.sin(C * np.arctan(Bk - E * (Bk - np.arctan(Bk))))


def test_read_tir_parses_sections_values_and_tables_exactly(tmp_path):
    tir = read_tir(write(tmp_path, MF52))
    for key, value in COEFFS.items():
        section = "LONGITUDINAL_COEFFICIENTS" if key[2] == "X" else "LATERAL_COEFFICIENTS"
        assert tir.get(section, key) == value
    assert tir.get("MODEL", "FITTYP") == 6.0
    assert tir.get("MODEL", "TYRESIDE") == "LEFT"
    assert tir.get("MDI_HEADER", "FILE_FORMAT") == "ASCII"
    assert tir.get("VERTICAL", "VERTICAL_STIFFNESS") == 2.1e5
    assert tir.tables["SHAPE"] == ["{radial width}", "1.0    0.0", "1.0    0.4", "0.9    0.9"]


def test_comment_marks_inside_quotes_are_kept(tmp_path):
    text = MF52.replace("='PAC2002'", "='PAC$2002 ! x'  $ comment")
    assert read_tir(write(tmp_path, text)).get("MODEL", "PROPERTY_FILE_FORMAT") == "PAC$2002 ! x"


@pytest.mark.parametrize("crlf", [True, False])
def test_mapped_forces_match_the_mf52_pure_slip_formulas(tmp_path, crlf):
    tire = MagicFormula.from_tir(write(tmp_path, MF52, crlf=crlf))
    alpha = np.linspace(-0.3, 0.3, 31)
    kappa = np.linspace(-0.5, 0.5, 31)
    for Fz in (2000.0, 4000.0, 6500.0):
        # ISO W-axis file: α_file = −α for pendjax's α (F_y > 0 for α > 0)
        Fy = jax.vmap(lambda a: tire.forces(a, 0.0, Fz, 20.0)[1])(jnp.asarray(alpha))
        np.testing.assert_allclose(Fy, mf52_fy(-alpha, Fz, COEFFS, 4000.0, LMUY=0.95),
                                   rtol=1e-12, atol=1e-8)
        Fx = jax.vmap(lambda s: tire.forces(0.0, s, Fz, 20.0)[0])(jnp.asarray(kappa))
        np.testing.assert_allclose(Fx, mf52_fx(kappa, Fz, COEFFS, 4000.0), rtol=1e-12, atol=1e-8)
    assert tire.forces(0.1, 0.0, 4000.0, 20.0)[1] > 0


def test_mf61_with_kilonewtons_and_pky4(tmp_path):
    text = (MF52.replace("= 6                 $Magic", "= 61   $Magic")
            .replace("FORCE                    ='newton'", "FORCE = 'kN'")
            .replace("FNOMIN                   = 4000", "FNOMIN = 4.0")
            .replace("PKY3                     = -0.028", "PKY3 = -0.028\nPKY4 = 1.9"))
    tir = read_tir(write(tmp_path, text))
    assert tir.get("VERTICAL", "FNOMIN") == 4.0  # the file's value, unconverted
    tire = MagicFormula.from_tir(tir.path)
    alpha = np.linspace(-0.3, 0.3, 13)
    Fy = jax.vmap(lambda a: tire.forces(a, 0.0, 5200.0, 20.0)[1])(jnp.asarray(alpha))
    np.testing.assert_allclose(Fy, mf52_fy(-alpha, 5200.0, COEFFS, 4000.0, LMUY=0.95, PKY4=1.9),
                               rtol=1e-12, atol=1e-8)


def test_non_zero_shifts_are_reported_as_not_mapped(tmp_path):
    text = MF52.replace("PHY1                     = 0", "PHY1 = 0.002")
    with pytest.warns(UserWarning, match=r"PHY1 = 0\.002"):
        MagicFormula.from_tir(write(tmp_path, text))


def test_imported_tire_works_in_the_vehicle_model_transforms(tmp_path):
    tire = MagicFormula.from_tir(write(tmp_path, MF52))
    f = jax.jit(jax.vmap(lambda a, Fz: pj.tires.axle_forces(tire, a, -0.05, Fz, 25.0)[1]))
    out = f(jnp.array([0.01, 0.05, 0.1]), jnp.array([8000.0, 9000.0, 10000.0]))
    np.testing.assert_allclose(out[1], 2 * tire.forces(0.05, -0.05, 4500.0, 25.0)[1], rtol=1e-12)
    grad = jax.grad(lambda t: t.forces(0.05, -0.05, 4500.0, 25.0)[1])(tire)
    assert all(np.isfinite(g) for g in jax.tree_util.tree_leaves(grad))


@pytest.mark.parametrize(
    "old, new, match",
    [
        ("FITTYP                   = 6 ", "FITTYP = 5 ", r"unknown FITTYP = 5 "),
        ("FORCE                    ='newton'", "FORCE = 'furlong'",
         r"\[UNITS\] FORCE = 'furlong' cannot be converted"),
        ("ANGLE                    ='radians'", "ANGLE = 'degree'",
         r"ANGLE = 'degree' cannot be converted.*only radians"),
        ("PDY1                     = 0.99\n", "", r"required coefficient PDY1 missing"),
        ("FNOMIN                   = 4000", "FNOMIN = 'heavy'", r"FNOMIN must be a number"),
        ("PKX1                     = 21.51", "PKX1     21.51", r":\d+: malformed line 'PKX1"),
        ("PKX1                     = 21.51", "PKX1 = 21.51 22", r"PKX1: malformed value"),
        ("[VERTICAL]", "[VERTICAL", r"malformed section header"),
        ("PEX2                     = 0.095", "PEX2 = 0.095\nPEX2 = 0.1", r"PEX2 given twice"),
        ("PDY1                     = 0.99", "PDY1 = -0.99", r"PDY1·LMUY > 0"),
    ],
)
def test_bad_files_raise_named_errors(tmp_path, old, new, match):
    assert old in MF52
    with pytest.raises(ValueError, match=match):
        MagicFormula.from_tir(write(tmp_path, MF52.replace(old, new)))


def test_key_outside_a_section_is_refused(tmp_path):
    with pytest.raises(ValueError, match=r"tyre\.tir:1: 'FITTYP = 6' is outside any \[SECTION\]"):
        read_tir(write(tmp_path, "FITTYP = 6\n" + MF52))
