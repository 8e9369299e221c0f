"""Former name of :mod:`samara_ctrl.discovery.calibration` (the Table 1 / Table 4 refit).

Kept so that ``from samara_ctrl.fitting import fit_steady`` keeps working;
everything is defined in :mod:`samara_ctrl.discovery.calibration`.
"""

from samara_ctrl.discovery.calibration import *  # noqa: F401,F403
from samara_ctrl.discovery.calibration import __all__  # noqa: F401
