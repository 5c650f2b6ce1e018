"""pendjax: stable regions of a car's yaw/lateral motion, in JAX."""

from . import tires
from .dynamics import RearSlipModel as RearSlipModel
from .equilibria import SADDLE as SADDLE
from .equilibria import STABLE as STABLE
from .equilibria import UNSTABLE as UNSTABLE
from .equilibria import Equilibria as Equilibria
from .equilibria import equilibria as equilibria
from .params import Condition as Condition
from .params import Vehicle as Vehicle

__version__ = "0.1.0"
