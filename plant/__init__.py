"""The samara plant: one CasADi model, parameters, specimens, trim,
linearisation, simulation and the python-control system factory.

Installed as ``samara_ctrl.plant`` (the repository folder is ``plant/``).
"""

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

from .linearization import jacobians, linearize, linearize_batch  # noqa: E402
from .simulation import SimulationError, simulate  # noqa: E402
from .system import samara_system  # noqa: E402

__all__ += ["jacobians", "linearize", "linearize_batch", "SimulationError", "simulate",
            "samara_system"]
