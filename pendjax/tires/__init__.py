"""Tire models: each a pytree with `forces(alpha, slip, Fz, vx) -> (Fx, Fy)` (see base.py)."""

from .base import Tire as Tire
from .base import axle_forces as axle_forces
from .fiala import Fiala as Fiala
from .linear import Linear as Linear
from .lugre import NOMINAL_LOAD as NOMINAL_LOAD
from .lugre import HybridLuGre as HybridLuGre
from .lugre import phi_parabolic as phi_parabolic
from .lugre import stribeck as stribeck
from .magic import MagicFormula as MagicFormula
from .tir import MF52Load as MF52Load
from .tir import TirFile as TirFile
from .tir import magic_formula_from_tir as magic_formula_from_tir
from .tir import read_tir as read_tir
