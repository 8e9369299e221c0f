"""Sensor models of a samara's flight computer, and the body-rate kinematics.

Body rates (the Euler kinematics, written once here)
----------------------------------------------------
The model's Euler angles are yaw (spin) ``phi`` about the vertical, pitch
(coning) ``theta`` and roll (feathering) ``psi_eff = psi + psi0`` (constant
between commands, ``psi_dot ~ 0``); the body ``x`` axis runs along the
blade (``I_x = 0``).  The vertical unit vector in body axes is
``e = (sin theta, cos theta sin psi, cos theta cos psi)`` (model docstring,
Eqs. 2 and 5) and the pitch rate turns about the body-fixed node line
``n = (0, -cos psi, sin psi)`` (orthogonal to ``e`` and to the blade), so::

    omega = phi_dot e + theta_dot n
          = ( phi_dot sin(theta),
             -theta_dot cos(psi) + phi_dot cos(theta) sin(psi),
              theta_dot sin(psi) + phi_dot cos(theta) cos(psi) )

Check: with ``I_x = 0``, ``I_y = I_z = I`` Euler's equations read
``I (omega_y' - omega_z omega_x) = M_y`` and
``I (omega_z' + omega_x omega_y) = M_z``; inserting this ``omega`` gives
term for term the two equations of Eq. 11 the model solves
(``theta_ddot cos psi + phi_dot^2 s c cos psi + 2 phi_dot theta_dot sin theta
sin psi - phi_ddot cos theta sin psi = -M_y / I`` and its ``M_z`` partner),
so these are the model's own body rates (Eq. 3 with ``psi_dot = 0``).  A
gyro triad strapped to the body measures the three components; the
``z`` axis carries most of the spin (``omega_z ~ phi_dot cos theta``) and the
pitch rate shows on ``y`` and ``z`` through ``psi``.  :func:`body_rates` is
the one CasADi function of these kinematics.

Channels
--------
Each :class:`Sensor` measures one quantity of the *truth vector*
``(theta, theta_dot, phi_dot, v0, psi, cd0, z, w)`` (:data:`TRUTH`: the
controlled plant's 6-state, the altitude ``z`` (m, up) and the vertical
wind ``w``):

``body_rates`` (3, rad/s)  gyro triad, ``omega`` above;
``theta`` (rad)            attitude from the autopilot's complementary
                           filter, modelled as ``theta`` + noise;
``altitude`` (m)           barometric or range altitude ``z``;
``specific_force`` (3, m/s^2)  accelerometer at the rotation centre:
                           ``(v0_dot + g) e`` (the hub moves vertically only);
``theta_dot``, ``phi_dot``, ``v0`` (one each)  direct state sensors (motion
                           capture) of the ``full-state`` set.

Default figures (assumptions where stated)
------------------------------------------
* gyro: the spin, ~84 rad/s = 4,800 deg/s at the Norberg trim, exceeds the
  +-2,000 deg/s full scale of consumer MEMS IMUs (ICM-20948, BMI088), so the
  default is a high-rate gyro class (ADXRS649: +-20,000 deg/s); noise density
  0.05 deg/s/sqrt(Hz) (assumed, ~3.5 x the BMI088 datasheet's 0.014), 1 kHz
  output averaged to the loop rate, 16-bit quantisation of the full scale
  (0.61 deg/s), constant bias (0.3, -0.2, 0.25) deg/s after calibration
  (assumed) and bias random walk 0.002 deg/s/sqrt(s) (assumed);
* attitude: 1 deg sd at 50 Hz (assumed accuracy of a complementary filter on
  a small UAS);
* barometer: BMP390 class, 0.1 m sd per sample at 25 Hz (the datasheet's
  relative accuracy +-3 Pa ~ +-0.25 m bounds it; assumed, including
  pressure noise of the spinning body), 2 m constant offset (absorbed in
  ``z``: a constant baro bias is unobservable and harmless, ``z`` is not
  controlled), 1 mm quantisation, 20 ms latency;
* range: VL53L1X time-of-flight class, 0.01 m sd at 25 Hz (assumed from the
  datasheet's ranging accuracy of about +-1 %), 1 mm steps, 20 ms latency;
* accelerometer: BMI088 class, 175 ug/sqrt(Hz) (datasheet), 1.6 kHz output
  averaged, 30 mg bias (assumed), +-24 g.

Sample rates and latency: a sensor faster than the loop (an integer
multiple of it) is averaged over the loop period (its noise sd drops by
the square root of the ratio); a slower one (the loop rate an integer
multiple of it) gives a new sample every few loop samples and ``NaN``
between them.  A latency is a whole number of loop samples (a FIFO of the
truth).  The samples themselves come from
:func:`samara_ctrl.estimation.sampling.measure`.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from samara_ctrl._checks import real
from samara_ctrl.errors import InputError, InputTypeError

__all__ = ["Sensor", "SensorSet", "SENSOR_SETS", "DEFAULT_SENSORS", "TRUTH",
           "MEASURABLES", "body_rates", "sensor_set", "measurement_function"]

#: The truth vector a sensor reads: the controlled plant's 6-state, altitude and wind.
TRUTH = ("theta", "theta_dot", "phi_dot", "v0", "psi", "cd0", "z", "w")
#: What a sensor can measure: dimension and unit.
MEASURABLES = {"body_rates": (3, "rad/s"), "theta": (1, "rad"), "altitude": (1, "m"),
               "specific_force": (3, "m/s^2"), "theta_dot": (1, "rad/s"),
               "phi_dot": (1, "rad/s"), "v0": (1, "m/s")}
_DEG = math.pi / 180.0
_G0 = 9.80665


@functools.lru_cache(maxsize=None)
def body_rates() -> ca.Function:
    """The body angular velocity of the samara (the Euler kinematics, module docstring).

    Returns
    -------
    casadi.Function
        ``omega(theta, theta_dot, phi_dot, psi_eff) -> (omega_x, omega_y, omega_z)``
        (rad/s, body axes: ``x`` along the blade); ``psi_eff`` is the
        feathering angle including the specimen's offset ``psi0``.
    """
    th, thd, phd, ps = (ca.SX.sym(n) for n in ("theta", "theta_dot", "phi_dot", "psi"))
    om = ca.vertcat(phd * ca.sin(th),
                    -thd * ca.cos(ps) + phd * ca.cos(th) * ca.sin(ps),
                    thd * ca.sin(ps) + phd * ca.cos(th) * ca.cos(ps))
    return ca.Function("samara_body_rates", [th, thd, phd, ps], [om],
                       ["theta", "theta_dot", "phi_dot", "psi"], ["omega"])


def _vec(name, val, dim, who):
    arr = np.atleast_1d(np.asarray(val, dtype=float))
    if arr.size == 1:
        arr = np.full(dim, float(arr[0]))
    if arr.shape != (dim,) or not np.all(np.isfinite(arr)):
        raise InputError(f"sensor {who!r}: {name!r} must be a finite number or {dim} numbers, "
                         f"got {val!r}")
    return tuple(float(v) for v in arr)


@dataclass(frozen=True)
class Sensor:
    """One sensor channel (SI units).

    Parameters
    ----------
    name : str
        Label (``"gyro"``, ``"baro"``, ...).
    measures : str
        One of :data:`MEASURABLES`.
    noise_density : float, optional
        White-noise density (unit/sqrt(Hz)); the per-sample sd is
        ``noise_density * sqrt(rate_hz / 2)``.  Give this or ``noise_sd``.
    noise_sd : float, optional
        Per-sample noise sd (unit), instead of a density.
    bias : float or tuple, optional
        Constant bias (unit), one number or one per component.
    bias_rw : float, optional
        Bias random-walk density (unit/sqrt(s)), default 0.
    quantum : float, optional
        Quantisation step (unit), 0 for none.
    rate_hz : float, optional
        Output rate (Hz), default 50.
    latency : float, optional
        Delay of the samples (s), a whole number of loop samples.
    full_scale : float, optional
        Saturation (unit), default infinite.
    estimate_bias : bool, optional
        Whether the EKF augments this sensor's bias as states (default
        False; the defaults set it for the gyro).

    Raises
    ------
    InputError
        Unknown ``measures``, negative noise, bias walk or quantum, a
        non-positive rate, a negative latency, or neither noise figure.
    """

    name: str
    measures: str
    noise_density: float | None = None
    noise_sd: float | None = None
    bias: float | tuple = 0.0
    bias_rw: float = 0.0
    quantum: float = 0.0
    rate_hz: float = 50.0
    latency: float = 0.0
    full_scale: float = math.inf
    estimate_bias: bool = False

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise InputTypeError(f"sensor name must be a non-empty string, got {self.name!r}")
        if self.measures not in MEASURABLES:
            raise InputError(f"sensor {self.name!r}: unknown measurement {self.measures!r}; "
                             f"use one of {tuple(MEASURABLES)}")
        what = f"sensor {self.name!r}"
        if (self.noise_density is None) == (self.noise_sd is None):
            raise InputError(f"{what}: give exactly one of noise_density and noise_sd")
        key = "noise_density" if self.noise_sd is None else "noise_sd"
        real(key, getattr(self, key), ge=0, what=what)
        real("bias_rw", self.bias_rw, ge=0, what=what)
        real("quantum", self.quantum, ge=0, what=what)
        real("rate_hz", self.rate_hz, gt=0, unit="Hz", what=what)
        real("latency", self.latency, ge=0, unit="s", what=what)
        if not (isinstance(self.full_scale, (int, float)) and self.full_scale > 0):
            raise InputError(f"{what}: 'full_scale' must be > 0, got {self.full_scale!r}")
        object.__setattr__(self, "bias", _vec("bias", self.bias, self.dim, self.name))

    @property
    def dim(self) -> int:
        """Number of components."""
        return MEASURABLES[self.measures][0]

    @property
    def sample_sd(self) -> float:
        """Noise sd of one raw sample (unit)."""
        if self.noise_sd is not None:
            return float(self.noise_sd)
        return float(self.noise_density) * math.sqrt(self.rate_hz / 2.0)

    def channels(self) -> list:
        """Channel labels, e.g. ``gyro_x, gyro_y, gyro_z``.

        Returns
        -------
        list of str
        """
        return [self.name] if self.dim == 1 else [f"{self.name}_{a}" for a in "xyz"[:self.dim]]

    def timing(self, dt: float) -> tuple:
        """Averaged samples per loop sample, loop samples per sample, latency in samples.

        Parameters
        ----------
        dt : float
            Loop sample time (s).

        Returns
        -------
        (int, int, int)
            ``(n_avg, every, lag)``.

        Raises
        ------
        InputError
            If the rate is not an integer multiple or divisor of the loop
            rate, or the latency not a whole number of loop samples.
        """
        f = 1.0 / dt
        ratio = self.rate_hz / f
        k = round(ratio) if ratio >= 1 else round(1 / ratio)
        if k < 1 or abs((ratio if ratio >= 1 else 1 / ratio) - k) > 1e-6 * k:
            raise InputError(f"sensor {self.name!r}: sample rate {self.rate_hz:g} Hz is not an "
                             f"integer multiple or divisor of the loop rate {f:g} Hz")
        lag = self.latency / dt
        if abs(lag - round(lag)) > 1e-6:
            raise InputError(f"sensor {self.name!r}: latency {self.latency:g} s is not a whole "
                             f"number of loop samples (dt = {dt:g} s)")
        return (k, 1, int(round(lag))) if ratio >= 1 else (1, k, int(round(lag)))

    def variance(self, dt: float) -> np.ndarray:
        """Measurement variance per component at the loop rate (noise and quantisation).

        Parameters
        ----------
        dt : float
            Loop sample time (s).

        Returns
        -------
        ndarray, shape (dim,)
        """
        n_avg = self.timing(dt)[0]
        v = self.sample_sd ** 2 / n_avg + self.quantum ** 2 / 12.0
        return np.full(self.dim, max(v, 1e-18))


@dataclass(frozen=True)
class SensorSet:
    """A named tuple of sensors (what the flight computer measures).

    Parameters
    ----------
    name : str
        Label.
    sensors : tuple of Sensor
        The channels, in the order of the measurement vector.
    description : str, optional
        One line.
    """

    name: str
    sensors: tuple
    description: str = ""

    def __post_init__(self):
        object.__setattr__(self, "sensors", tuple(self.sensors))
        if not self.sensors or not all(isinstance(s, Sensor) for s in self.sensors):
            raise InputTypeError(f"sensor set {self.name!r} needs one or more Sensor objects")
        names = [s.name for s in self.sensors]
        if len(set(names)) != len(names):
            raise InputError(f"sensor set {self.name!r}: duplicate sensor names {names}")

    def __iter__(self):
        return iter(self.sensors)

    def __len__(self):
        return len(self.sensors)

    def __getitem__(self, key):
        if isinstance(key, str):
            for s in self.sensors:
                if s.name == key:
                    return s
            raise KeyError(key)
        return self.sensors[key]

    @property
    def channels(self) -> list:
        """Labels of the measurement vector's entries."""
        return [c for s in self.sensors for c in s.channels()]

    def variance(self, dt: float) -> np.ndarray:
        """Measurement variances of all channels at the loop rate.

        Parameters
        ----------
        dt : float
            Loop sample time (s).

        Returns
        -------
        ndarray
        """
        return np.concatenate([s.variance(dt) for s in self.sensors])


def _gyro(**kw):
    base = dict(name="gyro", measures="body_rates", noise_density=0.05 * _DEG, rate_hz=1000.0,
                bias=tuple(b * _DEG for b in (0.3, -0.2, 0.25)), bias_rw=0.002 * _DEG,
                quantum=40000 / 65536 * _DEG, full_scale=20000 * _DEG, estimate_bias=True)
    return Sensor(**{**base, **kw})


_ATT = Sensor("attitude", "theta", noise_sd=1.0 * _DEG, rate_hz=50.0)
_BARO = Sensor("baro", "altitude", noise_sd=0.1, bias=2.0, quantum=0.001, rate_hz=25.0,
               latency=0.02)
_RANGE = Sensor("range", "altitude", noise_sd=0.01, quantum=0.001, rate_hz=25.0, latency=0.02)
_ACC = Sensor("accel", "specific_force", noise_density=175e-6 * _G0, rate_hz=1600.0,
              bias=(0.03 * _G0, -0.02 * _G0, 0.025 * _G0), full_scale=24 * _G0, quantum=0.0,
              estimate_bias=True)
_MOCAP = tuple(Sensor(f"mocap_{k}", k, noise_sd=sd, rate_hz=50.0) for k, sd in
               (("theta", 0.1 * _DEG), ("theta_dot", 0.01), ("phi_dot", 0.01), ("v0", 0.002)))

#: Named sensor sets (see the module docstring for the figures and their sources).
SENSOR_SETS = {
    "full-state": SensorSet("full-state", _MOCAP + (_RANGE,),
                            "motion capture of theta, theta_dot, phi_dot, v0 and a range finder"),
    "imu-baro": SensorSet("imu-baro", (_gyro(), _ATT, _BARO),
                          "high-rate gyro triad, complementary-filter attitude, barometer"),
    "imu-range": SensorSet("imu-range", (_gyro(), _ATT, _RANGE),
                           "high-rate gyro triad, complementary-filter attitude, range finder"),
    "imu-baro-accel": SensorSet("imu-baro-accel", (_gyro(), _ATT, _BARO, _ACC),
                                "the imu-baro set and a hub accelerometer"),
    "gyro-only": SensorSet("gyro-only", (_gyro(),), "the gyro triad alone"),
}
#: The default sensor set of the output-feedback loop.
DEFAULT_SENSORS = "imu-baro"


def sensor_set(sensors=None) -> SensorSet:
    """A :class:`SensorSet` from a name of :data:`SENSOR_SETS` (or the set itself).

    Parameters
    ----------
    sensors : str or SensorSet, optional
        Default :data:`DEFAULT_SENSORS`.

    Returns
    -------
    SensorSet

    Raises
    ------
    InputError
        For an unknown name (the message lists the known ones).
    """
    if sensors is None:
        sensors = DEFAULT_SENSORS
    if isinstance(sensors, SensorSet):
        return sensors
    if isinstance(sensors, str) and sensors in SENSOR_SETS:
        return SENSOR_SETS[sensors]
    raise InputError(f"unknown sensor set {sensors!r}; use one of {tuple(SENSOR_SETS)} "
                     "or a SensorSet")


def _rows(s: Sensor, xt, p, f_model):
    """Noise-free CasADi measurement of one sensor from the truth vector ``xt`` (8)."""
    from samara_ctrl.plant import PARAM_NAMES
    psi = xt[4] + p[PARAM_NAMES.index("psi0")]
    if s.measures == "body_rates":
        return body_rates()(xt[0], xt[1], xt[2], psi)
    if s.measures == "altitude":
        return xt[6]
    if s.measures == "specific_force":
        v0dot = f_model(xt[:6], ca.vertcat(xt[4], xt[5], xt[7]), p)[3]
        th = xt[0]
        e = ca.vertcat(ca.sin(th), ca.cos(th) * ca.sin(psi), ca.cos(th) * ca.cos(psi))
        return (v0dot + p[PARAM_NAMES.index("g")]) * e
    return xt[TRUTH.index(s.measures)]


def measurement_function(sensors: SensorSet, cplant) -> ca.Function:
    """The noise-free measurement map of a sensor set, on the one model.

    Parameters
    ----------
    sensors : SensorSet
        The channels.
    cplant : ControlledPlant
        Its ``f`` supplies ``v0_dot`` to the accelerometer.

    Returns
    -------
    casadi.Function
        ``h(xt[8], p) -> y`` with ``xt`` the truth vector :data:`TRUTH`.
    """
    xt = ca.SX.sym("xt", len(TRUTH))
    p = ca.SX.sym("p", cplant.f.size1_in(2))
    y = ca.vertcat(*[_rows(s, xt, p, cplant.f) for s in sensor_set(sensors)])
    return ca.Function("samara_sensors_h", [xt, p], [y], ["xt", "p"], ["y"])
