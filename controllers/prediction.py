"""The MPC's prediction model: one sample interval of the one controlled-plant RHS.

:func:`stage_function` integrates the controlled-plant right-hand side
(:func:`samara_ctrl.controllers.actuators.expr`, the one model) by
``substeps`` RK4 steps over the sample time; RK4 maps an equilibrium of the
RHS to itself, so the trims of
:func:`~samara_ctrl.controllers.reachability.reference_trim` are exact
equilibria of the prediction too.  :func:`compiled_stage_function` generates
it and its Jacobian as C and loads them from the verified compiled-code cache
(:mod:`samara_ctrl.controllers.codegen`).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from . import codegen
from .actuators import expr

__all__ = ["stage_function", "compiled_stage_function", "stage_jacobian", "wind_sensitivity"]

_STAGE_CACHE: dict = {}
_SOURCE_CACHE: dict = {}


def stage_function(cplant, dt: float, substeps: int = 2, wind: bool = False) -> ca.Function:
    """``F(x, u) -> x+``: ``substeps`` RK4 steps of the controlled-plant RHS over ``dt``.

    ``u = (psi_cmd, cd0_cmd)``; built from :func:`expr` (the one model) with
    the specimen's parameters folded in (SX).  Built once per plant, step and
    options (cached in the process).

    Parameters
    ----------
    cplant : ControlledPlant
        The samara model with its actuators.
    dt : float
        Sample time (s).
    substeps : int, optional
        RK4 steps per interval (default 2).
    wind : bool, optional
        Without it the vertical wind is zero; with it a third input,
        ``F(x, u, w) -> x+`` (``w`` in m/s, positive up, constant over the
        interval).

    Returns
    -------
    casadi.Function
    """
    key = (cplant.servo, cplant.drag, tuple(np.asarray(cplant.p, dtype=float)), cplant.n_nodes,
           float(dt), int(substeps), bool(wind))
    if key not in _STAGE_CACHE:
        x = ca.SX.sym("x", 6)
        u = ca.SX.sym("u", 2)
        w = ca.SX.sym("w") if wind else ca.SX(0.0)
        pnum = ca.DM(cplant.p)

        def f(xx):
            return expr(cplant.servo, cplant.drag, xx, ca.vertcat(u, w), pnum, cplant.n_nodes)

        h = dt / substeps
        xn = x
        for _ in range(int(substeps)):
            k1 = f(xn)
            k2 = f(xn + 0.5 * h * k1)
            k3 = f(xn + 0.5 * h * k2)
            k4 = f(xn + h * k3)
            xn = xn + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
        if wind:
            _STAGE_CACHE[key] = ca.Function("mpc_step_w", [x, u, w], [xn], ["x", "u", "w"], ["xn"])
        else:
            _STAGE_CACHE[key] = ca.Function("mpc_step", [x, u], [xn], ["x", "u"], ["xn"])
    return _STAGE_CACHE[key]


def stage_jacobian(F: ca.Function) -> ca.Function:
    """``(x, u) -> (A, B)``: the Jacobians of a stage map at zero wind.

    Parameters
    ----------
    F : casadi.Function
        From :func:`stage_function` (with or without the wind input).

    Returns
    -------
    casadi.Function
    """
    x, u = ca.SX.sym("x", 6), ca.SX.sym("u", 2)
    xn = F(x, u, 0.0) if F.n_in() == 3 else F(x, u)
    return ca.Function("mpc_step_AB", [x, u], [ca.jacobian(xn, x), ca.jacobian(xn, u)])


def wind_sensitivity(F: ca.Function) -> ca.Function:
    """``(x, u, w) -> (x+, dx+/dw)`` of a stage map with the wind input.

    Parameters
    ----------
    F : casadi.Function
        From :func:`stage_function` with ``wind=True``.

    Returns
    -------
    casadi.Function
    """
    x, u, w = ca.SX.sym("x", 6), ca.SX.sym("u", 2), ca.SX.sym("w")
    xn = F(x, u, w)
    return ca.Function("mpc_step_dw", [x, u, w], [xn, ca.jacobian(xn, w)])


def compiled_stage_function(F: ca.Function, cflags: str = "-O1") -> ca.Function:
    """``F`` and its Jacobian generated as C, compiled once, loaded as an external.

    The shared library lives in the verified compiled-code cache of
    :mod:`samara_ctrl.controllers.codegen` (a private folder; each artefact
    keyed by a hash of its source, compiler command line, flags, CasADi
    version and platform, and checked against its build record before it is
    loaded), so the compiler (``$CC``, a command line, default ``gcc``) runs
    once per model and machine (about 10 s at ``-O1``).  The Jacobian's own
    derivative is declared structurally zero: a Lagrangian Hessian taken by
    AD through this function keeps only the cost's curvature, i.e. it is
    the Gauss-Newton Hessian (used by ``"fatrop"``; ``"rti"``/``"sqp"``
    pass that Hessian explicitly).  Without a working compiler or a private
    cache folder the SX function is returned, with one warning: same
    numbers, slower.

    Parameters
    ----------
    F : casadi.Function
        The stage map (:func:`stage_function`).
    cflags : str, optional
        Compiler flags (default ``"-O1"``).

    Returns
    -------
    casadi.Function
        The external, or ``F`` itself.
    """
    key = F.serialize()
    if key not in _SOURCE_CACHE:
        J = F.jacobian()
        JJ = J.jacobian()
        ins = [ca.SX.sym(JJ.name_in(i), JJ.sparsity_in(i)) for i in range(JJ.n_in())]
        outs = [ca.SX(JJ.size1_out(i), JJ.size2_out(i)) for i in range(JJ.n_out())]
        zero = ca.Function(JJ.name(), ins, outs, JJ.name_in(), JJ.name_out())
        _SOURCE_CACHE[key] = codegen.generate_source([F, J, zero], F.name())
    return codegen.compile_source(F.name(), _SOURCE_CACHE[key], F, cflags,
                                  what="MPC prediction model")
