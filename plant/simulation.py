"""Simulation of the samara model: the one home of CasADi's CVODES integrator.

Every integration in samara-ctrl is built here, by :func:`cvodes` (the only
place ``ca.integrator`` is called), in three shapes:

:func:`integrator`
    the plain model over an output grid with constant inputs, plus the
    output map, in one CasADi call (used by :func:`simulate`);
:func:`sensitivity_integrator`
    the same with the forward sensitivities of the states to chosen inputs
    or parameters and to chosen initial states, which CasADi derives from
    the integrator itself (used by the discrepancy workflow's fits);
:func:`zoh_integrator`
    one sample interval of any right-hand side ``f(x, u, p)`` with
    zero-order-hold commands and a wind ramped linearly across the interval
    (used by the sampled-data closed loop).

The integrator runs the compiled right-hand side of the one model
definition in C (BDF with Newton iterations on the exact AD Jacobian), so a
3 s transient from rest costs milliseconds.  :func:`simulate` returns a
python-control :class:`~control.TimeResponseData` with named states, inputs
and outputs.
"""

from __future__ import annotations

import functools
import math

import casadi as ca
import control as ct
import numpy as np

from .model import DEFAULT_NODES, INPUTS, PARAM_NAMES, get_model
from .params import SamaraParams
from .specimens import as_params
from samara_ctrl._checks import real
from samara_ctrl.errors import InputError, SolverError

__all__ = ["SimulationError", "simulate", "integrator", "sensitivity_integrator",
           "zoh_integrator", "cvodes", "default_points"]


class SimulationError(SolverError):
    """The integration failed or left the model's domain (the message says where)."""


def cvodes(name: str, dae: dict, grid, *, t0: float = 0.0, rtol: float = 1e-8,
           atol: float = 1e-10, max_num_steps: int = 200000) -> ca.Function:
    """Build a CasADi CVODES integrator (the one place it is constructed).

    Parameters
    ----------
    name : str
        Name of the CasADi function.
    dae : dict
        ``{"x": states, "p": parameters, "ode": rhs}`` (SX), optionally
        ``"t"`` for a time-dependent right-hand side.
    grid : sequence of float
        Output times after ``t0`` (s).
    t0 : float, optional
        Initial time (s).
    rtol, atol : float, optional
        CVODES tolerances.
    max_num_steps : int, optional
        CVODES step limit per output interval.

    Returns
    -------
    casadi.Function
        ``F(x0=..., p=...) -> {"xf": states at every grid time}``.
    """
    return ca.integrator(name, "cvodes", dae, float(t0), [float(g) for g in grid],
                         {"abstol": atol, "reltol": rtol, "max_num_steps": int(max_num_steps)})


def _model_ode(n_nodes, with_position):
    model = get_model(n_nodes, with_position)
    nu = len(INPUTS)
    x = ca.SX.sym("x", model.nx)
    up = ca.SX.sym("up", nu + model.f.size1_in(2))
    return model, x, up, model.f(x, up[:nu], up[nu:])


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
    model, x, up, ode = _model_ode(n_nodes, with_position)
    nu = len(INPUTS)
    F = cvodes("samara_cvodes", {"x": x, "p": up, "ode": ode}, grid[1:], t0=grid[0],
               rtol=rtol, atol=atol)
    x0 = ca.MX.sym("x0", model.nx)
    upm = ca.MX.sym("up", up.numel())
    n = len(grid)
    X = ca.horzcat(x0, F(x0=x0, p=upm)["xf"])
    Y = model.h.map(n)(X, ca.repmat(upm[:nu], 1, n), ca.repmat(upm[nu:], 1, n))
    return ca.Function("samara_sim", [x0, upm], [X, Y], ["x0", "up"], ["X", "Y"])


#: Names of the entries of ``up = [u; p]``, the integrators' parameter vector.
UP_NAMES = tuple(INPUTS) + tuple(PARAM_NAMES)


@functools.lru_cache(maxsize=64)
def sensitivity_integrator(grid: tuple, fit: tuple = (), nuisance: tuple = (), *,
                           n_nodes: int = DEFAULT_NODES, with_position: bool = False,
                           rtol: float = 1e-7, atol: float = 1e-9) -> ca.Function:
    """States and their forward sensitivities over an output grid.

    Parameters
    ----------
    grid : tuple of float
        Output times (s); the first is the initial time.
    fit : tuple of str, optional
        Entries of ``up = [u; p]`` (names of :data:`UP_NAMES`, e.g.
        ``("f", "cd0", "k_lev")`` or ``("w",)``) to differentiate by.
    nuisance : tuple of int, optional
        Indices of the initial states to differentiate by.
    n_nodes : int, optional
        Quadrature node count.
    with_position : bool, optional
        Include the ``phi`` and ``z`` states.
    rtol, atol : float, optional
        CVODES tolerances (default 1e-7, 1e-9).

    Returns
    -------
    casadi.Function
        ``F(x0, up) -> (X, S)``.  ``X`` holds the states at every grid time
        (``nx x N``, first column ``x0``).  Column ``k`` of ``S``
        (``nx*ncol x N``) is the column-major ``vec`` of the ``nx x ncol``
        sensitivity ``dx(t_k) / d[up[fit]; x0[nuisance]]``, so
        ``S.reshape(ncol, nx, N).transpose(1, 0, 2)`` gives it as
        ``(nx, ncol, N)``.  The values of the ``fit`` entries are read from
        ``up``.

    Notes
    -----
    The sensitivities are integrated together with the states, as the
    forward sensitivity system ``dS/dt = f_x S + [f_theta, 0]``, whose
    Jacobians ``f_x`` and ``f_theta`` CasADi derives by AD from the one
    model; the error control of CVODES covers states and sensitivities.
    CasADi can also differentiate the plain integrator itself; on a 3-flight
    discovery problem that was measured about 4x slower (31 against 7.7 ms
    per call for 150 output times and 5 directions), so the augmented system
    is built here instead.
    """
    unknown = [n for n in fit if n not in UP_NAMES]
    if unknown:
        raise InputError(f"cannot differentiate by {unknown}: not inputs or parameters of "
                         f"the model ({', '.join(UP_NAMES)})")
    model = get_model(n_nodes, with_position)
    nx, nu = model.nx, len(INPUTS)
    x = ca.SX.sym("x", nx)
    up = ca.SX.sym("up", len(UP_NAMES))
    th = ca.SX.sym("th", len(fit))
    entries = [up[i] for i in range(len(UP_NAMES))]
    for k, name in enumerate(fit):
        entries[UP_NAMES.index(name)] = th[k]
    upf = ca.vertcat(*entries)
    f = model.f(x, upf[:nu], upf[nu:])
    ncol = len(fit) + len(nuisance)
    S = ca.SX.sym("S", nx, ncol)
    fp = ca.jacobian(f, th) if fit else ca.SX(nx, 0)
    dS = ca.jacobian(f, x) @ S + ca.horzcat(fp, ca.SX(nx, len(nuisance)))
    F = cvodes("samara_sens", {"x": ca.vertcat(x, ca.vec(S)), "p": ca.vertcat(th, up),
                               "ode": ca.vertcat(f, ca.vec(dS))},
               grid[1:], t0=grid[0], rtol=rtol, atol=atol, max_num_steps=100000)
    S0 = np.zeros((nx, ncol))
    for j, i in enumerate(nuisance):
        S0[i, len(fit) + j] = 1.0
    x0m = ca.MX.sym("x0", nx)
    upm = ca.MX.sym("up", len(UP_NAMES))
    thm = ca.vertcat(*[upm[UP_NAMES.index(n)] for n in fit]) if fit else ca.MX(0, 1)
    z0 = ca.vertcat(x0m, ca.DM(S0.ravel(order="F")))
    Z = ca.horzcat(z0, F(x0=z0, p=ca.vertcat(thm, upm))["xf"])
    return ca.Function("samara_sens_grid", [x0m, upm], [Z[:nx, :], Z[nx:, :]],
                       ["x0", "up"], ["X", "S"])


@functools.lru_cache(maxsize=64)
def zoh_integrator(f: ca.Function, dt: float, substeps: int, rtol: float = 1e-8,
                   atol: float = 1e-10) -> ca.Function:
    """CVODES over one sample interval with ZOH commands and a linear wind ramp.

    Parameters
    ----------
    f : casadi.Function
        ``f(x, u, p) -> xdot`` with ``u = (command_1, command_2, w)`` (the
        controlled plant's right-hand side).
    dt : float
        Sample interval (s).
    substeps : int
        Output times per interval, equally spaced in ``(0, dt]``.
    rtol, atol : float, optional
        CVODES tolerances.

    Returns
    -------
    casadi.Function
        ``F(x0=..., p=[u_cmd (2), w0, w1, p]) -> {"xf": X}``: the wind goes
        linearly from ``w0`` at the start to ``w1`` at the end of the
        interval; the commands are held.
    """
    nx = f.size1_in(0)
    npar = f.size1_in(2)
    x = ca.SX.sym("x", nx)
    q = ca.SX.sym("q", 4 + npar)
    t = ca.SX.sym("t")
    w = q[2] + (q[3] - q[2]) * t / dt
    ode = f(x, ca.vertcat(q[0], q[1], w), q[4:])
    grid = [dt * (k + 1) / substeps for k in range(substeps)]
    return cvodes("samara_zoh", {"x": x, "p": q, "t": t, "ode": ode}, grid, rtol=rtol,
                  atol=atol, max_num_steps=100000)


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
        raise InputError(f"{name} must be {n} numbers, got {val!r}") from None
    if arr.shape != (n,):
        raise InputError(f"{name} must have {n} entries, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name} must be finite, got {list(arr)}")
    return arr


def simulate(params: SamaraParams, t_end: float = 3.0, x0=None, *, psi: float = 0.0,
             cd0: float | None = None, w: float = 0.0, n_points: int | None = None,
             t_eval=None, rtol: float = 1e-8, atol: float = 1e-10,
             with_position: bool = False, n_nodes: int = DEFAULT_NODES) -> ct.TimeResponseData:
    """Simulate the samara with constant inputs.

    Parameters
    ----------
    params : str, Path or SamaraParams
        The specimen: a catalogue name, a TOML path or parameters (see
        :func:`samara_ctrl.plant.as_params`).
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
    with_position : bool, optional
        Add the yaw angle ``phi`` (rad) and altitude ``z`` (m) as states.
    n_nodes : int, optional
        Quadrature node count.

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
    params = as_params(params)
    model = get_model(n_nodes, with_position)
    if t_eval is not None:
        t = np.asarray(t_eval, dtype=float).ravel()
        if t.size < 2 or t[0] != 0.0 or np.any(np.diff(t) <= 0) or not np.all(np.isfinite(t)):
            raise InputError("t_eval must be finite, strictly increasing, start at 0 and have "
                             ">= 2 times")
    else:
        t_end = real("t_end", t_end, gt=0, unit="s", what="simulate")
        if n_points is None:
            n = default_points(t_end)
        else:
            n = int(real("n_points", n_points, ge=2, integer=True, what="simulate"))
        t = np.linspace(0.0, float(t_end), n)
    x0 = np.zeros(model.nx) if x0 is None else _check_vec("x0", x0, model.nx)
    if abs(x0[0]) >= math.pi / 2:
        raise InputError(f"x0 theta must be in (-90, 90) deg, got {math.degrees(x0[0]):.3g} deg")
    cd0 = params.cd0_input(cd0)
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
