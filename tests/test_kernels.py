"""The kernel layer: per-condition kernels compose under jit, vmap and grad without their wrappers,
and the batch wrapper only validates, pads and reshapes."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import pendjax as pj
from pendjax import _batch
from pendjax._batch import batched, flatten_conditions
from pendjax.critical import critical_steering_one
from pendjax.equilibrium import equilibria_one
from pendjax.region import programs
from pendjax.region.prepare import prepare_one
from pendjax.region.summary import area_one, summarise_one

from helpers import model_a

GRID = pj.StateGrid(beta_r=(-0.5, 0.5, 32), r=(-1.5, 1.5, 32))
CONDS = pj.Condition(delta=jnp.array([0.0, 0.01, 0.02]), vx=25.0, load_shift=-0.02)


def test_equilibria_kernel_under_plain_jit_vmap_equals_the_batch_function():
    model, opts = model_a(), pj.EquilibriumOptions()
    _, flat = flatten_conditions(CONDS)
    direct = jax.jit(jax.vmap(equilibria_one, in_axes=(None, 0, None)))(model, flat, opts)
    wrapped = pj.equilibria(model, CONDS, opts)
    np.testing.assert_array_equal(np.asarray(direct.kind), np.asarray(wrapped.kind))
    np.testing.assert_array_equal(np.asarray(direct.valid), np.asarray(wrapped.valid))
    # the same program up to XLA's vectorisation of a padded batch: equal to rounding
    np.testing.assert_allclose(np.asarray(direct.points), np.asarray(wrapped.points), rtol=1e-12,
                               atol=1e-15)
    np.testing.assert_allclose(np.asarray(direct.eigvals), np.asarray(wrapped.eigvals), rtol=1e-10,
                               atol=1e-12)


def test_prepare_and_summary_kernels_fuse_into_one_program_that_reproduces_stable_region():
    model = model_a()
    opts = pj.RegionOptions(grid=GRID, method="both")
    region = pj.stable_region(model, CONDS, options=opts)
    _, flat = flatten_conditions(CONDS)

    @jax.jit
    def fused(model, flat, labels):
        def one(c, lab):
            return summarise_one(lab, prepare_one(model, c, opts.preparation()), opts.summarising())
        return jax.vmap(one)(flat, labels)

    summary = fused(model, flat, region.labels)
    for name in ("r_lo", "r_hi", "area", "counts", "intervals", "n_intervals"):
        np.testing.assert_allclose(np.asarray(getattr(summary, name)), np.asarray(getattr(region.summary, name)),
                                   rtol=1e-12, atol=1e-14, err_msg=name)
    np.testing.assert_array_equal(np.asarray(summary.unexplained), np.asarray(region.summary.unexplained))


def test_equilibrium_kernel_gradient_matches_central_difference():
    model, opts = model_a(), pj.EquilibriumOptions()

    def saddle_r(vx):
        eq = equilibria_one(model, pj.Condition(delta=0.01, vx=vx, load_shift=-0.05), opts)
        is_saddle = eq.valid & (eq.kind == pj.SADDLE)
        return jnp.sum(jnp.where(is_saddle & (jnp.cumsum(is_saddle) == 2), eq.points[:, 1], 0.0))

    g = jax.jit(jax.grad(saddle_r))(25.0)
    h = 1e-4
    fd = (saddle_r(25.0 + h) - saddle_r(25.0 - h)) / (2 * h)
    np.testing.assert_allclose(float(g), float(fd), rtol=1e-6)


def test_critical_steering_kernel_gradient_in_speed_matches_central_difference():
    model, opts = model_a(), pj.ContinuationOptions()
    dc = lambda vx: critical_steering_one(model, pj.Condition(vx=vx, load_shift=-0.05), opts).delta_c
    g = jax.grad(dc)(25.0)
    h = 1e-3
    np.testing.assert_allclose(float(g), float((dc(25.0 + h) - dc(25.0 - h)) / (2 * h)), rtol=1e-5)
    assert float(g) < 0  # δ_c falls with speed


@pytest.mark.slow
def test_area_kernel_is_differentiable_in_the_condition():
    model = model_a()
    opts = pj.RegionOptions(grid=GRID, method="both",
                            separatrix=pj.SeparatrixOptions(steps=256, h=1.0 / 64))
    cond = pj.Condition(vx=25.0, load_shift=-0.02)
    stable = pj.stable_region(model, cond, options=opts).stable
    area = jax.jit(lambda vx: area_one(model, pj.Condition(vx=vx, load_shift=-0.02), opts, stable))
    g = jax.jacfwd(area)(25.0)
    h = 1e-3
    fd = (area(25.0 + h) - area(25.0 - h)) / (2 * h)
    np.testing.assert_allclose(float(g), float(fd), rtol=1e-4)
    assert float(g) < 0  # the region shrinks with speed


def test_batches_of_similar_size_share_one_compiled_program():
    model = model_a()
    pj.equilibria(model, pj.Condition(vx=jnp.array([20.0, 21.0, 22.0])))  # size 3 → bucket 4
    before = programs.traces()["equilibria"]
    pj.equilibria(model, pj.Condition(vx=jnp.array([23.0, 24.0, 25.0, 26.0])))
    pj.equilibria(model, pj.Condition(vx=jnp.array([27.0, 28.0, 29.0])))
    assert programs.traces()["equilibria"] == before


def test_a_batch_larger_than_a_slice_runs_slice_by_slice_with_the_same_results(monkeypatch):
    # a fresh batch function per slice size, so neither reuses the other's compiled program
    model, opts = model_a(), pj.EquilibriumOptions()
    cond = pj.Condition(delta=jnp.linspace(-0.03, 0.03, 13), vx=jnp.linspace(15.0, 35.0, 13))
    whole = batched(equilibria_one)(model, cond, opts)               # 13 -> 16 <= SLICE: one vmap
    padded = _batch.pad_batch(flatten_conditions(cond)[1], 16)

    def slice_loops(fn):  # top-level scans over 16 / 4 = 4 slices
        eqns = jax.make_jaxpr(fn.program.fun)(model, padded, opts).jaxpr.eqns
        return [e for e in eqns if e.primitive.name == "scan" and e.params["length"] == 4]

    assert not slice_loops(batched(equilibria_one))
    monkeypatch.setattr(_batch, "SLICE", 4)
    sliced_fn = batched(equilibria_one)
    sliced = sliced_fn(model, cond, opts)                             # 16 = 4 slices of 4
    assert len(slice_loops(sliced_fn)) == 1
    assert sliced.points.shape == whole.points.shape == (13, *whole.points.shape[1:])
    np.testing.assert_array_equal(np.asarray(sliced.kind), np.asarray(whole.kind))
    np.testing.assert_array_equal(np.asarray(sliced.valid), np.asarray(whole.valid))
    np.testing.assert_allclose(np.asarray(sliced.points), np.asarray(whole.points), rtol=1e-12,
                               atol=1e-15)


def test_batch_wrapper_validates_the_condition_against_the_model():
    with pytest.raises(ValueError, match=r"load_shift must be in \(-0\.4643, 0\.5357\)"):
        pj.equilibria(model_a(), pj.Condition(load_shift=jnp.array([0.0, 0.6])))
