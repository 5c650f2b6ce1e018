"""Parameter paths: every floating leaf named, read, replaced and described; bad paths refused."""

import equinox as eqx
import jax
import jax.numpy as jnp
import pytest

import pendjax as pj
from pendjax import parampath as P
from pendjax._batch import cast_floats
from helpers import model_a

LUGRE = pj.RearSlipModel(vehicle=pj.Vehicle(m=2000.0, Iz=3500.0, lf=1.3, lr=1.5),
                         front=pj.tires.Fiala(C_alpha=12.0, mu=0.9),
                         rear=pj.tires.HybridLuGre())
MF52 = pj.RearSlipModel(vehicle=pj.Vehicle(m=2000.0, Iz=3500.0, lf=1.3, lr=1.5),
                        front=pj.tires.MagicFormula(B=10.0, C=1.9, E=0.97, mu=1.0),
                        rear=pj.tires.MagicFormula(B=10.0, C=1.9, E=0.97, mu=1.0,
                                                   load=pj.tires.MF52Load(Fz0=4000.0, mu_dfz=-0.1)))


@pytest.mark.parametrize("model", [model_a(), LUGRE, MF52], ids=["mf", "lugre", "mf52"])
def test_paths_are_the_names_of_the_sensitivity_table(model):
    dyn, _ = eqx.partition(cast_floats(model, jnp.float64), eqx.is_inexact_array)
    names = [P.path_name(p) for p, _ in jax.tree_util.tree_flatten_with_path(dyn)[0]]
    assert list(P.parameter_paths(model)) == names


def test_get_and_set_reach_the_leaf_the_model_uses():
    model = model_a()
    assert P.get_parameter(model, "rear.mu") == model.rear.mu
    wet = P.set_parameter(model, "rear.mu", 0.5)
    assert wet.rear.mu == 0.5 and wet.front.mu == model.front.mu   # the front tire is its own leaf
    assert P.get_parameter(P.set_parameters(MF52, {"rear.load.mu_dfz": -0.2, "vehicle.lf": 1.2}),
                           "rear.load.mu_dfz") == -0.2
    # the field changes: the rear force at a slip angle scales with μ (D = μ F_z)
    fy = lambda m: m.rear.forces(0.05, 0.0, 4000.0, 25.0)[1]
    assert float(fy(wet)) == pytest.approx(0.5 / model.rear.mu * float(fy(model)), rel=1e-12)
    # a traced value passes through (no check), so one program serves every value
    f = jax.jit(lambda mu: fy(P.set_parameter(model, "rear.mu", mu)))
    assert float(f(0.5)) == pytest.approx(float(fy(wet)), rel=1e-12)


def test_a_concrete_value_is_checked_by_its_owner():
    with pytest.raises(ValueError, match=r"MagicFormula.mu must be > 0, got -1.0"):
        P.set_parameter(model_a(), "rear.mu", -1.0)
    with pytest.raises(ValueError, match=r"Vehicle.m must be in \[1, 1e\+06\] kg"):
        P.set_parameter(model_a(), "vehicle.m", 1e9)


def test_bad_paths_name_the_path_and_the_valid_ones():
    with pytest.raises(ValueError, match=r"unknown model parameter 'tire.rear.mu'.*tires\.rear\.mu"):
        P.get_parameter(model_a(), "tire.rear.mu")
    with pytest.raises(ValueError, match=r"'front.C_s'.*None in this model"):
        P.set_parameter(LUGRE, "front.C_s", 10.0)
    with pytest.raises(ValueError, match="unknown model parameter 'rear'"):
        P.get_parameter(model_a(), "rear")
    with pytest.raises(TypeError, match="non-empty string"):
        P.get_parameter(model_a(), 3)


def test_axes_carry_units_long_names_and_ranges():
    mu = P.parameter_axis(model_a(), "tires.rear.mu")
    assert (mu.name, mu.symbol, mu.units, mu.long_name) == (
        "tires.rear.mu", "μ", "1", "rear tire: friction coefficient (mu)")
    assert mu.allowed == "in (0, 5]"
    assert P.parameter_axis(model_a(), "vehicle.lf").units == "m"
    assert P.parameter_axis(LUGRE, "rear.sigma0y").units == "1/m"
    assert P.parameter_axis(LUGRE, "front.C_alpha").units == "N/rad"
    dfz = P.parameter_axis(MF52, "rear.load.mu_dfz")
    assert dfz.long_name.startswith("rear tire load: Magic Formula") and dfz.units == "1"
    # a field whose owner records no quantity says so
    assert P.parameter_axis(LUGRE, "rear.patch_exponent").units == "unknown"


def test_boxes_are_checked_against_the_physical_range():
    assert P.parameter_box(model_a(), {"rear.mu": (0.5, 1)}) == {"tires.rear.mu": (0.5, 1.0)}
    with pytest.raises(ValueError, match=r"over\['rear.mu'\].*-0.5 is outside.*in \(0, 5\]"):
        P.parameter_box(model_a(), {"rear.mu": (-0.5, 1.0)})
    tied = ("front.mu", "rear.mu")
    assert P.parameter_box(model_a(), {tied: (0.5, 1.0)}) == {("tires.front.mu", "tires.rear.mu"): (0.5, 1.0)}
    road = P.set_parameters(model_a(), {tied: 0.6})
    assert road.front.mu == road.rear.mu == 0.6
    with pytest.raises(ValueError, match=r"unknown model parameter 'rear.nu'"):
        P.parameter_box(model_a(), {("front.mu", "rear.nu"): (0.5, 1.0)})
    with pytest.raises(ValueError, match="pair"):
        P.parameter_box(model_a(), {"rear.mu": 0.5})
    with pytest.raises(ValueError, match="non-empty dict"):
        P.parameter_box(model_a(), {})


def test_the_canonical_spelling_names_the_tires_under_tires():
    model = model_a()
    assert "tires.rear.mu" in P.parameter_paths(model) and "vehicle.lf" in P.parameter_paths(model)
    assert not any(p.startswith(("front.", "rear.")) for p in P.parameter_paths(model))
    assert P.canonical("rear.mu") == "tires.rear.mu" and P.canonical("vehicle.lf") == "vehicle.lf"
    wet = P.set_parameter(model, "tires.rear.mu", 0.5)
    assert wet.rear.mu == 0.5 and P.get_parameter(wet, "rear.mu") == 0.5   # the alias
    assert P.parameter_axis(model, "rear.mu").name == "tires.rear.mu"
    with pytest.raises(ValueError, match=r"unknown model parameter 'tires.rear.nu'.*tires.rear.mu"):
        P.get_parameter(model, "tires.rear.nu")
