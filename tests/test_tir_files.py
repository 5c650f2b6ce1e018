"""Real .tir files (tests/data/tir, sources and licences in its README.md) against Pacejka's
equations written out in numpy (tests/pacejka.py), straight from each file's keys.

Reference: H. B. Pacejka, *Tire and Vehicle Dynamics*, 2nd/3rd ed., §4.3.2, MF 5.2 / 6.1 at zero
camber and nominal pressure: pure slip 4.E9–4.E30 (with α* = tan α, eq. 4.E3) and combined slip
4.E50–4.E67. The reference works in the file's own (ISO) axes; pendjax reads a file with
K_y < 0 with its slip angle mirrored, F_y(α) = F_y,file(−α), so α > 0 gives F_y > 0.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pacejka import TIR_DATA, combined_given, file_keys, iso_sign, mf_combined, mf_pure, nominal, slip_ratio

from pendjax.tires import MagicFormula, parse_tir, read_tir

# Chrono's FED 60 psi file writes a section twice: its warning is tested once, below.
pytestmark = pytest.mark.filterwarnings("ignore:.*DEFLECTION_LOAD_CURVE. is written twice")

FILES = sorted(p.name for p in TIR_DATA.glob("*.tir"))
SLIPS = np.linspace(-0.35, 0.35, 57)
VX = 20.0


# -- the tests ------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", FILES)
def test_every_vendored_file_loads_and_keeps_its_tables(name):
    tire = MagicFormula.from_tir(TIR_DATA / name)
    assert tire.mf_slips and tire.load is not None
    tir = read_tir(TIR_DATA / name)
    for section, rows in tir.tables.items():
        assert rows and all(isinstance(r, str) for r in rows), section
    if name.startswith("chrono_335"):  # MF-Tyre 5.0: a [SHAPE] of bare rows, a {header} table
        assert tir.tables["SHAPE"][0].split() == ["1.00", "0.00"] and len(tir.tables["SHAPE"]) == 10
        assert tir.tables["BOTTOMING_CURVE"][0] == "{pen         fz}"


@pytest.mark.parametrize("name", FILES)
@pytest.mark.parametrize("load", [0.5, 1.0, 1.5])
def test_pure_slip_matches_pacejkas_equations(name, load):
    p = file_keys(TIR_DATA / name)
    tire = MagicFormula.from_tir(TIR_DATA / name)
    Fz = load * nominal(p)
    sigma = iso_sign(p)
    _, Fy_ref, _ = mf_pure(p, sigma * SLIPS, 0.0, Fz)
    Fx_ref, _, _ = mf_pure(p, 0.0, SLIPS, Fz)
    peak_y, peak_x = np.max(np.abs(Fy_ref)), np.max(np.abs(Fx_ref))
    s = slip_ratio(SLIPS)
    # the pure-slip curves: Pacejka's formula exactly
    np.testing.assert_allclose(tire.pure_lateral(jnp.asarray(SLIPS), Fz), Fy_ref, rtol=0,
                               atol=1e-9 * peak_y)
    np.testing.assert_allclose(tire.pure_longitudinal(jnp.asarray(s), Fz), Fx_ref, rtol=0,
                               atol=1e-9 * peak_x)
    # forces() with the other slip at zero: within 1 % of the peak (exact with the weighting
    # functions; the similarity method shifts it at second order in the other component's shift)
    Fx, Fy = jax.jit(tire.forces)(jnp.asarray(SLIPS), 0.0, Fz, VX)
    assert np.max(np.abs(Fy - Fy_ref)) <= 0.01 * peak_y
    Fx, _ = jax.jit(tire.forces)(0.0, jnp.asarray(s), Fz, VX)
    assert np.max(np.abs(Fx - Fx_ref)) <= 0.01 * peak_x
    # pendjax's sign convention, whatever the file's: α > 0 gives F_y > 0 at small slip angles
    Fy_small = tire.forces(jnp.array([0.02, 0.05]), 0.0, Fz, VX)[1] - tire.forces(
        jnp.array([-0.02, -0.05]), 0.0, Fz, VX)[1]
    assert np.all(Fy_small > 0)
    assert tire.forces(0.05, 0.0, Fz, VX)[1] > 0 and tire.forces(0.0, 0.05, Fz, VX)[0] > 0


@pytest.mark.parametrize("name", [n for n in FILES
                                  if combined_given(file_keys(TIR_DATA / n), "RBX1", "RCX1")
                                  and combined_given(file_keys(TIR_DATA / n), "RBY1", "RCY1")])
@pytest.mark.parametrize("load", [0.5, 1.0, 1.5])
def test_combined_slip_matches_the_weighting_functions(name, load):
    p = file_keys(TIR_DATA / name)
    tire = MagicFormula.from_tir(TIR_DATA / name)
    Fz = load * nominal(p)
    alpha, kappa = np.meshgrid(np.linspace(-0.3, 0.3, 13), np.linspace(-0.3, 0.3, 11))
    Fx_ref, Fy_ref = mf_combined(p, iso_sign(p) * alpha, kappa, Fz)
    Fx, Fy = jax.jit(tire.forces)(jnp.asarray(alpha), jnp.asarray(slip_ratio(kappa)), Fz, VX)
    np.testing.assert_allclose(Fx, Fx_ref, rtol=0, atol=1e-9 * np.max(np.abs(Fx_ref)))
    np.testing.assert_allclose(Fy, Fy_ref, rtol=0, atol=1e-9 * np.max(np.abs(Fy_ref)))


def test_the_files_cover_both_sign_conventions_and_several_formats():
    keys = {n: file_keys(TIR_DATA / n) for n in FILES}
    assert any(k["PDY1"] < 0 for k in keys.values())  # MF-Tyre 5.0, W-axis: D_y < 0, K_y < 0
    assert any(k["PDY1"] > 0 and k["PKY1"] < 0 for k in keys.values())  # ISO: K_y < 0
    formats = {(k.get("FITTYP"), k.get("PROPERTY_FILE_FORMAT")) for k in keys.values()}
    assert {(None, "PAC2002"), (5.0, "MF_05"), (61.0, None)} <= formats
    assert any(k["PCY1"] == 2.0 for k in keys.values())  # C = 2 loads


LEFT_FILES = [n for n in FILES if str(file_keys(TIR_DATA / n).get("TYRESIDE")).upper() == "LEFT"]


@pytest.mark.parametrize("name", LEFT_FILES)
def test_a_left_tire_mounted_right_is_its_mirror_image(name):
    p = file_keys(TIR_DATA / name)
    left = MagicFormula.from_tir(TIR_DATA / name, side="left")
    right = MagicFormula.from_tir(TIR_DATA / name, side="right")
    Fz = nominal(p)
    a = jnp.linspace(-0.3, 0.3, 13)
    for s in (0.0, -0.1, 0.08):
        Fxl, Fyl = left.forces(-a, s, Fz, VX)
        Fxr, Fyr = right.forces(a, s, Fz, VX)
        np.testing.assert_allclose(Fyr, -Fyl, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(Fxr, Fxl, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(right.mirrored().forces(a, -0.1, Fz, VX),
                               left.forces(a, -0.1, Fz, VX), rtol=1e-12, atol=1e-9)
    # conicity and ply-steer (PHY1, PVY1): a side force at zero slip, reversed when mirrored
    F0 = float(left.forces(0.0, 0.0, Fz, VX)[1])
    assert (F0 != 0.0) == bool(p.get("PHY1") or p.get("PVY1"))
    np.testing.assert_allclose(right.forces(0.0, 0.0, Fz, VX)[1], -F0, rtol=1e-12)


def test_tyreside_symmetric_removes_the_left_right_asymmetry(tmp_path):
    text = (TIR_DATA / "chrono_Polaris_Pac02Tire.tir").read_text(encoding="latin-1")
    path = tmp_path / "symmetric.tir"
    path.write_text(text.replace("'LEFT'", "'SYMMETRIC'"), encoding="latin-1")
    tire = MagicFormula.from_tir(path)
    a = jnp.linspace(-0.3, 0.3, 13)
    Fx_p, Fy_p = tire.forces(a, -0.1, 1500.0, VX)
    Fx_m, Fy_m = tire.forces(-a, -0.1, 1500.0, VX)
    np.testing.assert_allclose(Fy_m, -Fy_p, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(Fx_m, Fx_p, rtol=1e-12, atol=1e-9)


TIRES = {n: MagicFormula.from_tir(TIR_DATA / n) for n in FILES}
SYMMETRIC = {n: MagicFormula.from_tir(TIR_DATA / n, side="symmetric") for n in FILES}


@settings(max_examples=60, deadline=None)
@given(name=st.sampled_from(FILES), alpha=st.floats(-0.6, 0.6), slip=st.floats(-1.0, 1.0),
       load=st.floats(0.2, 2.0))
def test_symmetric_tires_are_odd_in_the_slip_angle(name, alpha, slip, load):
    tire = SYMMETRIC[name]
    Fz = load * float(tire.load.Fz0)
    Fx_p, Fy_p = tire.forces(alpha, slip, Fz, VX)
    Fx_m, Fy_m = tire.forces(-alpha, slip, Fz, VX)
    scale = Fz * 1e-11
    assert abs(float(Fy_m + Fy_p)) <= scale and abs(float(Fx_m - Fx_p)) <= scale


@settings(max_examples=60, deadline=None)
@given(name=st.sampled_from(FILES), alpha=st.floats(-1.2, 1.2), load=st.floats(0.2, 2.0))
def test_pure_lateral_force_is_bounded_by_its_peak(name, alpha, load):
    # |F_y0 − S_Vy| ≤ D_y = |μ_y| F_z, from the file's own keys
    p = file_keys(TIR_DATA / name)
    Fz0 = nominal(p)
    Fz = load * Fz0
    dfz = load - 1.0
    D = abs((p["PDY1"] + p.get("PDY2", 0.0) * dfz) * p.get("LMUY", 1.0)) * Fz
    SV = (Fz * (p.get("PVY1", 0.0) + p.get("PVY2", 0.0) * dfz) * p.get("LVY", 1.0)
          * p.get("LMUY", 1.0))
    Fy = float(TIRES[name].pure_lateral(alpha, Fz))
    assert abs(Fy - SV) <= D * (1 + 1e-12)


@pytest.mark.parametrize("name", FILES)
def test_gradients_are_finite_at_zero_slip_and_at_full_slip(name):
    tire = MagicFormula.from_tir(TIR_DATA / name)
    Fz0 = float(tire.load.Fz0)
    for alpha, slip in ((0.0, 0.0), (0.0, 1.0), (0.1, -1.0), (0.0, 0.05)):
        jac = jax.jacfwd(lambda x: jnp.stack(tire.forces(x[0], x[1], x[2], VX)))(
            jnp.array([alpha, slip, Fz0]))
        assert np.all(np.isfinite(jac)), (alpha, slip)
        grads = jax.grad(lambda t: sum(t.forces(alpha, slip, Fz0, VX)))(tire)
        assert all(np.all(np.isfinite(g)) for g in jax.tree_util.tree_leaves(grads))


def test_chronos_repeated_deflection_curve_is_a_warning_not_a_refusal():
    """Chrono's FED 60 psi tire writes [DEFLECTION_LOAD_CURVE] (a vertical table, not read for
    the Magic Formula) twice: the tire loads with one warning naming both lines, and equals the
    tire of the same file without the second copy."""
    path = TIR_DATA / "chrono_335_65R22_5_G275MSA_60psi.tir"
    text = path.read_text(encoding="latin-1")
    lines = [i for i, row in enumerate(text.splitlines(), start=1)
             if row.strip() == "[DEFLECTION_LOAD_CURVE]"]
    assert len(lines) == 2
    with pytest.warns(UserWarning) as caught:
        tire = MagicFormula.from_tir(path)
    messages = [str(w.message) for w in caught]
    assert messages == [f"{path}: [DEFLECTION_LOAD_CURVE] is written twice (lines {lines[0]} and "
                        f"{lines[1]}); pendjax does not read it, so only the first copy is kept"]
    assert "\n" not in messages[0]
    first_only = "\n".join(text.splitlines()[:lines[1] - 2])  # up to the comment line before it
    assert not parse_tir(first_only).repeats
    plain = MagicFormula.from_tir(parse_tir(first_only, "first copy only"))
    assert jax.tree.all(jax.tree.map(lambda a, b: bool(np.all(a == b)), tire, plain))
