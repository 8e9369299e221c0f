"""Fast simulation of the samara model with CasADi's CVODES integrator.

The integrator runs the compiled right-hand side of the one model
definition in C (with its exact AD Jacobian for the Newton iterations), so a
3 s transient from rest costs milliseconds.  The result is a python-control
:class:`~control.TimeResponseData` with named states, inputs and outputs.
"""

from __future__ import annotations

import functools
import math

import casadi as ca
import control as ct
import numpy as np

from .model import DEFAULT_NODES, INPUTS, get_model
from .params import SamaraParams

__all__ = ["SimulationError", "simulate", "integrator", "default_points"]


class SimulationError(RuntimeError):
    """The integration failed or left the model's domain (the message says where)."""


@functools.lru_cache(maxsize=64)
def integrator(grid: tuple, *, n_nodes: int = DEFAULT_NODES, with_position: bool = False,
               rtol: float = 1e-8, atol: float = 1e-10) -> ca.Function:
    """Cached CVODES simulation function of the model over the output ``grid`` (s).

    Returns a CasADi function ``S(x0, up) -> (X, Y)`` with ``up = [u; p]``
    (constant inputs, then the parameter vector); ``X`` and ``Y`` hold the
    states and outputs at every grid time (first column at ``grid[0]``).
    The integrator (BDF with Newton iterations on the exact AD Jacobian) and
    the output map run in one CasADi call, with no Python in the loop.
    """
    model = get_model(n_nodes, with_position)
    nu = len(INPUTS)
    x = ca.SX.sym("x", model.nx)
    up = ca.SX.sym("up", nu + model.f.size1_in(2))
    ode = model.f(x, up[:nu], up[nu:])
    opts = {"abstol": atol, "reltol": rtol, "max_num_steps": 200000}
    cvodes = ca.integrator("samara_cvodes", "cvodes", {"x": x, "p": up, "ode": ode},
                           grid[0], list(grid[1:]), opts)
    x0 = ca.MX.sym("x0", model.nx)
    upm = ca.MX.sym("up", up.numel())
    n = len(grid)
    X = ca.horzcat(x0, cvodes(x0=x0, p=upm)["xf"])
    Y = model.h.map(n)(X, ca.repmat(upm[:nu], 1, n), ca.repmat(upm[nu:], 1, n))
    return ca.Function("samara_sim", [x0, upm], [X, Y], ["x0", "up"], ["X", "Y"])


#: Output spacing of the default grid (s).
DEFAULT_DT = 1e-3
#: Most output times of the default grid (a longer run gets a coarser grid).
MAX_DEFAULT_POINTS = 1_000_001


def default_points(t_end: float) -> int:
    """Number of output times of the default grid on ``[0, t_end]``.

    ``DEFAULT_DT`` spacing, with at least the two end points (so a run
    shorter than one spacing still reports its start and end) and at most
    ``MAX_DEFAULT_POINTS``.
    """
    return int(min(max(round(t_end / DEFAULT_DT) + 1, 2), MAX_DEFAULT_POINTS))


def _check_vec(name, val, n):
    try:
        arr = np.asarray(val, dtype=float).ravel()
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be {n} numbers, got {val!r}") from None
    if arr.shape != (n,):
        raise ValueError(f"{name} must have {n} entries, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {list(arr)}")
    return arr


def simulate(params: SamaraParams, t_end: float = 3.0, x0=None, *, psi: float = 0.0,
             cd0: float | None = None, w: float = 0.0, n_points: int | None = None,
             t_eval=None, rtol: float = 1e-8, atol: float = 1e-10,
             with_position: bool = False, n_nodes: int = DEFAULT_NODES) -> ct.TimeResponseData:
    """Simulate the samara with constant inputs.

    Parameters
    ----------
    params : SamaraParams
        The specimen.
    t_end : float, optional
        Final time (s), > 0 (default 3).
    x0 : array_like, optional
        Initial state ``(theta, theta_dot, phi_dot, v0)`` (and ``phi, z``
        with ``with_position``); default rest (all zero).
    psi, cd0, w : float, optional
        Constant inputs: feathering angle (rad), drag coefficient (default
        the specimen's), vertical wind (m/s).
    n_points : int, optional
        Number of output times on ``[0, t_end]``, >= 2 (default: 1 ms
        spacing, at least the two end points and at most
        ``MAX_DEFAULT_POINTS``; see :func:`default_points`).
    t_eval : array_like, optional
        Explicit increasing output times starting at 0 (overrides
        ``n_points``).
    rtol, atol : float, optional
        CVODES tolerances (default 1e-8, 1e-10).

    Returns
    -------
    control.TimeResponseData
        ``time``, ``states``, ``outputs`` (states and ``lambda``) and
        ``inputs``, all with their names.

    Raises
    ------
    SimulationError
        If CVODES fails or the state leaves ``|theta| < 90 deg`` (the model's
        Euler-angle singularity) or becomes non-finite.

    Examples
    --------
    >>> from samara_ctrl.plant import simulate, specimen
    >>> resp = simulate(specimen("norberg"), t_end=1.0)
    >>> resp.states.shape
    (4, 1001)
    """
    if not isinstance(params, SamaraParams):
        raise TypeError(f"params must be a SamaraParams, got {type(params).__name__}")
    model = get_model(n_nodes, with_position)
    if t_eval is not None:
        t = np.asarray(t_eval, dtype=float).ravel()
        if t.size < 2 or t[0] != 0.0 or np.any(np.diff(t) <= 0) or not np.all(np.isfinite(t)):
            raise ValueError("t_eval must be finite, strictly increasing, start at 0 and have "
                             ">= 2 times")
    else:
        if (isinstance(t_end, bool) or not isinstance(t_end, (int, float, np.integer, np.floating))
                or not math.isfinite(t_end) or t_end <= 0):
            raise ValueError(f"t_end must be a positive number of seconds, got {t_end!r}")
        if n_points is None:
            n = default_points(t_end)
        else:
            if (isinstance(n_points, bool)
                    or not isinstance(n_points, (int, float, np.integer, np.floating))
                    or not math.isfinite(n_points) or int(n_points) != n_points or n_points < 2):
                raise ValueError(f"n_points must be an integer >= 2, got {n_points!r}")
            n = int(n_points)
        t = np.linspace(0.0, float(t_end), n)
    x0 = np.zeros(model.nx) if x0 is None else _check_vec("x0", x0, model.nx)
    if abs(x0[0]) >= math.pi / 2:
        raise ValueError(f"x0 theta must be in (-90, 90) deg, got {math.degrees(x0[0]):.3g} deg")
    cd0 = params.cd0 if cd0 is None else cd0
    u = _check_vec("inputs (psi, cd0, w)", [psi, cd0, w], 3)
    F = integrator(tuple(float(v) for v in t), n_nodes=n_nodes, with_position=with_position,
                   rtol=rtol, atol=atol)
    try:
        X, Y = F(x0, np.concatenate([u, params.vector()]))
    except RuntimeError as exc:
        raise SimulationError(
            f"CVODES failed for specimen {params.name!r} from x0={list(np.round(x0, 6))} with "
            f"inputs psi={psi:.4g} rad, cd0={cd0:.4g}, w={w:.4g} m/s: "
            f"{str(exc).splitlines()[-1] if str(exc) else exc}") from None
    xs, ys = np.asarray(X), np.asarray(Y)
    if not np.all(np.isfinite(xs)):
        k = int(np.argmax(~np.all(np.isfinite(xs), axis=0)))
        raise SimulationError(f"state of {params.name!r} became non-finite at t={t[k]:.4g} s")
    if np.any(np.abs(xs[0]) >= math.pi / 2):
        k = int(np.argmax(np.abs(xs[0]) >= math.pi / 2))
        raise SimulationError(
            f"pitch of {params.name!r} reached |theta| >= 90 deg at t={t[k]:.4g} s, where the "
            f"model's Euler angles are singular")
    us = np.repeat(u[:, None], t.size, axis=1)
    return ct.TimeResponseData(
        t, ys, xs, us,
        output_labels=list(model.outputs), state_labels=list(model.states),
        input_labels=list(INPUTS), sysname=params.name, params=params.params_dict(),
        title=f"Samara {params.name} transient")
