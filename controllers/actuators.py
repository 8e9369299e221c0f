"""Actuators and the controlled plant.

* :class:`FlapServo` sets the feathering angle ``psi`` through a first-order
  lag (tau = 20 ms by default), a rate limit and the limits +-15 deg.
* :class:`DragActuator` sets ``cd0`` through its own lag, limited to
  [0.02, 1.0].

Each actuator's dynamics are written once, as CasADi expressions, and serve
its python-control system (:meth:`nlsys`), the controlled plant
(:func:`controlled_plant`: the samara model plus both actuator states), the
sampled-data simulator and the MPC.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import casadi as ca
import control as ct
import numpy as np

from samara_ctrl.plant import DEFAULT_NODES, PARAM_NAMES, as_params, get_model
from samara_ctrl.errors import InputError

__all__ = ["FlapServo", "DragActuator", "ControlledPlant", "controlled_plant",
           "CL_STATES", "CL_INPUTS"]

#: States of the controlled plant: the samara's and the two actuators'.
CL_STATES = ("theta", "theta_dot", "phi_dot", "v0", "psi", "cd0")
#: Inputs of the controlled plant: commands and the vertical wind.
CL_INPUTS = ("psi_cmd", "cd0_cmd", "w")


def _sat(x, lo, hi):
    return ca.fmin(ca.fmax(x, lo), hi)


@dataclass(frozen=True)
class _Actuator:
    tau: float
    lower: float
    upper: float
    rate_limit: float
    name: str = ""
    unit: str = ""

    def __post_init__(self):
        for key in ("tau", "rate_limit"):
            v = getattr(self, key)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0) and not (
                    key == "rate_limit" and v == math.inf):
                raise InputError(f"{type(self).__name__}: {key!r} must be a positive number, got {v!r}")
        if not (math.isfinite(self.lower) and math.isfinite(self.upper) and self.lower < self.upper):
            raise InputError(f"{type(self).__name__}: need finite lower < upper, got "
                             f"[{self.lower!r}, {self.upper!r}]")

    def rhs(self, state, command):
        """CasADi expression of the actuator rate: saturated command, lag, rate limit."""
        rate = (_sat(command, self.lower, self.upper) - state) / self.tau
        if math.isfinite(self.rate_limit):
            rate = _sat(rate, -self.rate_limit, self.rate_limit)
        return rate

    def nlsys(self) -> ct.NonlinearIOSystem:
        """The actuator as a python-control system (state and output ``name``,
        input ``name + '_cmd'``)."""
        s, c = ca.SX.sym("s"), ca.SX.sym("c")
        f = ca.Function(f"{self.name}_actuator", [s, c], [self.rhs(s, c)])

        def upd(t, x, u, params):
            return np.array([float(f(x[0], u[0]))])

        return ct.nlsys(upd, lambda t, x, u, params: x, states=[self.name],
                        inputs=[f"{self.name}_cmd"], outputs=[self.name],
                        name=f"{self.name}_actuator")


@dataclass(frozen=True)
class FlapServo(_Actuator):
    """Flap (feathering-angle) servo.

    Parameters
    ----------
    tau : float
        Time constant (s), default 0.02.
    lower, upper : float
        Angle limits (rad), default -+15 deg.
    rate_limit : float
        Rate limit (rad/s), default 10.5 (a 0.1 s / 60 deg hobby servo).
    name : str
        Signal name of the actuator state (the command is ``name + "_cmd"``).
    unit : str
        Unit of the state.
    """

    tau: float = 0.02
    lower: float = -math.radians(15.0)
    upper: float = math.radians(15.0)
    rate_limit: float = 10.5
    name: str = "psi"
    unit: str = "rad"


@dataclass(frozen=True)
class DragActuator(_Actuator):
    """Drag device setting C_D0.

    Parameters
    ----------
    tau : float
        Time constant (s), default 0.05.
    lower, upper : float
        Limits, default [0.02, 1.0].
    rate_limit : float
        Rate limit (1/s), default 5.
    name : str
        Signal name of the actuator state (the command is ``name + "_cmd"``).
    unit : str
        Unit of the state.
    """

    tau: float = 0.05
    lower: float = 0.02
    upper: float = 1.0
    rate_limit: float = 5.0
    name: str = "cd0"
    unit: str = "-"


@dataclass(frozen=True)
class ControlledPlant:
    """The samara with both actuators as states (see :func:`controlled_plant`).

    Attributes
    ----------
    params : SamaraParams
    servo : FlapServo
    drag : DragActuator
    f : casadi.Function
        ``f(x6, u3, p) -> xdot`` built from the one samara model.
    jac : casadi.Function
        ``jac(x6, u3, p) -> (A, B)`` exact AD.
    n_nodes : int
        Quadrature nodes of the blade-element integrals.
    """

    params: object
    servo: FlapServo
    drag: DragActuator
    f: ca.Function
    jac: ca.Function
    n_nodes: int = DEFAULT_NODES

    states = CL_STATES
    inputs = CL_INPUTS

    @property
    def p(self) -> np.ndarray:
        return self.params.vector()

    def equilibrium(self, tr) -> tuple:
        """State and input of the controlled plant at a trim (actuators at rest).

        Parameters
        ----------
        tr : TrimResult
            The trim.

        Returns
        -------
        (ndarray, ndarray)
            The 6-state and the 3 inputs ``(psi_cmd, cd0_cmd, w = 0)``.
        """
        x = np.concatenate([tr.x, [tr.psi, tr.cd0]])
        u = np.array([tr.psi, tr.cd0, tr.w])
        return x, u

    def linearize(self, tr) -> ct.StateSpace:
        """Exact linearisation about a trim, as a named ``StateSpace``.

        Parameters
        ----------
        tr : TrimResult
            The trim.

        Returns
        -------
        control.StateSpace
        """
        x, u = self.equilibrium(tr)
        A, B = (np.asarray(m) for m in self.jac(x, u, self.p))
        return ct.ss(A, B, np.eye(6), np.zeros((6, 3)), states=list(CL_STATES),
                     inputs=list(CL_INPUTS), outputs=list(CL_STATES),
                     name=f"{self.params.name}_controlled_lin")

    def nlsys(self, *, lambda_output: bool = False, name: str | None = None) -> ct.NonlinearIOSystem:
        """The controlled plant as one continuous python-control system (compiled RHS).

        Parameters
        ----------
        lambda_output : bool, optional
            Add the model's output ``lambda`` (Eq. 14) after the states.  Off
            by default, so that the outputs are exactly the states, as
            ``ct.create_statefbk_iosystem`` requires.
        name : str, optional
            System name (default ``<specimen>_controlled``).

        Returns
        -------
        control.NonlinearIOSystem
            States and outputs ``theta, theta_dot, phi_dot, v0, psi, cd0``
            (and ``lambda``), inputs ``psi_cmd, cd0_cmd, w``.  Its ``params``
            dict holds the physical parameters (``SamaraParams`` fields); a
            (partial) ``params`` dict given to ``input_output_response``
            changes them (an unknown key raises ``SpecimenError``; ``cd0``,
            the drag actuator's state here, ``InputError``).  For a
            discrete controller use
            :func:`~samara_ctrl.controllers.iosys.discrete_plant`.
        """
        from .iosys import _ControlledParams
        f, pvec = self.f, _ControlledParams(self.params)

        def upd(t, x, u, params):
            return np.asarray(f(x, u, pvec(params))).ravel()

        outputs = list(CL_STATES)
        if lambda_output:
            from .iosys import _lambda_map
            lam = _lambda_map(self, pvec)
            outputs.append("lambda")

            def out(t, x, u, params):
                return np.concatenate([x, [lam(x, u, params)]])
        else:
            def out(t, x, u, params):
                return np.asarray(x, dtype=float)

        return ct.nlsys(upd, out, states=list(CL_STATES), inputs=list(CL_INPUTS),
                        outputs=outputs, params=self.params.params_dict(),
                        name=name or f"{self.params.name}_controlled")

    def interconnected(self, *, lambda_output: bool = True) -> ct.InterconnectedSystem:
        """Plant, servo and drag device as separate python-control blocks, interconnected.

        Parameters
        ----------
        lambda_output : bool, optional
            Keep the samara's output ``lambda`` after the six states (default);
            ``False`` for ``ct.create_statefbk_iosystem``, which needs the
            outputs to be exactly the states.

        Returns
        -------
        control.InterconnectedSystem
        """
        from samara_ctrl.plant import samara_system
        plant = samara_system(self.params, n_nodes=self.n_nodes)
        return ct.interconnect(
            [plant, self.servo.nlsys(), self.drag.nlsys()],
            inputs=["psi_cmd", "cd0_cmd", "w"],
            outputs=list(CL_STATES) + (["lambda"] if lambda_output else []),
            ignore_outputs=None if lambda_output else ["lambda"],
            name=f"{self.params.name}_controlled_blocks")


def expr(servo: FlapServo, drag: DragActuator, x, u, p, n_nodes: int = DEFAULT_NODES):
    """Symbolic controlled-plant RHS on CasADi symbols (for MPC transcription)."""
    model = get_model(n_nodes)
    xdot = model.f(x[:4], ca.vertcat(x[4], x[5], u[2]), p)
    return ca.vertcat(xdot, servo.rhs(x[4], u[0]), drag.rhs(x[5], u[1]))


@functools.lru_cache(maxsize=32)
def _functions(servo, drag, n_nodes):
    x = ca.SX.sym("x", 6)
    u = ca.SX.sym("u", 3)
    p = ca.SX.sym("p", len(PARAM_NAMES))
    xdot = expr(servo, drag, x, u, p, n_nodes)
    f = ca.Function("samara_cl_f", [x, u, p], [xdot], ["x", "u", "p"], ["xdot"])
    jac = ca.Function("samara_cl_jac", [x, u, p], [ca.jacobian(xdot, x), ca.jacobian(xdot, u)],
                      ["x", "u", "p"], ["A", "B"])
    return f, jac


def controlled_plant(spec="norberg", servo: FlapServo | None = None,
                     drag: DragActuator | None = None, *,
                     n_nodes: int = DEFAULT_NODES) -> ControlledPlant:
    """The samara model with the flap servo and drag actuator as states.

    Parameters
    ----------
    spec : str, Path or SamaraParams
        Specimen name, TOML file or parameters (:func:`samara_ctrl.plant.as_params`).
    servo : FlapServo, optional
        Default ``FlapServo()``.
    drag : DragActuator, optional
        Default ``DragActuator()``.
    n_nodes : int, optional
        Quadrature nodes of the blade-element integrals.

    Returns
    -------
    ControlledPlant
        States ``theta, theta_dot, phi_dot, v0, psi, cd0``; inputs
        ``psi_cmd, cd0_cmd, w``.
    """
    servo = servo or FlapServo()
    drag = drag or DragActuator()
    f, jac = _functions(servo, drag, n_nodes)
    return ControlledPlant(as_params(spec), servo, drag, f, jac, n_nodes)
