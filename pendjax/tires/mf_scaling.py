"""The scaling factors λ of a .tir file kept as parameters: `MFScaling`, a pytree of the factors
the Magic Formula reads ([SCALING_COEFFICIENTS], `pendjax.tires.mf_from_tir`), multiplied into a
`MagicFormula`'s coefficients where the tire is evaluated rather than when the file is read.

A `MagicFormula` with `scaling` (`MagicFormula.from_tir(..., scaling=True)`) holds the file's
unscaled coefficients (every λ = 1) and its factors as leaves, so a factor is a parameter path
(`tires.rear.scaling.LMUY`, dimensionless) that a sweep varies as a traced leaf and a
sensitivity differentiates. `MFScaling.apply` gives the tire with the factors folded in, the one
`from_tir` reads without `scaling` (equal up to round-off): with the factors of the equations of
`pendjax.tires.mf_from_tir`,

    B *= LKY/(LCY LMUY), C *= LCY, E *= LEY, mu *= LMUY, Bx *= LKX/(LCX LMUX), Cx *= LCX,
    Ex *= LEX; load: Fz0 *= LFZO, mu_dfz *= LMUY, E_dfz *= LEY, SHy(_dfz) *= LHY,
    SVy(_dfz) *= LVY LMUY, mux(_dfz) *= LMUX, Ex_dfz(2) *= LEX, SHx(_dfz) *= LHX,
    SVx(_dfz) *= LVX LMUX; gx.B1 *= LXAL; gy.B1 *= LYKA, gy.V1, gy.V2 *= LVYKA.

The factors that set a sign when the file is read (LMUX, LMUY, LKX, LKY) and those of a shape,
stiffness or load (LFZO, LCX, LCY, LXAL, LYKA) must be > 0; the others (curvature, shifts) any
number in [-1e3, 1e3] (`pendjax._validate.PHYSICAL_BOUNDS`: tir_scale, tir_scale_signed).
"""

from __future__ import annotations

import dataclasses
from types import MappingProxyType
from typing import ClassVar

import equinox as eqx
import jax

from .._validate import check, check_physical

POSITIVE = ("LFZO", "LCX", "LMUX", "LKX", "LCY", "LMUY", "LKY", "LXAL", "LYKA")
SIGNED = ("LEX", "LHX", "LVX", "LEY", "LHY", "LVY", "LVYKA")

_f = jax.Array | float


class MFScaling(eqx.Module):
    """The scaling factors of a .tir file that the Magic Formula reads (each 1 by default; see the
    module docstring for what each multiplies and its range)."""

    LFZO: _f = 1.0
    LCX: _f = 1.0
    LMUX: _f = 1.0
    LEX: _f = 1.0
    LKX: _f = 1.0
    LHX: _f = 1.0
    LVX: _f = 1.0
    LCY: _f = 1.0
    LMUY: _f = 1.0
    LEY: _f = 1.0
    LKY: _f = 1.0
    LHY: _f = 1.0
    LVY: _f = 1.0
    LXAL: _f = 1.0
    LYKA: _f = 1.0
    LVYKA: _f = 1.0
    QUANTITIES: ClassVar = MappingProxyType({**dict.fromkeys(POSITIVE, "tir_scale"),
                                             **dict.fromkeys(SIGNED, "tir_scale_signed")})
    LONG_NAMES: ClassVar = MappingProxyType({
        "LFZO": "scale of the nominal load", "LCX": "scale of the F_x shape factor",
        "LMUX": "scale of the F_x peak friction", "LEX": "scale of the F_x curvature factor",
        "LKX": "scale of the F_x slip stiffness", "LHX": "scale of the F_x horizontal shift",
        "LVX": "scale of the F_x vertical shift", "LCY": "scale of the F_y shape factor",
        "LMUY": "scale of the F_y peak friction", "LEY": "scale of the F_y curvature factor",
        "LKY": "scale of the cornering stiffness", "LHY": "scale of the F_y horizontal shift",
        "LVY": "scale of the F_y vertical shift", "LXAL": "scale of α's influence on F_x",
        "LYKA": "scale of κ's influence on F_y", "LVYKA": "scale of the κ-induced side force"})
    """Field → the long name of its parameter axis (`pendjax.parampath.parameter_axis`)."""

    def __check_init__(self):
        for name in POSITIVE:
            check("MFScaling", name, getattr(self, name), lambda a: a > 0, "> 0")
        check_physical("MFScaling", self, self.QUANTITIES)

    def apply(self, mf):
        """The `MagicFormula` `mf` (its unscaled coefficients, with `load`, `Bx`, `Cx`, `Ex`) with
        these factors multiplied in and no `scaling` (the module docstring's table)."""
        s, load = self, mf.load
        load = dataclasses.replace(
            load, Fz0=load.Fz0 * s.LFZO, mu_dfz=load.mu_dfz * s.LMUY, E_dfz=load.E_dfz * s.LEY,
            SHy=load.SHy * s.LHY, SHy_dfz=load.SHy_dfz * s.LHY, SVy=load.SVy * s.LVY * s.LMUY,
            SVy_dfz=load.SVy_dfz * s.LVY * s.LMUY, mux=load.mux * s.LMUX,
            mux_dfz=load.mux_dfz * s.LMUX, Ex_dfz=load.Ex_dfz * s.LEX,
            Ex_dfz2=load.Ex_dfz2 * s.LEX, SHx=load.SHx * s.LHX, SHx_dfz=load.SHx_dfz * s.LHX,
            SVx=load.SVx * s.LVX * s.LMUX, SVx_dfz=load.SVx_dfz * s.LVX * s.LMUX)
        gx = None if mf.gx is None else dataclasses.replace(mf.gx, B1=mf.gx.B1 * s.LXAL)
        gy = None if mf.gy is None else dataclasses.replace(
            mf.gy, B1=mf.gy.B1 * s.LYKA, V1=mf.gy.V1 * s.LVYKA, V2=mf.gy.V2 * s.LVYKA)
        return dataclasses.replace(
            mf, B=mf.B * s.LKY / (s.LCY * s.LMUY), C=mf.C * s.LCY, E=mf.E * s.LEY,
            mu=mf.mu * s.LMUY, Bx=mf.Bx * s.LKX / (s.LCX * s.LMUX), Cx=mf.Cx * s.LCX,
            Ex=mf.Ex * s.LEX, load=load, gx=gx, gy=gy, scaling=None)
