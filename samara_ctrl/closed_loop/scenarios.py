"""Closed-loop scenarios and their pass/fail criteria.

``heave-step``
    At t = 0.5 s the v0 reference steps from the trim to 0.9 x the trim
    descent speed (10 % slower).  Holds when |v0 - ref| <= 2 % |ref| from
    t = 2.0 s to the end, with every input inside its limits.
``pitch-step``
    At t = 0.5 s the theta reference steps to trim + 5 deg.  Holds when
    |theta - ref| <= 0.5 deg from t = 2.0 s, inputs inside their limits.
``gust``
    A 1-cos vertical gust peaking at 0.5 m/s over 0.4 s from t = 0.5 s,
    references at the trim.  Holds when the peak deviations of theta and v0
    are both below open loop's.

The loop each controller closes by default: ``heave-step`` - v0 through
C_D0 (``heave``; psi cannot reach a 10 % slower descent), ``pitch-step`` -
theta through psi (``pitch``), ``gust`` - both (``mimo``).  For a ``mimo``
loop on a step, the other channel's reference is the steady value of the
single-input trim that reaches the step (theta and v0 cannot be set
independently here: holding one while moving the other needs C_D0 < 0.02).
"""

from __future__ import annotations

import math

import numpy as np

from samara_ctrl.errors import InputError, SamaraError

from .gusts import gust_one_minus_cos, no_gust
from .loop import simulate_closed_loop

__all__ = ["SCENARIOS", "DEFAULT_LOOP", "SCENARIO_CHANNEL", "LOOP_CHANNELS", "ScenarioLoopError",
           "OpenLoop", "make_controller", "run_scenario", "scenario_reference",
           "check_scenario_loop"]

SCENARIOS = ("heave-step", "pitch-step", "gust")
DEFAULT_LOOP = {"heave-step": "heave", "pitch-step": "pitch", "gust": "mimo"}
T_STEP = 0.5
T_CHECK = 2.0
PITCH_STEP = math.radians(5.0)
PITCH_TOL = math.radians(0.5)
HEAVE_FACTOR = 0.9
HEAVE_TOL = 0.02
#: The output each step scenario judges (the gust judges both).
SCENARIO_CHANNEL = {"heave-step": ("v0",), "pitch-step": ("theta",), "gust": ("theta", "v0")}
#: The outputs each loop tracks, and through which inputs.
LOOP_CHANNELS = {"pitch": (("theta",), "psi"), "heave": (("v0",), "cd0"),
                 "heave-psi": (("v0",), "psi"), "mimo": (("theta", "v0"), "psi and cd0")}


class ScenarioLoopError(SamaraError, ValueError):
    """A loop that does not act on the channel a scenario judges."""


def check_scenario_loop(scenario: str, loop: str) -> None:
    """Refuse a loop that tracks none of the outputs the scenario's criteria judge.

    Parameters
    ----------
    scenario : str
        One of :data:`SCENARIOS`.
    loop : str
        A loop name (``pitch``, ``heave``, ``heave-psi``, ``mimo``).

    Raises
    ------
    ScenarioLoopError
        Naming the scenario, its channel, the loop and what the loop tracks.
    """
    if loop not in LOOP_CHANNELS:
        raise InputError(f"unknown loop {loop!r}; use one of {tuple(LOOP_CHANNELS)}")
    judged = SCENARIO_CHANNEL[scenario]
    tracked, through = LOOP_CHANNELS[loop]
    if not set(judged) & set(tracked):
        fits = [name for name, (out, _) in LOOP_CHANNELS.items() if set(out) & set(judged)]
        raise ScenarioLoopError(
            f"loop {loop!r} does not act on the {scenario!r} scenario's channel "
            f"{' and '.join(judged)}: {loop!r} tracks {' and '.join(tracked)} through {through}, "
            f"so the criteria could only fail; use --loop {' or '.join(fits)}")


class OpenLoop:
    """Holds the trim inputs (no feedback).

    Parameters
    ----------
    cplant : ControlledPlant
        From :func:`samara_ctrl.controllers.controlled_plant`.
    trim : TrimResult
        The operating point whose inputs are held.
    """

    name = "open"
    fallbacks = 0
    tracked = ()                       # tracks no output (plots draw no reference)

    def __init__(self, cplant, trim):
        _, self.u = cplant.equilibrium(trim)

    def reset(self):
        """Nothing to reset (the protocol of the closed loop's controllers)."""

    def __call__(self, t, x, ref):
        return self.u[:2].copy()


def make_controller(kind: str, cplant, loop: str, trim, *, dt: float = 0.02, solver=None,
                    mpc_options: dict | None = None):
    """Build ``open``, ``lqr`` or ``mpc`` for ``loop``.

    The feedback controllers refuse an actuator box that excludes the trim
    input (:class:`~samara_ctrl.controllers.ActuatorRangeError`).

    Parameters
    ----------
    kind : {"open", "lqr", "mpc"}
        The controller.
    cplant : ControlledPlant
        From :func:`samara_ctrl.controllers.controlled_plant`.
    loop : str
        The loop it closes.
    trim : TrimResult
        The operating point.
    dt : float, optional
        Sample time (s).
    solver : str, optional
        MPC solver (see :data:`samara_ctrl.controllers.SOLVERS`); only
        for ``kind="mpc"``.
    mpc_options : dict, optional
        More :class:`~samara_ctrl.controllers.MPCController` options (problem
        fields or solver settings, e.g. ``{"codegen": False}``); only for
        ``kind="mpc"``.

    Returns
    -------
    callable
        ``controller(t, x, ref) -> (psi_cmd, cd0_cmd)``.
    """
    if kind == "open":
        return OpenLoop(cplant, trim)
    if kind in ("lqr", "mpc"):
        from samara_ctrl.controllers import check_actuator_range
        check_actuator_range(cplant, trim)
    if kind == "lqr":
        from samara_ctrl.controllers import design_lqr
        return design_lqr(cplant, loop, dt=dt, trim=trim)
    if kind == "mpc":
        from samara_ctrl.controllers import MPCController
        kw = dict(mpc_options or {}, **({} if solver is None else {"solver": solver}))
        return MPCController(cplant, loop, dt=dt, trim=trim, **kw)
    raise InputError(f"unknown controller {kind!r}; use 'open', 'lqr' or 'mpc'")


def scenario_reference(scenario: str, cplant, trim, loop: str):
    """Reference function ``t -> (theta_ref, v0_ref)`` and the final target.

    Parameters
    ----------
    scenario : str
        One of :data:`SCENARIOS`.
    cplant : ControlledPlant
        From :func:`samara_ctrl.controllers.controlled_plant`.
    trim : TrimResult
        The operating point the step starts from.
    loop : str
        The loop that tracks the reference.

    Returns
    -------
    tuple
        ``(reference, (theta_target, v0_target))``.

    Raises
    ------
    UnreachableReference
        Before any simulation, if the step target cannot be held in steady
        state with the actuator limits through ``loop``.
    """
    from samara_ctrl.controllers import reference_trim

    th0, v00 = trim.theta, trim.v0
    if scenario == "gust":
        return (lambda t: (th0, v00)), (th0, v00)
    if scenario == "pitch-step":
        th1 = th0 + PITCH_STEP
        sub = "pitch" if loop == "mimo" else loop
        tr1 = reference_trim(cplant, sub, theta_ref=th1, v0_ref=v00)
        target = (th1, tr1.v0 if loop == "mimo" else v00)
    elif scenario == "heave-step":
        v1 = HEAVE_FACTOR * v00
        sub = "heave" if loop == "mimo" else loop
        tr1 = reference_trim(cplant, sub, theta_ref=th0, v0_ref=v1)
        target = (tr1.theta if loop == "mimo" else th0, v1)
    else:
        raise InputError(f"unknown scenario {scenario!r}; use one of {SCENARIOS}")
    if loop == "mimo":
        reference_trim(cplant, "mimo", theta_ref=target[0], v0_ref=target[1])

    def ref(t):
        return target if t >= T_STEP else (th0, v00)

    return ref, target


def _limits_violation(cplant, res):
    x = res.response.states
    u = res.u_samples
    lo = [cplant.servo.lower, cplant.drag.lower]
    hi = [cplant.servo.upper, cplant.drag.upper]
    worst = 0.0
    for k in range(2):
        for series in (u[k], x[4 + k]):
            worst = max(worst, float(np.max(series - hi[k])), float(np.max(lo[k] - series)))
    return max(0.0, worst)


def _settling(t, err, tol, t0):
    """First time >= t0 after which |err| stays <= tol (None if never)."""
    bad = np.flatnonzero((np.abs(err) > tol) & (t >= t0))
    if bad.size == 0:
        return 0.0
    k = bad[-1] + 1
    if k >= t.size:
        return None
    return float(t[k] - t0)


def _peak_dev(res, trim):
    x = res.response.states
    return {"theta_deg": float(np.degrees(np.max(np.abs(x[0] - trim.theta)))),
            "v0": float(np.max(np.abs(x[3] - trim.v0)))}


def run_scenario(spec, scenario: str, controller: str = "lqr", *, loop: str | None = None,
                 t_end: float = 4.0, dt: float = 0.02, solver=None, gust=None,
                 n_nodes: int | None = None, mpc_options: dict | None = None,
                 sensors=None, estimator=None) -> dict:
    """Run one scenario and evaluate its criteria.

    Parameters
    ----------
    spec : str, Path or SamaraParams
        The specimen (see :func:`samara_ctrl.plant.as_params`).
    scenario : str
        ``heave-step``, ``pitch-step`` or ``gust`` (see the module docstring).
    controller : {"open", "lqr", "mpc"}, optional
        The controller (default ``lqr``).
    loop : str, optional
        The loop to close (default :data:`DEFAULT_LOOP` of the scenario).
    t_end : float, optional
        Duration (s), > the criteria's check time (2 s).
    dt : float, optional
        Sample time (s).
    solver : str, optional
        MPC solver; only with ``controller="mpc"``.
    gust : Gust or callable, optional
        Vertical wind ``w(t)`` (m/s, positive up) replacing the scenario's
        default disturbance (the 1-cos gust of ``gust``, still air for the
        steps), e.g. a seeded :func:`~samara_ctrl.closed_loop.dryden_turbulence`.
        The criteria are unchanged; for ``gust`` the open-loop comparison
        flies through the same wind.
    n_nodes : int, optional
        Quadrature nodes of the plant (default the model's).
    mpc_options : dict, optional
        More MPC options (see :func:`make_controller`); only with
        ``controller="mpc"``.
    sensors : str or SensorSet, optional
        Output feedback: the controller flies on an EKF's estimate from
        these sensors (e.g. ``"imu-baro"``, see
        :data:`samara_ctrl.estimation.SENSOR_SETS`); the metrics then hold
        ``sensors`` and ``estimation_rms`` (per state, SI units).  Default
        None: state feedback.
    estimator : {"ekf", "mhe"} or EKF or MHE, optional
        The output feedback's estimator
        (:func:`~samara_ctrl.estimation.make_estimator`, or one built on
        this specimen's controlled plant); alone it turns output feedback
        on with the default sensors.  Default: the EKF.

    Raises
    ------
    ScenarioLoopError
        If ``loop`` tracks none of the outputs the scenario judges (e.g.
        ``pitch-step`` with ``heave``).
    ActuatorRangeError
        If an actuator box excludes the specimen's trim input.

    Returns
    -------
    dict
        ``result`` (ClosedLoopResult), ``controller`` (the controller that
        flew, e.g. an LQRController with its ``margins()``) and ``metrics``
        (JSON-ready): at least
        ``settled``, ``settling_time``, ``overshoot``, ``steady_error``,
        ``peak_deviation``, ``input_limit_violation``, ``fallbacks`` and
        ``solve_time_ms`` (``median``, ``p99``, ``max``).
    """
    from samara_ctrl.controllers import controlled_plant
    from samara_ctrl.plant import trim as do_trim

    if scenario not in SCENARIOS:
        raise InputError(f"unknown scenario {scenario!r}; use one of {SCENARIOS}")
    if not (isinstance(t_end, (int, float)) and math.isfinite(t_end) and t_end > T_CHECK):
        raise InputError(f"--t-end must be > {T_CHECK} s for the scenario criteria, got {t_end!r}")
    cplant = controlled_plant(spec) if n_nodes is None else controlled_plant(spec, n_nodes=n_nodes)
    tr = do_trim(cplant.params, n_nodes=cplant.n_nodes)
    loop = loop or DEFAULT_LOOP[scenario]
    check_scenario_loop(scenario, loop)                              # before any trim
    ref, target = scenario_reference(scenario, cplant, tr, loop)     # raises before simulating
    if gust is None:
        gust = gust_one_minus_cos(T_STEP, 0.4, 0.5) if scenario == "gust" else no_gust()
    ctrl = make_controller(controller, cplant, loop, tr, dt=dt, solver=solver,
                           mpc_options=mpc_options)
    if hasattr(ctrl, "target"):          # solve the reference trims before the clock runs
        ctrl.target(target)
    fb = {} if sensors is None else {"sensors": sensors}
    if estimator is not None:
        if isinstance(estimator, str):
            from samara_ctrl.estimation import make_estimator
            estimator = make_estimator(estimator, cplant, sensors, dt, tr)
        fb = {"estimator": estimator}          # the sensors are the estimator's
    res = simulate_closed_loop(cplant, ctrl, t_end, dt=dt, trim=tr, gust=gust, reference=ref,
                               **fb)
    t, x = res.response.time, res.response.states
    st = res.solve_times * 1e3
    metrics = {
        "specimen": cplant.params.name, "scenario": scenario, "controller": ctrl.name,
        "loop": loop, "dt": dt, "t_end": t_end,
        "reference": {"theta_deg": math.degrees(target[0]), "v0": target[1]},
        "trim": {"theta_deg": tr.theta_deg, "v0": tr.v0, "psi": tr.psi, "cd0": tr.cd0},
        "peak_deviation": _peak_dev(res, tr),
        "input_limit_violation": _limits_violation(cplant, res),
        "fallbacks": int(res.fallbacks),
        "controller_stats": {k: v for k, v in res.stats.items()
                             if k in ("solver_failures", "nan_steps", "infeasible_moves",
                                      "exceptions", "clipped", "saturated_refs")},
        "solve_time_ms": {"median": float(np.median(st)), "p99": float(np.percentile(st, 99)),
                          "max": float(np.max(st))},
        "real_time_factor": res.real_time_factor,
    }
    if res.estimation_rms is not None:
        est = fb.get("estimator")
        et = res.estimates.step_times * 1e3
        metrics.update(sensors=res.estimates.sensors, estimation_rms=res.estimation_rms,
                       estimator="EKF" if est is None else type(est).__name__,
                       estimator_time_ms={"median": float(np.median(et)),
                                          "p99": float(np.percentile(et, 99))})
    late = t >= T_CHECK
    if scenario == "gust":
        ol = simulate_closed_loop(cplant, OpenLoop(cplant, tr), t_end, dt=dt, trim=tr, gust=gust,
                                  reference=ref)
        olp = _peak_dev(ol, tr)
        beats = (metrics["peak_deviation"]["theta_deg"] < olp["theta_deg"]
                 and metrics["peak_deviation"]["v0"] < olp["v0"])
        err_th = x[0] - tr.theta
        metrics.update({
            "open_loop_peak_deviation": olp, "beats_open_loop": bool(beats),
            "settled": bool(beats if controller != "open" else True),
            "settling_time": _settling(t, x[3] - tr.v0, HEAVE_TOL * abs(tr.v0), T_STEP),
            "overshoot": None,
            "steady_error": {"theta_deg": float(np.degrees(abs(err_th[-1]))),
                             "v0": float(abs(x[3, -1] - tr.v0))},
        })
        metrics["criteria_hold"] = bool(beats and metrics["input_limit_violation"] == 0.0)
        return {"result": res, "metrics": metrics, "open_loop": ol, "controller": ctrl}
    if scenario == "pitch-step":
        y, y0, y1, tol, scale = x[0], tr.theta, target[0], PITCH_TOL, 180 / math.pi
        unit = "deg"
    else:
        y, y0, y1, tol, scale = x[3], tr.v0, target[1], HEAVE_TOL * abs(target[1]), 1.0
        unit = "m/s"
    err = y - y1
    step = y1 - y0
    after = t >= T_STEP
    over = float(max(0.0, np.max((y[after] - y1) * np.sign(step))) / abs(step) * 100)
    hold = bool(np.all(np.abs(err[late]) <= tol))
    metrics.update({
        "settled": hold,
        "settling_time": _settling(t, err, tol, T_STEP),
        "overshoot": over,
        "steady_error": float(abs(err[-1]) * scale),
        "steady_error_unit": unit,
        "tolerance": tol * scale,
    })
    metrics["criteria_hold"] = bool(hold and metrics["input_limit_violation"] == 0.0)
    return {"result": res, "metrics": metrics, "controller": ctrl}
