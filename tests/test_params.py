"""Parameter pytrees: validation names the bad parameter and value, and never breaks tracing."""

import jax
import jax.numpy as jnp
import pytest

import pendjax as pj
from helpers import model_a


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(m=-1.0), r"Vehicle\.m must be > 0, got -1\.0"),
        (dict(Iz=0.0), r"Vehicle\.Iz must be > 0"),
        (dict(lf=float("nan")), r"Vehicle\.lf must be a finite number > 0, got nan"),
        (dict(h=-0.1), r"Vehicle\.h must be >= 0"),
        (dict(m=float("inf")), r"Vehicle\.m must be a finite number > 0, got inf"),
        (dict(Iz=-float("inf")), r"Vehicle\.Iz must be a finite number > 0, got -inf"),
    ],
)
def test_bad_vehicle_names_parameter_and_value(kwargs, match):
    base = dict(m=2000.0, Iz=3500.0, lf=1.3, lr=1.5, h=0.6)
    with pytest.raises(ValueError, match=match):
        pj.Vehicle(**{**base, **kwargs})


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(vx=0.0), r"Condition\.vx must be in \[0\.1, 1000\] m/s, got 0\.0"),
        (dict(vx=jnp.array([10.0, -3.0])), r"Condition\.vx must be in \[0\.1, 1000\] m/s, got "
                                           r"\[-3\.0\]"),
        (dict(slip_f=1.5), r"Condition\.slip_f must be in \[-1, 1\], got 1\.5"),
        (dict(slip_r=float("nan")), r"Condition\.slip_r must be a finite number"),
        (dict(vx=float("inf")), r"Condition\.vx must be a finite number in \[0\.1, 1000\] m/s, "
                                r"got inf"),
        (dict(delta=jnp.array([0.0, jnp.inf])), r"Condition\.delta must be a finite number.*\[inf\]"),
        (dict(load_shift=1.2), r"Condition\.load_shift must be in \(-1, 1\)"),
    ],
)
def test_bad_condition_names_parameter_and_value(kwargs, match):
    with pytest.raises(ValueError, match=match):
        pj.Condition(**kwargs)


@pytest.mark.parametrize("value", ["25", b"25", True, False, 1 + 2j, None, [1.0, "x"]])
def test_non_numbers_posing_as_numbers_are_refused(value):
    with pytest.raises(TypeError, match=r"Condition\.vx must be a real number"):
        pj.Condition(vx=value)
    with pytest.raises(TypeError, match=r"Vehicle\.m must be a real number"):
        pj.Vehicle(m=value, Iz=3500.0, lf=1.3, lr=1.5)


def test_load_shift_larger_than_an_axle_load_is_rejected_by_the_model():
    model = model_a()  # lf/l = 0.464, lr/l = 0.536
    with pytest.raises(ValueError, match=r"load_shift must be in \(-0\.4643, 0\.5357\).*got 0\.6"):
        pj.equilibria(model, pj.Condition(load_shift=0.6))


def test_bad_tire_parameter_is_named():
    with pytest.raises(ValueError, match=r"MagicFormula\.mu must be > 0, got -0\.5"):
        pj.tires.MagicFormula(B=10.0, C=1.9, E=0.97, mu=-0.5)


def test_validation_is_silent_under_jit_vmap_and_grad():
    def build(vx, m):
        veh = pj.Vehicle(m=m, Iz=3500.0, lf=1.3, lr=1.5)
        tire = pj.tires.MagicFormula(B=10.0, C=1.9, E=0.97)
        model = pj.RearSlipModel(vehicle=veh, front=tire, rear=tire)
        return model.rhs(jnp.array([0.05, 0.1]), pj.Condition(vx=vx))[1]

    jax.jit(build)(25.0, 2000.0)
    jax.vmap(build, in_axes=(0, None))(jnp.array([10.0, 20.0]), 2000.0)
    assert jnp.isfinite(jax.grad(build, argnums=1)(25.0, 2000.0))


def test_condition_broadcasts_into_a_batch():
    cond = pj.Condition(delta=jnp.zeros((3, 1)), vx=jnp.linspace(10, 40, 4))
    assert cond.shape == (3, 4)
    assert cond.broadcast().slip_f.shape == (3, 4)


def test_broadcast_conditions_are_never_weakly_typed():
    """Python floats and float arrays give the same array types, hence one compiled function."""
    import jax.numpy as jnp

    from_floats = pj.Condition(vx=25.0).broadcast()
    from_arrays = pj.Condition(delta=jnp.float64(0.0), vx=jnp.float64(25.0), slip_f=jnp.float64(0.0),
                               slip_r=jnp.float64(0.0), load_shift=jnp.float64(0.0)).broadcast()
    for a, b in zip(jax.tree.leaves(from_floats), jax.tree.leaves(from_arrays)):
        assert a.dtype == b.dtype == jnp.float64 and not a.weak_type and not b.weak_type
    # a float32 field sets the dtype of Python-float fields beside it (they are weak)
    mixed = pj.Condition(vx=jnp.float32(25.0)).broadcast()
    assert {leaf.dtype for leaf in jax.tree.leaves(mixed)} == {jnp.dtype(jnp.float32)}
