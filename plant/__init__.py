"""The samara plant: one CasADi model, parameters, specimens, trim,
linearisation, simulation and the python-control system factory.

Installed as ``samara_ctrl.plant`` (the repository folder is ``plant/``).

The import is light (CasADi and numpy): the names that need python-control
(:func:`linearize`, :func:`simulate`, :func:`samara_system`, ...) are
imported on first use (PEP 562), so ``samara-ctrl trim`` does not pay for
python-control's scipy.signal and matplotlib imports.
"""

from samara_ctrl._lazy import lazy_names as _lazy_names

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
    "SimulationError": "simulation", "simulate": "simulation", "simulate_arrays": "simulation",
    "samara_system": "system",
}
#: submodules reachable as attributes (``samara_ctrl.plant.simulation``) before an import
_SUBMODULES = frozenset({"effects", "equilibrium", "linearization", "model", "params",
                         "simulation", "specimens", "system", "_newton"})

__all__ += ["jacobians", "linearize", "linearize_batch", "SimulationError", "simulate",
            "simulate_arrays", "samara_system"]


__getattr__, __dir__ = _lazy_names(__name__, globals(), _LAZY, _SUBMODULES)
