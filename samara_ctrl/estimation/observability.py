"""Observability of a sensor set at the trim (with the filter's augmented states).

The test is on the filter's own discrete linearisation at the trim: the
RK4 sample's Jacobian ``Phi`` and the measurement Jacobian ``H`` (both by
AD from :class:`~samara_ctrl.estimation.EKF`), every channel active.  The
discrete observability matrix ``O = [H; H Phi; ...; H Phi^(n-1)]`` is scaled
by the measurement sd (rows, ``R^(-1/2)``) and by each state's initial sd
(columns, :data:`~samara_ctrl.estimation.DEFAULT_P0`), so that a singular
value compares information with prior uncertainty in consistent units.  Its
rank counts singular values above ``tol * sigma_max`` (default
``tol = 1e-8``: an exactly unobservable direction sits at round-off,
``~1e-15``, weakly observable ones of this model sit well above ``1e-6``).
A state ``x_i`` is observable when ``e_i`` lies in the row space of ``O``;
it is reported unobservable when its unit vector has a component above
``1e-6`` in the numerical null space.

The classic cases of this model: without an altimeter the wind and the
descent speed enter only as ``v0 - w``, so ``v0`` and ``w`` are each
unobservable (the direction ``v0 + w``) and so is the altitude ``z``; a
constant barometer bias is not a filter state for the same reason (it is
indistinguishable from ``z``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from samara_ctrl.errors import InputError

__all__ = ["ObservabilityReport", "observability", "require_observable", "CONTROLLED_STATES"]

#: The states a controller feeds back that must be estimated (the actuator
#: states are known to the flight computer).
CONTROLLED_STATES = ("theta", "theta_dot", "phi_dot", "v0")
_IN_NULL = 1e-6


@dataclass(frozen=True)
class ObservabilityReport:
    """Rank test of one sensor set.

    Attributes
    ----------
    sensors : str
        The sensor set's name.
    state_names : tuple of str
        The filter's states.
    rank : int
        Numerical rank of the scaled observability matrix.
    singular_values : ndarray
        Its singular values (descending).
    tol : float
        Relative rank tolerance.
    directions : list of dict
        One per unobservable direction: ``{state: weight}`` (squared
        components of the unit null vector in scaled coordinates, those
        above 1e-4, summing to about 1).
    unobservable : tuple of str
        States with a component in the null space.
    """

    sensors: str
    state_names: tuple
    rank: int
    singular_values: np.ndarray
    tol: float
    directions: list
    unobservable: tuple

    @property
    def n(self) -> int:
        """Number of filter states."""
        return len(self.state_names)

    @property
    def observable(self) -> bool:
        """Full rank."""
        return self.rank == self.n

    def describe(self) -> str:
        """One line per finding.

        Returns
        -------
        str
        """
        head = f"sensor set {self.sensors!r}: rank {self.rank} of {self.n}"
        if self.observable:
            return head + " (every state observable)"
        dirs = "; ".join(" + ".join(f"{w:.2f} {k}" for k, w in d.items())
                         for d in self.directions)
        return f"{head}; unobservable: {', '.join(self.unobservable)} (directions: {dirs})"


def observability(cplant, sensors=None, trim=None, *, dt: float = 0.02, wind: bool = True,
                  biases: bool = True, tol: float = 1e-8) -> ObservabilityReport:
    """Rank of the discrete observability matrix of the filter's linearisation at trim.

    Parameters
    ----------
    cplant : ControlledPlant
        From :func:`samara_ctrl.controllers.controlled_plant`.
    sensors : str or SensorSet, optional
        Default :data:`~samara_ctrl.estimation.DEFAULT_SENSORS`.
    trim : TrimResult, optional
        Operating point (default the specimen's trim).
    dt : float, optional
        Sample time (s) of the discrete model.
    wind, biases : bool, optional
        The filter's augmented states (as :class:`~samara_ctrl.estimation.EKF`).
    tol : float, optional
        Relative singular-value tolerance of the rank.

    Returns
    -------
    ObservabilityReport

    Raises
    ------
    InputError
        Unknown sensor set, or a bad ``tol``.
    """
    from samara_ctrl._checks import real
    from samara_ctrl.plant import trim as do_trim

    from .ekf import EKF

    tol = real("tol", tol, gt=0, lt=1, what="observability")
    tr = trim if trim is not None else do_trim(cplant.params)
    ekf = EKF(cplant, sensors, dt, wind=wind, biases=biases, trim=tr, compiled=False)
    return _report(ekf, tr, tol)


def _report(ekf, tr, tol: float = 1e-8) -> ObservabilityReport:
    """The rank test on a built filter's functions (see :func:`observability`)."""
    import casadi as ca
    xe, ue = ekf.cplant.equilibrium(tr)
    x = np.concatenate([xe, np.zeros(ekf.n - 6)])
    xs = ca.SX.sym("x", ekf.n)
    H = np.asarray(ca.Function("H", [xs], [ca.jacobian(ekf.output(xs, ue[:2]), xs)])(x))
    Phi = np.asarray(ekf.transition_jacobian(x, ue[:2]))
    D = ekf.sd0
    rows, blk = [], H / np.sqrt(ekf.r)[:, None]
    for _ in range(ekf.n):
        rows.append(blk)
        blk = blk @ Phi
    O = np.vstack(rows) * D[None, :]
    _, s, vt = np.linalg.svd(O)
    rank = int(np.sum(s > tol * s[0]))
    null = vt[rank:].T
    directions = []
    for v in null.T:
        w = v ** 2
        directions.append({ekf.state_names[i]: float(w[i]) for i in np.argsort(-w) if w[i] > 1e-4})
    proj = np.linalg.norm(null, axis=1) if null.size else np.zeros(ekf.n)
    unobs = tuple(nm for nm, pr in zip(ekf.state_names, proj) if pr > _IN_NULL)
    return ObservabilityReport(ekf.sensors.name, tuple(ekf.state_names), rank, s, tol,
                               directions, unobs)


def require_observable(report: ObservabilityReport, controlled_states=CONTROLLED_STATES) -> None:
    """Refuse a sensor set that leaves a controlled state unobservable.

    Parameters
    ----------
    report : ObservabilityReport
        From :func:`observability`.
    controlled_states : sequence of str, optional
        The states the controller needs (default :data:`CONTROLLED_STATES`).

    Raises
    ------
    InputError
        Naming the unobservable controlled state(s), the sensor set and
        the unobservable direction.
    """
    unknown = set(controlled_states) - set(report.state_names)
    if unknown:
        raise InputError(f"require_observable: unknown state(s) {sorted(unknown)}; the filter's "
                         f"states are {list(report.state_names)}")
    bad = [s for s in controlled_states if s in report.unobservable]
    if bad:
        dirs = "; ".join(" + ".join(f"{w:.2f} {k}" for k, w in d.items())
                         for d in report.directions if set(d) & set(bad))
        hint = " (add an altimeter: baro or range)" if "v0" in bad else ""
        raise InputError(f"sensor set {report.sensors!r} leaves the controlled state(s) "
                         f"{', '.join(bad)} unobservable at the trim (rank {report.rank} of "
                         f"{report.n}; unobservable direction: {dirs}){hint}")
