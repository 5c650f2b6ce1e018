"""Construction-time checks for parameter pytrees and query values that stay silent under tracing.

Checks run only on concrete values (Python numbers, numpy arrays, concrete jax arrays); inside
`jit`/`vmap`/`grad` the leaves are tracers and the value checks are skipped, so validation never
breaks a transformation. Only real, finite numbers pass: strings, booleans, complex numbers, None,
NaN and ±inf are refused with an error naming the field and the value.

Physical parameters are also held to `PHYSICAL_BOUNDS` (`check_physical`): generous ranges
that every real car and tire lies in, so absurd numbers (a mass of 1e308 kg, μ = 1e308,
I_z = 1e-300 kg m²), whose arithmetic would overflow, are refused where they are given.

numpy only: JAX is never imported here (a tracer can only exist once JAX is imported, so it is
looked up in `sys.modules`), so the numpy-only atlas readers use these checks too.
"""

from __future__ import annotations

import sys
from types import MappingProxyType

import numpy as np

from .conventions import Axis

_BOTH = (True, True)

PHYSICAL_BOUNDS = MappingProxyType({b.name: b for b in (
    Axis("mass", "m", "kg", "vehicle mass (a toy car to a mining truck)", 1.0, 1e6, _BOTH),
    Axis("yaw_inertia", "I_z", "kg m²", "yaw moment of inertia", 1e-3, 1e9, _BOTH),
    Axis("length", "l", "m", "a length of the car or its tires: l_f, l_r, track, wheel radius, "
         "contact patch", 1e-3, 100.0, _BOTH),
    Axis("height", "h", "m", "mass-centre height above ground", 0.0, 100.0, _BOTH),
    Axis("wheel_inertia", "I_w", "kg m²", "spin inertia of one wheel", 1e-6, 1e5, _BOTH),
    Axis("friction", "μ", "1", "friction coefficient", 0.0, 5.0, (False, True)),
    Axis("load", "F_z0", "N", "nominal or reference tire load", 0.0, 1e7, (False, True)),
    Axis("stiffness", "C", "N/rad", "tire slip stiffness at its reference load (per newton of "
         "load when that is 1 N)", 0.0, 1e9, (False, True)),
    Axis("mf_stiffness", "B", "1/rad", "Magic Formula stiffness factor", 0.0, 1e3, (False, True)),
    Axis("mf_shape", "C", "1", "Magic Formula shape factor", 0.0, 10.0, (False, True)),
    Axis("mf_curvature", "E", "1", "Magic Formula curvature factor", -1e3, 1.0, _BOTH),
    Axis("mf_coefficient", "p", "1", "Magic Formula load-dependence, shift or weighting "
         "coefficient", -1e4, 1e4, _BOTH),
    Axis("tir_scale", "λ", "1", "a .tir scaling factor of a shape, stiffness, friction or load",
         0.0, 1e3, (False, True)),
    Axis("tir_scale_signed", "λ", "1", "a .tir scaling factor of a curvature or shift", -1e3, 1e3,
         _BOTH),
    Axis("bristle_stiffness", "σ_0", "1/m", "LuGre bristle stiffness", 0.0, 1e6, (False, True)),
    Axis("bristle_damping", "σ_2", "s/m", "LuGre viscous damping", 0.0, 1e3, _BOTH),
    Axis("slip_speed", "v_s", "m/s", "Stribeck slip speed", 0.0, 1e3, (False, True)),
    Axis("exponent", "q", "1", "exponent of a friction or pressure law", 0.0, 10.0, (False, True)),
)})
"""Quantity → `conventions.Axis` with its unit and physical range, the one table of parameter
bounds (`check_physical`); the forward speed's range is `conventions.VX`. Units SI:

| quantity | unit | range |
| --- | --- | --- |
| mass | kg | [1, 1e6] |
| yaw_inertia | kg m² | [1e-3, 1e9] |
| length (l_f, l_r, T, R_w, patch L, W) | m | [1e-3, 100] |
| height | m | [0, 100] |
| wheel_inertia | kg m² | [1e-6, 1e5] |
| friction (μ, μ_s, μ_c) | 1 | (0, 5] |
| load (F_z0, F_n0, FNOMIN) | N | (0, 1e7] |
| stiffness (C_alpha, C_s) | N/rad | (0, 1e9] |
| mf_stiffness (B, Bx, B1) | 1/rad | (0, 1e3] |
| mf_shape (C, Cx) | 1 | (0, 10] |
| mf_curvature (E, Ex) | 1 | [-1e3, 1] |
| mf_coefficient (the other MF numbers) | 1 | [-1e4, 1e4] |
| tir_scale (LMUY, LKY, LFZO, ...: `MFScaling`) | 1 | (0, 1e3] |
| tir_scale_signed (LEY, LHY, LVY, ...) | 1 | [-1e3, 1e3] |
| bristle_stiffness (σ_0x, σ_0y) | 1/m | (0, 1e6] |
| bristle_damping (σ_2x, σ_2y) | s/m | [0, 1e3] |
| slip_speed (v_s) | m/s | (0, 1e3] |
| exponent (Stribeck) | 1 | (0, 10] |
"""

_NOT_NUMBERS = (str, bytes, bool, np.bool_)


def is_traced(*values) -> bool:
    """Whether any of `values`, or a leaf of their pytrees, is a JAX tracer (a value inside `jit`,
    `vmap` or `grad`). The one test of the package; JAX is looked up, never imported."""
    jax = sys.modules.get("jax")
    return jax is not None and any(isinstance(leaf, jax.core.Tracer)
                                   for leaf in jax.tree.leaves(values))


def real(value, where: str = "value"):
    """`value` as a numpy array of real numbers (its own dtype), or None for a tracer.

    Raises TypeError naming `where` for anything that is not a real number or array of them
    (strings, bytes, booleans, complex numbers, None, objects); a tracer of a non-real dtype
    too. Non-finite values pass (see `check`).
    """
    if is_traced(value):
        if np.dtype(value.dtype).kind not in "iuf":
            raise TypeError(f"{where} must be real numbers, got a traced array of dtype {value.dtype}")
        return None
    if isinstance(value, _NOT_NUMBERS) or value is None:
        raise TypeError(f"{where} must be a real number, got {value!r} ({type(value).__name__})")
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError) as err:
        raise TypeError(f"{where} must be a real number, got {value!r}") from err
    if arr.dtype.kind not in "iuf":
        shown = value if arr.size <= 5 else f"an array of {arr.size}"
        raise TypeError(f"{where} must be a real number or array of them, got {shown!r} "
                        f"(dtype {arr.dtype})")
    return arr


def concrete(value, where: str = "value"):
    """`value` as a float numpy array, or None when it is a tracer (inside a transformation);
    TypeError as `real`."""
    arr = real(value, where)
    return None if arr is None else arr.astype(float)


def check(owner: str, name: str, value, ok, allowed: str) -> None:
    """Raise ValueError naming `owner.name` and the value unless it is finite and `ok(array)`
    holds everywhere (TypeError if it is not a real number). `allowed` says in words what is
    accepted, e.g. "> 0"."""
    arr = concrete(value, f"{owner}.{name}")
    if arr is None:
        return
    finite = np.isfinite(arr)
    if not np.all(finite):
        shown = arr if arr.ndim == 0 else arr[~finite].ravel()[:5]
        raise ValueError(f"{owner}.{name} must be a finite number{' ' + allowed if allowed else ''}, "
                         f"got {shown.tolist()!r}")
    bad = ~np.asarray(ok(arr), dtype=bool)
    if np.any(bad):
        shown = arr if arr.ndim == 0 else arr[bad].ravel()[:5]
        raise ValueError(f"{owner}.{name} must be {allowed}, got {shown.tolist()!r}")


def check_axis(owner: str, axis, value) -> None:
    """`check` of a value against a `conventions.Axis` range."""
    check(owner, axis.name, value, axis.contains, axis.allowed)


def check_physical(owner: str, obj, quantities) -> None:
    """`check` of each field `name` of `obj` (skipping None) against the range of
    `PHYSICAL_BOUNDS[quantities[name]]`: ValueError naming `owner.name`, the value and the range
    with its unit. Run after a field's own checks (sign, finiteness), which say more."""
    for name, quantity in quantities.items():
        value, bound = getattr(obj, name), PHYSICAL_BOUNDS[quantity]
        if value is not None:
            check(owner, name, value, bound.contains, bound.allowed)


def number(value, where: str) -> float:
    """`value` as a Python float if it is one finite real number (not a string, boolean, array of
    several values, NaN or ±inf); else ValueError/TypeError naming `where` and the value."""
    arr = real(value, where)
    if arr is None or arr.size != 1:
        raise TypeError(f"{where} must be one number, got {value!r}")
    x = float(arr.reshape(()))
    if not np.isfinite(x):
        raise ValueError(f"{where} must be a finite number, got {x!r}")
    return x
