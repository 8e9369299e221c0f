"""Vertical wind profiles ``w(t)`` (m/s, positive up) for the closed loop.

:func:`gust_step`, :func:`gust_one_minus_cos` and :func:`dryden_turbulence`
(seeded), and :func:`no_gust`; each returns a :class:`Gust`, a callable of
time with a description.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from samara_ctrl._checks import real

__all__ = ["Gust", "gust_step", "gust_one_minus_cos", "dryden_turbulence", "no_gust"]


# ----------------------------------------------------------------------
@dataclass(frozen=True)
class Gust:
    """A vertical wind profile ``w(t)`` (m/s, positive up) with a description.

    Parameters
    ----------
    fn : callable
        ``fn(t) -> w`` for an array of times (s).
    description : str
        One line, shown in plots and reports.
    """

    fn: object
    description: str

    def __call__(self, t):
        return self.fn(np.asarray(t, dtype=float))


def no_gust() -> Gust:
    """Still air."""
    return Gust(lambda t: np.zeros_like(t), "no gust")


def gust_step(t0: float, amplitude: float) -> Gust:
    """A step of ``amplitude`` m/s at ``t0`` s.

    Parameters
    ----------
    t0 : float
        Time of the step (s).
    amplitude : float
        Wind after the step (m/s, positive up).

    Returns
    -------
    Gust
    """
    return Gust(lambda t: np.where(t >= t0, amplitude, 0.0),
                f"step of {amplitude:g} m/s at t={t0:g} s")


def gust_one_minus_cos(t0: float, duration: float, peak: float) -> Gust:
    """A 1-cos gust: ``peak/2 (1 - cos(2 pi (t - t0)/duration))`` on ``[t0, t0 + duration]``.

    Parameters
    ----------
    t0 : float
        Start (s).
    duration : float
        Length (s), > 0.
    peak : float
        Peak wind (m/s, positive up).

    Returns
    -------
    Gust
    """
    real("duration", duration, gt=0, unit="s", what="gust")

    def fn(t):
        s = (t - t0) / duration
        return np.where((s >= 0) & (s <= 1), 0.5 * peak * (1 - np.cos(2 * np.pi * s)), 0.0)

    return Gust(fn, f"1-cos gust peaking at {peak:g} m/s over {duration:g} s from t={t0:g} s")


def dryden_turbulence(sigma: float, length_scale: float = 5.0, airspeed: float = 1.0,
                      t_end: float = 10.0, dt: float = 0.005, seed: int = 0) -> Gust:
    """Seeded Dryden-like vertical turbulence.

    White noise through the first-order Dryden shaping filter
    ``H(s) = sigma sqrt(2 L / (pi V)) / (1 + (L/V) s)``, sampled at ``dt``
    and interpolated linearly; the same seed gives the same gust.

    Parameters
    ----------
    sigma : float
        RMS vertical gust (m/s).
    length_scale : float
        Turbulence scale length L (m).
    airspeed : float
        Speed V (m/s) at which the samara crosses the turbulence.
    t_end : float
        Length of the sampled record (s); later times hold the last value.
    dt : float
        Sampling interval of the filter (s).
    seed : int
        Seed of the white noise: the same seed gives the same gust.

    Returns
    -------
    Gust
    """
    rng = np.random.default_rng(seed)
    n = int(math.ceil(t_end / dt)) + 2
    a = math.exp(-airspeed * dt / length_scale)
    noise = rng.standard_normal(n)
    w = np.zeros(n)
    gain = sigma * math.sqrt(1 - a * a)       # stationary RMS = sigma
    for k in range(1, n):
        w[k] = a * w[k - 1] + gain * noise[k]
    tt = np.arange(n) * dt
    return Gust(lambda t: np.interp(t, tt, w),
                f"Dryden turbulence sigma={sigma:g} m/s, L={length_scale:g} m, seed={seed}")


