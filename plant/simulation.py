"""Simulation of the samara model: the one home of CasADi's CVODES integrator.

Every integration in samara-ctrl is built here, by :func:`cvodes` (the only
place ``ca.integrator`` is called), in four shapes:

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
:func:`integrator_map`
    the plain model from many initial states in one CasADi ``map`` over
    threads (used by the release-basin map).

CVODES runs the one model's right-hand side (BDF, Newton iterations on the
exact AD Jacobian).  For :func:`integrator` and :func:`simulate` the
functions CVODES calls and the output map are C compiled once per model and
machine into the verified cache of :mod:`samara_ctrl.controllers.codegen`
(:func:`model_library`; what CasADi's ``jit`` option compiles, but not
rebuilt by every process): the interpreted numbers bit for bit, a 3 s
transient from rest in about 2 ms.  Without a compiler or a private cache
folder the interpreted functions run (one warning; same numbers, slower).
:func:`simulate` returns a python-control :class:`~control.TimeResponseData`
with named signals; :func:`simulate_arrays` the arrays, without python-control.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .model import DEFAULT_NODES, INPUTS, PARAM_NAMES, get_model
from .params import SamaraParams
from .specimens import as_params
from samara_ctrl._checks import real
from samara_ctrl.errors import InputError, SolverError

__all__ = ["SimulationError", "simulate", "simulate_arrays", "SimulationArrays", "integrator",
           "integrator_map", "model_library", "sensitivity_integrator", "zoh_integrator", "cvodes",
           "default_points"]

#: Compiler flags of the compiled simulation library (:func:`model_library`).
SIM_CFLAGS = "-O1"
#: Columns per call of its output map (a grid is padded to a multiple of them).
H_BLOCK = 256


class SimulationError(SolverError):
    """The integration failed or left the model's domain (the message says where)."""


def cvodes(name: str, dae, grid, *, t0: float = 0.0, rtol: float = 1e-8,
           atol: float = 1e-10, max_num_steps: int = 200000, options=None) -> ca.Function:
    """Build a CasADi CVODES integrator (the one place it is constructed).

    Parameters
    ----------
    name : str
        Name of the CasADi function.
    dae : dict or casadi.Function
        ``{"x": states, "p": parameters, "ode": rhs}`` (SX), optionally
        ``"t"`` for a time-dependent right-hand side; or a DAE function of
        CasADi's integrator signature (the compiled ``dae`` of
        :func:`model_library`: CVODES takes ``daeF``, ``jacF`` from its library).
    grid : sequence of float
        Output times after ``t0`` (s).
    t0 : float, optional
        Initial time (s).
    rtol, atol : float, optional
        CVODES tolerances.
    max_num_steps : int, optional
        CVODES step limit per output interval.
    options : dict, optional
        Further CasADi integrator options (e.g. ``disable_internal_warnings``).

    Returns
    -------
    casadi.Function
        ``F(x0=..., p=...) -> {"xf": states at every grid time}``.
    """
    return ca.integrator(name, "cvodes", dae, float(t0), [float(g) for g in grid],
                         {"abstol": atol, "reltol": rtol, "max_num_steps": int(max_num_steps),
                          **(options or {})})


def _model_ode(n_nodes, with_position):
    model, nu = get_model(n_nodes, with_position), len(INPUTS)
    x, up = ca.SX.sym("x", model.nx), ca.SX.sym("up", nu + model.f.size1_in(2))
    return model, x, up, model.f(x, up[:nu], up[nu:])


def model_library(n_nodes: int = DEFAULT_NODES, with_position: bool = False,
                  compiled: bool = True):
    """The functions the simulation integrators call, compiled once per model and machine.

    Parameters
    ----------
    n_nodes : int, optional
        Quadrature node count.
    with_position : bool, optional
        Include the ``phi`` and ``z`` states.
    compiled : bool, optional
        False: the interpreted (SX) functions, without looking for a
        compiler.

    Returns
    -------
    tuple
        ``(dae, h_block)``: CVODES's DAE function of the model (parameters
        ``[u; p]``) and the output map ``h_block(X, u, p) -> Y`` over
        :data:`H_BLOCK` columns (None on the interpreted path).

    Notes
    -----
    CVODES evaluates ``daeF`` (the right-hand side) and ``jacF`` (its
    Jacobian by the states) that CasADi derives from ``dae``.  They are
    taken from a probe integrator, generated as C in one library with
    ``dae`` and ``h_block``, compiled with :data:`SIM_CFLAGS` and loaded
    through the verified cache of :mod:`samara_ctrl.controllers.codegen`.
    An integrator built on the compiled ``dae`` finds ``daeF`` and ``jacF``
    in the same library (CasADi's ``External`` factory): the same
    arithmetic, in C.  The library depends on neither the grid nor the
    tolerances; it is not differentiable (the sensitivity integrators stay
    interpreted).
    """
    return _library(int(n_nodes), bool(with_position), bool(compiled))


@functools.lru_cache(maxsize=16)
def _library(n_nodes: int, with_position: bool, compiled: bool):
    model, x, up, ode = _model_ode(n_nodes, with_position)
    probe = cvodes("samara_cvodes", {"x": x, "p": up, "ode": ode}, [1.0])
    funcs = {name: probe.get_function(name) for name in probe.get_function()}
    if not compiled:
        return funcs["dae"], None
    from samara_ctrl.controllers import codegen

    h_block = model.h.map("samara_h_block", "serial", H_BLOCK, [1, 2], [])
    stem = f"samara_sim_{n_nodes}{'_pos' if with_position else ''}"
    source = codegen.generate_source([*funcs.values(), h_block], stem)
    lib = codegen.compile_functions(stem, source, {"dae": funcs["dae"], "samara_h_block": h_block},
                                    SIM_CFLAGS, what="simulation model")
    compiled = lib["dae"] is not funcs["dae"]         # else the fallback: nothing compiled
    return lib["dae"], (lib["samara_h_block"] if compiled else None)


def _pieces(grid: np.ndarray, n_nodes: int, with_position: bool, rtol: float, atol: float,
            compiled: bool):
    """``(F, H, rows)``: CVODES over ``grid[1:]`` and the output map ``H(X, u, p)`` over
    ``rows >= grid.size`` columns (whole compiled blocks; the extra columns are padding)."""
    dae, h_block = model_library(n_nodes, with_position, compiled)
    n = int(grid.size)
    F = cvodes("samara_cvodes", dae, grid[1:], t0=grid[0], rtol=rtol, atol=atol)
    if h_block is None:
        return F, get_model(n_nodes, with_position).h.map("h_map", "serial", n, [1, 2], []), n
    k = -(-n // H_BLOCK)
    return F, h_block.map("samara_h_blocks", "serial", k, [1, 2], []), k * H_BLOCK


@functools.lru_cache(maxsize=64)
def integrator(grid: tuple, *, n_nodes: int = DEFAULT_NODES, with_position: bool = False,
               rtol: float = 1e-8, atol: float = 1e-10, compiled: bool = True) -> ca.Function:
    """Cached CVODES simulation function of the model over the output ``grid`` (s).

    Parameters
    ----------
    grid : tuple of float
        Output times (s), increasing; the first is the initial time.
    n_nodes : int, optional
        Quadrature node count.
    with_position : bool, optional
        Include the ``phi`` and ``z`` states.
    rtol, atol : float, optional
        CVODES tolerances (default 1e-8, 1e-10).
    compiled : bool, optional
        Use the compiled functions of :func:`model_library` (default).
        False: the interpreted ones (same numbers, slower).

    Returns
    -------
    casadi.Function
        ``S(x0, up) -> (X, Y)`` with ``up = [u; p]`` (constant inputs, then
        the parameter vector); ``X`` and ``Y`` hold the states and outputs
        at every grid time (first column at ``grid[0]``), from one CasADi
        call with no Python in the loop.
    """
    grid = np.asarray(grid, dtype=float)
    F, H, rows = _pieces(grid, n_nodes, with_position, rtol, atol, compiled)
    nx, nu, n = F.size1_in(0), len(INPUTS), int(grid.size)
    x0, upm = ca.MX.sym("x0", nx), ca.MX.sym("up", F.size1_in(F.index_in("p")))
    X = ca.horzcat(x0, F(x0=x0, p=upm)["xf"])
    Y = H(ca.horzcat(X, ca.repmat(x0, 1, rows - n)), upm[:nu], upm[nu:])[:, :n]
    return ca.Function("samara_sim", [x0, upm], [X, Y], ["x0", "up"], ["X", "Y"])


@functools.lru_cache(maxsize=32)
def integrator_map(grid: tuple, n: int, *, with_position: bool = True,
                   n_nodes: int = DEFAULT_NODES, rtol: float = 1e-8, atol: float = 1e-10,
                   n_threads: int = 2, max_num_steps: int = 20000,
                   compiled: bool = True) -> ca.Function:
    """Cached CVODES run of the model from ``n`` initial states at once (a CasADi ``map``).

    Parameters
    ----------
    grid : tuple of float
        Output times (s), increasing; the first is the initial time.
    n : int
        Number of initial states per call, >= 1.
    with_position : bool, optional
        Include the ``phi`` and ``z`` states (default True).
    n_nodes : int, optional
        Quadrature node count.
    rtol, atol : float, optional
        CVODES tolerances (default 1e-8, 1e-10, as :func:`simulate`).
    n_threads : int, optional
        Threads of the map; lowered to the largest divisor of ``n`` not above
        it, so that the result is one CasADi ``ThreadMap`` that writes into
        the caller's buffer.
    max_num_steps : int, optional
        CVODES step limit per output interval.
    compiled : bool, optional
        The compiled model functions of :func:`model_library` (default).

    Returns
    -------
    casadi.Function
        ``M(x0=[nx x n], p=[up x n]) -> {"xf": [nx x len(grid) n]}``: state
        ``j``'s trajectory at every grid time (the first is ``x0``) in
        columns ``j len(grid) ...``; ``up = [u; p]`` per column as
        :func:`integrator`.  The same CVODES run as :func:`simulate_arrays`
        on that grid, one CasADi call for all ``n``.

    Notes
    -----
    A state whose integration fails (CVODES gives up, e.g. past the
    ``|theta| = 90 deg`` singularity) raises inside its thread: CasADi
    prints a warning, and that state's columns from the failing output time
    on, and those of the states after it in the same thread, are left
    unwritten.  Call through :meth:`casadi.Function.buffer` with the result
    filled with NaN, and run the unfinished states again with ``n_threads``
    equal to their number (each then alone in its thread): what stays NaN
    is the failure.
    """
    grid = np.asarray(grid, dtype=float)
    n = int(real("n", n, ge=1, integer=True, what="integrator_map"))
    top = min(int(real("n_threads", n_threads, ge=1, integer=True, what="integrator_map")), n)
    dae, _ = model_library(n_nodes, with_position, compiled)
    F = cvodes("samara_cvodes", dae, grid, t0=grid[0], rtol=rtol, atol=atol,
               max_num_steps=max_num_steps, options={"disable_internal_warnings": True})
    return F.map(n, "thread", max(d for d in range(1, top + 1) if n % d == 0))


@functools.lru_cache(maxsize=64)
def _grid_pieces(key: tuple, n_nodes: int, with_position: bool, rtol: float, atol: float,
                 compiled: bool):
    """:func:`_pieces` keyed ``("linspace", t_end, n)`` or ``("times", bytes, None)``."""
    grid = np.linspace(0.0, key[1], key[2]) if key[0] == "linspace" else np.frombuffer(key[1])
    return _pieces(grid, n_nodes, with_position, rtol, atol, compiled)


#: Names of the entries of ``up = [u; p]``, the integrators' parameter vector.
UP_NAMES = tuple(INPUTS) + tuple(PARAM_NAMES)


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
    x, q, t = ca.SX.sym("x", f.size1_in(0)), ca.SX.sym("q", 4 + f.size1_in(2)), ca.SX.sym("t")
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


@dataclass(frozen=True)
class SimulationArrays:
    """A transient as plain arrays (:func:`simulate_arrays`), with the signal names.

    Attributes
    ----------
    time, states, outputs, inputs : numpy.ndarray
        Output times (s), ``(N,)``; ``(nx, N)``, ``(ny, N)`` and ``(3, N)``.
    state_labels, output_labels, input_labels : tuple of str
        Signal names.
    params : SamaraParams
        The specimen.
    """

    time: np.ndarray
    states: np.ndarray
    outputs: np.ndarray
    inputs: np.ndarray
    state_labels: tuple
    output_labels: tuple
    input_labels: tuple
    params: SamaraParams

    def response(self):
        """The same transient as a python-control ``TimeResponseData``.

        Returns
        -------
        control.TimeResponseData
        """
        import control as ct

        p = self.params
        return ct.TimeResponseData(
            self.time, self.outputs, self.states, self.inputs,
            output_labels=list(self.output_labels), state_labels=list(self.state_labels),
            input_labels=list(self.input_labels), sysname=p.name, params=p.params_dict(),
            title=f"Samara {p.name} transient")


def simulate(params: SamaraParams, t_end: float = 3.0, x0=None, *, psi: float = 0.0,
             cd0: float | None = None, w: float = 0.0, n_points: int | None = None,
             t_eval=None, rtol: float = 1e-8, atol: float = 1e-10,
             with_position: bool = False, n_nodes: int = DEFAULT_NODES,
             compiled: bool = True):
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
    compiled : bool, optional
        Run the compiled model functions (default; see
        :func:`model_library`).  False: CasADi's virtual machine, the
        fallback without a compiler (same numbers, slower).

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
    return simulate_arrays(params, t_end, x0, psi=psi, cd0=cd0, w=w, n_points=n_points,
                           t_eval=t_eval, rtol=rtol, atol=atol, with_position=with_position,
                           n_nodes=n_nodes, compiled=compiled).response()


def simulate_arrays(params: SamaraParams, t_end: float = 3.0, x0=None, *, psi: float = 0.0,
                    cd0: float | None = None, w: float = 0.0, n_points: int | None = None,
                    t_eval=None, rtol: float = 1e-8, atol: float = 1e-10,
                    with_position: bool = False, n_nodes: int = DEFAULT_NODES,
                    compiled: bool = True) -> SimulationArrays:
    """:func:`simulate` without python-control: the same numbers (and errors) as arrays.

    Parameters
    ----------
    params, t_end, x0, psi, cd0, w, n_points, t_eval, rtol, atol, with_position, n_nodes, compiled
        As :func:`simulate`.

    Returns
    -------
    SimulationArrays
    """
    params = as_params(params)
    model = get_model(n_nodes, with_position)
    if t_eval is not None:
        t = np.array(t_eval, dtype=float).ravel()
        if t.size < 2 or t[0] != 0.0 or np.any(np.diff(t) <= 0) or not np.all(np.isfinite(t)):
            raise InputError("t_eval must be finite, strictly increasing, start at 0 and have "
                             ">= 2 times")
        key = ("times", t.tobytes(), None)
    else:
        t_end = real("t_end", t_end, gt=0, unit="s", what="simulate")
        n = default_points(t_end) if n_points is None else int(
            real("n_points", n_points, ge=2, integer=True, what="simulate"))
        t = np.linspace(0.0, float(t_end), n)
        key = ("linspace", float(t_end), n)
    x0 = np.zeros(model.nx) if x0 is None else _check_vec("x0", x0, model.nx)
    if abs(x0[0]) >= math.pi / 2:
        raise InputError(f"x0 theta must be in (-90, 90) deg, got {math.degrees(x0[0]):.3g} deg")
    cd0 = params.cd0_input(cd0)
    u = _check_vec("inputs (psi, cd0, w)", [psi, cd0, w], 3)
    rtol = real("rtol", rtol, gt=0, what="simulate")
    atol = real("atol", atol, gt=0, what="simulate")
    F, H, rows = _grid_pieces(key, n_nodes, with_position, float(rtol), float(atol),
                              bool(compiled))
    up, n = np.concatenate([u, params.vector()]), t.size
    # nonzeros straight into the arrays (column-major: row k is time k), no DM; the rows
    # past n are the padding of the output map's last block
    X, Y = np.empty((rows, model.nx)), np.empty((rows, H.size1_out(0)))
    X[0] = X[n:] = x0
    try:
        fb, run = F.buffer()              # CVODES checks its options here
        fb.set_arg(0, memoryview(X[0]))
        fb.set_arg(F.index_in("p"), memoryview(up))
        fb.set_res(0, memoryview(X[1:n]))
        run()
    except RuntimeError as exc:
        raise SimulationError(
            f"CVODES failed for specimen {params.name!r} from x0={np.round(x0, 6).tolist()} with "
            f"inputs psi={psi:.4g} rad, cd0={cd0:.4g}, w={w:.4g} m/s: "
            f"{str(exc).splitlines()[-1] if str(exc) else exc}") from None
    if not np.isfinite(X).all():
        k = int(np.argmin(np.isfinite(X).all(axis=1)))
        raise SimulationError(f"state of {params.name!r} became non-finite at t={t[k]:.4g} s")
    if np.any(np.abs(X[:, 0]) >= math.pi / 2):
        k = int(np.argmax(np.abs(X[:, 0]) >= math.pi / 2))
        raise SimulationError(
            f"pitch of {params.name!r} reached |theta| >= 90 deg at t={t[k]:.4g} s, where the "
            f"model's Euler angles are singular")
    hb, run = H.buffer()                  # the outputs, from the checked states
    for i, a in enumerate((X, up[:len(INPUTS)], up[len(INPUTS):])):
        hb.set_arg(i, memoryview(a))
    hb.set_res(0, memoryview(Y))
    run()
    return SimulationArrays(t, X[:n].T, Y[:n].T, np.repeat(u[:, None], n, axis=1),
                            tuple(model.states), tuple(model.outputs), tuple(INPUTS), params)



def __getattr__(name):
    # sensitivity_integrator moved to plant/sensitivity.py (which builds on cvodes)
    if name == "sensitivity_integrator":
        from .sensitivity import sensitivity_integrator
        return sensitivity_integrator
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
