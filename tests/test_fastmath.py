"""FAST polynomial functions against the library functions over the arguments the model produces."""

import jax.numpy as jnp
import numpy as np
import pytest

import pendjax as pj
from pendjax.fastmath import EXACT, FAST

from helpers import model_a

# (name, input range, kind of error, float64 bound, float32 bound)
CASES = [
    ("sin", (-2 * np.pi, 2 * np.pi), "abs", 3e-11, 4e-7),   # sin(C atan(.)), C < 2; sin δ
    ("cos", (-2 * np.pi, 2 * np.pi), "abs", 3e-11, 4e-7),   # cos β_r, cos δ
    # tan β_r in the escape box; float32: cos(1.5) = 0.07 carries its rounding into the quotient
    ("tan", (-1.5, 1.5), "rel", 1e-9, 2e-6),
    ("atan", (-1e4, 1e4), "abs", 2e-8, 3e-7),               # slip-angle and Magic Formula arguments
    ("exp", (-80.0, 80.0), "rel", 5e-11, 6e-7),
]


def _errors(name, lo, hi, kind, dtype):
    x = np.concatenate([np.linspace(lo, hi, 400_001), np.geomspace(1e-8, min(hi, 1.0), 2001)])
    x = np.concatenate([x, -x]).astype(dtype)
    ref = getattr(np, {"atan": "arctan"}.get(name, name))(x.astype(np.float64))
    got = np.asarray(getattr(FAST, name)(jnp.asarray(x))).astype(np.float64)
    err = np.abs(got - ref)
    return err / np.maximum(np.abs(ref), 1e-30) if kind == "rel" else err


@pytest.mark.parametrize("name, rng, kind, bound64, bound32", CASES)
def test_fast_function_matches_library_float64(name, rng, kind, bound64, bound32):
    assert np.max(_errors(name, *rng, kind, np.float64)) < bound64


@pytest.mark.parametrize("name, rng, kind, bound64, bound32", CASES)
def test_fast_function_matches_library_float32(name, rng, kind, bound64, bound32):
    # a few float32 ulps: the polynomials are exact to float32 rounding
    assert np.max(_errors(name, *rng, kind, np.float32)) < bound32


def test_fast_rhs_matches_exact_rhs():
    model = model_a()
    rng = np.random.default_rng(0)
    x = jnp.asarray(np.stack([rng.uniform(-1.5, 1.5, 4000), rng.uniform(-4.5, 4.5, 4000)], -1))
    cond = pj.Condition(delta=0.05, vx=jnp.asarray(rng.uniform(5, 40, 4000)), slip_f=-0.1, slip_r=0.1,
                        load_shift=-0.05)
    exact = model.rhs(x, cond)
    fast = model.rhs(x, cond, math=FAST)
    scale = jnp.max(jnp.abs(exact), axis=0)
    assert float(jnp.max(jnp.abs(fast - exact) / scale)) < 1e-7
    assert model.rhs(x, cond, math=EXACT).dtype == jnp.float64
