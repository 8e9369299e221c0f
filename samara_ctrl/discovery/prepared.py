"""A transient flight prepared for the discovery fits: channels, noise levels, release state.

:func:`prepare` checks what the workflow cannot use (time-varying ``psi`` or
``cd0`` inputs) and estimates each channel's noise level from its samples
(:func:`~samara_ctrl.discovery.noise.noise_estimate`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .noise import noise_estimate
from .problem import DiscoveryError

__all__ = ["FlightData", "prepare"]


@dataclass
class FlightData:
    """One flight as the fits see it (measured channels, noise, scale, release state)."""

    flight: object
    t: np.ndarray
    channels: dict           # name -> measured values
    sigma: dict              # name -> noise RMS estimate
    scale: dict              # name -> channel scale (RMS) for the normalised gap
    x0: np.ndarray           # initial state (measured or default)
    nuisance: tuple          # indices of the fitted initial states
    psi: float
    with_position: bool


def prepare(fl):
    """The :class:`FlightData` of a :class:`~samara_ctrl.flightdata.Flight`.

    Parameters
    ----------
    fl : Flight
        A transient flight.

    Returns
    -------
    FlightData

    Raises
    ------
    DiscoveryError
        A time-varying `cd0` or `psi` input.
    """
    from samara_ctrl.flightdata import CHANNELS
    chans = {c: np.asarray(v, dtype=float) for c, v in fl.channels.items() if c in CHANNELS}
    wp = any(c in chans for c in ("phi", "z"))
    x0 = np.zeros(6 if wp else 4)
    x0[:4] = fl.x0
    if wp:
        x0[4] = chans["phi"][0] if "phi" in chans else 0.0
        x0[5] = chans["z"][0] if "z" in chans else 0.0
    sigma = {c: max(noise_estimate(y), 1e-6 * (np.std(y) + 1e-12)) for c, y in chans.items()}
    # channel scale for the normalised gap: its RMS (the generator's noise scale)
    scale = {c: float(np.sqrt(np.mean(y ** 2))) or 1.0 for c, y in chans.items()}
    if "cd0" in fl.inputs and np.ptp(fl.inputs["cd0"]) > 0:
        raise DiscoveryError(f"{fl.source}: a time-varying 'cd0' input is not supported by "
                             f"the discrepancy workflow (C_D0 is the tunable it calibrates); "
                             f"drop the column")
    if "psi" in fl.inputs and np.ptp(fl.inputs["psi"]) > 1e-12:
        raise DiscoveryError(f"{fl.source}: a time-varying 'psi' input is not supported by "
                             f"the discrepancy workflow yet; give flights at constant psi")
    psi = float(fl.inputs["psi"][0]) if "psi" in fl.inputs else 0.0
    # every initial state is estimated per flight (an offset from the measured value, or
    # from the stated default where the channel is not measured): a noisy first sample
    # would otherwise bias the whole transient
    return FlightData(fl, np.asarray(fl.t, dtype=float), chans, sigma, scale, x0,
                       tuple(range(x0.size)), psi, wp)


