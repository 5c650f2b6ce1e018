"""Sensitivities: gradients against central differences, and elasticities against scaling laws."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import pendjax as pj
from pendjax import sensitivity as S
from pendjax._batch import cast_floats
from pendjax.parampath import path_name
from helpers import Strip, model_a

COND = pj.Condition(vx=25.0, load_shift=-0.05)
"""Reference vehicle A under light braking: it has a fold (δ_c ≈ 0.9°)."""
COND_STEERED = pj.Condition(delta=0.01, vx=25.0, load_shift=-0.05)

SADDLE_R = S.equilibrium_coordinate(1, kind=pj.SADDLE, which=1)
"""r of the second saddle in β_r order (β_r > 0 side), rad/s."""
SADDLE_BETA = S.equilibrium_coordinate(0, kind=pj.SADDLE, which=1)
STABLE_R = S.equilibrium_coordinate(1, kind=pj.STABLE)
DELTA_C = S.critical_steering_angle()


def central_differences(quantity, model, cond, rel=1e-5):
    """{name: (y(p + h) − y(p − h))/(2h)} for every float leaf, h = rel·max(|p|, 1e-2); `quantity`
    is compiled once (the leaves are traced arrays) and evaluated at every perturbed point."""
    model, cond = cast_floats(model, jnp.float64), cast_floats(cond, jnp.float64)
    model, cond = jax.tree.map(jnp.asarray, (model, cond))
    evaluate = eqx.filter_jit(lambda m, c: quantity(m, c))
    dyn, static = eqx.partition(model, eqx.is_inexact_array)
    out = {}
    for prefix, tree, rebuild in (("", dyn, lambda t: (eqx.combine(t, static), cond)),
                                  ("cond.", cond, lambda t: (model, t))):
        leaves, treedef = jax.tree_util.tree_flatten_with_path(tree)
        values = [v for _, v in leaves]
        for i, (path, p) in enumerate(leaves):
            h = rel * max(abs(float(p)), 1e-2)
            ys = []
            for sign in (1.0, -1.0):
                vals = list(values)
                vals[i] = p + sign * h
                ys.append(float(evaluate(*rebuild(jax.tree.unflatten(jax.tree.structure(tree), vals)))))
            out[prefix + path_name(path)] = (ys[0] - ys[1]) / (2 * h)
    return out


def assert_matches_fd(sens, fd, rtol):
    """Every gradient equals its central difference: relative error < rtol on the parameters that
    matter (|elasticity| > 1e-4), and normalised error |Δg|·|p|/|y| < rtol·1e-2 on the rest."""
    y = abs(float(sens.value))
    rows = S.sensitivity_table(sens, sort=False)
    assert {r.name for r in rows} == set(fd)
    worst, worst_name = 0.0, None
    for r in rows:
        scale = max(abs(r.value), 1e-2) / y
        if abs(fd[r.name]) * scale > 1e-4:
            err = abs(r.gradient - fd[r.name]) / abs(fd[r.name])
            if err > worst:
                worst, worst_name = err, r.name
        else:
            assert abs(r.gradient - fd[r.name]) * scale < rtol * 1e-2, (r.name, r.gradient, fd[r.name])
    assert worst < rtol, f"max relative error {worst:.2e} (at {worst_name}) exceeds {rtol:.0e}"


# -- gradients against central differences ----------------------------------------------------------


@pytest.mark.parametrize("quantity,cond", [(SADDLE_R, COND_STEERED), (SADDLE_BETA, COND_STEERED),
                                           (STABLE_R, COND_STEERED)], ids=["saddle_r", "saddle_beta", "stable_r"])
def test_equilibrium_gradients_match_central_differences(quantity, cond):
    model = model_a()
    sens = S.sensitivity(quantity, model, cond)
    assert np.isfinite(float(sens.value))
    assert_matches_fd(sens, central_differences(quantity, model, cond), rtol=1e-6)


def test_critical_steering_gradients_match_central_differences():
    model = model_a()
    sens = S.sensitivity(DELTA_C, model, COND)
    assert np.isfinite(float(sens.value))
    assert_matches_fd(sens, central_differences(DELTA_C, model, COND), rtol=1e-5)
    # δ_c does not depend on the steering input it replaces
    assert float(sens.grad_cond.delta) == 0.0


def test_forward_and_reverse_mode_agree():
    model = model_a()
    rev = S.sensitivity(SADDLE_R, model, COND_STEERED)
    fwd = S.sensitivity(SADDLE_R, model, COND_STEERED, mode="forward")
    for a, b in zip(jax.tree.leaves((rev.grad_model, rev.grad_cond)), jax.tree.leaves((fwd.grad_model, fwd.grad_cond))):
        np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-14)


# -- elasticities against scaling laws ---------------------------------------------------------------
#
# With a tire force proportional to μ (Magic Formula with fixed B, C, E: F = μ F_z·shape), the
# equations are invariant under v_x → λ v_x, μ_f, μ_r → λ² μ_f, λ² μ_r, r → λ r (β_r unchanged,
# time → t/λ): α_f = δ − atan(tan β_r + l r/v_x) is unchanged, F_Y/(m v_x) and l_r ṙ/v_x scale
# like r. So every equilibrium β_r and δ_c are homogeneous of degree 0 and every equilibrium r of
# degree 1 in (v_x, μ_f, μ_r) with weights (1, 2, 2); Euler's relation gives
# e_vx + 2(e_μf + e_μr) = k. Equilibria do not involve I_z at all (ṙ = M_z/I_z = 0), and with forces
# linear in F_z ∝ m, F_Y/m and hence the equilibria do not depend on m either: e_Iz = e_m = 0.


def _euler_sum(sens):
    e = {r.name: r.elasticity for r in S.sensitivity_table(sens)}
    return e["cond.vx"] + 2 * (e["tires.front.mu"] + e["tires.rear.mu"]), e


@pytest.mark.parametrize("quantity,cond,degree", [(SADDLE_R, COND_STEERED, 1.0), (STABLE_R, COND_STEERED, 1.0),
                                                  (SADDLE_BETA, COND_STEERED, 0.0), (DELTA_C, COND, 0.0)],
                         ids=["saddle_r", "stable_r", "saddle_beta", "delta_c"])
def test_elasticities_obey_the_speed_friction_scaling_law(quantity, cond, degree):
    model = model_a()
    sens = S.sensitivity(quantity, model, cond)
    total, e = _euler_sum(sens)
    assert abs(total - degree) < 1e-8, f"e_vx + 2(e_muf + e_mur) = {total!r}, expected {degree}"
    assert abs(e["cond.vx"]) > 0.1  # the law is not satisfied trivially
    assert abs(e["vehicle.Iz"]) < 1e-10 and abs(e["vehicle.m"]) < 1e-10
    # the law itself, independently of any gradient: y(λ v_x, λ² μ) = λ^k y
    lam = 1.1
    scaled_model = eqx.tree_at(lambda m: (m.front.mu, m.rear.mu), model,
                               (lam**2 * model.front.mu, lam**2 * model.rear.mu))
    scaled_cond = eqx.tree_at(lambda c: c.vx, cond, lam * cond.vx)
    np.testing.assert_allclose(float(quantity(scaled_model, scaled_cond)), lam**degree * float(sens.value),
                               rtol=1e-9)


# -- the table -------------------------------------------------------------------------------------


def test_table_names_every_parameter_and_sorts_by_elasticity():
    sens = S.sensitivity(DELTA_C, model_a(), COND)
    rows = S.sensitivity_table(sens)
    names = [r.name for r in rows]
    assert set(names) >= {"vehicle.lf", "vehicle.Iz", "tires.front.B", "tires.rear.mu", "cond.vx", "cond.load_shift"}
    finite = [abs(r.elasticity) for r in rows if np.isfinite(r.elasticity)]
    assert finite == sorted(finite, reverse=True)
    by = {r.name: r for r in rows}
    # a parameter at zero has a gradient but no elasticity (log 0 undefined)
    assert np.isnan(by["cond.slip_r"].elasticity) and np.isfinite(by["cond.slip_r"].gradient)
    assert by["cond.vx"].value == 25.0
    np.testing.assert_allclose(by["cond.vx"].elasticity,
                               by["cond.vx"].gradient * 25.0 / float(sens.value), rtol=1e-12)
    assert "tires.rear.mu" in S.format_table(sens, top=3)


def test_batched_conditions_are_refused():
    with pytest.raises(ValueError, match="single condition"):
        S.sensitivity(DELTA_C, model_a(), pj.Condition(vx=jnp.array([20.0, 25.0])))


# -- the stable region's area -------------------------------------------------------------------------

AREA = S.region_area(pj.StateGrid(beta_r=(-0.5, 0.5, 64), r=(-1.5, 1.5, 64)),
                     pj.RegionOptions(separatrix=pj.SeparatrixOptions(steps=512, h=1.0 / 128)))


@pytest.fixture(scope="module")
def area_sensitivity():
    return S.sensitivity(AREA, model_a(), COND)


@pytest.mark.slow
def test_area_gradients_match_central_differences(area_sensitivity):
    sens = area_sensitivity
    region = AREA.region(model_a(), COND)
    assert int(region.summary.unexplained) == 0  # grid labels and separatrices agree
    np.testing.assert_allclose(float(sens.value), float(region.summary.area), rtol=1e-12)
    # differences of the area with the labels held (the function whose derivative this is)
    fixed = S.AreaWithLabels(AREA.options, region.stable)
    assert_matches_fd(sens, central_differences(fixed, model_a(), COND), rtol=1e-5)
    # the window clips the region: nothing outside the dynamics matters, and m, I_z enter only as
    # I_z/m for a load-linear tire (rhs invariant under m, I_z → λm, λI_z): e_m + e_Iz = 0
    e = {r.name: r.elasticity for r in S.sensitivity_table(sens)}
    assert abs(e["vehicle.m"]) > 0.1
    assert abs(e["vehicle.m"] + e["vehicle.Iz"]) < 1e-8, (e["vehicle.m"], e["vehicle.Iz"])
    assert e["vehicle.h"] == 0.0 and e["vehicle.Rw"] == 0.0


@pytest.mark.slow
def test_a_step_along_the_area_gradient_grows_the_region(area_sensitivity):
    sens = area_sensitivity
    model = sens.model
    dyn, static = eqx.partition(model, eqx.is_inexact_array)
    e = sens.elasticity_model
    eta = 0.01 / max(abs(float(x)) for x in jax.tree.leaves(e) if np.isfinite(x))
    # log p ← log p + η e_p: to first order Δ log A = η Σ e_p² > 0
    stepped = jax.tree.map(lambda p, ep: p * jnp.exp(eta * jnp.nan_to_num(ep)), dyn, e)
    predicted = float(sens.value) * eta * sum(float(x) ** 2 for x in jax.tree.leaves(e) if np.isfinite(x))
    new_area = float(AREA(eqx.combine(stepped, static), COND))
    gain = new_area - float(sens.value)
    assert gain > 0, f"area fell by {-gain:.3g} rad^2/s along its gradient"
    assert abs(gain - predicted) < 0.3 * predicted, (gain, predicted)


@pytest.mark.slow
def test_area_gradients_in_reverse_mode_equal_forward_mode_and_the_formula():
    # the strip |r| < ρ, ρ = c0 + c1 a + c2 a², spans the window's β_r width of 1 rad: the area
    # is 2ρ, so ∂A/∂c0 = 2, ∂A/∂c1 = 2a, ∂A/∂c2 = 2a², ∂A/∂a = 2(c1 + 2 c2 a), ∂A/∂s = 0
    area = S.region_area(pj.StateGrid(beta_r=(-0.5, 0.5, 9), r=(-1.5, 1.5, 31)),
                         pj.RegionOptions(separatrix=pj.SeparatrixOptions(steps=256, h=1.0 / 64)))
    model, cond = Strip(a=0.5, c2=0.2), pj.Condition()
    fixed = area.prepare(model, cond)
    rev = S.sensitivity(fixed, model, cond)                  # the default: one backward pass
    assert S.region_area.mode == S.AreaWithLabels.mode == "reverse"
    fwd = S.sensitivity(fixed, model, cond, mode="forward")
    rho = 0.76 + 0.3 * 0.5 + 0.2 * 0.25
    np.testing.assert_allclose(float(rev.value), 2 * rho, rtol=1e-9)
    g = rev.grad_model
    np.testing.assert_allclose([g.c0, g.c1, g.c2, g.a, g.s], [2.0, 1.0, 0.5, 2 * (0.3 + 0.2), 0.0],
                               rtol=1e-6, atol=1e-9)
    for r, f in zip(S.sensitivity_table(rev, sort=False), S.sensitivity_table(fwd, sort=False)):
        assert np.isfinite(r.gradient), r.name
        assert abs(r.gradient - f.gradient) <= 1e-10 * max(abs(f.gradient), 1.0), (r, f)


def test_without_a_fold_delta_c_and_its_gradients_are_nan():
    sens = S.sensitivity(DELTA_C, model_a(), pj.Condition(vx=25.0, load_shift=0.0))  # front-limited
    assert np.isnan(float(sens.value))
    assert all(np.isnan(r.gradient) for r in S.sensitivity_table(sens))
