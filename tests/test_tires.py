"""Tire models: each checked against a formula or limit known independently of its code."""

import pathlib

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import quad

import pendjax as pj
from pendjax._batch import cast_floats
from pendjax.fastmath import EXACT
from pendjax.tires import AbstractTire, Fiala, HybridLuGre, Linear, MagicFormula

TIR = pathlib.Path(__file__).parent / "data" / "tir"

VX = 25.0
FN0 = 2000.0 * 9.81 / 4.0  # the documented default nominal load of HybridLuGre


def stribeck_np(v, mu_s=1.2, mu_c=0.8, v_s=3.1):
    """Canudas-de-Wit Stribeck curve with exponent 1/2 (docs/paper.md §3.2)."""
    return mu_c + (mu_s - mu_c) * np.exp(-np.sqrt(np.abs(v) / v_s))


# -- Magic Formula --------------------------------------------------------------------------------


def test_magic_formula_at_zero_slip_is_the_pure_slip_formula():
    B, C, E, mu, Fz = 9.0, 1.8, 0.6, 0.95, 3000.0
    alpha = np.linspace(-0.4, 0.4, 41)
    Ba = B * alpha
    expected = mu * Fz * np.sin(C * np.arctan(Ba - E * (Ba - np.arctan(Ba))))
    tire = MagicFormula(B=B, C=C, E=E, mu=mu)
    Fx, Fy = jax.jit(tire.forces)(jnp.asarray(alpha), 0.0, Fz, VX)
    np.testing.assert_allclose(Fy, expected, rtol=1e-13, atol=1e-9)
    np.testing.assert_array_equal(Fx, 0.0)


def test_magic_formula_combined_slip_stays_inside_the_friction_circle():
    tire = MagicFormula(B=9.0, C=1.8, E=0.6, mu=0.95, Bx=12.0, Cx=1.6, Ex=0.2)
    a, s = jnp.meshgrid(jnp.linspace(-0.5, 0.5, 21), jnp.linspace(-1.0, 1.0, 21))
    Fx, Fy = tire.forces(a, s, 3000.0, VX)
    assert np.max(np.hypot(Fx, Fy)) <= 0.95 * 3000.0 * (1 + 1e-12)


def test_magic_formula_pure_slip_methods_are_the_formula():
    tire = MagicFormula(B=9.0, C=1.8, E=0.6, mu=0.95, Bx=12.0, Cx=1.6, Ex=-0.4)
    x = np.linspace(-0.5, 0.5, 41)
    curve = lambda u, C, E: np.sin(C * np.arctan(u - E * (u - np.arctan(u))))
    np.testing.assert_allclose(tire.pure_lateral(jnp.asarray(x), 3000.0),
                               0.95 * 3000.0 * curve(9.0 * x, 1.8, 0.6), rtol=1e-13, atol=1e-9)
    np.testing.assert_allclose(tire.pure_longitudinal(jnp.asarray(x), 3000.0),
                               0.95 * 3000.0 * curve(12.0 * x, 1.6, -0.4), rtol=1e-13, atol=1e-9)
    np.testing.assert_allclose(tire.forces(jnp.asarray(x), 0.0, 3000.0, VX)[1],
                               tire.pure_lateral(jnp.asarray(x), 3000.0), rtol=1e-14)


def test_mf_slips_take_tan_alpha_and_the_practical_slip_kappa():
    # κ = (R_w ω − u)/u: κ = s under braking, s/(1 − s) in traction; the slip angle enters as tan α
    kw = dict(B=9.0, C=1.8, E=0.6, mu=0.95, Bx=12.0, Cx=1.6, Ex=0.2)
    plain, mf = MagicFormula(**kw), MagicFormula(**kw, mf_slips=True)
    a = np.linspace(-1.2, 1.2, 25)
    np.testing.assert_allclose(mf.pure_lateral(jnp.asarray(a), 2000.0),
                               plain.pure_lateral(jnp.tan(a), 2000.0), rtol=1e-13, atol=1e-9)
    s = np.linspace(-1.0, 0.95, 40)
    kappa = np.where(s > 0, s / (1 - s), s)
    np.testing.assert_allclose(mf.pure_longitudinal(jnp.asarray(s), 2000.0),
                               plain.pure_longitudinal(jnp.asarray(kappa), 2000.0), rtol=1e-12,
                               atol=1e-9)
    spinning = mf.forces(0.1, 1.0, 2000.0, VX)
    assert np.all(np.isfinite(spinning)) and spinning[0] > 0


def test_curvature_factor_is_clipped_at_one_where_it_is_evaluated():
    # E_y = E (1 − E_sgn sgn α) = 1.2 for α > 0 with E = 0.8, E_sgn = −0.5: evaluated as E = 1
    asym = MagicFormula(B=9.0, C=1.8, E=0.8, load=pj.tires.MF52Load(Fz0=3000.0, E_sgn=-0.5))
    flat = MagicFormula(B=9.0, C=1.8, E=1.0)
    a = jnp.linspace(0.01, 0.6, 12)
    np.testing.assert_allclose(asym.pure_lateral(a, 3000.0), flat.pure_lateral(a, 3000.0),
                               rtol=1e-14)


def test_mirrored_and_symmetric_tires():
    tire = MagicFormula.from_tir(TIR / "chrono_mf_185_80R14.tir")
    a = jnp.linspace(-0.3, 0.3, 13)
    for s in (0.0, -0.2, 0.1):
        Fx, Fy = tire.forces(a, s, 3800.0, VX)
        Fxm, Fym = tire.mirrored().forces(-a, s, 3800.0, VX)
        np.testing.assert_allclose((Fxm, -Fym), (Fx, Fy), rtol=1e-12, atol=1e-9)
        Fxs, Fys = tire.symmetric().forces(a, s, 3800.0, VX)
        Fxs_m, Fys_m = tire.symmetric().forces(-a, s, 3800.0, VX)
        np.testing.assert_allclose((Fxs_m, -Fys_m), (Fxs, Fys), rtol=1e-12, atol=1e-9)
    plain = MagicFormula(B=9.0, C=1.8, E=0.6)
    assert plain.mirrored() == plain and plain.symmetric() == plain


def test_weighting_functions_do_not_depend_on_the_sign_of_their_shape_factor():
    # cos is even: C_yκ = −1.05 weights F_y exactly as +1.05 (RCY1 < 0 appears in fitted files)
    tire = MagicFormula.from_tir(TIR / "externdata_sample.tir")
    flipped = eqx.tree_at(lambda t: (t.gx.C, t.gy.C), tire, replace_fn=lambda c: -c)
    a, s = jnp.meshgrid(jnp.linspace(-0.3, 0.3, 7), jnp.linspace(-0.5, 0.5, 9))
    np.testing.assert_allclose(flipped.forces(a, s, 4000.0, VX), tire.forces(a, s, 4000.0, VX),
                               rtol=1e-13, atol=1e-9)


def test_a_tir_tire_on_the_fast_float32_path_stays_close_to_the_exact_one():
    tire = MagicFormula.from_tir(TIR / "chrono_mf_185_80R14.tir")
    a, s = jnp.meshgrid(jnp.linspace(-0.4, 0.4, 17), jnp.linspace(-1.0, 1.0, 21))
    exact = tire.forces(a, s, 3800.0, VX)
    f32 = jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float32), tire)
    fast = jax.jit(lambda a, s: f32.forces(a, s, jnp.float32(3800.0), VX, pj.fastmath.FAST))(
        a.astype(jnp.float32), s.astype(jnp.float32))
    for e, f in zip(exact, fast):
        assert f.dtype == jnp.float32
        np.testing.assert_allclose(f, e, rtol=0, atol=2e-4 * 3800.0)


# -- the tire interface ---------------------------------------------------------------------------


class Brush(AbstractTire):
    """The example of pendjax/tires/base.py's docstring."""

    stiffness: float
    mu: float

    def forces(self, alpha, slip, Fz, vx, math=EXACT):
        del vx
        Fy = self.mu * Fz * math.sin(math.atan(self.stiffness * alpha / self.mu))
        return 0.0 * Fy, Fy


def test_a_user_defined_tire_works_in_the_vehicle_model():
    tire = Brush(stiffness=15.0, mu=0.9)
    np.testing.assert_allclose(pj.tires.axle_forces(tire, 0.02, 0.0, 8000.0, VX)[1],
                               2 * 0.9 * 4000.0 * np.sin(np.arctan(15.0 * 0.02 / 0.9)), rtol=1e-14)
    model = pj.RearSlipModel(vehicle=pj.presets.ford_explorer_vehicle(), front=tire, rear=tire)
    jac = model.jacobian(jnp.array([0.01, 0.05]), pj.Condition(vx=VX))
    assert np.all(np.isfinite(jac))
    fast = pj.tires.axle_forces(tire, 0.02, 0.0, 8000.0, VX, pj.fastmath.FAST)[1]
    np.testing.assert_allclose(fast, pj.tires.axle_forces(tire, 0.02, 0.0, 8000.0, VX)[1],
                               rtol=1e-6)


def test_every_built_in_tire_is_an_abstract_tire_and_the_base_cannot_be_built():
    assert all(isinstance(t, AbstractTire) for t in TIRES.values())
    with pytest.raises(TypeError):
        AbstractTire()

    class Incomplete(AbstractTire):
        mu: float

    with pytest.raises(TypeError):
        Incomplete(mu=1.0)


# -- Fiala ----------------------------------------------------------------------------------------


def fiala_np(alpha, C, mu, Fz):
    """Textbook Fiala (parabolic pressure) pure lateral force, written from its three terms."""
    t = np.tan(alpha)
    F = C * t - C**2 / (3 * mu * Fz) * np.abs(t) * t + C**3 / (27 * mu**2 * Fz**2) * t**3
    return np.where(np.abs(alpha) < np.arctan(3 * mu * Fz / C), F, mu * Fz * np.sign(alpha))


def test_fiala_matches_the_textbook_formula_and_linear_at_small_slip_angle():
    Fz = 4000.0
    fiala, linear = Fiala(C_alpha=15.0, mu=0.9), Linear(C_alpha=15.0)
    alpha = np.linspace(-0.4, 0.4, 81)
    Fy = jax.jit(fiala.forces)(jnp.asarray(alpha), 0.0, Fz, VX)[1]
    np.testing.assert_allclose(Fy, fiala_np(alpha, 15.0 * Fz, 0.9, Fz), rtol=1e-12, atol=1e-8)
    # same cornering stiffness: equal slopes at 0, and relative gap ≈ λ = C α/(3 μ F_z) at small α
    slope = jax.grad(lambda a: fiala.forces(a, 0.0, Fz, VX)[1])(0.0)
    np.testing.assert_allclose(slope, 15.0 * Fz, rtol=1e-14)
    a = 1e-4
    gap = fiala.forces(a, 0.0, Fz, VX)[1] / linear.forces(a, 0.0, Fz, VX)[1] - 1.0
    assert abs(gap) < 2 * 15.0 * a / (3 * 0.9)


def test_fiala_saturates_at_mu_fz_past_the_full_sliding_angle():
    Fz, mu, C_alpha = 3000.0, 0.8, 12.0
    tire = Fiala(C_alpha=C_alpha, mu=mu)
    alpha_sl = np.arctan(3 * mu * Fz / (C_alpha * Fz))
    np.testing.assert_allclose(tire.sliding_angle(), alpha_sl, rtol=1e-15)
    for a in (alpha_sl * (1 + 1e-9), 0.4, 1.2):
        np.testing.assert_allclose(tire.forces(a, 0.0, Fz, VX)[1], mu * Fz, rtol=1e-12)
        np.testing.assert_allclose(tire.forces(-a, 0.0, Fz, VX)[1], -mu * Fz, rtol=1e-12)
    assert tire.forces(alpha_sl * 0.99, 0.0, Fz, VX)[1] < mu * Fz


def test_fiala_combined_slip_is_bounded_and_a_locked_wheel_slides_at_mu_fz():
    tire = Fiala(C_alpha=15.0, mu=0.9, C_s=20.0)
    a, s = jnp.meshgrid(jnp.linspace(-0.5, 0.5, 21), jnp.linspace(-1.0, 1.0, 21))
    Fx, Fy = tire.forces(a, s, 3000.0, VX)
    assert np.max(np.hypot(Fx, Fy)) <= 0.9 * 3000.0 * (1 + 1e-12)
    Fx, Fy = tire.forces(0.0, -1.0, 3000.0, VX)
    np.testing.assert_allclose((Fx, Fy), (-0.9 * 3000.0, 0.0), rtol=1e-14)
    # small longitudinal slip: the slip stiffness C_s
    slope = jax.grad(lambda s: tire.forces(0.0, s, 3000.0, VX)[0])(0.0)
    np.testing.assert_allclose(slope, 20.0 * 3000.0, rtol=1e-14)


# -- Hybrid LuGre ---------------------------------------------------------------------------------


def test_hybrid_lugre_has_no_force_at_zero_slip():
    np.testing.assert_array_equal(HybridLuGre().forces(0.0, 0.0, FN0, VX), (0.0, 0.0))


@pytest.mark.parametrize("load", [0.5, 1.0, 1.5])
def test_hybrid_lugre_small_slip_stiffness_is_three_quarters_sigma0_L_Fn0(load):
    # s → 0: ζ_c → L, Z → ∞, f_ref[ζ_c − Z(1 − e^{−ζ_c/Z})] g → f_ref σ0 s L²/2 = k_b L² s/2 with
    # f_ref = 3 F_n0/(2L), and the sliding share F_n(1 − P) = O(s²): C_s = (3/4) σ0 L F_n0.
    tire = HybridLuGre()
    Fn = load * FN0
    Cs = jax.grad(lambda s: tire.forces(0.0, s, Fn, VX)[0])(0.0)
    Ca = jax.grad(lambda a: tire.forces(a, 0.0, Fn, VX)[1])(0.0)
    np.testing.assert_allclose(Cs, 0.75 * 150.0 * 0.20 * FN0, rtol=1e-12)
    np.testing.assert_allclose(Ca, 0.75 * 100.0 * 0.20 * FN0, rtol=1e-12)
    np.testing.assert_allclose(jax.grad(lambda s: tire.longitudinal(s, Fn, VX))(0.0), Cs,
                               rtol=1e-12)


@pytest.mark.parametrize("alpha", [0.0, 0.1, -0.3])
def test_hybrid_lugre_locked_wheel_slides_with_stribeck_friction(alpha):
    # ω = 0: v_r = (−u, u tan α), ‖v_r‖ = u/cos α, F = g(‖v_r‖) F_n along v_r
    Fn = 1.3 * FN0
    Fx, Fy = HybridLuGre().forces(alpha, -1.0, Fn, VX)
    g = stribeck_np(VX / np.cos(alpha))
    np.testing.assert_allclose((Fx, Fy), (-g * Fn * np.cos(alpha), g * Fn * np.sin(alpha)),
                               rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("alpha, slip", [(0.0, -0.05), (0.0, 0.3), (0.08, -0.02), (0.2, 0.0)])
def test_hybrid_lugre_deformation_vanishes_at_the_trailing_edge(alpha, slip):
    tire = HybridLuGre()
    zx, zy = tire.deformation(tire.L, alpha, slip, FN0, VX)
    np.testing.assert_allclose((zx, zy), (0.0, 0.0), atol=1e-18)
    # ... where the plain distributed LuGre model keeps z(L) = (g/σ0)(1 − e^{−L/Z}) ≠ 0
    mid = tire.deformation(0.5 * tire.L, alpha, slip, FN0, VX)
    assert np.hypot(*mid) > 1e-5


def test_hybrid_lugre_2d_forces_reduce_to_the_1d_steady_state_at_zero_slip_angle():
    tire = HybridLuGre()
    s = jnp.linspace(-1.0, 1.0, 41)
    for Fn in (0.5 * FN0, FN0, 1.5 * FN0):
        Fx, Fy = jax.jit(tire.forces)(0.0, s, Fn, VX)
        np.testing.assert_allclose(Fx, jax.jit(tire.longitudinal)(s, Fn, VX), rtol=1e-12,
                                   atol=1e-9)
        np.testing.assert_array_equal(Fy, 0.0)


def assert_closed_form_matches_quadrature(tire, loads):
    """`tire.forces` equals `tire.forces_quadrature` (the stress integrated over the patch) at
    eight combined-slip samples, the i-th at normal load loads[i]·FN0."""
    a = jnp.array([0.0, 0.02, -0.05, 0.1, 0.25, 0.05, 0.0, 0.03])
    s = jnp.array([0.01, -0.03, 0.0, -0.1, 0.02, 0.5, -1.0, 0.9])
    Fn = jnp.array(loads) * FN0
    closed = jax.jit(tire.forces)(a, s, Fn, VX)
    numeric = jax.jit(tire.forces_quadrature)(a, s, Fn, VX)
    np.testing.assert_allclose(numeric, closed, rtol=1e-10, atol=1e-7)


def test_hybrid_lugre_closed_form_matches_quadrature_of_the_stress():
    assert_closed_form_matches_quadrature(HybridLuGre(), [1.0, 0.5, 1.5, 1.0, 1.2, 0.8, 1.0, 1.0])


def test_cdw_parabolic_factor_matches_quadrature_of_the_lugre_steady_state():
    # F/F_n = ∫ σ0 z f_n dζ / F_n with z = (g/σ0)(1 − e^{−ζ/Z}), f_n = (6/L)(ζ/L)(1 − ζ/L)
    L = 0.2
    for a in (1e-3, 0.3, 0.7, 4.0, 30.0):
        Z = L / a
        integral, _ = quad(lambda z: (1 - np.exp(-z / Z)) * 6 / L * (z / L) * (1 - z / L), 0, L,
                           epsabs=1e-14, epsrel=1e-13)
        np.testing.assert_allclose(1.0 - pj.tires.phi_parabolic(a), integral, rtol=1e-10)
    # the tire's CdW force at a braking slip, from the same integral
    tire, s = HybridLuGre(), -0.05
    s_p, g = s / (1 + s), stribeck_np(s * VX)
    Z = g / (150.0 * abs(s_p))
    integral, _ = quad(lambda z: (1 - np.exp(-z / Z)) * 6 / L * (z / L) * (1 - z / L), 0, L)
    np.testing.assert_allclose(tire.cdw_longitudinal(s, FN0, VX), -g * FN0 * integral, rtol=1e-9)


def test_hybrid_lugre_lateral_force_is_odd_in_slip_angle():
    tire = HybridLuGre()
    a = jnp.linspace(0.0, 0.5, 11)
    for s in (0.0, -0.1, 0.2, -1.0):
        Fx_p, Fy_p = tire.forces(a, s, FN0, VX)
        Fx_m, Fy_m = tire.forces(-a, s, FN0, VX)
        np.testing.assert_array_equal(Fy_m, -Fy_p)
        np.testing.assert_array_equal(Fx_m, Fx_p)


def test_hybrid_lugre_reproduces_the_reconstruction_table_at_the_nominal_load():
    # docs/paper.md §3.5 at F_n = F_n0, v = 25 m/s: peak F_y/F_n 0.91 at 11.6°,
    # peak braking F_x/F_n 0.95 at s ≈ 0.12, F_x/F_n = 0.82 locked
    tire = HybridLuGre()
    a = jnp.linspace(0.0, 0.4, 2001)
    Fy = jax.jit(tire.forces)(a, 0.0, FN0, VX)[1] / FN0
    assert abs(float(Fy.max()) - 0.91) < 0.006
    assert abs(np.degrees(float(a[jnp.argmax(Fy)])) - 11.6) < 0.3
    s = jnp.linspace(-0.5, 0.0, 2001)
    Fx = -jax.jit(tire.longitudinal)(s, FN0, VX) / FN0
    assert abs(float(Fx.max()) - 0.95) < 0.006
    assert abs(-float(s[jnp.argmax(Fx)]) - 0.12) < 0.006
    np.testing.assert_allclose(-tire.longitudinal(-1.0, FN0, VX) / FN0, 0.82, atol=0.005)


# -- Hybrid LuGre with load dependence (docs/paper.md §3.6) ---------------------------------------

LOADED = HybridLuGre(patch_exponent=0.5, mu_load=-0.08)
"""The load-dependent tire: L(F_n) = L sqrt(F_n/F_n0), μ × (1 − 0.08 (F_n − F_n0)/F_n0)."""


def test_hybrid_lugre_defaults_have_no_load_dependence():
    tire = HybridLuGre()
    assert tire.patch_exponent == 0.0 and tire.mu_load == 0.0
    for load in (0.3, 1.0, 2.0):
        np.testing.assert_allclose(tire.patch_length(load * FN0), tire.L, rtol=1e-15)
        np.testing.assert_allclose(tire.friction_scale(load * FN0), 1.0, rtol=1e-15)


@pytest.mark.parametrize("q", [0.0, 0.3, 0.5, 1.0])
@pytest.mark.parametrize("load", [0.5, 1.0, 1.7])
def test_load_dependent_stiffness_follows_the_patch_length(q, load):
    # s → 0: F = k_b L_n² s/2 with k_b = σ0·3F_n0/(2L) and L_n = L (F_n/F_n0)^q, so
    # C_s = (3/4) σ0x L F_n0 (F_n/F_n0)^{2q}; μ does not enter the small-slip stiffness
    tire = HybridLuGre(patch_exponent=q, mu_load=-0.1)
    Fn = load * FN0
    Cs = jax.grad(lambda s: tire.forces(0.0, s, Fn, VX)[0])(0.0)
    Ca = jax.grad(lambda a: tire.forces(a, 0.0, Fn, VX)[1])(0.0)
    np.testing.assert_allclose(Cs, 0.75 * 150.0 * 0.20 * FN0 * load ** (2 * q), rtol=1e-12)
    np.testing.assert_allclose(Ca, 0.75 * 100.0 * 0.20 * FN0 * load ** (2 * q), rtol=1e-12)
    np.testing.assert_allclose(tire.slip_stiffness(Fn), Cs, rtol=1e-12)
    np.testing.assert_allclose(tire.cornering_stiffness(Fn), Ca, rtol=1e-12)
    np.testing.assert_allclose(jax.grad(lambda s: tire.longitudinal(s, Fn, VX))(0.0), Cs, rtol=1e-12)


def test_square_root_patch_makes_the_stiffnesses_proportional_to_the_load():
    # the distributed LuGre model's σ0 is per unit normal load: C ∝ F_n (Canudas-de-Wit et al.)
    loads = np.array([0.4, 1.0, 1.6]) * FN0
    per_load = np.array([float(LOADED.cornering_stiffness(F)) / F for F in loads])
    np.testing.assert_allclose(per_load, per_load[1], rtol=1e-12)
    np.testing.assert_allclose(per_load[1], 15.0, rtol=1e-12)  # (3/4)·100·0.20 = 15 per rad


@pytest.mark.parametrize("alpha", [0.0, 0.1, -0.3])
def test_load_dependent_locked_wheel_slides_with_the_scaled_stribeck_friction(alpha):
    Fn = 1.4 * FN0
    Fx, Fy = LOADED.forces(alpha, -1.0, Fn, VX)
    g = (1.0 - 0.08 * 0.4) * stribeck_np(VX / np.cos(alpha))
    np.testing.assert_allclose((Fx, Fy), (-g * Fn * np.cos(alpha), g * Fn * np.sin(alpha)),
                               rtol=1e-12, atol=1e-9)


def test_load_dependent_full_sliding_starts_at_the_closed_form_slip():
    # θ_s = 1 at a traction slip s* = 4 k μ_s F_n L/(σ0x F_n0 L_n²), = 4 k μ_s/(σ0x L) for q = 1/2
    for load in (0.6, 1.0, 1.5):
        Fn = load * FN0
        k = 1.0 - 0.08 * (load - 1.0)
        s_star = 4 * k * 1.2 / (150.0 * 0.20)
        np.testing.assert_allclose(LOADED.critical_length(0.0, 0.999 * s_star, Fn, VX) /
                                   LOADED.patch_length(Fn), 1e-3, rtol=1e-6)
        assert float(LOADED.critical_length(0.0, 1.001 * s_star, Fn, VX)) == 0.0


def test_load_dependent_closed_form_matches_quadrature_and_the_1d_steady_state():
    assert_closed_form_matches_quadrature(LOADED, [1.0, 0.5, 1.5, 1.0, 1.2, 0.8, 1.0, 2.0])
    slips = jnp.linspace(-1.0, 1.0, 41)
    for load in (0.5, 1.0, 1.5):
        Fx, Fy = jax.jit(LOADED.forces)(0.0, slips, load * FN0, VX)
        np.testing.assert_allclose(Fx, LOADED.longitudinal(slips, load * FN0, VX), rtol=1e-12,
                                   atol=1e-9)
        np.testing.assert_array_equal(Fy, 0.0)


@pytest.mark.parametrize("alpha, slip", [(0.0, -0.05), (0.08, -0.02), (0.2, 0.0)])
def test_load_dependent_deformation_vanishes_at_the_trailing_edge_of_the_loaded_patch(alpha, slip):
    for load in (0.5, 1.5):
        Fn = load * FN0
        Ln = float(LOADED.patch_length(Fn))
        np.testing.assert_allclose(Ln, 0.20 * np.sqrt(load), rtol=1e-14)
        zx, zy = LOADED.deformation(Ln, alpha, slip, Fn, VX)
        np.testing.assert_allclose((zx, zy), (0.0, 0.0), atol=1e-18)


def test_load_dependent_peak_friction_falls_with_load_like_the_reconstruction_table():
    # docs/paper.md §3.5 (load-independent patch): peak braking F_x/F_n 1.00, 0.95, 0.92 at
    # F_n/F_n0 = 0.5, 1, 1.5; the square-root patch alone keeps it at 0.95, mu_load restores it
    s = jnp.linspace(-0.5, 0.0, 4001)
    peaks = [float(jnp.max(-LOADED.longitudinal(s, load * FN0, VX))) / (load * FN0)
             for load in (0.5, 1.0, 1.5)]
    np.testing.assert_allclose(peaks, [1.00, 0.95, 0.92], atol=0.015)
    flat = HybridLuGre(patch_exponent=0.5)
    flat_peaks = [float(jnp.max(-flat.longitudinal(s, load * FN0, VX))) / (load * FN0)
                  for load in (0.5, 1.0, 1.5)]
    np.testing.assert_allclose(flat_peaks, 0.95, atol=0.006)


def test_load_dependent_tire_is_finite_with_finite_gradients_at_zero_load():
    for alpha, slip in ((0.0, 0.0), (0.1, -0.1), (0.05, 1.0)):
        jac = jax.jacfwd(lambda x: jnp.stack(LOADED.forces(x[0], x[1], x[2], VX)))(
            jnp.array([alpha, slip, FN0]))
        assert np.all(np.isfinite(jac))
        np.testing.assert_array_equal(LOADED.forces(alpha, slip, 0.0, VX), (0.0, 0.0))
    with pytest.raises(ValueError, match=r"HybridLuGre\.patch_exponent must be in \[0, 1\]"):
        HybridLuGre(patch_exponent=1.5)
    with pytest.raises(ValueError, match=r"HybridLuGre\.mu_load must be in \(-1, 1\)"):
        HybridLuGre(mu_load=-1.0)


# -- every tire -----------------------------------------------------------------------------------

TIRES = {
    "linear": Linear(C_alpha=15.0, C_s=22.0),
    "magic": MagicFormula(B=8.7, C=1.9, E=0.97, mu=0.91, Bx=14.0, Cx=1.65, Ex=0.3),
    "fiala": Fiala(C_alpha=15.0, mu=0.91),
    "hybrid": HybridLuGre(),
    "magic_load": MagicFormula(
        B=8.7, C=1.9, E=0.5, mu=0.91, load=pj.tires.MF52Load(
            Fz0=FN0, mu_dfz=-0.08, E_dfz=0.1, E_sgn=0.05, Ky2=1.7, mux=1.0, mux_dfz=-0.05,
            Kx_dfz=0.1, Kx_exp=-0.2)),
    "magic_tir": MagicFormula.from_tir(TIR / "chrono_Polaris_Pac02Tire.tir"),
}


@pytest.mark.parametrize("name", list(TIRES))
def test_jit_vmap_batch_matches_unbatched_calls(name):
    tire = TIRES[name]
    alpha = jnp.array([0.0, 0.05, -0.2, 0.3, 0.0, -0.01, 0.1])
    slip = jnp.array([0.0, -0.1, 0.05, -1.0, 1.0, 0.0, 0.6])
    Fz = jnp.array([FN0, 0.5 * FN0, 1.5 * FN0, FN0, 2000.0, 0.0, FN0])
    batched = jax.jit(jax.vmap(lambda a, s, f: tire.forces(a, s, f, VX)))(alpha, slip, Fz)
    for i in range(alpha.size):
        one = tire.forces(float(alpha[i]), float(slip[i]), float(Fz[i]), VX)
        np.testing.assert_allclose([b[i] for b in batched], one, rtol=1e-12, atol=1e-9)
        assert np.all(np.isfinite(one))


@pytest.mark.parametrize("name", ["fiala", "hybrid", "magic", "magic_load", "magic_tir"])
@pytest.mark.parametrize("alpha, slip", [(0.0, 0.0), (0.0, 1.0), (0.0, -1.0), (0.1, -1.0),
                                         (0.1, 1.0), (0.1, 0.0), (0.0, 0.05)])
def test_gradients_are_finite_at_zero_and_full_slip(name, alpha, slip):
    tire = TIRES[name]
    jac = jax.jacfwd(lambda x: jnp.stack(tire.forces(x[0], x[1], x[2], VX)))(
        jnp.array([alpha, slip, FN0]))
    assert np.all(np.isfinite(jac))
    grads = jax.grad(lambda t: sum(t.forces(alpha, slip, FN0, VX)))(tire)
    assert all(np.all(np.isfinite(g)) for g in jax.tree_util.tree_leaves(grads))


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: Fiala(C_alpha=15.0, mu=-1.0), r"Fiala\.mu must be > 0, got -1\.0"),
        (lambda: Fiala(C_alpha=float("nan")), r"Fiala\.C_alpha must be a finite number > 0, got nan"),
        (lambda: Fiala(C_alpha=15.0, C_s=0.0), r"Fiala\.C_s must be > 0, got 0\.0"),
        (lambda: HybridLuGre(mu_s=-0.2), r"HybridLuGre\.mu_s must be > 0, got -0\.2"),
        (lambda: HybridLuGre(sigma0x=float("nan")), r"HybridLuGre\.sigma0x must be a finite number"),
        (lambda: HybridLuGre(L=0.0), r"HybridLuGre\.L must be > 0 m, got 0\.0"),
        (lambda: HybridLuGre(sigma2y=-1.0), r"HybridLuGre\.sigma2y must be >= 0 s/m"),
        (lambda: Linear(C_alpha=-3.0), r"Linear\.C_alpha must be > 0, got -3\.0"),
        (lambda: MagicFormula(B=8.0, C=1.9, E=0.9, mu=float("nan")), r"MagicFormula\.mu"),
        (lambda: pj.tires.MF52Load(Fz0=-1.0), r"MF52Load\.Fz0 must be > 0 N, got -1\.0"),
        (lambda: pj.tires.MF52Load(Fz0=1.0, SHy=float("inf")), r"MF52Load\.SHy must be a finite number, got inf"),
        (lambda: MagicFormula(B=8.0, C=0.0, E=0.9), r"MagicFormula\.C must be > 0, got 0\.0"),
        (lambda: MagicFormula(B=8.0, C=1.9, E=1.1), r"MagicFormula\.E must be <= 1, got 1\.1"),
        (lambda: MagicFormula(B=8.0, C=1.9, E=0.9, Ex=1.5), r"MagicFormula\.Ex must be <= 1"),
        (lambda: pj.tires.MFCombinedX(B1=-1.0, C=1.0), r"MFCombinedX\.B1 must be > 0, got -1\.0"),
        (lambda: pj.tires.MFCombinedY(B1=5.0, C=1.0, V4=float("nan")), r"MFCombinedY\.V4"),
    ],
)
def test_bad_tire_parameters_name_the_parameter_and_value(make, match):
    with pytest.raises(ValueError, match=match):
        make()


# -- both axles in one evaluation -----------------------------------------------------------------


def _pairs():
    """(front, rear) pairs of one form (cast to arrays as a batch program casts them) and not."""
    cast = lambda t: cast_floats(t, jnp.float64)
    paper = pj.presets.ford_explorer_paper()
    tir = MagicFormula.from_tir(TIR / "externdata_sample.tir")
    mf = MagicFormula(B=10.0, C=1.9, E=0.97, mu=1.0)
    return {"hybrid": (cast(paper.front), cast(paper.rear)),
            "magic": (cast(mf), cast(MagicFormula(B=8.0, C=1.7, E=0.9, mu=0.9))),
            "tir": (cast(tir), cast(tir.mirrored())),
            "mixed": (cast(mf), cast(paper.rear))}


@pytest.mark.parametrize("name", ["hybrid", "magic", "tir", "mixed"])
def test_the_axle_pair_gives_each_axle_s_forces_and_derivatives(name):
    """`axle_pair_forces` against two `axle_forces` calls: the forces (to round-off: XLA may
    vectorise the stacked pair otherwise) and their derivatives along α, the slip and the tire's
    parameters (forward and reverse)."""
    from pendjax.tires.base import axle_pair_forces, same_form

    front, rear = _pairs()[name]
    assert same_form(front, rear) == (name != "mixed")
    alpha = (jnp.float64(0.03), jnp.float64(-0.07))
    slip, Fz = (jnp.float64(0.02), jnp.float64(-0.05)), (jnp.float64(9000.0), jnp.float64(7000.0))

    def pair(tires, a, s):
        (fxf, fyf), (fxr, fyr) = axle_pair_forces(tires[0], tires[1], a, s, Fz, VX)
        return jnp.stack([fxf, fyf, fxr, fyr])

    def apart(tires, a, s):
        f = [pj.tires.axle_forces(t, a[i], s[i], Fz[i], VX) for i, t in enumerate(tires)]
        return jnp.stack([f[0][0], f[0][1], f[1][0], f[1][1]])

    args = ((front, rear), alpha, slip)
    np.testing.assert_allclose(jax.jit(pair)(*args), apart(*args), rtol=1e-14)
    for d in (jax.jacfwd, jax.jacrev):
        got, want = d(pair, argnums=(0, 1, 2))(*args), d(apart, argnums=(0, 1, 2))(*args)
        for g, w in zip(jax.tree.leaves(got), jax.tree.leaves(want)):
            np.testing.assert_allclose(g, w, rtol=1e-12, atol=1e-9 * np.max(np.abs(w), initial=1.0))


def test_tires_of_other_fields_or_dtypes_are_not_stacked():
    """Python-number fields that differ (an eager model), another dtype, another type."""
    from pendjax.tires.base import same_form

    mf = MagicFormula(B=10.0, C=1.9, E=0.97, mu=1.0)
    assert same_form(mf, mf)
    assert not same_form(mf, MagicFormula(B=8.0, C=1.9, E=0.97, mu=1.0))
    f64 = cast_floats(mf, jnp.float64)
    assert not same_form(f64, cast_floats(mf, jnp.float32))
    assert not same_form(f64, cast_floats(Linear(C_alpha=80000.0, C_s=90000.0), jnp.float64))
