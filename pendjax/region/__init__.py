"""The stable region of the (β_r, r) model: certificates, the work queue, separatrices, summaries.

Data path: `prepare` (equilibria, primary branch, `certificates`, `separatrix`) → the labeller:
`queue` (RK4 work queue, `integrate`) over the grid's `points`, by the coarse-to-fine descent
(`refine`) or every point, then `recheck` (what the working precision or a fill could have got
wrong, at the certifying precision) → `summary`; `engine` composes them into `stable_region` and
`classify_states`.
"""

from ..grid import StateGrid as StateGrid
from ..grid import Window as Window
from .certificates import Certificates as Certificates
from .certificates import certificates_one as certificates_one
from .engine import certify as certify
from .engine import classify_states as classify_states
from .engine import label_grid as label_grid
from .engine import prepare as prepare
from .engine import stable_region as stable_region
from .prepare import Certified as Certified
from .prepare import Prepared as Prepared
from .prepare import certify_one as certify_one
from .prepare import prepare_one as prepare_one
from .points import How as How
from .points import LabelGrid as LabelGrid
from .queue import QueueStats as QueueStats
from .queue import run_jobs as run_jobs
from .queue import run_points as run_points
from .separatrix import Separatrix as Separatrix
from .separatrix import boundary_cells as boundary_cells
from .separatrix import separatrices_one as separatrices_one
from .separatrix import trace_separatrices as trace_separatrices
from .summary import COUNT_ORDER as COUNT_ORDER
from .summary import REASON_ORDER as REASON_ORDER
from .summary import LabelStats as LabelStats
from .summary import Region as Region
from .summary import RegionSummary as RegionSummary
from .summary import area_one as area_one
from .summary import summarise_one as summarise_one
from .traced import TracedOnce as TracedOnce
from .traced import traced_once as traced_once
