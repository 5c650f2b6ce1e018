"""pendjax: stable regions of a car's yaw/lateral motion, in JAX.

The public API is re-exported here lazily (PEP 562): each name is imported from its module on first
use, so `import pendjax.lookup` (the numpy-only atlas lookup) does not import JAX. No exported
name is also a submodule's name (an imported submodule would shadow it): `pj.equilibria` is the
function of `pendjax.equilibrium`; `pendjax.sensitivity` is the module of `sensitivity.sensitivity`.
"""

import importlib

__version__ = "0.1.0"

_EXPORTS = {
    # vocabulary and options
    "Label": "conventions", "Outcome": "conventions", "EquilibriumKind": "conventions",
    "ContinuationEvent": "conventions",
    "RegionOptions": "options", "EquilibriumOptions": "options", "ContinuationOptions": "options",
    "SeparatrixOptions": "options", "PrepareOptions": "options", "QueueOptions": "options",
    "LabelOptions": "options", "SummaryOptions": "options",
    # parameters and models
    "Vehicle": "params", "Condition": "params", "AbstractModel": "dynamics",
    "RearSlipModel": "dynamics",
    # equilibria and the fold of the primary branch
    "Equilibria": "equilibrium", "equilibria": "equilibrium",
    "STABLE": "conventions:EquilibriumKind.STABLE", "SADDLE": "conventions:EquilibriumKind.SADDLE",
    "UNSTABLE": "conventions:EquilibriumKind.UNSTABLE",
    "CriticalSteering": "critical", "critical_steering": "critical",
    "critical_steering_info": "critical", "primary_equilibrium": "critical",
    # stable regions
    "StateGrid": "grid", "Window": "grid", "Region": "region", "stable_region": "region",
    "classify_states": "region",
    "DIVERGED": "conventions:Outcome.DIVERGED", "UNDECIDED": "conventions:Outcome.UNDECIDED",
    "LIMIT_CYCLE": "conventions:Outcome.LIMIT_CYCLE",
    "STABLE_STATE": "conventions:Label.STABLE",
    "UNSTABLE_REGION_EXISTS": "conventions:Label.UNSTABLE_REGION_EXISTS",
    "NO_STABLE_REGION": "conventions:Label.NO_STABLE_REGION",
    # atlases and sensitivities
    "Atlas": "atlas.query", "Sensitivity": "sensitivity",
    # robust regions over a parameter box (parameters named by path: pendjax.parampath)
    "robust_region": "robust", "RobustRegion": "robust",
}
"""Exported name → its module (`module:attribute.path` where the name is an alias)."""
_SUBMODULES = ("agility", "atlas", "calibrate", "conventions", "critical", "dynamics",
               "equilibrium", "gallery", "grid", "lookup", "manoeuvre", "options", "parampath",
               "params", "plot", "presets", "region", "robust", "sensitivity", "tires")

__all__ = sorted(set(_EXPORTS) | set(_SUBMODULES))


def __getattr__(name):
    if name in _EXPORTS:
        module, _, path = _EXPORTS[name].partition(":")
        value = importlib.import_module(f".{module}", __name__)
        for attr in (path or name).split("."):
            value = getattr(value, attr)
    elif name in _SUBMODULES:
        value = importlib.import_module(f".{name}", __name__)
    else:
        raise AttributeError(f"module 'pendjax' has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__():
    return __all__
