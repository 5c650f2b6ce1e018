"""Elementary functions used by the models, chosen in one place.

Tire models and the vehicle right-hand side take a `math` argument: `EXACT` (the jax.numpy
functions, the default everywhere) or a faster polynomial namespace for brute-force grids.
"""

from __future__ import annotations

from typing import NamedTuple
from collections.abc import Callable

import jax
import jax.numpy as jnp


class MathOps(NamedTuple):
    """A namespace of elementwise functions: sin, cos, tan, atan, exp, sqrt."""

    sin: Callable
    cos: Callable
    tan: Callable
    atan: Callable
    exp: Callable
    sqrt: Callable

    def __repr__(self) -> str:
        # pendjax's and JAX's functions by name, so that stored traces (pendjax.tracestore) are
        # found again; any other function prints with its address, so none of its traces is kept
        return "MathOps(" + ", ".join(f"{k}={_name(f)}" for k, f in zip(self._fields, self)) + ")"


def _name(fun) -> str:
    name = f"{getattr(fun, '__module__', '')}.{getattr(fun, '__qualname__', '<>')}"
    known = name.startswith(("pendjax.", "jax.")) and "<" not in name
    return name if known else object.__repr__(fun)


EXACT = MathOps(jnp.sin, jnp.cos, jnp.tan, jnp.arctan, jnp.exp, jnp.sqrt)
"""The library (XLA) functions: accurate to the last bit or two of the dtype."""


# -- FAST: polynomial functions for brute-force grids ----------------------------------------------
#
# Each function reduces its argument to a short interval and evaluates a near-minimax polynomial
# (Lawson-weighted least squares on Chebyshev nodes, float64 fit) with Horner's rule, in the dtype
# of the input. The whole computation is elementwise multiply/add/select, which XLA vectorises on
# CPUs, unlike its scalar-library sin/atan/tan. Errors of the polynomials themselves (the float64
# evaluation error; in float32 rounding dominates, see tests/test_fastmath.py):
#   sin, cos: |err| ≤ 3e-11 on any |x| ≤ 1e4 (reduction by the nearest multiple of π);
#   tan: relative 1e-10 for |x| < π/2 − 1e-3 (sin/cos of the reduced argument);
#   atan: |err| ≤ 1.6e-8 for all x (reduction to [0, 1] by atan x = π/2 − atan(1/x));
#   exp: relative 5e-11 on |x| ≤ 80 (reduction by multiples of ln 2, scaling by ldexp).

_SIN = (0.999999999978877, -0.16666666608845201, 0.008333330720975987, -0.00019840832860932426,
        2.7523972561640596e-06, -2.3868367887740166e-08)
"""sin y ≈ y·p(y²) on |y| ≤ π/2 (relative error 2e-11)."""
_COS = (0.9999999999992517, -0.49999999997026057, 0.041666666473422855, -0.0013888884180372721,
        2.480104067039216e-05, -2.7524697114574367e-07, 1.9907865386777417e-09)
"""cos y ≈ p(y²) on |y| ≤ π/2 (absolute error 8e-13)."""
_ATAN = (0.9999999847837553, -0.3333307343198674, 0.1999262061399545, -0.14203652172712203,
         0.1064095976909816, -0.07504343300074004, 0.04269204508990357, -0.016068929751476543,
         0.0028499604580747117)
"""atan z ≈ z·p(z²) on |z| ≤ 1 (relative error 1.5e-8)."""
_EXP = (0.9999999999616824, 1.0000000002430962, 0.5000000104536223, 0.16666665126134894,
        0.04166622542545754, 0.008333561090669904, 0.0013948183331094423, 0.00019775171375092663)
"""exp y ≈ p(y) on |y| ≤ ln(2)/2 (relative error 4e-11)."""

_PI_HI = 3.140625  # π split so that k·_PI_HI is exact for |k| < 2**13 (Cody–Waite reduction)
_PI_LO = 9.676535897932795e-4
_LN2_HI = 0.693145751953125
_LN2_LO = 1.4286068203094173e-06


def _horner(coeffs, z):
    acc = jnp.full_like(z, coeffs[-1])
    for c in coeffs[-2::-1]:
        acc = acc * z + c
    return acc


def _reduce_pi(x):
    """(y, sign) with x = y + kπ, |y| ≤ π/2, sign = (−1)^k."""
    x = jnp.asarray(x)
    x = x if jnp.issubdtype(x.dtype, jnp.floating) else x.astype(float)
    k = jnp.round(x * (1.0 / jnp.pi))
    y = (x - k * _PI_HI) - k * _PI_LO
    odd = jnp.abs(k - 2.0 * jnp.round(0.5 * k)) > 0.5
    return y, jnp.where(odd, -1.0, 1.0).astype(y.dtype)


def _sin_reduced(y):
    return y * _horner(_SIN, y * y)


def _cos_reduced(y):
    return _horner(_COS, y * y)


def fast_sin(x):
    """Polynomial sin (range reduction by π, odd degree-11 polynomial)."""
    y, sign = _reduce_pi(x)
    return sign * _sin_reduced(y)


def fast_cos(x):
    """Polynomial cos (range reduction by π, even degree-12 polynomial)."""
    y, sign = _reduce_pi(x)
    return sign * _cos_reduced(y)


def fast_tan(x):
    """Polynomial tan as sin/cos of the same reduced argument (the sign (−1)^k cancels)."""
    y, _ = _reduce_pi(x)
    return _sin_reduced(y) / _cos_reduced(y)


def fast_atan(x):
    """Polynomial atan: z = min(|x|, 1)/max(|x|, 1) ∈ [0, 1], odd degree-17 polynomial in z, and
    atan|x| = π/2 − atan(1/|x|) for |x| > 1."""
    x = jnp.asarray(x)
    a = jnp.abs(x)
    z = jnp.minimum(a, 1.0) / jnp.maximum(a, 1.0)
    p = z * _horner(_ATAN, z * z)
    return jnp.copysign(jnp.where(a > 1.0, 0.5 * jnp.pi - p, p), x)


def fast_exp(x):
    """Polynomial exp: x = k ln 2 + y, |y| ≤ ln(2)/2, degree-7 polynomial times 2^k.

    2^k is built from its exponent bits (k clipped to the normal range, so |x| ≲ 87 in float32).
    """
    x = jnp.asarray(x)
    k = jnp.round(x * (1.0 / 0.6931471805599453))
    y = (x - k * _LN2_HI) - k * _LN2_LO
    info = jnp.finfo(y.dtype)
    itype = jnp.int64 if info.bits == 64 else jnp.int32
    ki = jnp.clip(k, info.minexp, info.maxexp - 1).astype(itype)
    scale = jax.lax.bitcast_convert_type((ki - (info.minexp - 1)) << info.nmant, y.dtype)
    return _horner(_EXP, y) * scale


FAST = MathOps(fast_sin, fast_cos, fast_tan, fast_atan, fast_exp, jnp.sqrt)
"""Polynomial sin, cos, tan, atan and exp (sqrt is the hardware one), for brute-force grids.

Meant for float32 (errors at the level of float32 rounding); accuracy against the library functions
is tested in tests/test_fastmath.py over the arguments the (β_r, r) model produces.
"""
