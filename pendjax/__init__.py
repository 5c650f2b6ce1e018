"""pendjax: stable regions of a car's yaw/lateral motion, in JAX."""

from . import presets, tires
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
from . import region as region
from .region import DIVERGED as DIVERGED
from .region import NO_STABLE_REGION as NO_STABLE_REGION
from .region import STABLE_STATE as STABLE_STATE
from .region import UNDECIDED as UNDECIDED
from .region import UNSTABLE_REGION_EXISTS as UNSTABLE_REGION_EXISTS
from .region import Region as Region
from .region import StateGrid as StateGrid
from .region import classify_states as classify_states
from .region import stable_region as stable_region
