"""Tire models: each an `AbstractTire` pytree with `forces(alpha, slip, Fz, vx, math) -> (Fx, Fy)`
(see base.py)."""

from .base import AbstractTire as AbstractTire
from .base import axle_forces as axle_forces
from .fiala import Fiala as Fiala
from .linear import Linear as Linear
from .lugre import NOMINAL_LOAD as NOMINAL_LOAD
from .lugre import HybridLuGre as HybridLuGre
from .lugre import phi_parabolic as phi_parabolic
from .lugre import stribeck as stribeck
from .magic import MagicFormula as MagicFormula
from .magic import MF52Load as MF52Load
from .magic import MFCombinedX as MFCombinedX
from .magic import MFCombinedY as MFCombinedY
from .magic import magic_formula_from_tir as magic_formula_from_tir
from .mf_scaling import MFScaling as MFScaling
from .tir import TirFile as TirFile
from .tir import parse_tir as parse_tir
from .tir import read_tir as read_tir
