"""One flight's sensors: bias random walks, the latency FIFO, sample clocks, and
:func:`measure` (noisy, biased, saturated, quantised, delayed samples).

The channels and their figures are in :mod:`samara_ctrl.estimation.sensors`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from samara_ctrl._checks import real
from samara_ctrl.errors import InputError, InputTypeError

from .sensors import TRUTH, measurement_function, sensor_set

__all__ = ["SensorBank", "measure"]


@dataclass
class SensorBank:
    """The sensors of one flight: bias walks, latency FIFO and sample clocks.

    Parameters
    ----------
    sensors : str or SensorSet
        The channels.
    cplant : ControlledPlant
        The plant (its parameters and model).
    dt : float
        Loop sample time (s); :func:`measure` is called once per sample.

    Raises
    ------
    InputError
        A sample rate or latency that does not fit the loop rate.
    """

    sensors: object
    cplant: object
    dt: float
    k: int = field(default=0, init=False)

    def __post_init__(self):
        self.sensors = sensor_set(self.sensors)
        self.dt = real("dt", self.dt, gt=0, unit="s", what="sensor bank")
        self.timing = [s.timing(self.dt) for s in self.sensors]
        self.h = measurement_function(self.sensors, self.cplant)
        self.p = np.asarray(self.cplant.p, dtype=float)
        self.reset()

    def reset(self):
        """Zero the bias walks, empty the FIFO, restart the clock."""
        self.k = 0
        self.walk = [np.zeros(s.dim) for s in self.sensors]
        self.fifo = []

    @property
    def bias(self) -> np.ndarray:
        """Current total bias of every channel (constant + random walk)."""
        return np.concatenate([np.asarray(s.bias) + w for s, w in zip(self.sensors, self.walk)])


def measure(sensors: SensorBank, x_true, t: float, rng) -> np.ndarray:
    """One loop sample of every channel: noisy, biased, saturated, quantised, delayed.

    Parameters
    ----------
    sensors : SensorBank
        The flight's sensors (call once per loop sample, in order).
    x_true : array_like, shape (8,)
        The truth vector :data:`TRUTH` at ``t``.
    t : float
        Time (s), ``k * dt`` of the ``k``-th call.
    rng : numpy.random.Generator
        Noise source.

    Returns
    -------
    ndarray
        One entry per channel (:attr:`SensorSet.channels`); ``NaN`` for a
        channel with no new sample at ``t`` (a sensor slower than the loop).

    Raises
    ------
    InputError
        A truth vector of the wrong size, or a call out of order.
    """
    if not isinstance(sensors, SensorBank):
        raise InputTypeError(f"measure needs a SensorBank (it keeps the FIFO and the bias walks), "
                             f"got {type(sensors).__name__}")
    bank = sensors
    xt = np.asarray(x_true, dtype=float).ravel()
    if xt.shape != (len(TRUTH),):
        raise InputError(f"x_true must have {len(TRUTH)} entries {TRUTH}, got {xt.size}")
    if abs(t - bank.k * bank.dt) > 1e-6 * max(1.0, abs(t)):
        raise InputError(f"measure: call {bank.k} expected t = {bank.k * bank.dt:g} s, got {t!r}")
    bank.fifo.insert(0, xt.copy())
    maxlag = max(lag for _, _, lag in bank.timing)
    del bank.fifo[maxlag + 1:]
    out, i = [], 0
    for s, (n_avg, every, lag), walk in zip(bank.sensors, bank.timing, bank.walk):
        if bank.k > 0 and s.bias_rw > 0:
            walk += s.bias_rw * math.sqrt(bank.dt) * rng.standard_normal(s.dim)
        x_old = bank.fifo[min(lag, len(bank.fifo) - 1)]
        if bank.k % every:
            out.append(np.full(s.dim, np.nan))
            i += s.dim
            continue
        clean = np.asarray(bank.h(x_old, bank.p)).ravel()[i:i + s.dim]
        y = clean + np.asarray(s.bias) + walk + s.sample_sd / math.sqrt(n_avg) \
            * rng.standard_normal(s.dim)
        y = np.clip(y, -s.full_scale, s.full_scale)
        if s.quantum > 0:
            y = np.round(y / s.quantum) * s.quantum
        out.append(y)
        i += s.dim
    bank.k += 1
    return np.concatenate(out)
