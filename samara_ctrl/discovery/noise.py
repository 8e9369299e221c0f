"""The noise model of transient flights: per channel, white or AR(1) (issue #10, item 5).

The noise level of each flight's channel comes from its samples
(:func:`noise_estimate`, the MAD of second differences: smooth signal
content cancels, so it sees the noise only).  Its lag-1 autocorrelation
``rho`` comes from a model residual (:func:`ar1_noise_model`), pooled over
the flights; ``rho`` is set to 0 unless ``|rho| sqrt(N)`` exceeds
:data:`WHITE_Z` (white data keep the white-noise scores exactly).

For AR(1) noise ``n_t = rho n_{t-1} + e_t`` of marginal RMS ``s`` the second
difference has variance ``2 s^2 (1 - rho)(3 - rho)``, so the second-difference
estimate ``s2`` (calibrated for white noise, ``6 s^2``) gives
``s = s2 sqrt(3 / ((1 - rho)(3 - rho)))`` and the innovation RMS
``s sqrt(1 - rho^2)``.  :func:`whiten` prewhitens a residual:
``u_0 = e_0 / s`` and ``u_t = (e_t - rho e_{t-1}) / (s sqrt(1 - rho^2))``,
independent N(0, 1) under the model; chi2, BIC and the adequacy test use ``u``.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["noise_estimate", "ar1_noise_model", "whiten", "whitened_chi2", "is_white",
           "WHITE_Z", "RHO_RANGE"]

#: ``rho`` counts as 0 unless ``|rho| sqrt(N)`` exceeds this (3 standard errors).
WHITE_Z = 3.0
#: The range ``rho`` is clipped to.
RHO_RANGE = (-0.9, 0.99)


def noise_estimate(y: np.ndarray) -> float:
    """Robust white-noise RMS of a sampled channel from its second differences.

    ``1.4826 MAD(y[k+1] - 2 y[k] + y[k-1]) / sqrt(6)``: smooth signal
    content cancels in the second difference, white noise of RMS s gives a
    difference of RMS s sqrt(6).

    Parameters
    ----------
    y : array_like
        Samples of one channel (uniformly spaced).

    Returns
    -------
    float
        Noise RMS, in the unit of ``y``.
    """
    d2 = np.diff(np.asarray(y, dtype=float), 2)
    mad = np.median(np.abs(d2 - np.median(d2)))
    return float(1.4826 * mad / math.sqrt(6.0))


def _marginal(rho: float) -> float:
    """Marginal RMS / second-difference estimate of AR(1) noise."""
    return math.sqrt(3.0 / ((1.0 - rho) * (3.0 - rho)))


def ar1_noise_model(residuals: list, sigmas: list) -> dict:
    """Per channel, the AR(1) noise model from a fitted model's residual.

    Parameters
    ----------
    residuals : list of dict
        Per flight, the residual (model - data) of each channel.
    sigmas : list of dict
        Per flight, each channel's second-difference noise estimate
        (:func:`noise_estimate`).

    Returns
    -------
    dict
        ``{channel: {"sigma", "rho", "rho_raw", "n", "sigma_per_flight"}}``:
        ``sigma`` the marginal noise RMS (RMS over the flights that measure
        the channel; ``sigma_per_flight`` lists them in order), ``rho`` the
        lag-1 autocorrelation used (0 when not significant), ``rho_raw`` the
        estimate before that test, ``n`` the number of lag products.
    """
    out = {}
    # every channel of any flight: flights may measure different channels (one with z)
    for c in dict.fromkeys(c for rr in residuals for c in rr):
        num = den = 0.0
        n = 0
        for rr, sg in zip(residuals, sigmas):
            if c not in rr:
                continue
            e = np.asarray(rr[c], dtype=float) / sg[c]
            num += float(e[1:] @ e[:-1])
            den += float(e @ e)
            n += e.size - 1
        raw = num / den if den > 0 else 0.0
        rho = float(np.clip(raw, *RHO_RANGE)) if abs(raw) * math.sqrt(max(n, 1)) > WHITE_Z \
            else 0.0
        per = [float(sg[c] * _marginal(rho)) for rr, sg in zip(residuals, sigmas) if c in rr]
        out[c] = {"sigma": float(math.sqrt(np.mean(np.square(per)))), "rho": rho,
                  "rho_raw": float(raw), "n": n, "sigma_per_flight": per}
    return out


def is_white(model: dict) -> bool:
    """Whether every channel's ``rho`` is 0 (then whitening changes nothing).

    Parameters
    ----------
    model : dict
        As returned by :func:`ar1_noise_model`.

    Returns
    -------
    bool
    """
    return all(m["rho"] == 0.0 for m in model.values())


def whiten(r: np.ndarray, s2: float, rho: float) -> np.ndarray:
    """The prewhitened, normalised residual of one flight's channel.

    Parameters
    ----------
    r : ndarray
        Residual samples (model - data).
    s2 : float
        The channel's second-difference noise estimate for this flight.
    rho : float
        Lag-1 autocorrelation of the noise.

    Returns
    -------
    ndarray
        ``u`` (see the module docstring); ``r / s2`` when ``rho == 0``.
    """
    r = np.asarray(r, dtype=float)
    if rho == 0.0:
        return r / s2
    s = s2 * _marginal(rho)
    u = np.empty_like(r)
    u[0] = r[0] / s
    u[1:] = (r[1:] - rho * r[:-1]) / (s * math.sqrt(1.0 - rho * rho))
    return u


def whitened_chi2(residuals: list, sigmas: list, model: dict, masks=None) -> float:
    """Sum of squared whitened residuals over flights and channels.

    Parameters
    ----------
    residuals : list of dict
        Per flight, per channel residuals.
    sigmas : list of dict
        Per flight, per channel second-difference noise estimates.
    model : dict
        The noise model (:func:`ar1_noise_model`).
    masks : list of ndarray, optional
        Per flight, the samples that count (default all).

    Returns
    -------
    float
    """
    tot = 0.0
    for j, (rr, sg) in enumerate(zip(residuals, sigmas)):
        for c, r in rr.items():
            u = whiten(r, sg[c], model[c]["rho"])
            if masks is not None:
                u = u[masks[j]]
            tot += float(u @ u)
    return tot
