"""Tire models: each a pytree with `forces(alpha, slip, Fz, vx) -> (Fx, Fy)` (see base.py)."""

from .base import Tire as Tire
from .base import axle_forces as axle_forces
from .linear import Linear as Linear
from .magic import MagicFormula as MagicFormula
