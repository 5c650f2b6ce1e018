"""`pendjax.presets.commonroad` against the numbers of the `commonroad-vehicle-models` package."""

import dataclasses
import importlib

import jax.numpy as jnp
import numpy as np
import pytest
from pacejka import mf_combined, mf_pure, slip_ratio

import pendjax as pj

vehiclemodels = pytest.importorskip("vehiclemodels")
from vehiclemodels.utils import tire_model  # noqa: E402

VX = 20.0


def params(vehicle_id):
    module = importlib.import_module(f"vehiclemodels.parameters_vehicle{vehicle_id}")
    return getattr(module, f"parameters_vehicle{vehicle_id}")()


def keys(p):
    """The package's tire coefficients under their .tir names (p_cx1 → PCX1), for the reference."""
    return {name.replace("_", "").upper(): float(value) for name, value in vars(p.tire).items()
            if value is not None} | {"FNOMIN": 4000.0}


@pytest.mark.parametrize("vehicle_id", [1, 2, 3])
def test_vehicle_numbers_are_the_packages(vehicle_id):
    p = params(vehicle_id)
    model = pj.presets.commonroad(vehicle_id)
    v = model.vehicle
    np.testing.assert_array_equal([v.m, v.Iz, v.lf, v.lr, v.h, v.Rw, v.Iw],
                                  [p.m, p.I_z, p.a, p.b, p.h_cg, p.R_w, p.I_y_w])
    np.testing.assert_allclose(v.T, 0.5 * (p.T_f + p.T_r), rtol=1e-15)
    assert model.front is model.rear


@pytest.mark.parametrize("vehicle_id", [1, 2, 3])
@pytest.mark.parametrize("Fz", [2000.0, 4000.0, 6000.0])
def test_tire_forces_match_pacejkas_equations_with_the_packages_coefficients(vehicle_id, Fz):
    p = params(vehicle_id)
    tire = pj.presets.commonroad(vehicle_id).rear
    k = keys(p)
    Ky = p.tire.p_ky1 * Fz  # CommonRoad's K_y (ISO signs: p_ky1 < 0, so α_file = −α)
    alpha, kappa = np.meshgrid(np.linspace(-0.3, 0.3, 9), np.linspace(-0.3, 0.3, 7))
    Fx_ref, Fy_ref = mf_combined(k, -alpha, kappa, Fz, Ky)
    Fx, Fy = tire.forces(jnp.asarray(alpha), jnp.asarray(slip_ratio(kappa)), Fz, VX)
    np.testing.assert_allclose(Fx, Fx_ref, rtol=0, atol=1e-9 * np.abs(Fx_ref).max())
    np.testing.assert_allclose(Fy, Fy_ref, rtol=0, atol=1e-9 * np.abs(Fy_ref).max())
    _, Fy0_ref, _ = mf_pure(k, -alpha[0], 0.0, Fz, Ky)
    np.testing.assert_allclose(tire.pure_lateral(jnp.asarray(alpha[0]), Fz), Fy0_ref, rtol=1e-12)
    assert tire.forces(0.05, 0.0, Fz, VX)[1] > 0 and tire.forces(0.0, 0.05, Fz, VX)[0] > 0


def test_pure_slip_agrees_with_commonroads_own_formulas_where_they_coincide():
    # CommonRoad's formula_longitudinal takes −κ and adds S_Vx = F_z p_vx1 inside the sine (here it
    # is added to the force, as in Pacejka's 4.E10), so they agree with p_vx1 = 0; its
    # formula_lateral takes α (not tan α) and drops S_Hy, S_Vy at zero camber (sign(γ) = 0)
    p, Fz = params(2), 4000.0
    tire = pj.presets.commonroad(2).rear
    no_svx = dataclasses.replace(tire, load=dataclasses.replace(tire.load, SVx=0.0))
    kappa = np.linspace(-0.4, 0.4, 17)
    coeffs = dataclasses.replace(p.tire, p_vx1=0.0)
    Fx_cr = np.array([tire_model.formula_longitudinal(-x, 0.0, Fz, coeffs) for x in kappa])
    np.testing.assert_allclose(no_svx.pure_longitudinal(jnp.asarray(slip_ratio(kappa)), Fz),
                               Fx_cr, rtol=1e-12, atol=1e-9)
    alpha = np.linspace(-0.3, 0.3, 13)
    Fy_cr = np.array([tire_model.formula_lateral(-np.tan(a), 0.0, Fz, p.tire)[0] for a in alpha])
    np.testing.assert_allclose(tire.symmetric().pure_lateral(jnp.asarray(alpha), Fz), Fy_cr,
                               rtol=1e-12, atol=1e-9)


def test_the_model_runs_and_is_differentiable():
    model = pj.presets.commonroad(3)
    jac = model.jacobian(jnp.array([0.02, 0.1]), pj.Condition(vx=VX, slip_r=-0.05))
    assert np.all(np.isfinite(jac))


@pytest.mark.parametrize("bad", [0, 4, "2", 2.0, True, None])
def test_vehicle_id_is_checked_and_named(bad):
    with pytest.raises(ValueError, match=rf"vehicle_id must be 1 \(Ford Escort\), 2 \(BMW 320i\) "
                                         rf"or 3 \(VW Vanagon\), got {bad!r}"):
        pj.presets.commonroad(bad)


def test_missing_package_says_how_to_install_it(monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "vehiclemodels.parameters_vehicle2", None)
    with pytest.raises(ImportError, match=r"pip install 'pendjax\[commonroad\]'"):
        pj.presets.commonroad(2)
