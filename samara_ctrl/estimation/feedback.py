"""Output feedback in the sampled-data loop.

:class:`OutputFeedback` is the estimator step of
:func:`samara_ctrl.closed_loop.simulate_closed_loop` when it is given
``sensors`` or ``estimator``:

* the plant is integrated with the altitude as a 7th state (``z_dot = v0``,
  the same CVODES builder :func:`~samara_ctrl.plant.simulation.zoh_integrator`
  on the controlled plant's ``f`` with one more row), so the altimeter
  reads the exact ``z``;
* at each sample the sensors (:class:`~samara_ctrl.estimation.SensorBank`)
  measure the truth ``(x, z, w(t))``, the EKF predicts over the last
  interval with the commands it sent and updates with the sample, and the
  controller gets the estimated 6-state.  The actuator states ``psi, cd0``
  are estimated too, predicted from the commands by the actuator models;
* the first sample's prediction holds the trim commands (the filter's
  prior is the trim, an equilibrium under them), and the filter's altitude
  starts at the first altimeter reading, with that reading's variance (a
  flight computer references its altitude to the first sample; a constant
  baro offset is then harmless).

The sensor set is checked first (:func:`~samara_ctrl.estimation.require_observable`
on the controlled states).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from samara_ctrl.errors import InputError

from .ekf import EKF
from .sampling import SensorBank, measure
from .sensors import sensor_set

__all__ = ["OutputFeedback", "EstimateHistory", "make_estimator", "ESTIMATORS"]

#: Estimator names of :func:`make_estimator` (``--estimator``).
ESTIMATORS = ("ekf", "mhe")


def make_estimator(name: str, cplant, sensors, dt: float, trim):
    """The closed loop's estimator by name, as the loop builds its default.

    Parameters
    ----------
    name : {"ekf", "mhe"}
        :class:`~samara_ctrl.estimation.EKF` or
        :class:`~samara_ctrl.estimation.MHE` (its defaults: 10 samples, 2
        Gauss-Newton iterations), both started from the covariance of a
        filter that has flown the trimmed descent (``p0="steady"``).
    cplant : ControlledPlant
        The plant.
    sensors : str or SensorSet or None
        The sensor set (None: the default set).
    dt : float
        Sample time (s).
    trim : TrimResult
        Operating point.

    Returns
    -------
    EKF or MHE

    Raises
    ------
    InputError
        An unknown name.
    """
    if name == "ekf":
        return EKF(cplant, sensors, dt, trim=trim, p0="steady")
    if name == "mhe":
        from .mhe import MHE
        return MHE(cplant, sensors, dt, trim=trim, p0="steady")
    raise InputError(f"estimator must be one of {', '.join(ESTIMATORS)}, got {name!r}")


@dataclass(frozen=True)
class EstimateHistory:
    """Estimates of one closed-loop run, at the controller samples.

    Attributes
    ----------
    t : ndarray
        Sample times (s).
    state_names : tuple of str
        The filter's states.
    x : ndarray, shape (n, k)
        Estimates (after each sample's update).
    sd : ndarray, shape (n, k)
        Their standard deviations (``sqrt(diag P)``).
    truth : ndarray, shape (8, k)
        The truth vector :data:`~samara_ctrl.estimation.TRUTH` at the samples.
    sensors : str
        The sensor set's name.
    step_times : ndarray or None
        Wall time of the estimator's step at each sample (s; the sensor
        simulation excluded).
    """

    t: np.ndarray
    state_names: tuple
    x: np.ndarray
    sd: np.ndarray
    truth: np.ndarray
    sensors: str
    step_times: np.ndarray | None = None

    def rms(self) -> dict:
        """RMS estimation error per state with a truth (the 6-state, and ``w``).

        Returns
        -------
        dict
            ``{state: rms}`` in SI units.
        """
        from .sensors import TRUTH
        out = {}
        for i, name in enumerate(self.state_names):
            if name in TRUTH and name != "z":
                err = self.x[i] - self.truth[TRUTH.index(name)]
                out[name] = float(np.sqrt(np.mean(err ** 2)))
        return out


class OutputFeedback:
    """The sensors and the estimator of one closed-loop run (module docstring).

    Parameters
    ----------
    cplant : ControlledPlant
        The plant.
    sensors : str or SensorSet, optional
        The sensor set (default the estimator's, else
        :data:`~samara_ctrl.estimation.DEFAULT_SENSORS`).
    estimator : EKF or MHE, optional
        Default ``EKF(cplant, sensors, dt, trim=trim, p0="steady")``: a
        filter that has flown the trimmed descent before ``t = 0`` (the SX
        function; pass an ``EKF(..., compiled=True)`` for the C step).
    dt : float
        Sample time (s).
    trim : TrimResult
        Operating point (the filter's prior).
    seed : int, optional
        Seed of the sensor noise.

    Raises
    ------
    InputError
        An estimator built for another sample time or sensor set, or a
        sensor set that leaves a controlled state unobservable.
    """

    def __init__(self, cplant, sensors, estimator, dt, trim, seed=0):
        from .observability import CONTROLLED_STATES, require_observable, _report
        if estimator is None:
            estimator = EKF(cplant, sensors, dt, trim=trim, p0="steady")
        elif sensors is not None and sensor_set(sensors) != estimator.sensors:
            raise InputError(f"sensors {sensor_set(sensors).name!r} differ from the estimator's "
                             f"{estimator.sensors.name!r}; give one of them")
        if abs(estimator.dt - dt) > 1e-12:
            raise InputError(f"the estimator runs at dt = {estimator.dt:g} s, the loop at "
                             f"{dt:g} s")
        require_observable(_report(estimator, trim), CONTROLLED_STATES)
        self.ekf, self.cplant, self.dt = estimator, cplant, float(dt)
        self.bank = SensorBank(estimator.sensors, cplant, dt)
        self.rng = np.random.default_rng(seed)
        self.u_prev = np.asarray(cplant.equilibrium(trim)[1][:2], dtype=float)
        self.alt = [i for i, s in enumerate(_channel_sensors(estimator.sensors))
                    if s.measures == "altitude"]
        self.ekf.reset()
        self._t, self._x, self._sd, self._truth, self._step_t = [], [], [], [], []

    def integrator(self, substeps: int, rtol: float, atol: float) -> ca.Function:
        """The CVODES ZOH integrator of the plant with the altitude as a 7th state.

        Parameters
        ----------
        substeps : int
            Output points per interval.
        rtol, atol : float
            CVODES tolerances.

        Returns
        -------
        casadi.Function
            As :func:`~samara_ctrl.plant.simulation.zoh_integrator`, on ``(x6, z)``.
        """
        from samara_ctrl.plant.simulation import zoh_integrator
        f = self.cplant.f
        x, u, p = ca.SX.sym("x", 7), ca.SX.sym("u", 3), ca.SX.sym("p", f.size1_in(2))
        f7 = ca.Function("samara_cl_f_z", [x, u, p], [ca.vertcat(f(x[:6], u, p), x[3])])
        return zoh_integrator(f7, self.dt, int(substeps), rtol, atol)

    def estimate(self, t: float, xz, w: float) -> np.ndarray:
        """Measure the truth, update the filter, return the estimated 6-state.

        Parameters
        ----------
        t : float
            Sample time (s).
        xz : array_like, shape (7,)
            True 6-state and altitude.
        w : float
            True vertical wind at ``t`` (m/s).

        Returns
        -------
        ndarray, shape (6,)
        """
        truth = np.append(np.asarray(xz, dtype=float), w)
        y = measure(self.bank, truth, t, self.rng)
        if not self._t:
            zi = self.ekf.state_names.index("z")
            for i in self.alt:
                if np.isfinite(y[i]):
                    self.ekf.x[zi] = y[i] + (self.ekf.lags[i] - self.dt) * self.ekf.x[3]
                    self.ekf.P[zi, :] = self.ekf.P[:, zi] = 0.0     # as uncertain as the reading
                    self.ekf.P[zi, zi] = self.ekf.r[i]
                    break
        t0 = time.perf_counter()
        self.ekf.step(self.u_prev, y)
        self._step_t.append(time.perf_counter() - t0)
        self._t.append(t)
        self._x.append(self.ekf.x.copy())
        self._sd.append(np.sqrt(np.maximum(np.diag(self.ekf.P), 0.0)))
        self._truth.append(truth)
        return self.ekf.x6

    def command(self, u) -> None:
        """Record the commands sent (the filter's next prediction holds them).

        Parameters
        ----------
        u : array_like, shape (2,)
        """
        self.u_prev = np.asarray(u, dtype=float).copy()

    def history(self) -> EstimateHistory:
        """The run's estimates.

        Returns
        -------
        EstimateHistory
        """
        return EstimateHistory(np.asarray(self._t), tuple(self.ekf.state_names),
                               np.asarray(self._x).T, np.asarray(self._sd).T,
                               np.asarray(self._truth).T, self.ekf.sensors.name,
                               np.asarray(self._step_t))


def _channel_sensors(sensors):
    return [s for s in sensors for _ in range(s.dim)]
