"""pendjax: stable regions of a car's yaw/lateral motion, in JAX.

The public API is re-exported here lazily (PEP 562): each name is imported from its module on first
use, so `import pendjax.lookup` (the numpy-only atlas lookup) does not import JAX. No exported
name is also a submodule's name (an imported submodule would shadow it): `pj.equilibria` is the
function of `pendjax.equilibrium`; `pendjax.sensitivity` is the module of `sensitivity.sensitivity`.
"""

import importlib

__version__ = "0.1.0"

_EXPORTS = {
    # parameters and models
    "Vehicle": "params", "Condition": "params", "RearSlipModel": "dynamics",
    # equilibria and the fold of the primary branch
    "Equilibria": "equilibrium", "equilibria": "equilibrium",
    "STABLE": "equilibrium", "SADDLE": "equilibrium", "UNSTABLE": "equilibrium",
    "CriticalSteering": "critical", "critical_steering": "critical",
    "critical_steering_info": "critical", "primary_equilibrium": "critical",
    # stable regions
    "StateGrid": "region", "Region": "region", "stable_region": "region", "classify_states": "region",
    "DIVERGED": "region", "UNDECIDED": "region", "STABLE_STATE": "region",
    "UNSTABLE_REGION_EXISTS": "region", "NO_STABLE_REGION": "region",
    # atlases and sensitivities
    "Atlas": "atlas.query", "Sensitivity": "sensitivity",
}
_SUBMODULES = ("agility", "atlas", "calibrate", "critical", "dynamics", "equilibrium", "gallery", "lookup",
               "manoeuvre", "params", "plot", "presets", "region", "sensitivity", "tires")

__all__ = sorted(set(_EXPORTS) | set(_SUBMODULES))


def __getattr__(name):
    if name in _EXPORTS:
        value = getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
    elif name in _SUBMODULES:
        value = importlib.import_module(f".{name}", __name__)
    else:
        raise AttributeError(f"module 'pendjax' has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__():
    return __all__
