"""Manoeuvre simulation: the two-track vehicle, the MacAdam preview driver, velocity profiles and
the pendulum-turn comparison of Yi et al. (2012) §IV–V."""

from .brakes import BrakeSystem as BrakeSystem
from .brakes import typical_brakes as typical_brakes
from .driver import PreviewDriver as PreviewDriver
from .driver import cornering_stiffness as cornering_stiffness
from .pendulum import BRAKING_LIMIT as BRAKING_LIMIT
from .pendulum import REPORTED_LABELS as REPORTED_LABELS
from .pendulum import TYPICAL_AY_MAX as TYPICAL_AY_MAX
from .pendulum import DriverRun as DriverRun
from .pendulum import agility_correlations as agility_correlations
from .pendulum import compare as compare
from .pendulum import counterfactual_labels as counterfactual_labels
from .pendulum import default_tire as default_tire
from .pendulum import equilibrium_labeler as equilibrium_labeler
from .pendulum import explorer_twotrack as explorer_twotrack
from .pendulum import explorer_vehicle as explorer_vehicle
from .pendulum import ideal_brake_front as ideal_brake_front
from .pendulum import instant_conditions as instant_conditions
from .pendulum import paper_twotrack as paper_twotrack
from .pendulum import read_inputs as read_inputs
from .pendulum import rear_slip_model as rear_slip_model
from .pendulum import region_labeler as region_labeler
from .pendulum import run_racing as run_racing
from .pendulum import run_typical as run_typical
from .pendulum import typical_braking as typical_braking
from .pendulum import typical_driver as typical_driver
from .pendulum import with_vx_dot as with_vx_dot
from .profile import Track as Track
from .profile import velocity_profile as velocity_profile
from .twotrack import Inputs as Inputs
from .twotrack import OpenLoop as OpenLoop
from .twotrack import Signals as Signals
from .twotrack import TwoTrack as TwoTrack
from .twotrack import initial_state as initial_state
from .twotrack import simulate as simulate
