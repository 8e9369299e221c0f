"""The samara plant: one CasADi model, parameters, specimens, trim,
linearisation, simulation and the python-control system factory.

Installed as ``samara_ctrl.plant`` (the repository folder is ``plant/``).

The import is light (CasADi and numpy): the names that need python-control
(:func:`linearize`, :func:`simulate`, :func:`samara_system`, ...) are
imported on first use (PEP 562), so ``samara-ctrl trim`` does not pay for
python-control's scipy.signal and matplotlib imports.
"""

import importlib as _importlib

from .model import DEFAULT_NODES, INPUTS, PARAM_NAMES, STATES, STATES_WITH_POSITION, get_model
from .params import SamaraParams, SpecimenError, load_specimen_toml
from .specimens import (CATALOGUE, DEFAULT_SPECIMEN, as_params, catalogue, infer_chord, specimen,
                        specimen_info)
from .equilibrium import BatchTrim, TrimError, TrimResult, trim, trim_batch

__all__ = [
    "DEFAULT_NODES", "INPUTS", "PARAM_NAMES", "STATES", "STATES_WITH_POSITION", "get_model",
    "SamaraParams", "SpecimenError", "load_specimen_toml",
    "CATALOGUE", "DEFAULT_SPECIMEN", "as_params", "catalogue", "infer_chord", "specimen", "specimen_info",
    "BatchTrim", "TrimError", "TrimResult", "trim", "trim_batch",
]

#: public names imported on first use, by the submodule that defines them
_LAZY = {
    "jacobians": "linearization", "linearize": "linearization", "linearize_batch": "linearization",
    "SimulationError": "simulation", "simulate": "simulation",
    "samara_system": "system",
}
#: submodules reachable as attributes (``samara_ctrl.plant.simulation``) before an import
_SUBMODULES = frozenset({"effects", "equilibrium", "linearization", "model", "params",
                         "simulation", "specimens", "system", "_newton"})

__all__ += ["jacobians", "linearize", "linearize_batch", "SimulationError", "simulate",
            "samara_system"]


def __getattr__(name):
    if name in _LAZY:
        value = getattr(_importlib.import_module(f".{_LAZY[name]}", __name__), name)
        globals()[name] = value
        return value
    if name in _SUBMODULES:
        return _importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
