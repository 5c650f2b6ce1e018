"""TeimOrbit .tir import: exact parsing, format and side detection, MF 5.2 forces with shifts
against Pacejka's equations (`tests/pacejka.py`), and errors that name file, section, key
and value."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from pacejka import MF52, TIR_DATA, file_keys, mf_pure, slip_ratio, write_tir

import pendjax as pj
from pendjax.tires import MagicFormula, TirFile, read_tir

# The coefficients of pacejka.MF52 (TeimOrbit layout, ISO W-axis: PKY1 < 0), as written there.
COEFFS = {
    "PCX1": 1.65, "PDX1": 1.21, "PDX2": -0.037, "PEX1": 0.344, "PEX2": 0.095, "PEX3": -0.02,
    "PEX4": 0.05, "PKX1": 21.51, "PKX2": 13.90, "PKX3": -0.4098,
    "PCY1": 1.193, "PDY1": 0.99, "PDY2": -0.145, "PEY1": -1.003, "PEY2": -0.537, "PEY3": 0.083,
    "PKY1": -14.95, "PKY2": 2.13,
}


ALPHA = np.linspace(-0.35, 0.35, 29)
KAPPA = np.linspace(-0.35, 0.35, 29)


def assert_matches_pacejka(tire, path, loads=(0.5, 1.0, 1.5)):
    """pendjax's pure-slip curves equal Pacejka's (file axes; K_y < 0 here, so α_file = −α), and
    `forces` with the other slip at zero is within 1 % of the peak (exact without shifts)."""
    p = file_keys(path)
    if p.get("FORCE") == "kN":
        p["FNOMIN"] *= 1e3
    s = jnp.asarray(slip_ratio(KAPPA))
    for load in loads:
        Fz = load * p["FNOMIN"]
        _, Fy_ref, _ = mf_pure(p, -ALPHA, 0.0, Fz)
        Fx_ref, _, _ = mf_pure(p, 0.0, KAPPA, Fz)
        np.testing.assert_allclose(tire.pure_lateral(jnp.asarray(ALPHA), Fz), Fy_ref, rtol=1e-11,
                                   atol=1e-8)
        np.testing.assert_allclose(tire.pure_longitudinal(s, Fz), Fx_ref, rtol=1e-11, atol=1e-8)
        Fy = jax.vmap(lambda a: tire.forces(a, 0.0, Fz, 20.0)[1])(jnp.asarray(ALPHA))
        Fx = jax.vmap(lambda s: tire.forces(0.0, s, Fz, 20.0)[0])(s)
        assert np.max(np.abs(Fy - Fy_ref)) <= 0.01 * np.max(np.abs(Fy_ref))
        assert np.max(np.abs(Fx - Fx_ref)) <= 0.01 * np.max(np.abs(Fx_ref))


# -- parsing --------------------------------------------------------------------------------------


def test_read_tir_parses_sections_values_and_tables_exactly(tmp_path):
    tir = read_tir(write_tir(tmp_path, MF52))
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
    assert read_tir(write_tir(tmp_path, text)).get("MODEL", "PROPERTY_FILE_FORMAT") == "PAC$2002 ! x"


def test_bare_table_rows_and_empty_values_are_read(tmp_path):
    text = MF52.replace("{radial width}\n", "").replace(
        "VXLOW                    = 1", "VXLOW = 1\nROAD_INCREMENT =   $ none given")
    tir = read_tir(write_tir(tmp_path, text))
    assert tir.tables["SHAPE"] == ["1.0    0.0", "1.0    0.4", "0.9    0.9"]
    assert tir.sections["MODEL"]["ROAD_INCREMENT"] is None
    assert tir.get("MODEL", "ROAD_INCREMENT", 0.01) == 0.01
    MagicFormula.from_tir(tir)


# -- forces ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("crlf", [True, False])
def test_mapped_forces_match_pacejkas_pure_slip_equations(tmp_path, crlf):
    path = write_tir(tmp_path, MF52, crlf=crlf)
    tire = MagicFormula.from_tir(path)
    assert_matches_pacejka(tire, path)
    assert tire.forces(0.1, 0.0, 4000.0, 20.0)[1] > 0


def test_shifts_and_their_load_dependence_are_applied(tmp_path):
    text = (MF52.replace("PHY1                     = 0", "PHY1 = 0.004")
            .replace("PHY2                     = 0", "PHY2 = -0.002")
            .replace("PVY1                     = 0", "PVY1 = 0.03")
            .replace("PVY2                     = 0", "PVY2 = -0.01")
            .replace("PHX1                     = 0", "PHX1 = 0.001")
            .replace("PHX2                     = 0", "PHX2 = 0.0005")
            .replace("PVX1                     = 0", "PVX1 = -0.002")
            .replace("PVX2                     = 0", "PVX2 = 0.001"))
    path = write_tir(tmp_path, text)
    tire = MagicFormula.from_tir(path)
    assert_matches_pacejka(tire, path)
    # at zero slip the shifted curves give F_y = D sin(C atan(B S_H ...)) + S_V ≠ 0
    assert abs(float(tire.forces(0.0, 0.0, 4000.0, 20.0)[1])) > 50.0


def test_mf61_with_kilonewtons_and_pky4(tmp_path):
    text = (MF52.replace("= 6                 $Magic", "= 61   $Magic")
            .replace("FORCE                    ='newton'", "FORCE = 'kN'")
            .replace("FNOMIN                   = 4000", "FNOMIN = 4.0")
            .replace("PKY3                     = -0.028", "PKY3 = -0.028\nPKY4 = 1.9"))
    path = write_tir(tmp_path, text)
    tir = read_tir(path)
    assert tir.get("VERTICAL", "FNOMIN") == 4.0  # the file's value, unconverted
    assert_matches_pacejka(MagicFormula.from_tir(path), path, loads=(1.3,))


@pytest.mark.parametrize("old, new", [
    ("= 6                 $Magic", "= 21  $Magic"),
    ("= 6                 $Magic", "= 62  $Magic"),
    ("FITTYP                   = 6                 $Magic Formula Version number\n", ""),
])
def test_format_is_read_from_fittyp_or_property_file_format(tmp_path, old, new):
    path = write_tir(tmp_path, MF52.replace(old, new))
    assert_matches_pacejka(MagicFormula.from_tir(path), path, loads=(1.0,))


@pytest.mark.parametrize("fmt", ["'MF_05'", "'MF-TYRE 5.2'", "'MF62'", "'MF61'"])
def test_property_file_formats_without_fittyp(tmp_path, fmt):
    text = MF52.replace("FITTYP                   = 6                 $Magic Formula Version "
                        "number\n", "").replace("='PAC2002'", f"={fmt}")
    MagicFormula.from_tir(write_tir(tmp_path, text))


def test_a_file_that_names_no_version_is_read_as_mf52_with_a_warning(tmp_path):
    text = MF52.replace("FITTYP                   = 6                 $Magic Formula Version "
                        "number\n", "").replace("='PAC2002'", "='MF-TYRE'")
    with pytest.warns(UserWarning, match=r"read as MF 5\.2"):
        MagicFormula.from_tir(write_tir(tmp_path, text))


def test_use_mode_below_zero_and_the_other_side_mirror_the_tire(tmp_path):
    plain = MagicFormula.from_tir(write_tir(tmp_path, MF52, "a.tir"))
    negative = MagicFormula.from_tir(write_tir(tmp_path, MF52.replace(
        "VXLOW                    = 1", "VXLOW = 1\nUSE_MODE = -4"), "b.tir"))
    right = MagicFormula.from_tir(write_tir(tmp_path, MF52, "c.tir"), side="right")
    same = MagicFormula.from_tir(write_tir(tmp_path, MF52, "d.tir"), side="left")
    a = jnp.linspace(-0.3, 0.3, 7)
    for tire in (negative, right):
        np.testing.assert_allclose(tire.forces(a, -0.1, 3000.0, 20.0)[1],
                                   -plain.forces(-a, -0.1, 3000.0, 20.0)[1], rtol=1e-12)
    np.testing.assert_allclose(same.forces(a, -0.1, 3000.0, 20.0)[1],
                               plain.forces(a, -0.1, 3000.0, 20.0)[1], rtol=1e-12)


def test_pressure_differing_from_nominal_is_reported(tmp_path):
    text = MF52.replace("= 6                 $Magic", "= 61  $Magic").replace(
        "[DIMENSION]", "[OPERATING_CONDITIONS]\nINFLPRES = 250000\nNOMPRES = 220000\n[DIMENSION]")
    with pytest.warns(UserWarning, match=r"INFLPRES = 250000\.0 differs from NOMPRES"):
        MagicFormula.from_tir(write_tir(tmp_path, text))


def test_a_parsed_file_and_the_function_give_the_same_tire(tmp_path):
    path = write_tir(tmp_path, MF52)
    a = MagicFormula.from_tir(read_tir(path))
    b = pj.tires.magic_formula_from_tir(path)
    assert isinstance(read_tir(path), TirFile)
    np.testing.assert_array_equal(a.forces(0.1, -0.05, 4000.0, 20.0),
                                  b.forces(0.1, -0.05, 4000.0, 20.0))


def test_imported_tire_works_in_the_vehicle_model_transforms(tmp_path):
    tire = MagicFormula.from_tir(write_tir(tmp_path, MF52))
    f = jax.jit(jax.vmap(lambda a, Fz: pj.tires.axle_forces(tire, a, -0.05, Fz, 25.0)[1]))
    out = f(jnp.array([0.01, 0.05, 0.1]), jnp.array([8000.0, 9000.0, 10000.0]))
    np.testing.assert_allclose(out[1], 2 * tire.forces(0.05, -0.05, 4500.0, 25.0)[1], rtol=1e-12)
    grad = jax.grad(lambda t: t.forces(0.05, -0.05, 4500.0, 25.0)[1])(tire)
    assert all(np.isfinite(g) for g in jax.tree_util.tree_leaves(grad))


def test_shape_factor_two_and_beyond_is_accepted():
    assert MagicFormula.from_tir(TIR_DATA / "briann92_example.tir").C == 2.0
    tire = MagicFormula(B=6.0, C=2.4, E=0.2, mu=1.0)
    Fy = tire.forces(jnp.array([0.05, 1.4]), 0.0, 1000.0, 20.0)[1]
    assert Fy[0] > 0 and Fy[1] < 0  # C > 2: the force reverses at large slip, as the formula says


# -- named errors ---------------------------------------------------------------------------------

COMBINED = MF52.replace("PVY2                     = 0", "PVY2 = 0\nRBY1 = 5\nRCY1 = 1")


@pytest.mark.parametrize(
    "text, old, new, match",
    [
        (MF52, "FITTYP                   = 6 ", "FITTYP = 7 ",
         r"tyre\.tir: \[MODEL\] FITTYP = 7\.0: not a Magic Formula version"),
        (MF52.replace("FITTYP                   = 6                 $Magic Formula Version "
                      "number\n", ""), "='PAC2002'", "='PAC89'",
         r"\[MODEL\] PROPERTY_FILE_FORMAT = 'PAC89': not a Magic Formula 5\.x/6\.x"),
        (MF52, "FORCE                    ='newton'", "FORCE = 'furlong'",
         r"\[UNITS\] FORCE = 'furlong' cannot be converted"),
        (MF52, "ANGLE                    ='radians'", "ANGLE = 'degree'",
         r"ANGLE = 'degree' cannot be converted.*only radians"),
        (MF52, "PDY1                     = 0.99\n", "",
         r"\[LATERAL_COEFFICIENTS\] PDY1 is missing"),
        (MF52, "FNOMIN                   = 4000", "FNOMIN = 'heavy'",
         r"\[VERTICAL\] FNOMIN = 'heavy': must be a number"),
        (MF52, "FNOMIN                   = 4000", "FNOMIN = 0",
         r"\[VERTICAL\] FNOMIN = 0\.0: nominal load must be in \(0, 1e\+07\] N"),
        (MF52, "PKX1                     = 21.51", "PKX1     21.51",
         r":\d+: \[LONGITUDINAL_COEFFICIENTS\] malformed line 'PKX1"),
        (MF52, "PKX1                     = 21.51", "PKX1 = 21.51 22",
         r":\d+: \[LONGITUDINAL_COEFFICIENTS\] PKX1: malformed value '21\.51 22'"),
        (MF52, "PKX1                     = 21.51", "PKX1 = 1e999",
         r"\[LONGITUDINAL_COEFFICIENTS\] PKX1 = inf: must be a finite number"),
        (MF52, "PKX1                     = 21.51", "PKX1 = -21.51",
         r"\[LONGITUDINAL_COEFFICIENTS\] PKX1 = -21\.51: slip stiffness .* must be > 0"),
        (MF52, "[VERTICAL]", "[VERTICAL", r"malformed section header"),
        (MF52, "PCY1                     = 1.193", "PCY1 = -1.3",
         r"tyre\.tir: \[LATERAL_COEFFICIENTS\] PCY1 = -1\.3: shape factor C_y = PCY1·LCY must "
         r"be > 0"),
        (MF52, "LMUY                     = 0.95", "LMUY = 0.95\nLCY = -1",
         r"\[LATERAL_COEFFICIENTS\] PCY1 = 1\.193 \(with \[SCALING_COEFFICIENTS\] LCY = -1\.0\)"),
        (MF52, "PDY1                     = 0.99", "PDY1 = 0",
         r"\[LATERAL_COEFFICIENTS\] PDY1 = 0\.0 \(with \[SCALING_COEFFICIENTS\] LMUY = 0\.95\): "
         r"peak factor D_y = PDY1·LMUY must not be 0"),
        (MF52, "PKY2                     = 2.13", "PKY2 = 0",
         r"\[LATERAL_COEFFICIENTS\] PKY2 = 0\.0: must not be 0"),
        (MF52, "PEY1                     = -1.003", "PEY1 = 1.2",
         r"\[LATERAL_COEFFICIENTS\] PEY1 = 1\.2: curvature factor E_y = PEY1·LEY must be <= 1"),
        (MF52, "PHY1                     = 0", "PHY1 = 'none'",
         r"\[LATERAL_COEFFICIENTS\] PHY1 = 'none': must be a number"),
        (COMBINED, "RBY1 = 5", "RBY1 = -5",
         r"\[LATERAL_COEFFICIENTS\] RBY1 = -5\.0: slope factor B_yκ = RBY1·LYKA must be > 0"),
    ],
)
def test_bad_files_raise_errors_naming_file_section_key_and_value(tmp_path, text, old, new, match):
    assert old in text
    with pytest.raises(ValueError, match=match):
        MagicFormula.from_tir(write_tir(tmp_path, text.replace(old, new)))


def test_a_side_the_file_cannot_be_mirrored_to_is_named(tmp_path):
    path = write_tir(tmp_path, MF52.replace("'LEFT'", "'UNKNOWN'"))
    MagicFormula.from_tir(path)  # as measured: fine
    with pytest.raises(ValueError, match=r"\[MODEL\] TYRESIDE = 'UNKNOWN': cannot tell whether"):
        MagicFormula.from_tir(path, side="right")
    with pytest.raises(ValueError, match=r"side must be None, 'left', 'right' or 'symmetric', "
                                         r"got 'top'"):
        MagicFormula.from_tir(path, side="top")


def test_key_outside_a_section_is_refused(tmp_path):
    with pytest.raises(ValueError, match=r"tyre\.tir:1: 'FITTYP = 6' is outside any \[SECTION\]"):
        read_tir(write_tir(tmp_path, "FITTYP = 6\n" + MF52))


# -- sections and keys written twice ---------------------------------------------------------------


def lines_of(text, line):
    """The 1-based numbers of the lines of `text` that read `line` (surrounding blanks ignored)."""
    return [i for i, row in enumerate(text.splitlines(), start=1) if row.strip() == line]


@pytest.mark.parametrize(
    "old, new, what, first, repeat",
    [  # a key the Magic Formula reads, a section it reads, a key only the second copy gives
        ("PEX2                     = 0.095", "PEX2 = 0.095\nPEX2 = 0.1",
         r"\[LONGITUDINAL_COEFFICIENTS\] PEX2", "PEX2 = 0.095", "PEX2 = 0.1"),
        ("[LATERAL_COEFFICIENTS]", "[LATERAL_COEFFICIENTS]\n[LATERAL_COEFFICIENTS]",
         r"\[LATERAL_COEFFICIENTS\]", "[LATERAL_COEFFICIENTS]", None),
        ("[VERTICAL]", "[SCALING_COEFFICIENTS]\nLKY = 2\n[VERTICAL]",
         r"\[SCALING_COEFFICIENTS\]", "[SCALING_COEFFICIENTS]", None),
    ],
)
def test_a_repeat_of_what_is_read_is_refused_naming_both_lines(tmp_path, old, new, what, first,
                                                                repeat):
    text = MF52.replace(old, new)
    lines = lines_of(text, first) if repeat is None else lines_of(text, first) + lines_of(text, repeat)
    assert len(lines) == 2
    with pytest.raises(ValueError, match=rf"tyre\.tir: {what} is written twice \(lines "
                                         rf"{lines[0]} and {lines[1]}\)"):
        MagicFormula.from_tir(write_tir(tmp_path, text))


@pytest.mark.parametrize(
    "old, new, what, line",
    [  # a section not read, a key of a section not read, a camber key of a section read
        ("[VERTICAL]", "[DIMENSION]\nWIDTH = 0.2\n[VERTICAL]", r"\[DIMENSION\]", "[DIMENSION]"),
        ("WIDTH                    = 0.205", "WIDTH = 0.205\nWIDTH = 0.21",
         r"\[DIMENSION\] WIDTH", None),
        ("PDY3                     = 11.1              $ camber: not used at zero camber",
         "PDY3 = 11.1\nPDY3 = 12", r"\[LATERAL_COEFFICIENTS\] PDY3", None),
    ],
)
def test_a_repeat_of_what_is_not_read_warns_and_changes_nothing(tmp_path, old, new, what, line):
    text = MF52.replace(old, new)
    if line is None:
        key = new.split(" = ")[0]
        lines = [i for i, row in enumerate(text.splitlines(), start=1) if row.startswith(key + " ")]
    else:
        lines = lines_of(text, line)
    assert old in MF52 and len(lines) == 2
    with pytest.warns(UserWarning, match=rf"tyre\.tir: {what} is written twice \(lines "
                                         rf"{lines[0]} and {lines[1]}\); pendjax does not read it"):
        tire = MagicFormula.from_tir(write_tir(tmp_path, text))
    plain = MagicFormula.from_tir(write_tir(tmp_path, MF52, name="plain.tir"))
    assert jax.tree.all(jax.tree.map(lambda a, b: bool(np.all(a == b)), tire, plain))


def test_a_later_copy_of_a_section_is_still_checked_line_by_line(tmp_path):
    text = MF52 + "[DIMENSION]\nWIDTH = 0.2 0.3\n"
    with pytest.raises(ValueError, match=rf"tyre\.tir:{len(text.splitlines())}: \[DIMENSION\] "
                                         r"WIDTH: malformed value"):
        read_tir(write_tir(tmp_path, text))


# -- scaling factors kept as parameters ------------------------------------------------------------

FACTORS = {"LFZO": 1.1, "LCX": 0.95, "LMUX": 0.9, "LEX": 0.8, "LKX": 1.2, "LHX": 1.5, "LVX": 0.7,
           "LCY": 1.05, "LMUY": 0.85, "LEY": 0.9, "LKY": 1.1, "LHY": 1.3, "LVY": 0.6,
           "LXAL": 1.2, "LYKA": 0.8, "LVYKA": 1.4}
"""Every scaling factor the Magic Formula reads, each moved away from 1."""


def with_factors(text: str, factors: dict) -> str:
    """The .tir `text` with each [SCALING_COEFFICIENTS] key of `factors` set to its value."""
    import re

    for key, value in factors.items():
        line = re.compile(rf"(?mi)^\s*{key}\s*=.*$")
        text = (line.sub(f"{key} = {value!r}", text) if line.search(text) else
                text.replace("[SCALING_COEFFICIENTS]", f"[SCALING_COEFFICIENTS]\n{key} = {value!r}"))
    return text


@pytest.mark.parametrize("name", ["externdata_sample.tir", "chrono_mf_185_80R14.tir"])
def test_scaling_factors_as_leaves_give_the_forces_of_the_file_with_them_edited(tmp_path, name):
    import dataclasses

    text = (TIR_DATA / name).read_text(encoding="latin-1")
    folded = MagicFormula.from_tir(TIR_DATA / name)
    kept = MagicFormula.from_tir(TIR_DATA / name, scaling=True)
    assert kept.scaling is not None and folded.scaling is None and kept.gx is not None
    edited = MagicFormula.from_tir(write_tir(tmp_path, with_factors(text, FACTORS)))
    moved = dataclasses.replace(kept, scaling=dataclasses.replace(kept.scaling, **FACTORS))
    a, s = jnp.asarray(ALPHA)[:, None], jnp.asarray(slip_ratio(KAPPA))[None, :]
    for Fz in (2000.0, 4000.0, 6500.0):
        for want, got in ((folded, kept), (edited, moved)):
            np.testing.assert_allclose(got.forces(a, s, Fz, 20.0), want.forces(a, s, Fz, 20.0),
                                       rtol=1e-11, atol=1e-8)
            np.testing.assert_allclose(got.pure_lateral(a, Fz), want.pure_lateral(a, Fz),
                                       rtol=1e-11, atol=1e-8)
    assert not np.allclose(moved.forces(a, s, 4000.0, 20.0), kept.forces(a, s, 4000.0, 20.0))


def test_scaled_leaves_match_pacejkas_equations_with_the_factors(tmp_path):
    """Against the independent implementation of `tests/pacejka.py`, which reads the factors."""
    import dataclasses

    path = write_tir(tmp_path, MF52)
    kept = MagicFormula.from_tir(path, scaling=True)
    moved = dataclasses.replace(kept, scaling=dataclasses.replace(kept.scaling, **FACTORS))
    p = {**file_keys(path), **FACTORS}
    s = jnp.asarray(slip_ratio(KAPPA))
    for Fz in (2000.0, 4000.0, 6000.0):
        _, Fy_ref, _ = mf_pure(p, -ALPHA, 0.0, Fz)
        Fx_ref, _, _ = mf_pure(p, 0.0, KAPPA, Fz)
        np.testing.assert_allclose(moved.pure_lateral(jnp.asarray(ALPHA), Fz), Fy_ref, rtol=1e-11,
                                   atol=1e-8)
        np.testing.assert_allclose(moved.pure_longitudinal(s, Fz), Fx_ref, rtol=1e-11, atol=1e-8)


def test_a_scaling_factor_is_a_dimensionless_parameter_with_a_long_name():
    from pendjax.parampath import parameter_axis, parameter_paths, set_parameter

    tire = MagicFormula.from_tir(TIR_DATA / "externdata_sample.tir", scaling=True)
    model = pj.RearSlipModel(vehicle=pj.Vehicle(m=1600.0, Iz=2600.0, lf=1.2, lr=1.4), front=tire,
                            rear=tire)
    assert "tires.rear.scaling.LMUY" in parameter_paths(model)
    axis = parameter_axis(model, "tires.rear.scaling.LMUY")
    assert (axis.units, axis.long_name) == ("1", "rear tire scaling: scale of the F_y peak "
                                                 "friction (LMUY)")
    assert float(set_parameter(model, "rear.scaling.LKY", 0.9).rear.scaling.LKY) == 0.9
    with pytest.raises(ValueError, match=r"MFScaling\.LMUY must be > 0, got -0\.5"):
        set_parameter(model, "tires.rear.scaling.LMUY", -0.5)
    with pytest.raises(ValueError, match=r"MFScaling\.LHY must be in \[-1000, 1000\]"):
        set_parameter(model, "tires.rear.scaling.LHY", 5e3)
    with pytest.raises(ValueError, match=r"MagicFormula\.scaling needs load"):
        MagicFormula(B=10.0, C=1.9, E=0.9, scaling=tire.scaling)
