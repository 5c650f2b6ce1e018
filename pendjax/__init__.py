"""pendjax: stable regions of a car's yaw/lateral motion, in JAX."""

from . import tires
from .critical import CriticalSteering as CriticalSteering
from .critical import critical_steering as critical_steering
from .critical import critical_steering_info as critical_steering_info
from .critical import primary_equilibrium as primary_equilibrium
from .dynamics import RearSlipModel as RearSlipModel
from .equilibria import SADDLE as SADDLE
from .equilibria import STABLE as STABLE
from .equilibria import UNSTABLE as UNSTABLE
from .equilibria import Equilibria as Equilibria
from .equilibria import equilibria as equilibria
from .params import Condition as Condition
from .params import Vehicle as Vehicle

__version__ = "0.1.0"
