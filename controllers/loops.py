"""The loop tables: which inputs each loop moves, which outputs it tracks, the limits.

The one home of what the LQR (:mod:`.lqr`), the MPC (:mod:`.ocp`,
:mod:`.mpc`) and the reachability maps (:mod:`.reachability`) share:

=============  ===================  ================  ==============================
loop           tracks (outputs)     moves (inputs)    held
=============  ===================  ================  ==============================
``"pitch"``    theta                psi_cmd           cd0 at its trim value
``"heave"``    v0                   cd0_cmd           psi at its trim value
``"heave-psi"`` v0                  psi_cmd           cd0 (often unreachable, Fig. 6a)
``"mimo"``     theta, v0            psi_cmd, cd0_cmd  -
=============  ===================  ================  ==============================

Channels are indices: outputs into the controlled-plant state
(:data:`~samara_ctrl.controllers.actuators.CL_STATES`: 0 = theta, 3 = v0),
inputs into the commands ``(psi_cmd, cd0_cmd)``.  The box and rate limits come
from the actuators of the controlled plant (:func:`box_limits`,
:func:`rate_limits`); the Bryson scales of the designs are
:data:`DEFAULT_SCALES` (LQR), :data:`DEFAULT_MPC_SCALES` and
:data:`MIMO_SCALES` (MPC).  :func:`check_actuator_range` refuses a box that
excludes the design point, and :class:`LimitedCommands` clips any
controller's commands to the actuators' box and rate limits.
"""

from __future__ import annotations

import math

import numpy as np

from samara_ctrl._checks import real
from samara_ctrl.errors import InputError, SamaraError

__all__ = ["LOOPS", "CHANNELS", "OUTPUT_NAMES", "INPUT_NAMES", "channels", "check_loop",
           "box_limits", "rate_limits", "DEFAULT_SCALES", "DEFAULT_MPC_SCALES", "MIMO_SCALES",
           "ActuatorRangeError", "check_actuator_range", "LimitedCommands"]

#: The loops every design offers.
LOOPS = ("pitch", "heave", "heave-psi", "mimo")
#: ``loop -> (outputs, inputs)``: tracked state indices and moved command indices.
CHANNELS = {"pitch": ((0,), (0,)), "heave": ((3,), (1,)), "heave-psi": ((3,), (0,)),
            "mimo": ((0, 3), (0, 1))}
#: Names of the trackable outputs, by state index.
OUTPUT_NAMES = {0: "theta", 3: "v0"}
#: Names of the commands, by input index.
INPUT_NAMES = {0: "psi_cmd", 1: "cd0_cmd"}

# the private spellings the designs used before this module (kept for their readers)
_CHANNELS = {k: (list(o), list(i)) for k, (o, i) in CHANNELS.items()}
_OUT_NAMES = _OUT_KEYS = OUTPUT_NAMES
_IN_NAMES = INPUT_NAMES
_IN_KEYS = ("psi_cmd", "cd0_cmd")

#: Bryson-style scales of the LQR: the deviation each state/input may take.
DEFAULT_SCALES = {"theta": math.radians(0.5), "theta_dot": 2.0, "phi_dot": 20.0, "v0": 0.005,
                  "psi": math.radians(10), "cd0": 0.5, "int_theta": math.radians(0.15),
                  "int_v0": 0.0015, "psi_cmd": math.radians(4), "cd0_cmd": 0.3}
#: Bryson scales of the MPC (weight = 1/scale^2): the LQR's
#: (:data:`DEFAULT_SCALES`), plus the input increments per sample (light smoothing).
DEFAULT_MPC_SCALES = dict(DEFAULT_SCALES, dpsi_cmd=math.radians(10.0), dcd0_cmd=0.5)
#: Overrides of the MPC scales for the two-input loop: a tighter pitch scale, so that in
#: a gust the flap holds theta while the drag input takes the heave (measured on the 1-cos
#: gust scenario: peak dtheta 6.4 -> 4.2 deg, open loop 5.7 deg), and a looser
#: descent-speed scale (10x the LQR's, with its integrator's): under a sustained vertical
#: wind the ground-relative v0 of the reference is not reachable (the wind shifts the
#: descent speed one for one), and a v0 weight as tight as the LQR's makes the
#: rate-limited plan spend the flap on v0 and let theta go
#: (``benchmarks/bench_mpc_wind.py``, +3 m/s step with the wind estimate: peak dtheta
#: 42 deg with the tight scale, 27.6 deg with this one, the LQR 27.6 deg).  With both and
#: the wind estimate, the 1-cos gust scenario: peak dtheta 2.55 deg, peak dv0 0.207 m/s
#: (LQR 4.83 deg, 0.200 m/s; open loop 5.73 deg, 0.467 m/s).
MIMO_SCALES = {"theta": math.radians(0.25), "v0": 0.05, "int_v0": 0.015}


def check_loop(loop) -> str:
    """Return ``loop`` if it is one of :data:`LOOPS`, else raise naming it.

    Parameters
    ----------
    loop : str
        A loop name.

    Returns
    -------
    str

    Raises
    ------
    InputError
        For an unknown loop (the message lists :data:`LOOPS`).
    """
    if not isinstance(loop, str) or loop not in LOOPS:
        raise InputError(f"unknown loop {loop!r}; use one of {LOOPS}")
    return loop


def channels(loop: str) -> tuple:
    """``(outputs, inputs)`` of a loop, as lists of indices (see the module table).

    Parameters
    ----------
    loop : str
        One of :data:`LOOPS`.

    Returns
    -------
    (list of int, list of int)
        Tracked state indices and moved command indices.
    """
    outs, ins = CHANNELS[check_loop(loop)]
    return list(outs), list(ins)


def box_limits(cplant) -> tuple:
    """``(lower, upper)`` of the commands ``(psi_cmd, cd0_cmd)``, from the actuators.

    Parameters
    ----------
    cplant : ControlledPlant
        Gives ``servo`` and ``drag``.

    Returns
    -------
    (ndarray, ndarray)
    """
    return (np.array([cplant.servo.lower, cplant.drag.lower]),
            np.array([cplant.servo.upper, cplant.drag.upper]))


def rate_limits(cplant) -> np.ndarray:
    """The actuators' rate limits ``(psi rad/s, cd0 1/s)`` (``inf`` for none).

    Parameters
    ----------
    cplant : ControlledPlant
        Gives ``servo`` and ``drag``.

    Returns
    -------
    ndarray
    """
    return np.array([float(cplant.servo.rate_limit), float(cplant.drag.rate_limit)])


class ActuatorRangeError(SamaraError, ValueError):
    """An actuator box that excludes the specimen's own trim input."""


def check_actuator_range(cplant, trim) -> None:
    """Refuse an actuator box that does not contain the trim input it must hold.

    Parameters
    ----------
    cplant : ControlledPlant
        Its ``servo`` and ``drag`` give the box.
    trim : TrimResult
        The design point; its ``psi`` and ``cd0`` must lie inside the box.

    Raises
    ------
    ActuatorRangeError
        Naming the actuator, its range and the trim value.
    """
    name = cplant.params.name
    for label, act, val, deg in (("flap servo", cplant.servo, trim.psi, True),
                                 ("drag actuator", cplant.drag, trim.cd0, False)):
        if not (act.lower <= val <= act.upper):
            if deg:
                rng = f"[{math.degrees(act.lower):.3g}, {math.degrees(act.upper):.3g}] deg"
                v = f"psi = {math.degrees(val):.4g} deg"
            else:
                rng = f"[{act.lower:.4g}, {act.upper:.4g}]"
                v = f"cd0 = {val:.4g}"
            raise ActuatorRangeError(
                f"the {label}'s range {rng} excludes the trim value {v} of specimen {name!r}: "
                "no controller can hold the design point; widen the actuator range or trim "
                "at an input inside it")


class LimitedCommands:
    """Any controller with its commands clipped to the actuators' box and rate limits.

    The comparison at equal applied-input limits: the raw LQR's first command
    after a wind step may break the rate limit (the one violation the MPC is
    forbidden); wrapped, it is applied as a flight computer would apply it.
    The move per sample is bounded by ``rate_limit * dt`` from the previous
    applied command (the trim input at the first sample), then the command
    is clipped to the box.  Every other attribute (``stats``, ``fallbacks``,
    ``target``, ...) is the wrapped controller's.

    Parameters
    ----------
    controller : callable
        ``u = controller(t, x, ref)``, with ``reset()`` and ``name``.
    cplant : ControlledPlant
        Gives the box and rate limits.
    trim : TrimResult
        The command before the first sample is ``(trim.psi, trim.cd0)``.
    dt : float
        Sample time (s).

    Examples
    --------
    >>> from samara_ctrl.controllers import LimitedCommands, controlled_plant, design_lqr
    >>> from samara_ctrl.plant import trim
    >>> cp = controlled_plant("norberg"); tr = trim(cp.params)
    >>> lqr = LimitedCommands(design_lqr(cp, "mimo", trim=tr), cp, tr, 0.02)
    >>> lqr.name
    'lqr-mimo (limited)'
    """

    def __init__(self, controller, cplant, trim, dt):
        self.ctrl = controller
        self.name = getattr(controller, "name", type(controller).__name__) + " (limited)"
        dt = real("dt", dt, gt=0, unit="s", what="LimitedCommands")
        self.lo, self.hi = box_limits(cplant)
        self.mm = rate_limits(cplant) * dt
        self.u0 = np.array([trim.psi, trim.cd0], dtype=float)
        self.reset()

    def reset(self):
        """Reset the wrapped controller and the previous command (the trim input)."""
        if hasattr(self.ctrl, "reset"):
            self.ctrl.reset()
        self.prev = self.u0.copy()

    def __call__(self, t, x, ref):
        u = np.asarray(self.ctrl(t, x, ref), dtype=float)
        u = np.clip(np.clip(u, self.prev - self.mm, self.prev + self.mm), self.lo, self.hi)
        self.prev = u
        return u

    def __getattr__(self, name):
        if name == "ctrl":                 # not yet set (copy / unpickling)
            raise AttributeError(name)
        return getattr(self.ctrl, name)
