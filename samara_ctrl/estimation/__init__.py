"""State estimation from real sensors (issue #13).

* :mod:`.sensors` - sensor channels (:class:`Sensor`, :class:`SensorSet`,
  :data:`SENSOR_SETS`), the body-rate kinematics and :func:`measure`;
* :mod:`.ekf` - :class:`EKF`, a discrete extended Kalman filter on the one
  model (AD Jacobians, one ``ekf_step`` CasADi function);
* :mod:`.mhe` - :class:`MHE`, a moving-horizon estimator on the EKF's own
  functions (its arrival cost the EKF's), a drop-in estimator of the loop;
* :mod:`.observability` - rank tests of each sensor set at the trim and
  :func:`require_observable`;
* :mod:`.feedback` - the output-feedback step of the closed loop;
* :mod:`.consistency` - the NEES/NIS Monte Carlo (:func:`nees_nis`).
"""

from .ekf import DEFAULT_P0, DEFAULT_Q, EKF
from .consistency import NeesNisResult, nees_nis
from .feedback import ESTIMATORS, EstimateHistory, OutputFeedback, make_estimator
from .mhe import MHE
from .observability import (CONTROLLED_STATES, ObservabilityReport, observability,
                            require_observable)
from .sampling import SensorBank, measure
from .sensors import (DEFAULT_SENSORS, MEASURABLES, SENSOR_SETS, TRUTH, Sensor, SensorSet,
                      body_rates, measurement_function, sensor_set)

__all__ = ["EKF", "MHE", "DEFAULT_Q", "DEFAULT_P0", "OutputFeedback", "EstimateHistory",
           "make_estimator", "ESTIMATORS",
           "NeesNisResult", "nees_nis", "observability", "require_observable",
           "ObservabilityReport", "CONTROLLED_STATES", "Sensor", "SensorSet", "SensorBank",
           "SENSOR_SETS", "DEFAULT_SENSORS", "TRUTH", "MEASURABLES", "body_rates", "measure",
           "measurement_function", "sensor_set"]
