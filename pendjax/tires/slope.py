"""Tire forces whose derivative along the slip angle is a closed form (`jax.custom_jvp`).

In the (β_r, r) kernels the state and the steering angle reach a tire through its slip angle α
only (slip ratio, load and speed are fixed by the condition), so every Jacobian of the model
(equilibria, certificates, the continuation, the fold system) needs ∂F/∂α, N/rad, and nothing
else of the tire. `alpha_slope_forces` gives a tire's `forces` a JVP rule that takes the α
tangent from a closed form evaluated beside the value, on the value's own intermediates, and every
other tangent (slip ratio, load, speed, the tire's parameters: sensitivities and gradients with
respect to the model) from automatic differentiation of the plain forces, traced only where such
a tangent is not a symbolic zero. The rule is plain JAX, so it differentiates again (second
derivatives, reverse mode).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.custom_derivatives import SymbolicZero


def _instantiate(t):
    if not isinstance(t, SymbolicZero):
        return t
    return np.zeros(t.shape, t.dtype) if t.dtype == jax.dtypes.float0 else jnp.zeros(t.shape, t.dtype)


def alpha_slope_forces(plain, with_slope):
    """`forces(tire, alpha, slip, Fz, vx)` with the value of `plain` (same signature, returns
    (F_x, F_y) in N) and a JVP whose α part is `with_slope(tire, alpha, slip, Fz, vx)` =
    ((F_x, F_y), (∂F_x/∂α, ∂F_y/∂α)): its value must be `plain`'s (the same operations), its
    slopes in N/rad. The tire's array leaves are the differentiated arguments; its other leaves
    (Python numbers) stay constants of the program, as in `plain`."""

    def forces(tire, alpha, slip, Fz, vx):
        dynamic, static = eqx.partition(tire, eqx.is_array)
        join = lambda d: eqx.combine(d, static)
        fun = jax.custom_jvp(lambda d, *args: plain(join(d), *args))

        def jvp(primals, tangents):
            dynamic, alpha, slip, Fz, vx = primals
            tire = join(dynamic)
            value, slope = with_slope(tire, alpha, slip, Fz, vx)
            out = [jnp.zeros(jnp.shape(v), jnp.result_type(v)) for v in value]
            t_alpha, others = tangents[1], (tangents[0],) + tuple(tangents[2:])
            if not isinstance(t_alpha, SymbolicZero):
                out = [(d * t_alpha).astype(o.dtype) for d, o in zip(slope, out)]
            zero = lambda t: isinstance(t, SymbolicZero)
            if not all(zero(t) for t in jax.tree.leaves(others, is_leaf=zero)):
                rest = jax.tree.map(_instantiate, others, is_leaf=zero)
                _, extra = jax.jvp(lambda d, s, f, v: plain(join(d), alpha, s, f, v),
                                   (dynamic, slip, Fz, vx), rest)
                out = [o + e for o, e in zip(out, extra)]
            return value, tuple(out)

        fun.defjvp(jvp, symbolic_zeros=True)
        return fun(dynamic, alpha, slip, Fz, vx)

    return forces
