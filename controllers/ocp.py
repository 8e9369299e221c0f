"""The MPC problem description and solver settings, and the builder of the solver.

In the spirit of acados' Python interface and do-mpc, three objects keep three
concerns apart:

* :class:`MPCProblem` - *what* to solve: the controlled plant, the loop, the
  sample time and horizon, the Bryson weights, the constraints (actuator box,
  rate limits, ``|theta| <= theta_max``), the prediction model's RK4
  substeps, integral action and the wind model;
* :class:`SolverSettings` - *how* to solve it: the NLP solver and its QP
  solver, the iteration limit, what to do on a failed solve (fallback, cold
  retry), code generation;
* :func:`build_solver` - turns the two into an
  :class:`~samara_ctrl.controllers.mpc_solver.MPCSolver` (transcription,
  CasADi functions, compiled prediction model, NLP solver), built once; the
  controller runtime :class:`~samara_ctrl.controllers.mpc.MPCController`
  calls it in the loop.

Both dataclasses are frozen and validated when they are built, so a bad value
fails there with its name.  Solvers (``solver=``):

``"ipopt"``   interior point with the exact Hessian, converged each sample
              (the baseline; CasADi's SX virtual machine, no compilation);
``"rti"``     real-time iteration: ``sqpmethod`` with one full Gauss-Newton
              step per sample (``max_iter=1``, no line search) from the
              shifted previous solution, primal and dual - the default;
``"sqp"``     the same ``sqpmethod`` iterated to convergence;
``"fatrop"``  FATROP (structure-exploiting interior point, Riccati linear
              algebra) with the Gauss-Newton Hessian, converged each sample;
``"rti-compiled"``  the same real-time iteration as ``"rti"`` (same QP, so the
              same step to the QP tolerance) as ONE compiled function per
              sample: linearisation, the HPIPM QP and the shift generated as C
              together (:mod:`samara_ctrl.controllers.rti`,
              :meth:`~samara_ctrl.controllers.mpc_solver.MPCSolver.step_function`),
              called once per sample with no Python per stage; its QP solver is
              ``"hpipm"`` (default) or ``"qrqp"``, ``max_iter`` must be 1, and
              ``solver_options`` are QP-solver (conic) options, plus
              ``"riccati"`` (default True): solve the QP first without its
              inequalities by one Riccati recursion
              (:mod:`~samara_ctrl.controllers.riccati`) and call the QP solver
              only when that solution violates one (same solution).  The step is
              compiled with ``cflags`` plus ``-march=native`` (keyed by the
              CPU, :func:`~samara_ctrl.controllers.rti.cpu_flags`).  Same
              first move as ``"rti"`` to 1e-8, same closed loops to 1e-7
              deg; about 4x faster per call in
              ``benchmarks/bench_mpc_rti.py`` (0.6 ms median).  Not the
              default: a new parameter set costs a 20-50 s compile (cached
              afterwards), and the golden outputs record ``"rti"``.

``"rti"`` / ``"sqp"`` take ``qpsol`` = ``"hpipm"`` (structure-exploiting
interior point with Riccati recursion, the default), ``"qrqp"`` (CasADi's
sparse active-set solver: as fast on easy steps, but it returns
constraint-violating QP solutions - caught, so fallbacks - once bounds stay
active under large disturbances) or ``"osqp"`` (ADMM; good enough for RTI,
too inexact for the converged SQP).  ``benchmarks/bench_mpc.py`` measures
them.

Examples
--------
>>> from samara_ctrl.controllers import (MPCProblem, SolverSettings, build_solver,
...                                      controlled_plant)
>>> problem = MPCProblem(controlled_plant("norberg"), "pitch", horizon=10)
>>> solver = build_solver(problem, SolverSettings(solver="rti"))
>>> solver.N, solver.nu
(10, 1)
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from samara_ctrl._checks import real
from samara_ctrl.errors import InputError, InputTypeError

from .loops import DEFAULT_MPC_SCALES, MIMO_SCALES, channels, check_actuator_range, check_loop

__all__ = ["MPCProblem", "SolverSettings", "build_solver", "split_options", "resolve_trim", "SOLVERS",
           "DEFAULT_SOLVER", "QP_SOLVERS", "DEFAULT_QPSOL", "CODEGEN_QP_SOLVERS"]

#: Solver options offered by :class:`SolverSettings`.
SOLVERS = ("ipopt", "rti", "sqp", "fatrop", "rti-compiled")
#: Default solver: the fastest option in ``benchmarks/bench_mpc.py``.
DEFAULT_SOLVER = "rti"
#: QP solvers accepted by ``"rti"`` / ``"sqp"``.
QP_SOLVERS = ("hpipm", "qrqp", "osqp")
#: QP solvers that CasADi generates C for (``"rti-compiled"``).
CODEGEN_QP_SOLVERS = ("hpipm", "qrqp")
#: Default QP solver of ``"rti"`` / ``"sqp"``.
DEFAULT_QPSOL = "hpipm"
#: Iteration limit per solver when ``max_iter`` is not given.
DEFAULT_MAX_ITER = {"rti": 1, "sqp": 50, "ipopt": 100, "fatrop": 100, "rti-compiled": 1}
_FALLBACKS = ("lqr", "hold")
_QP_TAKERS = ("rti", "sqp", "rti-compiled")


def _count(name, val, what):
    return int(real(name, val, ge=1, integer=True, what=what))


@dataclass(frozen=True)
class MPCProblem:
    """The optimal-control problem of one loop: model, horizon, weights, constraints.

    Parameters
    ----------
    cplant : ControlledPlant
        The samara with its actuators (:func:`~samara_ctrl.controllers.controlled_plant`);
        its actuators give the input box.
    loop : {"pitch", "heave", "heave-psi", "mimo"}
        Which inputs move and which outputs are tracked
        (:mod:`samara_ctrl.controllers.loops`).
    dt : float
        Sample time (s), default 0.02 (50 Hz).
    horizon : int
        Number of shooting intervals N (default 20, i.e. 0.4 s).
    weights : dict, optional
        Bryson scales overriding :data:`~samara_ctrl.controllers.loops.DEFAULT_MPC_SCALES`
        (and, for ``"mimo"``, :data:`~samara_ctrl.controllers.loops.MIMO_SCALES`): the
        deviation each state (``theta``, ``theta_dot``, ``phi_dot``, ``v0``,
        ``psi``, ``cd0``), input (``psi_cmd``, ``cd0_cmd``, from ``u_ref``),
        input increment per sample (``dpsi_cmd``, ``dcd0_cmd``; ``math.inf``
        for none) and integrated error (``int_theta``, ``int_v0``) may take;
        the weight is ``1/scale**2``.
    trim : TrimResult, optional
        Design point, the default reference (default: the specimen's trim,
        solved when the solver is built).
    rate_limits : (float, float), optional
        Command rate limits (psi_cmd rad/s, cd0_cmd 1/s): the move per sample
        is bounded by ``rate * dt``.  Default: the actuators' ``rate_limit``.
    substeps : int
        RK4 steps per interval in the prediction (default 2).
    integral : bool
        Integral action on the tracked outputs (default True).
    estimate_wind : bool
        The wind model: estimate the vertical wind from the one-step
        prediction error and use it in the prediction (default True).  For
        ``"mimo"`` it goes with the looser v0 scale of ``MIMO_SCALES``.
    theta_max : float
        State constraint ``|theta| <= theta_max`` on the predicted states
        (rad, default 80 deg).

    Raises
    ------
    InputError
        For a bad value (the message names the field).
    """

    cplant: object
    loop: str = "mimo"
    dt: float = 0.02
    horizon: int = 20
    weights: dict | None = None
    trim: object = field(default=None, repr=False)
    rate_limits: tuple | None = None
    substeps: int = 2
    integral: bool = True
    estimate_wind: bool = True
    theta_max: float = math.radians(80.0)

    def __post_init__(self):
        what = "MPCProblem"
        check_loop(self.loop)
        set_ = object.__setattr__
        set_(self, "dt", real("dt", self.dt, gt=0, unit="s", what=what))
        set_(self, "horizon", _count("horizon", self.horizon, what))
        set_(self, "substeps", _count("substeps", self.substeps, what))
        set_(self, "theta_max", real("theta_max", self.theta_max, gt=0, unit="rad", what=what))
        if self.weights is not None and not isinstance(self.weights, dict):
            raise InputTypeError(f"{what} 'weights' must be a dict of scales, "
                                 f"got {self.weights!r}")
        unknown = set(self.weights or {}) - set(DEFAULT_MPC_SCALES)
        if unknown:
            raise InputError(f"unknown weight keys {sorted(unknown)}; "
                             f"use {sorted(DEFAULT_MPC_SCALES)}")
        for k, v in (self.weights or {}).items():
            if isinstance(v, bool) or not (isinstance(v, (int, float)) and v > 0):
                raise InputError(f"weights[{k!r}] must be a positive scale, got {v!r}")
        set_(self, "weights", None if self.weights is None else dict(self.weights))
        if self.rate_limits is not None:
            try:
                rl = tuple(float(r) for r in self.rate_limits)
            except (TypeError, ValueError):
                rl = ()
            if len(rl) != 2 or not all(r > 0 for r in rl):
                raise InputError(f"rate_limits must be two positive rates, "
                                 f"got {self.rate_limits!r}")
            set_(self, "rate_limits", rl)
        set_(self, "integral", bool(self.integral))
        set_(self, "estimate_wind", True if self.estimate_wind is None
             else bool(self.estimate_wind))

    @property
    def scales(self) -> dict:
        """The Bryson scales in force: the defaults, the mimo overrides, ``weights``."""
        base = dict(DEFAULT_MPC_SCALES, **(MIMO_SCALES if self.loop == "mimo" else {}))
        return dict(base, **(self.weights or {}))

    @property
    def channels(self) -> tuple:
        """``(outputs, inputs)`` of the loop (state and command indices)."""
        return channels(self.loop)


@dataclass(frozen=True)
class SolverSettings:
    """How an :class:`MPCProblem` is solved, and what happens when a solve fails.

    Parameters
    ----------
    solver : {"rti", "sqp", "fatrop", "ipopt", "rti-compiled"}
        NLP solver (see the module doc); default :data:`DEFAULT_SOLVER`.
    qpsol : {"hpipm", "qrqp", "osqp"}, optional
        QP solver of ``"rti"`` / ``"sqp"`` (default :data:`DEFAULT_QPSOL`);
        ``"hpipm"`` or ``"qrqp"`` for ``"rti-compiled"``.
    max_iter : int, optional
        Iteration limit (default 1 for ``"rti"``, 50 for ``"sqp"``, 100 for
        ``"ipopt"`` and ``"fatrop"``).
    fallback : {"lqr", "hold"}
        On a failed solve: apply the LQR of the same loop (the default), or
        hold the last applied input.
    cold_retry : bool
        Retry a failed warm-started solve once, in the same sample, from a
        cold start (default True).
    codegen : bool
        Compile the prediction model for the fast solvers (default True).
    cflags : str
        Compiler flags for ``codegen`` (default ``"-O1"``).
    threads : int
        Evaluate the N intervals on this many threads (default 1; the
        compiled step of ``"rti-compiled"`` is serial).
    solver_options : dict, optional
        Extra options for the solver plugin (ipopt / fatrop options, or
        ``sqpmethod`` options).

    Raises
    ------
    InputError
        For an unknown solver, QP solver or fallback (the message lists the
        valid ones), or a QP solver given to a solver that takes none.
    """

    solver: str = DEFAULT_SOLVER
    qpsol: str | None = None
    max_iter: int | None = None
    fallback: str = "lqr"
    cold_retry: bool = True
    codegen: bool = True
    cflags: str = "-O1"
    threads: int = 1
    solver_options: dict | None = None

    def __post_init__(self):
        what = "SolverSettings"
        set_ = object.__setattr__
        if self.solver not in SOLVERS:
            raise InputError(f"unknown solver {self.solver!r}; use one of {SOLVERS}")
        if self.fallback not in _FALLBACKS:
            raise InputError(f"fallback must be 'hold' or 'lqr', got {self.fallback!r}")
        if self.solver in _QP_TAKERS:
            if self.qpsol is not None and self.qpsol not in QP_SOLVERS:
                raise InputError(f"unknown qpsol {self.qpsol!r}; use one of {QP_SOLVERS}")
            if self.solver == "rti-compiled" and self.qp_solver not in CODEGEN_QP_SOLVERS:
                raise InputError(f"qpsol {self.qpsol!r} cannot be compiled into the "
                                 f"'rti-compiled' step; use one of {CODEGEN_QP_SOLVERS}")
        elif self.qpsol is not None:
            raise InputError(f"qpsol applies to {_QP_TAKERS} only, not {self.solver!r}")
        if self.max_iter is not None:
            set_(self, "max_iter", _count("max_iter", self.max_iter, what))
            if self.solver == "rti-compiled" and self.max_iter != 1:
                raise InputError(f"max_iter of 'rti-compiled' is one QP per sample (1), "
                                 f"got {self.max_iter!r}")
        set_(self, "threads", max(1, int(real("threads", self.threads, integer=True, what=what))))
        if not isinstance(self.cflags, str):
            raise InputTypeError(f"{what} 'cflags' must be a string, got {self.cflags!r}")
        if self.solver_options is not None:
            if not isinstance(self.solver_options, dict):
                raise InputTypeError(f"{what} 'solver_options' must be a dict, "
                                     f"got {self.solver_options!r}")
            set_(self, "solver_options", dict(self.solver_options))
        set_(self, "codegen", bool(self.codegen))
        set_(self, "cold_retry", bool(self.cold_retry))

    @property
    def qp_solver(self):
        """The QP solver in force (``qpsol`` or its default), None for ipopt / fatrop."""
        if self.solver in _QP_TAKERS:
            return self.qpsol or DEFAULT_QPSOL
        return None

    @property
    def iteration_limit(self) -> int:
        """The iteration limit in force (``max_iter`` or the solver's default)."""
        return self.max_iter if self.max_iter is not None else DEFAULT_MAX_ITER[self.solver]


_PROBLEM_FIELDS = tuple(f.name for f in dataclasses.fields(MPCProblem))
_SETTINGS_FIELDS = tuple(f.name for f in dataclasses.fields(SolverSettings))


def split_options(options: dict, *, what: str = "MPCController") -> tuple:
    """Split keyword options into :class:`MPCProblem` and :class:`SolverSettings` fields.

    Parameters
    ----------
    options : dict
        Field values of either dataclass.
    what : str, optional
        Who takes them (named in the error).

    Returns
    -------
    (dict, dict)
        The problem's and the settings' options.

    Raises
    ------
    InputTypeError
        For a key of neither, naming it and listing the valid ones.
    """
    unknown = [k for k in options if k not in _PROBLEM_FIELDS and k not in _SETTINGS_FIELDS]
    if unknown:
        raise InputTypeError(
            f"{what} got unknown option(s) {', '.join(map(repr, unknown))}; valid: "
            f"problem fields {list(_PROBLEM_FIELDS)}, solver settings {list(_SETTINGS_FIELDS)}")
    return ({k: v for k, v in options.items() if k in _PROBLEM_FIELDS},
            {k: v for k, v in options.items() if k in _SETTINGS_FIELDS})


def resolve_trim(problem: MPCProblem) -> MPCProblem:
    """The problem with its design point solved (if not given) and checked.

    Parameters
    ----------
    problem : MPCProblem
        The description.

    Returns
    -------
    MPCProblem

    Raises
    ------
    ActuatorRangeError
        If the actuator box excludes the trim input.
    """
    if problem.trim is None:
        from samara_ctrl.plant import trim as do_trim
        problem = dataclasses.replace(problem, trim=do_trim(problem.cplant.params))
    check_actuator_range(problem.cplant, problem.trim)
    return problem


def build_solver(problem: MPCProblem, settings: SolverSettings | None = None):
    """Build the solver of an MPC problem: transcription, CasADi functions, NLP solver.

    The prediction model is compiled for the fast solvers (cached on disk by
    :mod:`samara_ctrl.controllers.codegen`); everything else is built once
    here, so a call in the loop is one solver call.

    Parameters
    ----------
    problem : MPCProblem
        What to solve (its ``trim`` is solved here if not given).
    settings : SolverSettings, optional
        How (default ``SolverSettings()``: RTI with HPIPM).

    Returns
    -------
    MPCSolver
        See :class:`~samara_ctrl.controllers.mpc_solver.MPCSolver`.

    Raises
    ------
    ActuatorRangeError
        If the actuator box excludes the trim input.
    InputTypeError
        If ``problem`` or ``settings`` is of the wrong type.
    """
    from .mpc_solver import MPCSolver

    if not isinstance(problem, MPCProblem):
        raise InputTypeError(f"build_solver: 'problem' must be an MPCProblem, got {problem!r}")
    settings = SolverSettings() if settings is None else settings
    if not isinstance(settings, SolverSettings):
        raise InputTypeError(f"build_solver: 'settings' must be SolverSettings, got {settings!r}")
    return MPCSolver(resolve_trim(problem), settings)

