"""The controlled plant and the LQR as python-control block-diagram systems.

python-control cannot interconnect a continuous plant with a discrete
controller (``ct.interconnect`` refuses "incompatible timebases"), and the
project's controllers are discrete.  This module gives both sides of the
sampled-data loop the same time base:

:func:`discrete_plant`
    the controlled plant (samara + actuator states) sampled with a
    zero-order hold: ``x[k+1]`` is the state after integrating the one
    model (:func:`samara_ctrl.plant.simulation.zoh_integrator`, CVODES) over
    one sample interval with the commands and the wind held.  This is the
    *exact* ZOH discretisation of the nonlinear plant (up to the integrator
    tolerances), not an Euler or linear approximation.
:func:`lqr_iosystem`
    an :class:`~samara_ctrl.controllers.LQRController` as a discrete
    ``NonlinearIOSystem``: inputs the measured states and the references
    ``theta_ref, v0_ref``, states its integrators, outputs the commands
    ``psi_cmd, cd0_cmd`` -- with the reference feedforward, the command box
    and the conditional anti-windup exactly as ``LQRController.__call__``;
:func:`sampled_iosystem`
    any controller of the closed loop's protocol ``u = ctrl(t, x, ref)``
    (the MPC, :meth:`MPCController.iosystem`) as a discrete system that
    calls it once per sample.

Signals are named as everywhere else (states ``theta, theta_dot, phi_dot,
v0, psi, cd0``; inputs ``psi_cmd, cd0_cmd, w``), so ``ct.interconnect``
connects the blocks by name::

    plant = discrete_plant(cplant, ctrl.dt)
    lqr = lqr_iosystem(ctrl)
    loop = ct.interconnect([plant, lqr], inputs=["theta_ref", "v0_ref", "w"],
                           outputs=list(CL_STATES) + ["psi_cmd", "cd0_cmd"])

and ``ct.input_output_response(loop, T, U, X0)`` on ``T = k dt`` gives the
states at the sample times of
:func:`samara_ctrl.closed_loop.simulate_closed_loop`.
"""

from __future__ import annotations

import control as ct
import numpy as np

from samara_ctrl.errors import InputError
from samara_ctrl.plant.simulation import zoh_integrator
from samara_ctrl.plant.system import _ParamCache

from .actuators import CL_INPUTS, CL_STATES
from .loops import INPUT_NAMES, OUTPUT_NAMES, box_limits

__all__ = ["discrete_plant", "lqr_iosystem", "sampled_iosystem", "REF_NAMES"]

#: Names of the reference inputs of a controller system.
REF_NAMES = ("theta_ref", "v0_ref")


class _ControlledParams(_ParamCache):
    """The plant's ``params`` cache, refusing ``cd0``: in the controlled plant it is the
    drag actuator's state, set through ``cd0_cmd``, not a parameter."""

    def __call__(self, params) -> np.ndarray:
        if params and "cd0" in params:
            raise InputError("params: 'cd0' is not a parameter of the controlled plant but the "
                             "drag actuator's state; set the command 'cd0_cmd' (an input) or "
                             "the initial state instead")
        return super().__call__(params)


def _lambda_map(cplant, pvec):
    """``lam(x6, u3, params)``: the model's output ``lambda`` at the plant state."""
    from samara_ctrl.plant import get_model
    h = get_model(cplant.n_nodes).h

    def lam(x, u, params):
        y = np.asarray(h(x[:4], np.array([x[4], x[5], u[2]]), pvec(params))).ravel()
        return y[-1]

    return lam


def discrete_plant(cplant, dt: float = 0.02, *, substeps: int = 4, rtol: float = 1e-8,
                   atol: float = 1e-10, lambda_output: bool = False, wind: str = "hold",
                   name: str | None = None) -> ct.NonlinearIOSystem:
    """The controlled plant with a zero-order hold: a discrete python-control system.

    Parameters
    ----------
    cplant : ControlledPlant
        From :func:`samara_ctrl.controllers.controlled_plant`.
    dt : float, optional
        Sample time (s), default 0.02; use the controller's ``dt``.
    substeps : int, optional
        Output times of CVODES inside one interval (only the last is used);
        default 4, as :func:`samara_ctrl.closed_loop.simulate_closed_loop`,
        so that both take the same integrator steps.
    rtol, atol : float, optional
        CVODES tolerances (the closed loop's defaults).
    lambda_output : bool, optional
        Add the model's output ``lambda`` (Eq. 14) after the states.  Leave
        it off for ``ct.create_statefbk_iosystem``, which needs the outputs
        to be exactly the states.
    wind : {"hold", "ramp"}, optional
        ``"hold"`` (default): the wind input ``w`` is held over the interval,
        like the commands.  ``"ramp"``: a fourth input ``w_next``, the wind
        at the end of the interval, and ``w`` goes linearly from ``w`` to
        ``w_next`` across it -- what the project's loop does with a gust
        (feed ``w = gust(t_k)``, ``w_next = gust(t_k + dt)``).
    name : str, optional
        System name (default ``<specimen>_zoh``).

    Returns
    -------
    control.NonlinearIOSystem
        Discrete (``dt``), states ``theta, theta_dot, phi_dot, v0, psi,
        cd0``, inputs ``psi_cmd, cd0_cmd, w`` (and ``w_next``), outputs the states (and
        ``lambda``).  ``x[k+1]`` integrates the one model over
        ``[t_k, t_k + dt]`` with the inputs at ``t_k`` held; its ``params``
        dict holds the physical parameters, and a (partial) ``params`` dict
        given to ``input_output_response`` changes them (``cd0``, a state
        here, is refused).

    Raises
    ------
    InputError
        If ``dt`` is not a positive number or ``wind`` is unknown.

    Notes
    -----
    With ``wind="hold"`` the wind is held over the interval too.  The
    project's loop ramps ``w`` linearly from ``w(t_k)`` to ``w(t_k + dt)``;
    the two agree for a wind that is constant over each interval (still
    air, steps at sample times); use ``wind="ramp"`` to reproduce it for
    any gust.

    Examples
    --------
    >>> from samara_ctrl.controllers import controlled_plant, discrete_plant
    >>> sysd = discrete_plant(controlled_plant("norberg"), 0.02)
    >>> sysd.dt, sysd.ninputs, sysd.nstates
    (0.02, 3, 6)
    """
    if not (isinstance(dt, (int, float)) and np.isfinite(dt) and dt > 0):
        raise InputError(f"discrete_plant: dt must be a positive number of seconds, got {dt!r}")
    if wind not in ("hold", "ramp"):
        raise InputError(f"discrete_plant: wind must be 'hold' or 'ramp', got {wind!r}")
    F = zoh_integrator(cplant.f, float(dt), int(substeps), rtol, atol)
    pvec = _ControlledParams(cplant.params)
    w_end = 3 if wind == "ramp" else 2

    def update(t, x, u, params):
        q = np.concatenate([u[:2], [u[2], u[w_end]], pvec(params)])
        return np.asarray(F(x0=x, p=q)["xf"])[:, -1]

    outputs = list(CL_STATES)
    if lambda_output:
        lam = _lambda_map(cplant, pvec)
        outputs.append("lambda")

        def output(t, x, u, params):
            return np.concatenate([x, [lam(x, u, params)]])
    else:
        def output(t, x, u, params):
            return np.asarray(x, dtype=float)

    inputs = list(CL_INPUTS) + (["w_next"] if wind == "ramp" else [])
    return ct.nlsys(update, output, dt=float(dt), states=list(CL_STATES),
                    inputs=inputs, outputs=outputs, params=cplant.params.params_dict(),
                    name=name or f"{cplant.params.name}_zoh")


def lqr_iosystem(ctrl, *, clip: bool = True, name: str | None = None) -> ct.NonlinearIOSystem:
    """An LQR design as a discrete python-control system (the law of ``ctrl(t, x, ref)``).

    Parameters
    ----------
    ctrl : LQRController
        From :func:`samara_ctrl.controllers.design_lqr`.
    clip : bool, optional
        Clip the commands to the actuators' box and integrate only while the
        moved commands are inside it (conditional anti-windup), as
        ``LQRController.__call__`` does (default).  ``False`` gives the
        unlimited linear law.
    name : str, optional
        System name (default the controller's name).

    Returns
    -------
    control.NonlinearIOSystem
        Discrete with the design's ``dt``.  Inputs: the six states
        ``theta, theta_dot, phi_dot, v0, psi, cd0`` (named as the plant's
        outputs) and ``theta_ref, v0_ref``; states ``int_<output>_err``;
        outputs ``psi_cmd, cd0_cmd`` (the held command is the trim's, or the
        reference trim's, feedforward).  At each sample ``u = u_ref - K_x
        (x - x_ref) - K_z z`` and ``z[k+1] = z[k] + dt (y - y_ref)``, with
        ``(x_ref, u_ref)`` the trim holding the reference
        (``ctrl.target(ref)``, solved once per reference).

    Notes
    -----
    The system holds no state of its own: ``ctrl.z`` is not touched, so
    the same design can serve several simulations.  python-control first
    evaluates the outputs of an interconnection with its internal signals
    zero; with all six state inputs exactly zero (no physical state) the
    law answers the trim command without solving a target, so that a
    reference produced by another block (still zero then) is not solved.  It has no parameters
    (``params`` of a simulation belong to the other blocks and are ignored).
    A reference the actuators cannot hold raises
    :class:`~samara_ctrl.controllers.UnreachableReference` from the
    simulation, as in the project's loop.

    Examples
    --------
    >>> from samara_ctrl.controllers import controlled_plant, design_lqr, lqr_iosystem
    >>> sys = lqr_iosystem(design_lqr(controlled_plant("norberg"), "heave"))
    >>> sys.input_labels[-2:], sys.output_labels
    (['theta_ref', 'v0_ref'], ['psi_cmd', 'cd0_cmd'])
    """
    if not hasattr(ctrl, "K") or not hasattr(ctrl, "target"):
        raise InputError(f"lqr_iosystem needs an LQRController, got {type(ctrl).__name__}")
    nx = len(CL_STATES)
    K, dt = np.asarray(ctrl.K, dtype=float), float(ctrl.dt)
    outs, ins = list(ctrl.outputs), list(ctrl.inputs)
    lo, hi = box_limits(ctrl.cplant)

    _, u_trim = ctrl.cplant.equilibrium(ctrl.trim)

    def law(z, inp):
        x, ref = np.asarray(inp[:nx], dtype=float), inp[nx:nx + 2]
        if not np.any(x):            # python-control's first pass: internal signals still 0
            return u_trim[:2].copy(), np.zeros(len(outs)), True
        x_ref, u_ref = ctrl.target(ref)
        u = u_ref[:2].copy()
        u[ins] += -K @ np.concatenate([x - x_ref, z])
        sat = (u < lo) | (u > hi)
        if clip:
            u = np.clip(u, lo, hi)
        return u, x[outs] - x_ref[outs], bool(clip and np.any(sat[ins]))

    def update(t, z, inp, params):
        _, err, saturated = law(z, inp)
        return np.asarray(z, dtype=float) if saturated else z + dt * err

    def output(t, z, inp, params):
        return law(z, inp)[0]

    return ct.nlsys(update, output, dt=dt, inputs=list(CL_STATES) + list(REF_NAMES),
                    outputs=[INPUT_NAMES[0], INPUT_NAMES[1]],
                    states=[f"int_{OUTPUT_NAMES[i]}_err" for i in outs],
                    name=name or ctrl.name)


#: Attributes of a controller whose own state is saved and restored with it.
_NESTED = ("_lqr", "targets")


def _snapshot(obj) -> dict:
    """The instance attributes of ``obj``, containers copied (one level deep), and
    the same for the sub-objects named in :data:`_NESTED`."""
    snap = {}
    for key, val in vars(obj).items():
        if isinstance(val, (list, dict, set, np.ndarray)):
            val = val.copy()
        snap[key] = val
    for key in _NESTED:
        sub = getattr(obj, key, None)
        if sub is not None and hasattr(sub, "__dict__"):
            snap[("nested", key)] = _snapshot(sub)
    return snap


def _restore(obj, snap: dict) -> None:
    for key, val in snap.items():
        if isinstance(key, tuple):
            _restore(getattr(obj, key[1]), val)
        else:
            obj.__dict__[key] = val.copy() if isinstance(val, (list, dict, set, np.ndarray)) else val


def sampled_iosystem(ctrl, dt: float | None = None, *,
                     name: str | None = None) -> ct.NonlinearIOSystem:
    """Any sampled-data controller ``u = ctrl(t, x, ref)`` as a discrete python-control system.

    The controllers of :func:`samara_ctrl.closed_loop.simulate_closed_loop`
    (:class:`~samara_ctrl.controllers.MPCController`, an LQR, a user's
    callable) keep their memory (warm start, integrators, wind estimate,
    last command, counters) in Python attributes, not in a state vector.
    This wrapper calls ``ctrl`` exactly once per sample with the settled
    inputs, so the controller sees the same sequence of calls as in the
    project's loop.

    Parameters
    ----------
    ctrl : callable
        ``ctrl(t, x, ref) -> (psi_cmd, cd0_cmd)``, optionally with
        ``reset()``, ``dt`` and ``name``.
    dt : float, optional
        Sample time (s); default ``ctrl.dt``.
    name : str, optional
        System name (default ``ctrl.name``).

    Returns
    -------
    control.NonlinearIOSystem
        Discrete.  Inputs the six states and ``theta_ref, v0_ref``; outputs
        ``psi_cmd, cd0_cmd``; one state ``sample``, the number of samples
        taken.  A run starting from ``sample = 0`` resets the controller.

    Raises
    ------
    InputError
        If ``dt`` is neither given nor an attribute of ``ctrl``.

    Notes
    -----
    python-control evaluates a block's output several times per sample
    while it settles the interconnection, the first time with the internal
    signals still zero, and once more in the state update.  The wrapper
    therefore computes each sample's command from the controller's state
    saved at the start of the sample (restoring its attributes, see
    :data:`_NESTED`), caches it by the inputs, and commits the controller's
    new state only in the update, where the inputs are the settled ones.
    The preliminary evaluation with all six states exactly zero (no
    physical state: ``phi_dot = 0``, ``cd0 = 0`` below every drag box) is
    answered with the last command without calling the controller.

    Examples
    --------
    >>> from samara_ctrl.controllers import controlled_plant, design_lqr, sampled_iosystem
    >>> sys = sampled_iosystem(design_lqr(controlled_plant("norberg"), "pitch"))
    >>> sys.state_labels, sys.output_labels
    (['sample'], ['psi_cmd', 'cd0_cmd'])
    """
    dt = getattr(ctrl, "dt", None) if dt is None else dt
    if not (isinstance(dt, (int, float)) and np.isfinite(dt) and dt > 0):
        raise InputError(f"sampled_iosystem: give the sample time dt (s) of "
                         f"{getattr(ctrl, 'name', ctrl)!r}, got {dt!r}")
    nx = len(CL_STATES)
    mem = {"k": None, "base": None, "cache": {}, "u": np.zeros(2)}

    def evaluate(t, s, inp):
        k = int(round(float(s[0])))
        if k != mem["k"]:
            if k == 0 or mem["k"] is None:               # a new run
                if hasattr(ctrl, "reset"):
                    ctrl.reset()
                mem["u"] = np.zeros(2)
            mem["k"], mem["base"], mem["cache"] = k, _snapshot(ctrl), {}
        x, ref = np.asarray(inp[:nx], dtype=float), np.asarray(inp[nx:nx + 2], dtype=float)
        if not np.any(x):
            return mem["u"], None
        key = (float(t), np.asarray(inp, dtype=float).tobytes())
        if key not in mem["cache"]:
            _restore(ctrl, mem["base"])
            u = np.asarray(ctrl(float(t), x.copy(), ref), dtype=float).ravel()
            mem["cache"][key] = (u, _snapshot(ctrl))
        return mem["cache"][key]

    def update(t, s, inp, params):
        u, after = evaluate(t, s, inp)
        if after is not None:
            _restore(ctrl, after)
            mem["u"] = u
        mem["k"], mem["base"], mem["cache"] = int(round(float(s[0]))) + 1, _snapshot(ctrl), {}
        return np.asarray(s, dtype=float) + 1.0

    def output(t, s, inp, params):
        return evaluate(t, s, inp)[0]

    return ct.nlsys(update, output, dt=float(dt), inputs=list(CL_STATES) + list(REF_NAMES),
                    outputs=[INPUT_NAMES[0], INPUT_NAMES[1]], states=["sample"],
                    name=name or getattr(ctrl, "name", type(ctrl).__name__))
