"""The stable region of the (β_r, r) model: grid classification, separatrices and summaries."""

from .classify import DIVERGED as DIVERGED
from .classify import NO_STABLE_REGION as NO_STABLE_REGION
from .classify import STABLE_STATE as STABLE_STATE
from .classify import UNDECIDED as UNDECIDED
from .classify import UNSTABLE_REGION_EXISTS as UNSTABLE_REGION_EXISTS
from .grid import StateGrid as StateGrid
from .separatrix import Separatrix as Separatrix
from .separatrix import boundary_cells as boundary_cells
from .separatrix import trace_separatrices as trace_separatrices
from .summary import COUNT_ORDER as COUNT_ORDER
from .summary import Region as Region
from .summary import classify_states as classify_states
from .summary import stable_region as stable_region
