"""Filter consistency by Monte Carlo: average NEES and NIS against the chi^2 band.

:func:`nees_nis` flies ``runs`` independent open-loop descents at the trim
on the nonlinear model with the filter's own noise: the initial truth is
drawn from the filter's prior ``N(xhat_0, P_0)``, the truth (6-state,
altitude, wind and bias states) is propagated by the RK4 sample of the
model plus process noise ``N(0, Q_d)`` with the filter's ``Q_d`` (at the
trim), and the sensors (:func:`~samara_ctrl.estimation.measure`: noise,
quantisation, rates, latency) read it; the bias states of the truth are
added to their channels (the sensors' own constant biases and walks are
replaced by these, and a constant bias the filter does not estimate - the
baro offset, which only shifts ``z`` - is left out).

At each sample ``k`` the NEES ``e^T P^-1 e`` (``n`` dof) and the NIS
``nu^T S^-1 nu`` (``m_k`` dof, the channels with a new sample) are averaged
over the runs; for a consistent filter ``runs x average`` is chi^2 with
``runs x n`` dof, so the 95 % band of the average is
``chi2.ppf([0.025, 0.975], runs n) / runs``.  The filter is called
consistent when the time mean of the run averages lies inside that band
(for the NIS, at the mean dof), and the fraction of samples inside their
band is reported.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from samara_ctrl._checks import real

from .ekf import EKF
from .sampling import SensorBank, measure
from .sensors import SensorSet

__all__ = ["NeesNisResult", "nees_nis"]


@dataclass(frozen=True)
class NeesNisResult:
    """Average NEES and NIS of a Monte Carlo (module docstring).

    Attributes
    ----------
    runs, steps, n : int
        Runs, samples per run, filter states.
    t : ndarray
        Sample times (s).
    nees, nis : ndarray
        Run averages at each sample.
    nis_dof : ndarray
        Channels with a new sample at each sample.
    nees_band : tuple of float
        95 % band of a run average of the NEES.
    nis_band : tuple of float
        The band of the NIS average at the mean dof.
    nees_mean, nis_mean : float
        Time means of the run averages.
    nees_in_band, nis_in_band : float
        Fraction of samples whose run average lies inside its band.
    """

    runs: int
    steps: int
    n: int
    t: np.ndarray
    nees: np.ndarray
    nis: np.ndarray
    nis_dof: np.ndarray
    nees_band: tuple
    nis_band: tuple
    nees_mean: float
    nis_mean: float
    nees_in_band: float
    nis_in_band: float

    @property
    def consistent(self) -> bool:
        """Both time means inside their bands."""
        return (self.nees_band[0] <= self.nees_mean <= self.nees_band[1]
                and self.nis_band[0] <= self.nis_mean <= self.nis_band[1])

    def summary(self) -> str:
        """One line with the figures.

        Returns
        -------
        str
        """
        return (f"NEES {self.nees_mean:.2f} in [{self.nees_band[0]:.2f}, {self.nees_band[1]:.2f}] "
                f"(n = {self.n}; {100 * self.nees_in_band:.0f} % of samples in band), "
                f"NIS {self.nis_mean:.2f} in [{self.nis_band[0]:.2f}, {self.nis_band[1]:.2f}] "
                f"(mean dof {np.mean(self.nis_dof):.2f}; {100 * self.nis_in_band:.0f} % in band); "
                f"{self.runs} runs x {self.steps} samples")


def _sqrtm(Q):
    w, v = np.linalg.eigh(0.5 * (Q + Q.T))
    return v * np.sqrt(np.clip(w, 0.0, None))


def nees_nis(cplant, sensors=None, *, runs: int = 50, t_end: float = 1.0, dt: float = 0.02,
             seed: int = 0, trim=None, ekf: EKF | None = None, conf: float = 0.95) -> NeesNisResult:
    """Monte-Carlo NEES and NIS of the EKF on the nonlinear model (module docstring).

    Parameters
    ----------
    cplant : ControlledPlant
        From :func:`samara_ctrl.controllers.controlled_plant`.
    sensors : str or SensorSet, optional
        Default :data:`~samara_ctrl.estimation.DEFAULT_SENSORS` (ignored
        when ``ekf`` is given).
    runs : int, optional
        Monte-Carlo runs (default 50).
    t_end : float, optional
        Length of each run (s).
    dt : float, optional
        Sample time (s).
    seed : int, optional
        Seed of all the noise.
    trim : TrimResult, optional
        Operating point (default the specimen's trim).
    ekf : EKF or MHE, optional
        The filter to test (default ``EKF(cplant, sensors, dt)`` with its
        default ``q``, ``r`` and prior).
    conf : float, optional
        Band probability.

    Returns
    -------
    NeesNisResult

    Raises
    ------
    InputError
        Bad ``runs``, ``t_end``, ``dt`` or ``conf``.
    """
    from scipy.stats import chi2

    from samara_ctrl.plant import trim as do_trim

    runs = int(real("runs", runs, ge=2, integer=True, what="nees_nis"))
    t_end = real("t_end", t_end, gt=0, unit="s", what="nees_nis")
    conf = real("conf", conf, gt=0, lt=1, what="nees_nis")
    tr = trim if trim is not None else do_trim(cplant.params)
    if ekf is None:
        ekf = EKF(cplant, sensors, real("dt", dt, gt=0, unit="s", what="nees_nis"), trim=tr)
    dt, n = ekf.dt, ekf.n
    mc = SensorSet(ekf.sensors.name, tuple(dataclasses.replace(s, bias=0.0, bias_rw=0.0)
                                           for s in ekf.sensors))
    B = np.zeros((ekf.m, n))
    for i, c in ekf.bias_rows:
        B[c, i] = 1.0
    xe, u = cplant.equilibrium(tr)
    u = u[:2]
    x_trim = np.concatenate([xe, np.zeros(n - 6)])
    Lq = _sqrtm(np.asarray(ekf.process_noise(x_trim, u, ekf.q)))
    steps = max(1, int(round(t_end / dt)))
    rng = np.random.default_rng(seed)
    nees, nis, dof = np.zeros((runs, steps)), np.zeros((runs, steps)), np.zeros(steps)
    for j in range(runs):
        ekf.reset()
        bank = SensorBank(mc, cplant, dt)
        xt = ekf.x + _sqrtm(ekf.P) @ rng.standard_normal(n)
        for k in range(steps):
            xt = np.asarray(ekf.transition(xt, u)).ravel() + Lq @ rng.standard_normal(n)
            truth = np.append(xt[:7], xt[7] if ekf.wind else 0.0)
            y = measure(bank, truth, k * dt, rng) + B @ xt
            ekf.step(u, y)
            e = xt - ekf.x
            nees[j, k] = e @ np.linalg.solve(ekf.P, e)
            nis[j, k] = ekf.innovation @ np.linalg.solve(ekf.S, ekf.innovation)
            dof[k] = np.sum(np.isfinite(y))
    a_nees, a_nis = nees.mean(axis=0), nis.mean(axis=0)
    lo, hi = (1 - conf) / 2, (1 + conf) / 2
    nees_band = tuple(float(v) for v in chi2.ppf([lo, hi], runs * n) / runs)
    nis_lo, nis_hi = chi2.ppf(lo, runs * dof) / runs, chi2.ppf(hi, runs * dof) / runs
    nis_band = tuple(float(v) for v in chi2.ppf([lo, hi], runs * dof.mean()) / runs)
    ekf.reset()
    return NeesNisResult(
        runs, steps, n, dt * np.arange(steps), a_nees, a_nis, dof, nees_band, nis_band,
        float(a_nees.mean()), float(a_nis.mean()),
        float(np.mean((a_nees >= nees_band[0]) & (a_nees <= nees_band[1]))),
        float(np.mean((a_nis >= nis_lo) & (a_nis <= nis_hi))))
