"""The samara equations of motion, written once, in CasADi symbolics.

This module is the single source of truth for the right-hand side of the
McConnell & Das (2023) 4th-order blade-element model.  Everything else in
samara-ctrl (the python-control system, trim, exact Jacobians, the
simulator, and later MPC and the discrepancy workflow) asks this module for
the dynamics; nothing else writes them again.

Derivation (verified against the paper, Eqs. 1-12 and 19)
---------------------------------------------------------
Euler angles: yaw ``phi``, pitch/coning ``theta``, roll/feathering ``psi``
(constant, an input).  With ``I_x = 0`` and ``I_y = I_z = I = f m R^2 / 3``
the second and third Euler equations of Eq. 1 with the body rates of Eq. 3
(``psi_dot = 0``) give Eq. 11 (with the yaw *acceleration* ``phi_ddot``,
which the transcription prints as ``phi_dot``)::

    theta_ddot cos(psi) + phi_dot^2 s c cos(psi) + 2 phi_dot theta_dot sin(theta) sin(psi)
        - phi_ddot cos(theta) sin(psi) = -M_y / I
    theta_ddot sin(psi) + phi_dot^2 s c sin(psi) - 2 phi_dot theta_dot sin(theta) cos(psi)
        + phi_ddot cos(theta) cos(psi) =  M_z / I

Solving the 2x2 system exactly (its determinant is ``cos(theta)``)::

    theta_ddot = (-M_y cos(psi) + M_z sin(psi)) / I - phi_dot^2 sin(theta) cos(theta)
    phi_ddot   = ( M_y sin(psi) + M_z cos(psi)) / (I cos(theta))
                 + 2 phi_dot theta_dot tan(theta)

and Eq. 2 with ``F_x = 0`` gives the heave equation
``v0_dot = -g + cos(theta) (F_y sin(psi) + F_z cos(psi)) / m``.

The vertical unit vector in body axes is
``e = (sin(theta), cos(theta) sin(psi), cos(theta) cos(psi))`` (Eq. 2 and
Eq. 5 agree on this; Eq. 4 swaps the j and k components, a transcription
slip).  The blade-element velocity of Eq. 5 is then a rotation by ``psi`` of
``(p, q) = (r phi_dot cos(theta), v cos(theta) + r theta_dot)``::

    v_Py = p cos(psi) + q sin(psi),   v_Pz = q cos(psi) - p sin(psi)

so ``|U|^2 = p^2 + q^2`` (Eq. 12), ``sin(alpha) = -v_Pz/|U|`` and
``cos(alpha) = v_Py/|U|`` (Eq. 7), i.e. ``alpha = atan2(-q, p) + psi``.
Here ``v = v0 - w`` is the vertical velocity relative to the air (``w`` is
the vertical wind, positive up).  Element forces are Eq. 8 with the thin
airfoil coefficients of Eq. 19, and loads are Eq. 9, integrated over
``[r0 R, rf R]`` by Gauss-Legendre quadrature.

Regularisation at rest
----------------------
The products ``|U|^2 sin(alpha) C_L`` etc. are continuous at ``|U| = 0``
but the quotients are 0/0.  The division uses
``|U|_eps = sqrt(|U|^2 + eps^2)`` with ``eps = 1e-6`` m/s, a relative change
of order ``(eps/|U|)^2 ~ 1e-12`` at any flying state, which keeps the
right-hand side and its Jacobian finite from an all-zero initial state.

Optional effects (neutral by default)
-------------------------------------
These are options of this one model (named parameters), not copies of it:

``k_lev``
    leading-edge-vortex lift gain: ``C_L = k_lev 2 pi sin(alpha)``, and
    ``C_D = C_L sin(alpha) + C_D0`` with that ``C_L`` (default 1).
``k_levl``, ``k_levd``, ``k_lspan``
    other forms of the LEV effect: a gain on ``C_L`` in the lift terms of
    Eq. 8 only (``k_levl``, default 1), a gain on the induced drag
    ``C_L sin(alpha)`` only (``k_levd``, default 1), and a spanwise gain
    ``1 + k_lspan (1 - r/R)`` on ``C_L`` in lift and induced drag (stronger
    inboard, default 0).
``psi0``
    roll/feathering offset (rad) added to the commanded ``psi`` (default 0).
``cds``
    seed-body drag area ``C_d S`` (m^2): heave force
    ``-1/2 rho C_d S v |v|`` (default 0).
``cdl``
    linear seed-body drag coefficient (N s/m): heave force ``-cdl v``
    (default 0).
``m_a``
    apparent (added) mass in heave (kg):
    ``(m + m_a) v0_dot = -m g + ...`` (default 0).

A constant updraft is the ``w`` input held constant.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .effects import neutral_parameters
from samara_ctrl.errors import InputError

__all__ = [
    "STATES",
    "STATES_WITH_POSITION",
    "INPUTS",
    "PARAM_NAMES",
    "PARAM_DEFAULTS",
    "DEFAULT_NODES",
    "EPS_U",
    "SamaraModel",
    "get_model",
]

#: State names of the 4th-order model (SI units: rad, rad/s, rad/s, m/s).
STATES = ("theta", "theta_dot", "phi_dot", "v0")
#: State names with the optional yaw-angle and altitude integrators.
STATES_WITH_POSITION = STATES + ("phi", "z")
#: Input names: feathering angle (rad), drag coefficient C_D0 (-),
#: vertical wind speed (m/s, positive up).
INPUTS = ("psi", "cd0", "w")
#: Parameter names, in the order of the CasADi parameter vector ``p``.
PARAM_NAMES = (
    "mass", "radius", "chord", "f", "r0", "rf", "rho", "g",
    "k_lev", "psi0", "cds", "m_a", "k_levl", "k_levd", "k_lspan", "cdl",
)
#: Defaults for the parameters that a specimen may leave out: the span and
#: the air, then every effect parameter at its neutral value (from the one
#: effect registry, :mod:`samara_ctrl.plant.effects`).
PARAM_DEFAULTS = {"r0": 0.2, "rf": 0.9, "rho": 1.225, "g": 9.81, **neutral_parameters()}
#: Gauss-Legendre node count, chosen by the convergence study in
#: ``tests/test_quadrature.py`` (trim and right-hand side converge to
#: better than 1e-9 relative at this count; see README).
DEFAULT_NODES = 12
#: Regularisation speed (m/s) of ``|U|`` in the divisions (see module doc).
EPS_U = 1e-6


def _loads(theta, theta_dot, phi_dot, v_rel, psi, cd0, p, xi, wi):
    """Aerodynamic loads (F_y, F_z, M_y, M_z) of Eqs. 5-9 and 19.

    Works on CasADi SX/MX scalars; ``xi``, ``wi`` are the Gauss-Legendre
    nodes and weights on [-1, 1] (numpy arrays).
    """
    R, chord, r0, rf, rho = p["radius"], p["chord"], p["r0"], p["rf"], p["rho"]
    a = r0 * R
    b = rf * R
    half = 0.5 * (b - a)
    r = a + half * (ca.DM(xi) + 1.0)          # node radii (column)
    wq = half * ca.DM(wi)                     # node weights (column)
    ct = ca.cos(theta)
    cp, sp = ca.cos(psi), ca.sin(psi)
    pp = r * phi_dot * ct                     # in-plane (rotational) speed
    qq = v_rel * ct + r * theta_dot           # out-of-plane (inflow) speed
    v_py = pp * cp + qq * sp                  # Eq. 5, j component
    v_pz = qq * cp - pp * sp                  # Eq. 5, k component
    u2 = v_py**2 + v_pz**2                    # |U|^2 (Eq. 12)
    u_eps = ca.sqrt(u2 + EPS_U**2)
    sin_a = -v_pz / u_eps                     # Eq. 7 / Eq. 12
    cos_a = v_py / u_eps
    # Eq. 19 (x LEV gain, x spanwise LEV gain); with the neutral gains (1, 1, 1, 0)
    # every factor below is exactly 1.0 and the products are bit-identical to Eq. 19
    cl = p["k_lev"] * 2.0 * ca.pi * sin_a * (1.0 + p["k_lspan"] * (1.0 - r / R))
    cd = (cl * p["k_levd"]) * sin_a + cd0      # induced drag (x induced-drag gain)
    cl = cl * p["k_levl"]                      # lift terms only (x lift-only gain)
    q_dyn = 0.5 * rho * chord * u2            # 1/2 rho w |U|^2
    dfy = q_dyn * (sin_a * cl - cos_a * cd)   # Eq. 8
    dfz = q_dyn * (cos_a * cl + sin_a * cd)
    fy = ca.dot(wq, dfy)                      # Eq. 9
    fz = ca.dot(wq, dfz)
    mz = ca.dot(wq, r * dfy)
    my = -ca.dot(wq, r * dfz)
    return fy, fz, my, mz


def _rhs(x, u, pv, xi, wi, with_position):
    """Symbolic right-hand side ``xdot = f(x, u, p)``."""
    p = {name: pv[i] for i, name in enumerate(PARAM_NAMES)}
    theta, theta_dot, phi_dot, v0 = x[0], x[1], x[2], x[3]
    psi_cmd, cd0, w = u[0], u[1], u[2]
    psi = psi_cmd + p["psi0"]
    v_rel = v0 - w
    fy, fz, my, mz = _loads(theta, theta_dot, phi_dot, v_rel, psi, cd0, p, xi, wi)
    m = p["mass"]
    inertia = p["f"] * m * p["radius"] ** 2 / 3.0    # Eq. 10
    ct, st = ca.cos(theta), ca.sin(theta)
    cp, sp = ca.cos(psi), ca.sin(psi)
    theta_ddot = (-my * cp + mz * sp) / inertia - phi_dot**2 * st * ct
    phi_ddot = (my * sp + mz * cp) / (inertia * ct) + 2.0 * phi_dot * theta_dot * st / ct
    seed_drag = -0.5 * p["rho"] * p["cds"] * v_rel * ca.fabs(v_rel) - p["cdl"] * v_rel
    v0_dot = (-m * p["g"] + ct * (fy * sp + fz * cp) + seed_drag) / (m + p["m_a"])
    rows = [theta_dot, theta_ddot, phi_ddot, v0_dot]
    if with_position:
        rows += [phi_dot, v0]
    return ca.vertcat(*rows)


def _outputs(x, u, pv):
    """Outputs: every state, then the tip-speed ratio lambda (Eq. 14).

    ``lambda = -(v0 - w) / (phi_dot R)``, computed as
    ``-(v0 - w) phi_dot R / ((phi_dot R)^2 + eps^2)`` so that it stays
    finite at rest (``eps = EPS_U``); at any spinning state the difference
    is of relative order 1e-12.  With ``w = 0`` this is exactly Eq. 14.
    """
    radius = pv[PARAM_NAMES.index("radius")]
    tip = x[2] * radius
    lam = -(x[3] - u[2]) * tip / (tip**2 + EPS_U**2)
    return ca.vertcat(x, lam)


@dataclass(frozen=True)
class SamaraModel:
    """Compiled CasADi functions of the one samara model.

    Build it with :func:`get_model` (cached), not directly.

    Attributes
    ----------
    n_nodes : int
        Gauss-Legendre node count of the blade-element quadrature.
    with_position : bool
        Whether the yaw angle ``phi`` and altitude ``z`` are states.
    states, inputs, outputs : tuple of str
        Signal names.
    f : casadi.Function
        ``f(x, u, p) -> xdot``.
    h : casadi.Function
        ``h(x, u, p) -> y``.
    jac : casadi.Function
        ``jac(x, u, p) -> (A, B, C, D)``, exact AD Jacobians.
    jac_p : casadi.Function
        ``jac_p(x, u, p) -> (F_p, H_p)``, exact AD Jacobians of ``f`` and
        ``h`` by the parameter vector ``p`` (order :data:`PARAM_NAMES`).
    loads : casadi.Function
        ``loads(x, u, p) -> [F_y, F_z, M_y, M_z]`` at the blade (Eq. 9).
    """

    n_nodes: int
    with_position: bool
    states: tuple
    inputs: tuple
    outputs: tuple
    f: ca.Function
    h: ca.Function
    jac: ca.Function
    jac_p: ca.Function
    loads: ca.Function

    @property
    def nx(self) -> int:
        """Number of states."""
        return len(self.states)

    def map(self, name: str, n: int) -> ca.Function:
        """Return function ``name`` (``'f'``, ``'jac'``, ...) mapped over ``n`` columns."""
        return _mapped(self.n_nodes, self.with_position, name, int(n))


def _build(n_nodes: int, with_position: bool) -> SamaraModel:
    if int(n_nodes) != n_nodes or n_nodes < 1:
        raise InputError(f"n_nodes must be a positive integer, got {n_nodes!r}")
    xi, wi = np.polynomial.legendre.leggauss(int(n_nodes))
    states = STATES_WITH_POSITION if with_position else STATES
    x = ca.SX.sym("x", len(states))
    u = ca.SX.sym("u", len(INPUTS))
    pv = ca.SX.sym("p", len(PARAM_NAMES))
    xdot = _rhs(x, u, pv, xi, wi, with_position)
    y = _outputs(x, u, pv)
    outputs = states + ("lambda",)
    f = ca.Function("samara_f", [x, u, pv], [xdot], ["x", "u", "p"], ["xdot"])
    h = ca.Function("samara_h", [x, u, pv], [y], ["x", "u", "p"], ["y"])
    jac = ca.Function(
        "samara_jac", [x, u, pv],
        [ca.jacobian(xdot, x), ca.jacobian(xdot, u), ca.jacobian(y, x), ca.jacobian(y, u)],
        ["x", "u", "p"], ["A", "B", "C", "D"],
    )
    jac_p = ca.Function("samara_jac_p", [x, u, pv], [ca.jacobian(xdot, pv), ca.jacobian(y, pv)],
                        ["x", "u", "p"], ["F_p", "H_p"])
    p_dict = {name: pv[i] for i, name in enumerate(PARAM_NAMES)}
    psi = u[0] + p_dict["psi0"]
    loads = ca.Function(
        "samara_loads", [x, u, pv],
        [ca.vertcat(*_loads(x[0], x[1], x[2], x[3] - u[2], psi, u[1], p_dict, xi, wi))],
        ["x", "u", "p"], ["loads"],
    )
    return SamaraModel(int(n_nodes), bool(with_position), states, INPUTS, outputs,
                       f, h, jac, jac_p, loads)


@functools.lru_cache(maxsize=None)
def get_model(n_nodes: int = DEFAULT_NODES, with_position: bool = False) -> SamaraModel:
    """Return the (cached) compiled samara model.

    Parameters
    ----------
    n_nodes : int, optional
        Gauss-Legendre node count (default :data:`DEFAULT_NODES`).
    with_position : bool, optional
        Add the yaw angle ``phi`` (rad) and altitude ``z`` (m) as integrator
        states (default False).

    Returns
    -------
    SamaraModel

    Examples
    --------
    >>> from samara_ctrl.plant.model import get_model
    >>> get_model().states
    ('theta', 'theta_dot', 'phi_dot', 'v0')
    """
    return _build(n_nodes, with_position)


#: Threads of a large batch map (:func:`parallel_map`); the population engines set 1 in
#: their worker processes, which already share the cores.
MAP_THREADS = 2


def parallel_map(fun: ca.Function, n: int) -> ca.Function:
    """Map ``fun`` over ``n`` columns; large batches run on :data:`MAP_THREADS` threads."""
    if n >= 512 and MAP_THREADS > 1:
        return fun.map(n, "thread", MAP_THREADS)
    return fun.map(n, "serial")


@functools.lru_cache(maxsize=None)
def _mapped(n_nodes, with_position, name, n):
    return parallel_map(getattr(get_model(n_nodes, with_position), name), n)
