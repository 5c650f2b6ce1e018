"""The shape-annotated types of pendjax/_types.py hold for what the public functions return:
each field of a result is an instance of its jaxtyping annotation (dtype kind and named axes),
and an array of the wrong shape or dtype is not."""

import typing

import jax.numpy as jnp
import pytest

import pendjax as pj
from pendjax import equilibrium
from pendjax.region import engine

from helpers import model_a


@pytest.fixture(scope="module")
def batch():
    cond = pj.Condition(delta=jnp.array([0.0, 0.01, 0.02]), vx=25.0)
    return cond, pj.equilibria(model_a(), cond)


def test_equilibria_fields_have_their_annotated_types(batch):
    _, eq = batch
    hints = typing.get_type_hints(equilibrium.Equilibria)
    for name in ("points", "kind", "eigvals", "valid"):
        assert isinstance(getattr(eq, name), hints[name]), name
    assert eq.points.shape[0] == 3                                   # *batch is the condition's
    assert not isinstance(eq.points[..., 0], hints["points"])        # the last axis must be 2
    assert not isinstance(eq.points.astype(jnp.int32), hints["points"])   # and real
    assert not isinstance(eq.kind.astype(float), hints["kind"])      # codes are integers


def test_classify_states_returns_its_annotated_labels(batch):
    cond, _ = batch
    states = jnp.array([[0.05, 0.2], [0.3, -1.2], [0.0, 0.0]])
    labels = pj.classify_states(model_a(), states, cond)
    hint = typing.get_type_hints(engine.classify_states)["return"]
    assert isinstance(labels, hint) and labels.shape == (3,)
    assert not isinstance(labels.astype(float), hint)
