"""Sampled-data closed loop: a discrete controller, a zero-order hold, and the
continuous controlled plant integrated accurately between samples.

python-control cannot interconnect a continuous plant with a discrete
controller, so this module runs the loop itself:

* at each sample ``t_k`` the controller sees the state ``x(t_k)`` and the
  reference ``r(t_k)`` and returns the actuator commands;
* the commands are held constant (ZOH) over ``[t_k, t_k + dt]``;
* the plant (samara + actuators, :func:`samara_ctrl.controllers.controlled_plant`)
  is integrated by CVODES over the interval (the one integrator builder,
  :func:`samara_ctrl.plant.simulation.zoh_integrator`) with the wind
  ``w(t)`` interpolated linearly between the sample times.

The result is a python-control :class:`~control.TimeResponseData` with named
states and inputs, plus the controller's solve times and fallbacks.
"""

from __future__ import annotations

import gc
import math
import time
from dataclasses import dataclass, field

import control as ct
import numpy as np

from samara_ctrl._checks import real
from samara_ctrl.errors import InputError, SolverError
from samara_ctrl.plant.simulation import zoh_integrator

from .gusts import no_gust

__all__ = ["simulate_closed_loop", "ClosedLoopResult", "tracked_outputs"]


# ----------------------------------------------------------------------
@dataclass(frozen=True)
class ClosedLoopResult:
    """A sampled-data closed-loop run.

    Attributes
    ----------
    response : control.TimeResponseData
        Fine-grid response: states ``theta, theta_dot, phi_dot, v0, psi, cd0``,
        inputs ``psi_cmd, cd0_cmd, w``, outputs the states and ``lambda``.
    t_samples : ndarray
        Controller sample times (s).
    u_samples : ndarray, shape (2, n)
        Commands held over each interval.
    ref_samples : ndarray, shape (2, n)
        References ``(theta_ref, v0_ref)`` at the samples (NaN where a
        channel has no reference).
    solve_times : ndarray
        Controller wall time per sample (s): the controller's call (with
        output feedback the estimator's step is ``estimates.step_times``).
    fallbacks : int
        Samples where the controller reported a fallback.
    wall_time : float
        Whole run (s).
    controller : str
        The controller's name.
    notes : list of str
        What the run noticed (e.g. a controller that fell back).
    stats : dict
        The controller's ``stats()`` after the run (empty if it has none):
        for the MPC the fallbacks by kind, ``clipped``, ``saturated_refs``.
    tracked : tuple of str or None
        The outputs (``"theta"``, ``"v0"``) the controller tracks, from its
        ``tracked`` attribute or its ``loop``
        (:data:`samara_ctrl.controllers.loops.CHANNELS`); ``()`` for one
        that tracks none (open loop); None when the controller does not
        say.  Plots draw a reference only for a tracked output.
    estimates : EstimateHistory or None
        With output feedback (``sensors`` or ``estimator``): the filter's
        estimates, their sd and the truth at the samples
        (:class:`samara_ctrl.estimation.feedback.EstimateHistory`); None
        with state feedback.
    estimation_rms : dict or None
        RMS estimation error per state (SI units), or None.
    """

    response: ct.TimeResponseData
    t_samples: np.ndarray
    u_samples: np.ndarray
    ref_samples: np.ndarray
    solve_times: np.ndarray
    fallbacks: int
    wall_time: float
    controller: str = ""
    notes: list = field(default_factory=list)
    stats: dict = field(default_factory=dict)
    tracked: tuple | None = None
    estimates: object = None
    estimation_rms: dict | None = None

    @property
    def real_time_factor(self) -> float:
        """Simulated time divided by wall time (> 1 is faster than real time)."""
        return float(self.response.time[-1] / self.wall_time)


def tracked_outputs(controller):
    """The outputs ``controller`` tracks: its ``tracked``, else those of its ``loop``.

    Parameters
    ----------
    controller : callable
        A closed-loop controller (LQR, MPC, open loop or a user's callable).

    Returns
    -------
    tuple of str or None
        E.g. ``("v0",)`` for a heave loop; None when the controller names
        neither.
    """
    tracked = getattr(controller, "tracked", None)
    if tracked is not None:
        return tuple(tracked)
    from samara_ctrl.controllers.loops import CHANNELS, OUTPUT_NAMES
    loop = getattr(controller, "loop", None)
    if isinstance(loop, str) and loop in CHANNELS:
        return tuple(OUTPUT_NAMES[i] for i in CHANNELS[loop][0])
    return None


def simulate_closed_loop(cplant, controller, t_end: float, *, dt: float = 0.02, x0=None,
                         trim=None, gust=None, reference=None, substeps: int = 4,
                         rtol: float = 1e-8, atol: float = 1e-10, sensors=None,
                         estimator=None, sensor_seed: int = 0) -> ClosedLoopResult:
    """Run a discrete controller against the continuous controlled plant (ZOH).

    Parameters
    ----------
    cplant : ControlledPlant
        From :func:`samara_ctrl.controllers.controlled_plant`.
    controller : callable
        ``controller(t, x, ref) -> (psi_cmd, cd0_cmd)`` with ``x`` the
        6-state of the controlled plant at the sample and ``ref`` the
        ``(theta_ref, v0_ref)`` pair.  It may have ``reset()``, and a
        ``fallbacks`` counter; ``controller.name`` labels the result.
    t_end : float
        Duration (s).
    dt : float
        Sample time (s), default 0.02 (50 Hz).
    x0 : array_like, optional
        Initial 6-state; default the trim with the actuators at rest.
    trim : TrimResult, optional
        Operating point (default: the specimen's trim).
    gust : Gust or callable, optional
        Vertical wind ``w(t)`` (default still air).
    reference : callable, optional
        ``reference(t) -> (theta_ref, v0_ref)``; default the trim.
    substeps : int
        Output points per sample interval.
    rtol, atol : float
        CVODES tolerances.
    sensors : str or SensorSet, optional
        Output feedback: the controller sees the EKF's estimate from these
        sensors (a name of :data:`samara_ctrl.estimation.SENSOR_SETS`)
        instead of the state (see :mod:`samara_ctrl.estimation.feedback`).
        Default None: state feedback, as before.
    estimator : EKF or MHE, optional
        The filter (default an :class:`~samara_ctrl.estimation.EKF` on
        ``sensors``; or an :class:`~samara_ctrl.estimation.MHE`); giving it
        alone turns output feedback on.
    sensor_seed : int, optional
        Seed of the sensor noise.

    Returns
    -------
    ClosedLoopResult

    Raises
    ------
    InputError
        Bad ``x0``, or (output feedback) a sensor set that leaves a
        controlled state unobservable or does not fit ``dt``.
    SolverError
        A controller returning bad commands, or a diverging loop.
    """
    from samara_ctrl.plant import trim as do_trim

    dt = real("dt", dt, gt=0, unit="s", what="closed loop")
    t_end = real("t_end", t_end, gt=0, unit="s", what="closed loop")
    tr = trim if trim is not None else do_trim(cplant.params)
    xe, ue = cplant.equilibrium(tr)
    x = xe.copy() if x0 is None else np.asarray(x0, dtype=float).copy()
    if x.shape != (6,):
        raise InputError(f"x0 must have 6 entries {cplant.states}, got {x.shape}")
    gust = gust or no_gust()
    reference = reference or (lambda t: (tr.theta, tr.v0))
    n = int(round(t_end / dt))
    fb = None
    if sensors is not None or estimator is not None:
        from samara_ctrl.estimation.feedback import OutputFeedback
        fb = OutputFeedback(cplant, sensors, estimator, float(dt), tr, seed=sensor_seed)
        F = fb.integrator(int(substeps), rtol, atol)          # integrates the altitude too
        xz = np.append(x, 0.0)
    else:
        F = zoh_integrator(cplant.f, float(dt), int(substeps), rtol, atol)
        xz = x
    p = cplant.p
    if hasattr(controller, "reset"):
        controller.reset()
    ts, us, rs, times = [], [], [], []
    t_fine, x_fine, u_fine = [0.0], [x.copy()], []
    # The samples' objects are short-lived; the setup's are not.  Freezing the setup out of
    # the collector keeps full collections (of every CasADi/numpy object alive) out of the
    # timed steps: they were the 4-5 ms p99 spikes of a ~1 ms MPC step.
    gc.collect()
    gc.freeze()
    try:
        t_wall = time.perf_counter()
        for k in range(n):
            t = k * dt
            ref = np.asarray(reference(t), dtype=float)
            xc = x.copy() if fb is None else fb.estimate(t, xz, float(gust(t)))
            t0 = time.perf_counter()
            u = np.asarray(controller(t, xc, ref), dtype=float).ravel()
            times.append(time.perf_counter() - t0)
            if u.shape != (2,) or not np.all(np.isfinite(u)):
                raise SolverError(f"controller {getattr(controller, 'name', controller)!r} returned "
                                   f"{u!r} at t={t:.3f} s; expected 2 finite commands (psi_cmd, cd0_cmd)")
            w0, w1 = float(gust(t)), float(gust(t + dt))
            if fb is not None:
                fb.command(u)
            X = np.asarray(F(x0=xz, p=np.concatenate([u, [w0, w1], p]))["xf"])
            if not np.all(np.isfinite(X)):
                raise SolverError(f"closed loop diverged (non-finite state) at t={t:.3f} s")
            sub = t + dt * (np.arange(substeps) + 1) / substeps
            t_fine.extend(sub)
            x_fine.extend(X[:6].T)
            u_fine.extend([u] * substeps)
            xz = X[:, -1].copy()
            x = xz[:6].copy()
            ts.append(t)
            us.append(u)
            rs.append(ref)
            if abs(x[0]) >= math.pi / 2:
                raise SolverError(f"closed loop reached |theta| >= 90 deg at t={t + dt:.3f} s")
    finally:
        gc.unfreeze()
    wall = time.perf_counter() - t_wall
    t_fine = np.asarray(t_fine)
    xs = np.asarray(x_fine).T
    u_fine = [us[0]] + u_fine
    uc = np.asarray(u_fine).T
    ws = np.asarray(gust(t_fine), dtype=float) * np.ones_like(t_fine)
    inputs = np.vstack([uc, ws])
    # outputs from the model's own output map (lambda of Eq. 14)
    from samara_ctrl.plant import get_model
    h = get_model(cplant.n_nodes).h.map(t_fine.size)
    y = np.asarray(h(xs[:4], np.vstack([xs[4], xs[5], ws]),
                     np.repeat(p[:, None], t_fine.size, axis=1)))
    outputs = np.vstack([xs, y[-1]])
    resp = ct.TimeResponseData(
        t_fine, outputs, xs, inputs, output_labels=list(cplant.states) + ["lambda"],
        state_labels=list(cplant.states), input_labels=list(cplant.inputs),
        sysname=f"{cplant.params.name} + {getattr(controller, 'name', 'controller')}",
        title=f"{cplant.params.name}: sampled-data closed loop at {1 / dt:g} Hz")
    est = None if fb is None else fb.history()
    return ClosedLoopResult(resp, np.asarray(ts), np.asarray(us).T, np.asarray(rs).T,
                            np.asarray(times), int(getattr(controller, "fallbacks", 0)), wall,
                            getattr(controller, "name", type(controller).__name__),
                            stats=dict(controller.stats()) if hasattr(controller, "stats") else {},
                            tracked=tracked_outputs(controller), estimates=est,
                            estimation_rms=None if est is None else est.rms())
