"""Pacejka's Magic Formula: the simplified form (B, C, E, D = μ F_z) and the MF 5.2 / 6.1 pure-slip
model (load dependence, shifts), with combined slip by the similarity method or MF's weighting
functions.

Pure lateral slip, simplified form (docs/model.md §4), α in rad:

    F_y0(α) = μ F_z sin(C atan(B α − E (B α − atan(B α))))

and the same shape in the slip ratio s for F_x0 with (B_x, C_x, E_x). With an `MF52Load` the
coefficients depend on the load and the curves are shifted (Pacejka, *Tire and Vehicle Dynamics*,
2nd/3rd ed., §4.3.2; see `MF52Load`):

    F_y0 = D_y sin(C_y atan(B_y α_y − E_y (B_y α_y − atan(B_y α_y)))) + S_Vy,   α_y = α + S_Hy

(and F_x0 likewise in κ_x = κ + S_Hx). Combined slip, by default, is the similarity method with
scaled theoretical slips (Pacejka, 2002, §4.3.2): σ_x = B_x κ_x, σ_y = B_y α_y, ρ = ‖(σ_x, σ_y)‖,

    F_x = D_x (σ_x/ρ) sin(C_x atan(ρ − E_x(ρ − atan ρ))) + S_Vx,
    F_y = D_y (σ_y/ρ) sin(C_y atan(ρ − E_y(ρ − atan ρ))) + S_Vy,

so (F_x − S_Vx)²/D_x² + (F_y − S_Vy)²/D_y² ≤ 1 (in the simplified form |F| ≤ μ F_z) and, without
shifts, F_y(α, 0) is exactly the pure formula; with shifts F_y(α, s = 0) differs from F_y0 at
relative order (B_x S_Hx)² (and F_x(0, s) from F_x0 at order (B_y S_Hy)²). With the weighting
functions of MF 5.2 (`MFCombinedX`, `MFCombinedY`) a component is instead F_x = G_xα F_x0 and
F_y = G_yκ F_y0 + S_Vyκ, which reduce exactly to the pure curves.

Every curvature factor E is clipped to ≤ 1 where it is evaluated (Pacejka's bound, as MF-Tyre
does); the shape factor C may be any value > 0 (Pacejka's only condition): C = 2 makes the force
fall back to zero at large slip and C > 2 reverses its sign there.
"""

from __future__ import annotations

import dataclasses
import warnings
from types import MappingProxyType
from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._validate import check, check_physical
from ..fastmath import EXACT
from .base import AbstractTire
from .mf_from_tir import magic_formula_parameters, scaling_factors, unscaled
from .mf_scaling import MFScaling
from .tir import TirFile, read_tir

_KAPPA_DENOMINATOR_MIN = 1e-6
"""1 − s is floored here in κ = s/(1 − s), so a spinning wheel (s = 1) has a finite κ = 10⁶."""


def _finite(owner, name, value):
    check(owner, name, value, np.isfinite, "")


def _coefficients(owner, obj, quantities):
    """Each MF coefficient of `quantities` (field → quantity) finite, then every field within
    its range (`PHYSICAL_BOUNDS`)."""
    for name, quantity in quantities.items():
        if quantity == "mf_coefficient" and getattr(obj, name) is not None:
            _finite(owner, name, getattr(obj, name))
    check_physical(owner, obj, quantities)


def _table(special: dict, coefficients) -> MappingProxyType:
    """A `QUANTITIES` table: `special` and every name of `coefficients` an MF coefficient."""
    return MappingProxyType({**special, **dict.fromkeys(coefficients, "mf_coefficient")})


def _phase(u, E, math):
    """atan(u − E (u − atan u)) with E clipped to ≤ 1: the Magic Formula's inner angle."""
    E = jnp.minimum(E, 1.0)
    return math.atan(u - E * (u - math.atan(u)))


def _sin_curve(u, C, E, math):
    """sin(C atan(u − E (u − atan u))), the dimensionless Magic Formula curve of u = B·slip."""
    return math.sin(C * _phase(u, E, math))


def _cos_curve(u, C, E, math):
    """cos(C atan(u − E (u − atan u))), the weighting-function curve of MF's combined slip."""
    return math.cos(C * _phase(u, E, math))


def _cos_atan(x, math):
    """cos(atan x) = 1/√(1 + x²)."""
    return 1.0 / math.sqrt(1.0 + x * x)


def _stiffness_shape(x, p4, math):
    """sin(p4·atan x)/x (value p4 at x = 0): K_y(F_z)/F_z up to a constant, x = F_z/(PKY2 F_z0)."""
    nz = x != 0
    xs = jnp.where(nz, x, 1.0)
    return jnp.where(nz, math.sin(p4 * math.atan(xs)) / xs, p4)


class MF52Load(eqx.Module):
    """Load dependence, shifts and sign asymmetry of the Magic Formula, MF 5.2 / 6.1 pure slip at
    zero camber (Pacejka, *Tire and Vehicle Dynamics*, 2nd/3rd ed., eqs. 4.E9–4.E30).

    Used as `MagicFormula(..., load=MF52Load(...))`; the MagicFormula's `B`, `E`, `mu` (lateral)
    and `Bx`, `Ex` (longitudinal) are then the values at the nominal load `Fz0`. With
    dfz = (F_z − F_z0)/F_z0 and the formula's slips α (rad) and κ:

        mu_y(F_z) = mu + mu_dfz·dfz                                  (PDY1, PDY2)
        E_y       = (E + E_dfz·dfz)(1 − E_sgn·sgn α_y)                 (PEY1, PEY2, PEY3)
        K_y(F_z)  ∝ sin(Ky4·atan(F_z/(Ky2·F_z0)))                     (PKY1, PKY2, PKY4)
        B_y       = K_y/(C·mu_y·F_z);   D_y = mu_y F_z
        S_Hy      = SHy + SHy_dfz·dfz,   S_Vy = F_z (SVy + SVy_dfz·dfz)  (PHY1, PHY2, PVY1, PVY2)
        mu_x(F_z) = mux + mux_dfz·dfz                                (PDX1, PDX2)
        E_x       = (Ex + Ex_dfz·dfz + Ex_dfz2·dfz²)(1 − Ex_sgn·sgn κ_x)   (PEX1..PEX4)
        K_x(F_z)  ∝ F_z (1 + Kx_dfz·dfz)·exp(Kx_exp·dfz)             (PKX1, PKX2, PKX3)
        B_x       = K_x/(C_x·mu_x·F_z);  D_x = mu_x F_z
        S_Hx      = SHx + SHx_dfz·dfz,   S_Vx = F_z (SVx + SVx_dfz·dfz)  (PHX1, PHX2, PVX1, PVX2)

    with α_y = α + S_Hy and κ_x = κ + S_Hx.

    **Arguments:** `Fz0` nominal load, N, in (0, 1e+07]; `Ky2` (≠ 0; `None` holds B_y at its
    nominal value: K_y ∝ mu_y F_z), `Ky4` (default 2, its MF 5.2 value); `mux` (a friction
    coefficient, in (0, 5]; `None` takes the MagicFormula's `mu`); the others dimensionless,
    default 0 (no dependence, no shift). Shifts S_H are in the units of the slip (rad for α_y),
    S_V per newton of load. Every coefficient but `Fz0` and `mux` lies in [-1e+04, 1e+04]
    (`pendjax._validate.PHYSICAL_BOUNDS`).
    """

    Fz0: jax.Array | float
    mu_dfz: jax.Array | float = 0.0
    E_dfz: jax.Array | float = 0.0
    E_sgn: jax.Array | float = 0.0
    Ky2: jax.Array | float | None = None
    Ky4: jax.Array | float = 2.0
    SHy: jax.Array | float = 0.0
    SHy_dfz: jax.Array | float = 0.0
    SVy: jax.Array | float = 0.0
    SVy_dfz: jax.Array | float = 0.0
    mux: jax.Array | float | None = None
    mux_dfz: jax.Array | float = 0.0
    Ex_dfz: jax.Array | float = 0.0
    Ex_dfz2: jax.Array | float = 0.0
    Ex_sgn: jax.Array | float = 0.0
    Kx_dfz: jax.Array | float = 0.0
    Kx_exp: jax.Array | float = 0.0
    SHx: jax.Array | float = 0.0
    SHx_dfz: jax.Array | float = 0.0
    SVx: jax.Array | float = 0.0
    SVx_dfz: jax.Array | float = 0.0
    QUANTITIES: ClassVar = _table({"Fz0": "load", "mux": "friction"}, (
        "mu_dfz", "E_dfz", "E_sgn", "Ky2", "Ky4", "SHy", "SHy_dfz", "SVy",
        "SVy_dfz", "mux_dfz", "Ex_dfz", "Ex_dfz2", "Ex_sgn", "Kx_dfz", "Kx_exp", "SHx",
        "SHx_dfz", "SVx", "SVx_dfz"))

    def __check_init__(self):
        check("MF52Load", "Fz0", self.Fz0, lambda a: a > 0, "> 0 N")
        if self.Ky2 is not None:
            check("MF52Load", "Ky2", self.Ky2, lambda a: a != 0, "!= 0")
        if self.mux is not None:
            check("MF52Load", "mux", self.mux, lambda a: a > 0, "> 0")
        _coefficients("MF52Load", self, self.QUANTITIES)

    def dfz(self, Fz):
        """Relative load change (F_z − F_z0)/F_z0."""
        return (Fz - self.Fz0) / self.Fz0

    def lateral(self, mf, a, Fz, math=EXACT):
        """(B_y, C_y, E_y, D_y, S_Hy, S_Vy) of MagicFormula `mf` at load `Fz` and slip `a`."""
        dfz = self.dfz(Fz)
        mu = mf.mu + self.mu_dfz * dfz
        SH = self.SHy + self.SHy_dfz * dfz
        E = (mf.E + self.E_dfz * dfz) * (1.0 - self.E_sgn * jnp.sign(a + SH))
        B = mf.B
        if self.Ky2 is not None:  # B_y ∝ K_y/(mu_y F_z), relative to its value at F_z0
            shape = _stiffness_shape(Fz / (self.Ky2 * self.Fz0), self.Ky4, math)
            B = B * shape / _stiffness_shape(1.0 / self.Ky2, self.Ky4, math) * mf.mu / mu
        return B, mf.C, E, mu * Fz, SH, Fz * (self.SVy + self.SVy_dfz * dfz)

    def longitudinal(self, mf, k, Fz, math=EXACT):
        """(B_x, C_x, E_x, D_x, S_Hx, S_Vx) of MagicFormula `mf` at load `Fz` and slip `k`."""
        Bx, Cx, Ex = mf._long()
        dfz = self.dfz(Fz)
        mux0 = mf.mu if self.mux is None else self.mux
        mux = mux0 + self.mux_dfz * dfz
        SH = self.SHx + self.SHx_dfz * dfz
        Ex = (Ex + self.Ex_dfz * dfz + self.Ex_dfz2 * dfz * dfz) * (
            1.0 - self.Ex_sgn * jnp.sign(k + SH))
        Bx = Bx * (1.0 + self.Kx_dfz * dfz) * math.exp(self.Kx_exp * dfz) * mux0 / mux
        return Bx, Cx, Ex, mux * Fz, SH, Fz * (self.SVx + self.SVx_dfz * dfz)


class MFCombinedX(eqx.Module):
    """MF 5.2's weighting of F_x by the slip angle: F_x = G_xα F_x0 (Pacejka, eqs. 4.E50–4.E57).

        G_xα = cos(C atan(B α_S − E(B α_S − atan(B α_S))))
               / cos(C atan(B SH − E(B SH − atan(B SH))))
        B = B1 cos(atan(B2 κ)),  E = E + E_dfz·dfz (≤ 1),  α_S = α + SH

    **Arguments:** `B1` (RBX1·LXAL, > 0), `B2` (RBX2), `C` (RCX1; its sign does not matter, cos
    being even), `E` (REX1), `E_dfz` (REX2), `SH` (RHX1, rad); α and κ are the formula's slips
    (`MagicFormula`); each in [-1e+04, 1e+04] but `B1`, in (0, 1000] (`PHYSICAL_BOUNDS`).
    """

    B1: jax.Array | float
    C: jax.Array | float
    B2: jax.Array | float = 0.0
    E: jax.Array | float = 0.0
    E_dfz: jax.Array | float = 0.0
    SH: jax.Array | float = 0.0
    QUANTITIES: ClassVar = _table({"B1": "mf_stiffness"}, ("C", "B2", "E", "E_dfz", "SH"))

    def __check_init__(self):
        check("MFCombinedX", "B1", self.B1, lambda a: a > 0, "> 0")
        _coefficients("MFCombinedX", self, self.QUANTITIES)

    def weight(self, a, k, dfz, math=EXACT):
        """G_xα at slip angle `a`, slip `k` and relative load change `dfz`."""
        B = self.B1 * _cos_atan(self.B2 * k, math)
        E = self.E + self.E_dfz * dfz
        return (_cos_curve(B * (a + self.SH), self.C, E, math)
                / _cos_curve(B * self.SH, self.C, E, math))


class MFCombinedY(eqx.Module):
    """MF 5.2's weighting of F_y by the slip ratio: F_y = G_yκ F_y0 + S_Vyκ (eqs. 4.E58–4.E67).

        G_yκ = cos(C atan(B κ_S − E(B κ_S − atan(B κ_S))))
               / cos(C atan(B S_H − E(B S_H − atan(B S_H))))
        B = B1 cos(atan(B2 (α − B3))),  E = E + E_dfz·dfz (≤ 1),
        S_H = SH + SH_dfz·dfz,  κ_S = κ + S_H
        S_Vyκ = D_y (V1 + V2·dfz) cos(atan(V4 α)) sin(V5 atan(V6 κ)),  D_y = mu_y F_z

    **Arguments:** `B1` (RBY1·LYKA, > 0), `B2` (RBY2), `B3` (RBY3, rad), `C` (RCY1, any sign), `E`
    (REY1), `E_dfz` (REY2), `SH` (RHY1), `SH_dfz` (RHY2), `V1`, `V2` (RVY1·LVYKA, RVY2·LVYKA),
    `V4` (RVY4), `V5` (RVY5), `V6` (RVY6); each in [-1e+04, 1e+04] but `B1`, in (0, 1000].
    """

    B1: jax.Array | float
    C: jax.Array | float
    B2: jax.Array | float = 0.0
    B3: jax.Array | float = 0.0
    E: jax.Array | float = 0.0
    E_dfz: jax.Array | float = 0.0
    SH: jax.Array | float = 0.0
    SH_dfz: jax.Array | float = 0.0
    V1: jax.Array | float = 0.0
    V2: jax.Array | float = 0.0
    V4: jax.Array | float = 0.0
    V5: jax.Array | float = 0.0
    V6: jax.Array | float = 0.0
    QUANTITIES: ClassVar = _table({"B1": "mf_stiffness"}, ("C", "B2", "B3", "E", "E_dfz", "SH", "SH_dfz",
                                                           "V1", "V2", "V4", "V5", "V6"))

    def __check_init__(self):
        check("MFCombinedY", "B1", self.B1, lambda a: a > 0, "> 0")
        _coefficients("MFCombinedY", self, self.QUANTITIES)

    def weight(self, a, k, dfz, math=EXACT):
        """G_yκ at slip angle `a`, slip `k` and relative load change `dfz`."""
        B = self.B1 * _cos_atan(self.B2 * (a - self.B3), math)
        E = self.E + self.E_dfz * dfz
        SH = self.SH + self.SH_dfz * dfz
        return _cos_curve(B * (k + SH), self.C, E, math) / _cos_curve(B * SH, self.C, E, math)

    def kappa_force(self, a, k, dfz, D, math=EXACT):
        """S_Vyκ, N, the side force induced by the slip ratio, with D = mu_y F_z."""
        DV = D * (self.V1 + self.V2 * dfz) * _cos_atan(self.V4 * a, math)
        return DV * math.sin(self.V5 * math.atan(self.V6 * k))


class MagicFormula(AbstractTire):
    """Magic Formula tire: simplified (B, C, E, D = μ F_z) or MF 5.2 / 6.1 with `load`.

    **Arguments:**
    - `B`, `C`, `E`: lateral stiffness (in (0, 1000] 1/rad), shape (in (0, 10]) and curvature
      (in [-1000, 1]) factors (`pendjax._validate.PHYSICAL_BOUNDS`).
    - `mu`: peak friction coefficient, in (0, 5].
    - `Bx`, `Cx`, `Ex`: longitudinal factors; `None` takes the lateral value.
    - `load`: an `MF52Load` (load dependence and shifts; `B`, `E`, `mu`, `Bx`, `Ex` are then their
      values at its nominal load), or `None`: fixed coefficients, force linear in F_z.
    - `gx`, `gy`: `MFCombinedX` / `MFCombinedY` weighting functions for combined slip, or `None`
      (default): that component by the similarity method (module docstring).
    - `scaling`: an `MFScaling` (the scaling factors of a .tir file, `pendjax.tires.mf_scaling`),
      multiplied into the coefficients where the tire is evaluated (`scaled`), or `None`
      (default): the coefficients are used as given. With `scaling` the coefficients are the
      file's unscaled ones, and `load`, `Bx`, `Cx`, `Ex` and `load.mux` must be given.
    - `mf_slips` (static): `False` (default): the formula takes pendjax's slip angle α and slip
      ratio s as they are (docs/model.md §4). `True`: it takes MF-Tyre's slips, α* = tan α and the
      practical slip κ = (R_w ω − u)/u, which is κ = s under braking and κ = s/(1 − s) in
      traction (s > 0; 1 − s floored at 1e-6); this is what the coefficients of a .tir file expect
      (`from_tir` and `pendjax.presets.commonroad` set it).

    Forces are in N for α in rad (|α| < π/2), s in [−1, 1], F_z in N; `vx` is not used.
    """

    B: jax.Array | float
    C: jax.Array | float
    E: jax.Array | float
    mu: jax.Array | float = 1.0
    Bx: jax.Array | float | None = None
    Cx: jax.Array | float | None = None
    Ex: jax.Array | float | None = None
    load: MF52Load | None = None
    gx: MFCombinedX | None = None
    gy: MFCombinedY | None = None
    scaling: MFScaling | None = None
    mf_slips: bool = eqx.field(default=False, static=True)
    QUANTITIES: ClassVar = MappingProxyType({"B": "mf_stiffness", "C": "mf_shape",
                                             "E": "mf_curvature", "mu": "friction",
                                             "Bx": "mf_stiffness", "Cx": "mf_shape",
                                             "Ex": "mf_curvature"})

    def __check_init__(self):
        for name, ok, allowed in (("B", lambda a: a > 0, "> 0"), ("C", lambda a: a > 0, "> 0"),
                                  ("E", lambda a: a <= 1, "<= 1"), ("mu", lambda a: a > 0, "> 0")):
            check("MagicFormula", name, getattr(self, name), ok, allowed)
            value = getattr(self, name + "x", None) if name != "mu" else None
            if value is not None:
                check("MagicFormula", name + "x", value, ok, allowed)
        check_physical("MagicFormula", self, self.QUANTITIES)
        if not isinstance(self.mf_slips, bool):
            raise TypeError(f"MagicFormula.mf_slips must be True or False, got {self.mf_slips!r}")
        if self.scaling is not None:
            if self.load is None or self.load.mux is None or None in (self.Bx, self.Cx, self.Ex):
                raise ValueError("MagicFormula.scaling needs load (with mux), Bx, Cx and Ex: the "
                                 "coefficients of a .tir file that its scaling factors multiply")
            self.scaled()  # the scaled coefficients' checks (a traced value passes)

    def scaled(self) -> MagicFormula:
        """This tire with its `scaling` multiplied into the coefficients (itself without)."""
        return self if self.scaling is None else self.scaling.apply(self)

    @classmethod
    def from_tir(cls, source, side=None, *, scaling: bool = False) -> MagicFormula:
        """The Magic Formula of a TeimOrbit tire property file at zero camber.

        **Arguments:**
        - `source`: a .tir file (path) or a parsed `TirFile`.
        - `side`: None (the tire as the file describes it), 'left' or 'right' (mirrored when the
          file's TYRESIDE is the other side), or 'symmetric' (no conicity, ply-steer or other
          left/right asymmetry).
        - `scaling`: False (default): the file's scaling factors are folded into the
          coefficients. True: the coefficients are the file's unscaled ones and the factors are
          kept as the tire's `scaling` (an `MFScaling`), parameters like the others
          (`tires.rear.scaling.LMUY`); the forces are the same up to round-off.

        **Returns:** a `MagicFormula` with `load`, `gx` / `gy` where the file gives them, and
        `mf_slips=True`. See `pendjax.tires.mf_from_tir` for the keys read, the equations, the
        sign conventions and what is not modelled.

        **Raises** ValueError naming the file, section, key and value (see `read_tir` and
        `pendjax.tires.mf_from_tir.magic_formula_parameters`).
        """
        tir = source if isinstance(source, TirFile) else read_tir(source)
        p = magic_formula_parameters(tir, side)
        if scaling:  # checked with its factors above, read again without them
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # said by the first reading
                p = magic_formula_parameters(unscaled(tir), side)
        try:  # a coefficient outside its physical range: name the file
            factors = MFScaling(**scaling_factors(tir)) if scaling else None
            gx = None if p["gx"] is None else MFCombinedX(**p["gx"])
            gy = None if p["gy"] is None else MFCombinedY(**p["gy"])
            tire = cls(B=p["B"], C=p["C"], E=p["E"], mu=p["mu"], Bx=p["Bx"], Cx=p["Cx"],
                       Ex=p["Ex"], load=MF52Load(**p["load"]), gx=gx, gy=gy, scaling=factors,
                       mf_slips=p["mf_slips"])
        except ValueError as err:
            raise ValueError(f"{tir.path}: {err} (from its coefficients; pendjax.tires."
                             "mf_from_tir says which keys give it)") from None
        if p["transform"] == "mirror":
            return tire.mirrored()
        if p["transform"] == "symmetric":
            return tire.symmetric()
        return tire

    # -- the formula -------------------------------------------------------------------------------

    def _long(self):
        pick = lambda x, y: y if x is None else x
        return pick(self.Bx, self.B), pick(self.Cx, self.C), pick(self.Ex, self.E)

    def _slips(self, alpha, slip, math):
        """The formula's slips (α or tan α, s or κ), see `mf_slips`."""
        if not self.mf_slips:
            return alpha, slip
        slip = jnp.asarray(slip)
        kappa = jnp.where(slip > 0, slip / jnp.maximum(1.0 - slip, _KAPPA_DENOMINATOR_MIN), slip)
        return math.tan(alpha), kappa

    def _dfz(self, Fz):
        return 0.0 * Fz if self.load is None else self.load.dfz(Fz)

    def _lateral(self, a, Fz, math):
        if self.load is None:
            return self.B, self.C, self.E, self.mu * Fz, 0.0, 0.0
        return self.load.lateral(self, a, Fz, math)

    def _longitudinal(self, k, Fz, math):
        if self.load is None:
            return (*self._long(), self.mu * Fz, 0.0, 0.0)
        return self.load.longitudinal(self, k, Fz, math)

    def pure_lateral(self, alpha, Fz, math=EXACT):
        """F_y0, N: the lateral force at slip angle `alpha` (rad), zero slip ratio and load `Fz`."""
        if self.scaling is not None:
            return self.scaled().pure_lateral(alpha, Fz, math)
        a, _ = self._slips(alpha, 0.0, math)
        B, C, E, D, SH, SV = self._lateral(a, Fz, math)
        return D * _sin_curve(B * (a + SH), C, E, math) + SV

    def pure_longitudinal(self, slip, Fz, math=EXACT):
        """F_x0, N: the longitudinal force at slip ratio `slip`, zero slip angle and load `Fz`."""
        if self.scaling is not None:
            return self.scaled().pure_longitudinal(slip, Fz, math)
        _, k = self._slips(0.0, slip, math)
        B, C, E, D, SH, SV = self._longitudinal(k, Fz, math)
        return D * _sin_curve(B * (k + SH), C, E, math) + SV

    def forces(self, alpha, slip, Fz, vx, math=EXACT):
        """(F_x, F_y), N, at slip angle `alpha` (rad), slip ratio `slip`, load `Fz` (N); see the
        class and module docstrings. `vx` is not used."""
        if self.scaling is not None:
            return self.scaled().forces(alpha, slip, Fz, vx, math)
        del vx
        a, k = self._slips(alpha, slip, math)
        Bx, Cx, Ex, Dx, SHx, SVx = self._longitudinal(k, Fz, math)
        By, Cy, Ey, Dy, SHy, SVy = self._lateral(a, Fz, math)
        kx, ay = k + SHx, a + SHy
        if self.gx is None or self.gy is None:  # similarity method on the theoretical slips
            sx, sy = Bx * kx, By * ay
            rho2 = sx * sx + sy * sy
            tiny = rho2 < 1e-24
            rho = math.sqrt(jnp.where(tiny, 1.0, rho2))
            # F0(ρ)/ρ with its limit C at ρ → 0 (double-where keeps gradients finite)
            wx = jnp.where(tiny, Cx, _sin_curve(rho, Cx, Ex, math) / rho)
            wy = jnp.where(tiny, Cy, _sin_curve(rho, Cy, Ey, math) / rho)
        dfz = self._dfz(Fz)
        if self.gx is None:
            Fx = Dx * sx * wx + SVx
        else:
            Fx = self.gx.weight(a, k, dfz, math) * (Dx * _sin_curve(Bx * kx, Cx, Ex, math) + SVx)
        if self.gy is None:
            Fy = Dy * sy * wy + SVy
        else:
            Fy0 = Dy * _sin_curve(By * ay, Cy, Ey, math) + SVy
            Fy = self.gy.weight(a, k, dfz, math) * Fy0 + self.gy.kappa_force(a, k, dfz, Dy, math)
        return Fx, Fy

    # -- sides -------------------------------------------------------------------------------------

    def mirrored(self) -> MagicFormula:
        """The same tire mounted on the other side: F_y(α, s) → −F_y(−α, s), F_x(α, s) → F_x(−α, s).

        Negates the terms that are odd under the mirror (S_Hy, S_Vy, the E_y asymmetry, RHX1,
        RBY3, RVY1, RVY2); the simplified form is its own mirror image.
        """
        return self._map_asymmetric(lambda x: -x)

    def symmetric(self) -> MagicFormula:
        """This tire without left/right asymmetry: F_y odd and F_x even in α (the mirrored terms
        set to 0: no conicity, ply-steer, E_y asymmetry or shifted weighting functions)."""
        return self._map_asymmetric(lambda x: 0.0 * x)

    def _map_asymmetric(self, fn) -> MagicFormula:
        apply = lambda module, names: (None if module is None else dataclasses.replace(
            module, **{n: fn(getattr(module, n)) for n in names}))
        return dataclasses.replace(
            self, load=apply(self.load, ("SHy", "SHy_dfz", "SVy", "SVy_dfz", "E_sgn")),
            gx=apply(self.gx, ("SH",)), gy=apply(self.gy, ("B3", "V1", "V2")))


def magic_formula_from_tir(source, side=None) -> MagicFormula:
    """`MagicFormula.from_tir(source, side)`: the Magic Formula of a .tir file or `TirFile`."""
    return MagicFormula.from_tir(source, side)
