"""Forward sensitivities of the samara model over an output grid (for the discovery fits).

:func:`sensitivity_integrator` integrates the states together with their
sensitivities to chosen entries of ``up = [u; p]`` and to chosen initial
states, as one augmented ODE built from the one model's AD Jacobians.  It is
the hot loop of the discrepancy workflow (about 85 % of a discovery run's
CPU).  Like the simulation model (:func:`~samara_ctrl.plant.simulation.model_library`),
the functions CVODES calls for an augmented system (``dae``, ``daeF``,
``jacF``) are generated as C once per (differentiated entries, initial
states, model) and kept in the verified compiled-code cache of
:mod:`samara_ctrl.controllers.codegen`: 2-2.5x faster per call, the same
numbers bit for bit.  Systems with more than :data:`COMPILE_MAX_COLUMNS`
columns (the one-off screening integrations) stay interpreted.  Without a
compiler the interpreted functions run.
"""

from __future__ import annotations

import functools
import hashlib

import casadi as ca
import numpy as np

from .model import DEFAULT_NODES, INPUTS, get_model
from .simulation import UP_NAMES, cvodes
from samara_ctrl.errors import InputError

__all__ = ["sensitivity_integrator", "sensitivity_library", "COMPILE_MAX_COLUMNS", "SENS_CFLAGS"]

#: Augmented systems with at most this many sensitivity columns are compiled.
COMPILE_MAX_COLUMNS = 10
#: Compiler flags of the sensitivity libraries: -O0 builds one in about 1.5 s (-O1 takes
#: about 8 s for a 3-parameter, 4-initial-state system and runs 1.6x faster again).
SENS_CFLAGS = "-O0"


@functools.lru_cache(maxsize=128)
def _augmented(fit: tuple, nuisance: tuple, n_nodes: int, with_position: bool) -> dict:
    """The augmented ODE ``[x; vec S]`` (SX) with parameters ``[theta; up]``."""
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
    return {"x": ca.vertcat(x, ca.vec(S)), "p": ca.vertcat(th, up),
            "ode": ca.vertcat(f, ca.vec(dS))}


def sensitivity_library(fit: tuple, nuisance: tuple, n_nodes: int = DEFAULT_NODES,
                        with_position: bool = False):
    """CVODES's DAE function of an augmented system, compiled once per machine.

    Parameters
    ----------
    fit, nuisance, n_nodes, with_position
        As :func:`sensitivity_integrator`.

    Returns
    -------
    casadi.Function or None
        The compiled ``dae`` (CVODES finds ``daeF`` and ``jacF`` in its
        library), or None when nothing could be compiled (no compiler, no
        private cache folder: one warning from the cache).
    """
    return _library(tuple(fit), tuple(int(i) for i in nuisance), int(n_nodes),
                    bool(with_position))


@functools.lru_cache(maxsize=128)
def _library(fit, nuisance, n_nodes, with_position):
    from samara_ctrl.controllers import codegen
    probe = cvodes("samara_sens", _augmented(fit, nuisance, n_nodes, with_position), [1.0])
    funcs = {name: probe.get_function(name) for name in probe.get_function()}
    tag = hashlib.sha1(repr((fit, nuisance)).encode()).hexdigest()[:12]
    stem = f"samara_sens_{n_nodes}{'p' if with_position else ''}_{tag}"
    source = codegen.generate_source(list(funcs.values()), stem)
    lib = codegen.compile_functions(stem, source, {"dae": funcs["dae"]}, SENS_CFLAGS,
                                    what="sensitivity model")
    return None if lib["dae"] is funcs["dae"] else lib["dae"]


@functools.lru_cache(maxsize=64)
def sensitivity_integrator(grid: tuple, fit: tuple = (), nuisance: tuple = (), *,
                           n_nodes: int = DEFAULT_NODES, with_position: bool = False,
                           rtol: float = 1e-7, atol: float = 1e-9,
                           compiled: bool = True) -> ca.Function:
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
    compiled : bool, optional
        Run CVODES on the compiled functions of the augmented system (see
        :func:`sensitivity_library`) when it has at most
        :data:`COMPILE_MAX_COLUMNS` sensitivity columns; False: interpreted.
        The numbers are the same bit for bit.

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
    fit, nuisance = tuple(fit), tuple(int(i) for i in nuisance)
    nx = get_model(n_nodes, with_position).nx
    ncol = len(fit) + len(nuisance)
    dae = None
    if compiled and ncol <= COMPILE_MAX_COLUMNS:
        dae = sensitivity_library(fit, nuisance, n_nodes, with_position)
    if dae is None:
        dae = _augmented(fit, nuisance, n_nodes, with_position)
    F = cvodes("samara_sens", dae, grid[1:], t0=grid[0], rtol=rtol, atol=atol,
               max_num_steps=100000)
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
