"""Nonlinear model-predictive control of the controlled samara plant.

One transcription serves every solver:

* **prediction model** - the one controlled-plant RHS
  (:func:`samara_ctrl.controllers.actuators.expr`) integrated by ``substeps``
  RK4 steps per sample interval ``dt`` with zero vertical wind (``w = 0``).
  RK4 maps an equilibrium of the RHS to itself, so the targets of
  :func:`~samara_ctrl.controllers.reachability.reference_trim` are exact
  equilibria of the prediction too.  For the fast solvers the interval map
  and its Jacobian are generated as C and compiled once (cached on disk,
  see :func:`compiled_stage_function`);
* **multiple shooting** over ``N = horizon`` intervals.  The decision
  variables are the states ``X`` (6 x N+1) and the moving inputs ``U``
  (``nu`` x N: ``nu = 2`` for ``"mimo"``, 1 for the single loops, whose
  other input is held at its target value ``u_ref`` as in the LQR loops).
  Two lifted states per stage make every constraint stage-local - the form
  the structure-exploiting solvers (HPIPM, FATROP) need: ``V_k = U_{k-1}``
  (``V_0`` = the last applied input) turns the rate constraint into
  ``|U_k - V_k| <= rate dt``, and ``Z_k`` is the integrated tracking error
  (integral action, as in the LQR design; off with ``integral=False``);
* **constraints** - initial state = the measurement (with ``V_0``, ``Z_0``),
  dynamics continuity, the actuator box (``cplant.servo`` / ``cplant.drag``
  limits), the rate limits and ``|theta| <= 80 deg`` on ``X_1..X_N``;
* **cost** - Bryson-weighted deviations of the states from ``x_ref``
  (theta and v0 heavily, the others lightly), of the inputs from ``u_ref``,
  of the input increments (lightly) and of the integrated error, plus the
  terminal cost ``e_N' P e_N`` with ``P`` the discrete Riccati solution of
  the same lifted problem, linearised through the RK4 map about the target.
  Without active constraints the MPC is therefore the infinite-horizon LQR
  of the lifted model; with zero increment weight it is the LQR of
  :func:`~samara_ctrl.controllers.lqr.design_lqr` (same Q, R, integrators).

Solvers (``solver=``), each built once in ``__init__`` as a CasADi
``nlpsol`` with the parameters ``(x0, u_prev, z0, x_ref, u_ref, P)``:

``"ipopt"``   interior point with the exact Hessian, converged each sample
              (the baseline; CasADi's SX virtual machine, no compilation);
``"rti"``     real-time iteration: ``sqpmethod`` with one full Gauss-Newton
              step per sample (``max_iter=1``, no line search) from the
              shifted previous solution, primal and dual - the default;
``"sqp"``     the same ``sqpmethod`` iterated to convergence;
``"fatrop"``  FATROP (structure-exploiting interior point, Riccati linear
              algebra) with the Gauss-Newton Hessian, converged each sample.

``"rti"`` / ``"sqp"`` take ``qpsol`` = ``"hpipm"`` (structure-exploiting
interior point with Riccati recursion, the default), ``"qrqp"`` (CasADi's
sparse active-set solver: as fast on easy steps, but it returns
constraint-violating QP solutions - caught, so fallbacks - once bounds stay
active under large disturbances) or ``"osqp"`` (ADMM; good enough for RTI,
too inexact for the converged SQP).  ``benchmarks/bench_mpc.py`` measures
them; ``"rti"`` is the default because one QP per sample bounds its time,
it tracks as well as the converged solvers, and it keeps working where the
Gauss-Newton SQP / FATROP stop converging (references the actuators cannot
hold under a strong downdraft, see the module tests and benchmark).

Robustness under sustained disturbances (issue #15):

* the prediction carries the vertical wind as a parameter, estimated each
  sample from the last one-step prediction error (a Gauss-Newton fit of
  ``w`` through the stage map, ``estimate_wind``; on by default): under a
  sustained wind step the plan predicts what the plant does.  In ``"mimo"``
  the estimate goes with a looser v0 weight (:data:`MIMO_SCALES`): the
  wind makes the ground-relative v0 reference unreachable, and with the
  LQR's tight v0 scale the plan would trade theta for v0;
* a warm start that fails is retried once, in the same sample, from a cold
  start (the measured state held along the horizon, zero multipliers) and
  the retry is counted (``cold_restarts``).  Cause (measured on the -3 m/s
  step in ``"mimo"``): after the step the shifted primal-dual guess lies
  far from the new trajectory, the Gauss-Newton QP built about it is
  degenerate (``Non_Regular_Sensitivities``, NaN from HPIPM), and, as a
  fallback only shifts the stale plan again, every later sample failed too
  (96 of 100 samples went to the LQR); the cold retry solves every one of
  them.  A fallback also drops the stale plan, so the next sample starts
  cold;
* a peak that no admissible command can prevent: a step of the wind
  reaches its peak theta deviation within 1 - 1.25 samples of the first
  sample that sees it, so that peak is set by the first one or two moves.
  The MPC's commands obey the rate limit (``rate * dt`` per sample), the
  LQR's need not - its first command jumps the flap to the box bound and
  the servo's own rate limit acts on its state - and on the downdrafts that
  one faster command is worth 0.4 - 0.5 deg of peak (measured over every
  rate-admissible first move, ``benchmarks/bench_mpc_wind.py`` prints this
  bound as "best admissible");
* a failed solve (solver status, exception, non-finite solution, a first
  move clearly outside the limits, or an injected failure) never reaches
  the plant: the controller falls back (``fallback="lqr"``, the default,
  applies the LQR of the same loop; ``"hold"`` holds the last applied
  input), counts it in ``fallbacks`` (and by kind: ``solver_failures``,
  ``nan_steps``, ``infeasible_moves``) and records why in ``fallback_log``.
  The solvers print nothing (their messages become these counts);
* the applied command is always inside the box and the rate limits: a first
  move that is only slightly outside (QP tolerance) and every fallback
  command are clipped, and counted in ``clipped``;
* a reference met in the loop that was not prepared comes from a reachable-set
  table (batched trims over the input box, built once, interpolated by cubic
  splines) - no trim solve per sample; an unreachable one saturates to the
  nearest reachable reference, with one warning and a count
  (``saturated_refs``).  :meth:`MPCController.target` and
  :meth:`~MPCController.prepare` still solve exactly and raise
  :class:`~samara_ctrl.controllers.reachability.UnreachableReference`;
* an actuator box that excludes the specimen's own trim input is refused at
  construction (:class:`ActuatorRangeError`, also raised for the LQR through
  :func:`check_actuator_range`).
"""

from __future__ import annotations

import math
import time
import warnings

import casadi as ca
import numpy as np
from scipy.linalg import solve_discrete_are

from . import codegen
from .actuators import CL_STATES, expr
from .lqr import _CHANNELS, DEFAULT_SCALES
from .reachability import LOOPS, UnreachableReference, reference_trim, target_trim

__all__ = ["MPCController", "DEFAULT_MPC_SCALES", "SOLVERS", "FAST_SOLVERS", "DEFAULT_SOLVER",
           "QP_SOLVERS", "DEFAULT_QPSOL", "stage_function", "compiled_stage_function",
           "ActuatorRangeError", "check_actuator_range", "ReachableTable"]

#: Solver options offered by :class:`MPCController`.
SOLVERS = ("ipopt", "rti", "sqp", "fatrop")
#: The fast options.
FAST_SOLVERS = ("rti", "sqp", "fatrop")
#: Default solver: the fastest option in ``benchmarks/bench_mpc.py``.
DEFAULT_SOLVER = "rti"
#: QP solvers accepted by ``"rti"`` / ``"sqp"``.
QP_SOLVERS = ("hpipm", "qrqp", "osqp")
#: Default QP solver of ``"rti"`` / ``"sqp"``.
DEFAULT_QPSOL = "hpipm"

#: Bryson scales (the deviation each signal may take; weight = 1/scale^2):
#: the LQR's (:data:`~samara_ctrl.controllers.lqr.DEFAULT_SCALES`), plus the
#: input increments per sample (light smoothing).
DEFAULT_MPC_SCALES = dict(DEFAULT_SCALES, dpsi_cmd=math.radians(10.0), dcd0_cmd=0.5)
#: Overrides for the two-input loop: a tighter pitch scale, so that in a gust the
#: flap holds theta while the drag input takes the heave (measured on the 1-cos
#: gust scenario: peak dtheta 6.4 -> 4.2 deg, open loop 5.7 deg), and a looser
#: descent-speed scale (10x the LQR's, with its integrator's): under a sustained vertical wind the ground-relative v0 of the reference is not
#: reachable (the wind shifts the descent speed one for one), and a v0 weight as
#: tight as the LQR's makes the rate-limited plan spend the flap on v0 and let
#: theta go (``benchmarks/bench_mpc_wind.py``, +3 m/s step with the wind
#: estimate: peak dtheta 42 deg with the tight scale, 27.6 deg with this one,
#: the LQR 27.6 deg).  With both and the wind estimate, the 1-cos gust scenario:
#: peak dtheta 2.55 deg, peak dv0 0.207 m/s (LQR 4.83 deg, 0.200 m/s; open loop
#: 5.73 deg, 0.467 m/s).
MIMO_SCALES = {"theta": math.radians(0.25), "v0": 0.05, "int_v0": 0.015}

_THETA_MAX = math.radians(80.0)
#: Relative inset of the MPC's input box: the actuator model saturates its
#: command with fmin/fmax, whose derivative at the kink is 1/2, so an active
#: bound exactly on the limit would hand the solver a wrong Jacobian.
_BOX_INSET = 1e-6
_IN_KEYS = ("psi_cmd", "cd0_cmd")
_OUT_KEYS = {0: "theta", 3: "v0"}
# solver statuses that count as a usable solution
_OK_STATUS = {
    "ipopt": {"Solve_Succeeded", "Solved_To_Acceptable_Level"},
    "sqp": {"Solve_Succeeded", "Search_Direction_Becomes_Too_Small"},
    "rti": {"Solve_Succeeded", "Maximum_Iterations_Exceeded"},
    "fatrop": {"0"},
}
_MOVE_TOL = 1e-6
#: A first move outside the limits by at most this fraction of the per-sample
#: move (or of the box width without a rate limit) is a QP tolerance: clipped
#: and counted; beyond it the step has failed (fallback).
_CLIP_FRACTION = 0.05
#: Bound on the wind estimate (m/s).
_WIND_MAX = 10.0


class ActuatorRangeError(ValueError):
    """An actuator box that excludes the specimen's own trim input."""


def check_actuator_range(cplant, trim) -> None:
    """Refuse an actuator box that does not contain the trim input it must hold.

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


# ----------------------------------------------------------------------
# the prediction model: one sample interval, built once per plant
# ----------------------------------------------------------------------
_STAGE_CACHE: dict = {}
_SOURCE_CACHE: dict = {}


def stage_function(cplant, dt: float, substeps: int = 2, wind: bool = False) -> ca.Function:
    """``F(x, u) -> x+``: ``substeps`` RK4 steps of the controlled-plant RHS over ``dt``.

    ``u = (psi_cmd, cd0_cmd)``; built from :func:`expr` (the one model) with
    the specimen's parameters folded in (SX).  The vertical wind is zero, or
    with ``wind=True`` a third input: ``F(x, u, w) -> x+`` (``w`` in m/s,
    positive up, constant over the interval).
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


def _stage_jacobian(F):
    """``(A, B)`` of the stage map at zero wind."""
    x, u = ca.SX.sym("x", 6), ca.SX.sym("u", 2)
    xn = F(x, u, 0.0) if F.n_in() == 3 else F(x, u)
    return ca.Function("mpc_step_AB", [x, u], [ca.jacobian(xn, x), ca.jacobian(xn, u)])


def _wind_sensitivity(F):
    """``(x+, dx+/dw)`` of a stage map with the wind input."""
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


class ReachableTable:
    """Steady states over the actuator box, interpolated: references -> targets.

    Built once from batched trims (:func:`samara_ctrl.plant.trim_batch`):
    for the single-input loops over the moving input's range (the other
    input held at the trim), for ``"mimo"`` over a grid of both inputs.
    Cubic splines of the equilibrium states in the inputs give the target of
    any reference without a trim solve; outside the reachable set the
    reference saturates to the nearest reachable one.

    For a single-input loop the reachable range is that of the monotonic
    branch of the steady map through the trim input (the branch the exact
    :func:`~samara_ctrl.controllers.reachability.reference_trim` picks: the
    crossing nearest the nominal input).  For ``"mimo"`` "nearest" is in the
    Bryson-scaled distance ``((theta - theta_ref)/s_theta)^2 + ((v0 -
    v0_ref)/s_v0)^2``.

    Parameters
    ----------
    cplant : ControlledPlant
    loop : str
    trim : TrimResult
        Gives the held input and the nominal branch.
    n : int
        Grid points per input (default 161 for one input, 41 per input for
        ``"mimo"``).
    scales : (float, float)
        ``(s_theta, s_v0)`` for the mimo distance.
    """

    def __init__(self, cplant, loop, trim, n=None, scales=(math.radians(0.5), 0.005)):
        from scipy.interpolate import CubicSpline, RectBivariateSpline

        from samara_ctrl.plant import trim_batch

        self.loop = loop
        self.scales = np.asarray(scales, dtype=float)
        pv = np.asarray(cplant.p, dtype=float)
        lo = np.array([cplant.servo.lower, cplant.drag.lower])
        hi = np.array([cplant.servo.upper, cplant.drag.upper])
        self.lo, self.hi = lo, hi
        outs, ins = _CHANNELS[loop]
        self.outputs, self.inputs = list(outs), list(ins)
        held = np.array([trim.psi, trim.cd0])
        if len(ins) == 1:
            j, i = ins[0], outs[0]
            n = n or 161
            grid = np.linspace(lo[j], hi[j], n)
            u = np.repeat(held[:, None], n, axis=1)
            u[j] = grid
            X = trim_batch(np.repeat(pv[:, None], n, axis=1), u[0], u[1]).x
            y = X[i]
            dy = np.diff(y)
            k0 = int(np.clip(np.searchsorted(grid, held[j]) - 1, 0, n - 2))
            sgn = np.sign(dy[k0])
            a = k0
            while a > 0 and np.sign(dy[a - 1]) == sgn:
                a -= 1
            b = k0
            while b < n - 2 and np.sign(dy[b + 1]) == sgn:
                b += 1
            sl = slice(a, b + 2)
            ub, yb = grid[sl], y[sl]
            order = np.argsort(yb)
            self._u_of_y = CubicSpline(yb[order], ub[order])
            self._x_of_u = CubicSpline(grid, X, axis=1)
            self.range = (float(yb.min()), float(yb.max()))
            self._held = held
        else:
            n = n or 41
            gp, gc = np.linspace(lo[0], hi[0], n), np.linspace(lo[1], hi[1], n)
            P, C = np.meshgrid(gp, gc, indexing="ij")
            X = trim_batch(np.repeat(pv[:, None], n * n, axis=1), P.ravel(), C.ravel()).x
            self._grid = (P.ravel(), C.ravel(), X)
            self._spl = [RectBivariateSpline(gp, gc, X[r].reshape(n, n), kx=3, ky=3)
                         for r in range(4)]

    def _state_2d(self, z, dx=0, dy=0):
        return np.array([float(s.ev(z[0], z[1], dx=dx, dy=dy)) for s in self._spl])

    def lookup(self, ref):
        """``(x_ref, u_ref, reached, saturated)`` for ``ref = (theta_ref, v0_ref)``.

        ``reached`` is the reference actually targeted (``ref`` itself unless
        ``saturated``).
        """
        ref = np.asarray(ref, dtype=float)
        if len(self.inputs) == 1:
            j, i = self.inputs[0], self.outputs[0]
            r = float(ref[0 if i == 0 else 1])
            rc = float(np.clip(r, *self.range))
            uj = float(np.clip(self._u_of_y(rc), self.lo[j], self.hi[j]))
            u = self._held.copy()
            u[j] = uj
            xs = np.asarray(self._x_of_u(uj), dtype=float)
            reached = ref.copy()
            reached[0 if i == 0 else 1] = rc
            sat = abs(rc - r) > 1e-12 * (1.0 + abs(r))
        else:
            from scipy.optimize import least_squares

            sc = self.scales

            def res(z):
                s = self._state_2d(z)
                return np.array([s[0] - ref[0], s[3] - ref[1]]) / sc

            def jac(z):
                gx, gy = self._state_2d(z, dx=1), self._state_2d(z, dy=1)
                return np.array([[gx[0], gy[0]], [gx[3], gy[3]]]) / sc[:, None]

            P, C, X = self._grid
            d = ((X[0] - ref[0]) / sc[0]) ** 2 + ((X[3] - ref[1]) / sc[1]) ** 2
            z0 = np.array([P[np.argmin(d)], C[np.argmin(d)]])
            sol = least_squares(res, z0, jac=jac, bounds=(self.lo, self.hi), xtol=1e-15,
                                ftol=1e-15, gtol=1e-15, method="trf")
            u = np.clip(sol.x, self.lo, self.hi)
            xs = self._state_2d(u)
            sat = bool(np.max(np.abs(res(u))) > 1e-3)     # 1e-3 Bryson scales
            reached = np.array([xs[0], xs[3]]) if sat else ref.copy()
        x_ref = np.concatenate([xs, u])
        x_ref[1] = 0.0                                   # steady: no pitch rate
        return x_ref, np.array([u[0], u[1], 0.0]), reached, bool(sat)


class _InjectedFailure(RuntimeError):
    pass


class _StepFailure(RuntimeError):
    """A solve whose result must not reach the plant; ``kind`` is counted."""

    def __init__(self, kind, message):
        super().__init__(message)
        self.kind = kind


class MPCController:
    """Nonlinear MPC for one loop of the controlled plant.

    Same protocol as :class:`~samara_ctrl.controllers.lqr.LQRController`:
    ``u = ctrl(t, x, ref)`` with ``x`` the 6-state and ``ref = (theta_ref,
    v0_ref)``; ``reset()``; ``name``; ``fallbacks``; ``target(ref)``.

    Parameters
    ----------
    cplant : ControlledPlant
    loop : {"pitch", "heave", "heave-psi", "mimo"}
        Which inputs move and which outputs are tracked (as in the LQR).
    dt : float
        Sample time (s), default 0.02 (50 Hz).
    horizon : int
        Number of shooting intervals N (default 20, i.e. 0.4 s).
    solver : {"rti", "sqp", "fatrop", "ipopt"}
        NLP solver (see the module doc); default :data:`DEFAULT_SOLVER`.
    weights : dict, optional
        Bryson scales overriding :data:`DEFAULT_MPC_SCALES`: the deviation
        each state (``theta``, ``theta_dot``, ``phi_dot``, ``v0``, ``psi``,
        ``cd0``), input (``psi_cmd``, ``cd0_cmd``, from ``u_ref``), input
        increment per sample (``dpsi_cmd``, ``dcd0_cmd``; ``math.inf`` for
        none) and integrated error (``int_theta``, ``int_v0``) may take;
        the weight is ``1/scale**2``.
    trim : TrimResult, optional
        Design point, the default reference (default: the specimen's trim).
    rate_limits : (float, float), optional
        Command rate limits (psi_cmd rad/s, cd0_cmd 1/s): the move per sample
        is bounded by ``rate * dt``.  Default: the actuators' ``rate_limit``.
    substeps : int
        RK4 steps per interval in the prediction (default 2).
    integral : bool
        Integral action on the tracked outputs (default True).
    qpsol : {"hpipm", "qrqp", "osqp"}, optional
        QP solver of ``"rti"`` / ``"sqp"`` (default :data:`DEFAULT_QPSOL`).
    max_iter : int, optional
        Iteration limit (default 1 for ``"rti"``, 50 for ``"sqp"``, 100 for
        ``"ipopt"`` and ``"fatrop"``).
    fallback : {"lqr", "hold"}
        On a failed solve: apply the LQR of the same loop
        (:func:`~samara_ctrl.controllers.lqr.design_lqr`, the default), or
        hold the last applied input.
    estimate_wind : bool, optional
        Estimate the vertical wind from the one-step prediction error and
        use it in the prediction (default True).  For ``"mimo"`` it is
        paired with the looser v0 scale of :data:`MIMO_SCALES` (with the
        LQR's v0 scale and the estimate, +3 m/s step: peak dtheta 42 deg).
    inject_failure_at : set of int or callable, optional
        Test hook: sample indices (counted from ``reset()``) whose solve is
        declared failed, or ``fn(k, t, x) -> bool``.
    codegen : bool
        Compile the prediction model for the fast solvers (default True).
    cflags : str
        Compiler flags for ``codegen`` (default ``"-O1"``).
    threads : int
        Evaluate the N intervals on this many threads (default 1).
    solver_options : dict, optional
        Extra options for the solver plugin (ipopt / fatrop options, or
        ``sqpmethod`` options).
    name : str, optional

    Attributes
    ----------
    fallbacks : int
        Failed solves since ``reset()`` (see :meth:`stats` for the kinds).
    fallback_log : list of dict
        ``{"k", "t", "reason", "action"}`` per fallback.
    solve_times : list of float
        Wall time of each call (s), reference lookup included.
    """

    def __init__(self, cplant, loop: str = "mimo", *, dt: float = 0.02, horizon: int = 20,
                 solver: str = DEFAULT_SOLVER, weights: dict | None = None, trim=None,
                 rate_limits=None, substeps: int = 2, integral: bool = True,
                 qpsol: str | None = None, max_iter: int | None = None, fallback: str = "lqr",
                 estimate_wind: bool | None = None, inject_failure_at=None, codegen: bool = True, cflags: str = "-O1",
                 threads: int = 1, solver_options: dict | None = None, name: str | None = None):
        from samara_ctrl.plant import trim as do_trim

        if loop not in LOOPS:
            raise ValueError(f"unknown loop {loop!r}; use one of {LOOPS}")
        if solver not in SOLVERS:
            raise ValueError(f"unknown solver {solver!r}; use one of {SOLVERS}")
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
        if int(horizon) != horizon or horizon < 1:
            raise ValueError(f"horizon must be a positive integer, got {horizon!r}")
        if int(substeps) != substeps or substeps < 1:
            raise ValueError(f"substeps must be a positive integer, got {substeps!r}")
        if fallback not in ("hold", "lqr"):
            raise ValueError(f"fallback must be 'hold' or 'lqr', got {fallback!r}")
        if solver in ("rti", "sqp"):
            qpsol = qpsol or DEFAULT_QPSOL
            if qpsol not in QP_SOLVERS:
                raise ValueError(f"unknown qpsol {qpsol!r}; use one of {QP_SOLVERS}")
        elif qpsol is not None:
            raise ValueError(f"qpsol applies to 'rti' and 'sqp' only, not {solver!r}")
        unknown = set(weights or {}) - set(DEFAULT_MPC_SCALES)
        if unknown:
            raise ValueError(f"unknown weight keys {sorted(unknown)}; "
                             f"use {sorted(DEFAULT_MPC_SCALES)}")
        for k, v in (weights or {}).items():
            if not (isinstance(v, (int, float)) and v > 0):
                raise ValueError(f"weights[{k!r}] must be a positive scale, got {v!r}")

        self.cplant = cplant
        self.loop = loop
        self.dt = float(dt)
        self.N = int(horizon)
        self.solver = solver
        self.qpsol = qpsol
        self.substeps = int(substeps)
        self.integral = bool(integral)
        self.codegen = bool(codegen)
        self.cflags = str(cflags)
        self.threads = max(1, int(threads))
        self.solver_options = dict(solver_options or {})
        self.trim = trim if trim is not None else do_trim(cplant.params)
        check_actuator_range(cplant, self.trim)
        self.estimate_wind = True if estimate_wind is None else bool(estimate_wind)
        self.outputs, self.inputs = (list(v) for v in _CHANNELS[loop])
        self.held = [i for i in (0, 1) if i not in self.inputs]
        base = dict(DEFAULT_MPC_SCALES, **(MIMO_SCALES if loop == "mimo" else {}))
        self.scales = dict(base, **(weights or {}))
        self.lower = np.array([cplant.servo.lower, cplant.drag.lower])
        self.upper = np.array([cplant.servo.upper, cplant.drag.upper])
        rl = ((cplant.servo.rate_limit, cplant.drag.rate_limit) if rate_limits is None
              else rate_limits)
        self.rate_limits = np.array([float(r) for r in rl])
        if self.rate_limits.shape != (2,) or not np.all(self.rate_limits > 0):
            raise ValueError(f"rate_limits must be two positive rates, got {rate_limits!r}")
        self.max_move = self.rate_limits * self.dt          # per sample (inf allowed)
        self.fallback = fallback
        self.inject_failure_at = inject_failure_at
        self.name = name or (f"mpc-{solver}" + (f"[{qpsol}]" if qpsol else "") + f"-{loop}")
        self.max_iter = int(max_iter) if max_iter is not None else {
            "rti": 1, "sqp": 50, "ipopt": 100, "fatrop": 100}[solver]

        self._lqr = None
        if fallback == "lqr":
            from .lqr import design_lqr
            self._lqr = design_lqr(cplant, loop, dt=self.dt, trim=self.trim)

        t0 = time.perf_counter()
        self._build()
        self._ref_cache = {}
        self._online_cache = {}
        try:
            sc = (self.scales["theta"], self.scales["v0"])
            self.table = ReachableTable(cplant, loop, self.trim, scales=sc)
        except Exception as exc:            # noqa: BLE001 - then the exact solve per new reference
            warnings.warn(f"no reachable-set table for {cplant.params.name!r} ({exc}); new "
                          "references in the loop are solved exactly", RuntimeWarning,
                          stacklevel=2)
            self.table = None
        self.build_time = time.perf_counter() - t0
        self._last_target = None
        self.reset()

    # ------------------------------------------------------------------
    # transcription (once)
    # ------------------------------------------------------------------
    def _weights(self):
        sc = self.scales
        q = np.array([sc[s] for s in CL_STATES], dtype=float)
        for i in (0, 3):                       # untracked outputs: lighter, like the LQR
            if i not in self.outputs:
                q[i] *= 10.0
        Q = np.diag(1.0 / q**2)
        R = np.diag([1.0 / sc[_IN_KEYS[i]] ** 2 for i in self.inputs])
        S = np.diag([1.0 / sc["d" + _IN_KEYS[i]] ** 2 for i in self.inputs])
        Qz = (np.diag([1.0 / sc[f"int_{_OUT_KEYS[i]}"] ** 2 for i in self.outputs])
              if self.integral else np.zeros((0, 0)))
        return Q, R, S, Qz

    def _build(self):
        N, dt = self.N, self.dt
        nx, nu = 6, len(self.inputs)
        nz = len(self.outputs) if self.integral else 0
        na = nx + nu + nz                      # lifted stage state a = [x, v (= u_prev), z]
        self.nx, self.nu, self.nz, self.na = nx, nu, nz, na
        Q, R, S, Qz = self._weights()
        self.Q, self.R, self.S, self.Qz = Q, R, S, Qz

        # one interval of the prediction (RK4 substeps of the one model, w = 0)
        F_sx = stage_function(self.cplant, dt, self.substeps, wind=True)
        self._F = F_sx
        self._F_jac = _stage_jacobian(F_sx)
        self._F_dw = _wind_sensitivity(F_sx)
        F = compiled_stage_function(F_sx, self.cflags) if (
            self.solver != "ipopt" and self.codegen) else F_sx
        self.compiled = F is not F_sx
        Fmap = F.map(N, "serial") if self.threads == 1 else F.map(N, "thread", self.threads)

        # layout: w = [a_0 u_0 a_1 u_1 ... a_{N-1} u_{N-1} a_N]
        stride = na + nu
        self._ia = [np.arange(k * stride, k * stride + na) for k in range(N + 1)]
        self._iu = [np.arange(k * stride + na, k * stride + na + nu) for k in range(N)]
        self.nw = N * stride + na
        npar = na + nx + 2 + na * na + 1       # a_0, x_ref, u_ref, P, wind
        self.np_ = npar
        # FATROP wants x_{k+1} - F(x_k, u_k), HPIPM F(x_k, u_k) - x_{k+1}
        gap_sign = -1.0 if self.solver == "fatrop" else 1.0

        def transcribe(sym):
            w = sym.sym("w", self.nw)
            p = sym.sym("p", npar)
            p_a0, p_xr, p_ur = p[:na], p[na:na + nx], p[na + nx:na + nx + 2]
            p_P = ca.reshape(p[na + nx + 2:na + nx + 2 + na * na], na, na)
            p_w = p[npar - 1]
            Wm = ca.reshape(w[:N * stride], stride, N)           # one column per stage
            Xk, Vk, Zk, Uk = Wm[:nx, :], Wm[nx:nx + nu, :], Wm[nx + nu:na, :], Wm[na:, :]
            aN = w[N * stride:]
            nxt = ca.horzcat(Wm[:na, 1:], aN) if N > 1 else aN
            Xn, Vn, Zn = nxt[:nx, :], nxt[nx:nx + nu, :], nxt[nx + nu:, :]
            rows = [Uk[self.inputs.index(i), :] if i in self.inputs else ca.repmat(p_ur[i], 1, N)
                    for i in (0, 1)]
            gaps = [Fmap(Xk, ca.vertcat(*rows), ca.repmat(p_w, 1, N)) - Xn, Uk - Vn]
            if nz:
                err = Xk[self.outputs, :] - ca.repmat(p_xr[self.outputs], 1, N)
                gaps.append(Zk + dt * err - Zn)
            G = gap_sign * ca.vertcat(*gaps)                       # na x N
            dV = Uk - Vk                                           # nu x N: the moves
            ur_m = p_ur[self.inputs]
            dX = Xk - ca.repmat(p_xr, 1, N)
            dU = Uk - ca.repmat(ur_m, 1, N)

            def quad(W, E):
                return ca.sum2(ca.sum1(E * ca.mtimes(ca.DM(W), E)))

            J = quad(Q, dX) + quad(R, dU) + quad(S, dV)
            if nz:
                J += quad(Qz, Zk)
            eN = ca.vertcat(aN[:nx] - p_xr, aN[nx:nx + nu] - ur_m, aN[nx + nu:])
            J += ca.bilin(p_P, eN, eN)
            return w, p, G, dV, J, w[:na] - p_a0

        has_rate = bool(np.any(np.isfinite(self.max_move[self.inputs])))
        mm = self.max_move[self.inputs]
        w, p, G, dV, J, init = transcribe(ca.MX)
        # stage-wise constraint order (as HPIPM / FATROP need): gap_k, [init], [rate_k]
        g, lbg, ubg, eq = [], [], [], []
        self._ig_gap, self._ig_rate = [], []
        row = 0
        for k in range(N):
            g.append(G[:, k])
            self._ig_gap.append(np.arange(row, row + na))
            row += na
            lbg += [0.0] * na
            ubg += [0.0] * na
            eq += [True] * na
            if k == 0:
                g.append(init)
                row += na
                lbg += [0.0] * na
                ubg += [0.0] * na
                eq += [True] * na
            if has_rate:
                g.append(dV[:, k])
                self._ig_rate.append(np.arange(row, row + nu))
                row += nu
                lbg += list(-mm)
                ubg += list(mm)
                eq += [False] * nu
        g = ca.vertcat(*g)
        self.ng = g.numel()
        self._lbg, self._ubg = np.array(lbg), np.array(ubg)
        self._has_rate = has_rate

        # variable bounds: input box on U and V, |theta| <= 80 deg on X_1..X_N
        lbw, ubw = np.full(self.nw, -np.inf), np.full(self.nw, np.inf)
        inset = _BOX_INSET * (self.upper - self.lower)
        lo_m, hi_m = (self.lower + inset)[self.inputs], (self.upper - inset)[self.inputs]
        for k in range(N + 1):
            ia = self._ia[k]
            if k > 0:
                lbw[ia[0]], ubw[ia[0]] = -_THETA_MAX, _THETA_MAX
            lbw[ia[nx:nx + nu]] = self.lower[self.inputs]
            ubw[ia[nx:nx + nu]] = self.upper[self.inputs]
            if k < N:
                lbw[self._iu[k]], ubw[self._iu[k]] = lo_m, hi_m
        self._lbw, self._ubw = lbw, ubw

        nlp = {"x": w, "p": p, "f": J, "g": g}
        self._cost = ca.Function("mpc_cost", [w, p], [J])
        # the solvers print nothing: failures and NaN evaluations become counted statistics
        # (calc_lam_p would re-evaluate the gradient at a failed iterate and warn)
        opts = {"error_on_fail": False, "show_eval_warnings": False, "calc_lam_p": False}
        if not self.compiled:
            opts["expand"] = True                 # evaluate as SX (the model is SX)
        if self.solver == "ipopt":
            opts.update({"print_time": False,
                         "ipopt": {"print_level": 0, "sb": "yes", "max_iter": self.max_iter,
                                   "tol": 1e-8, "acceptable_tol": 1e-6,
                                   "warm_start_init_point": "yes", "warm_start_bound_push": 1e-6,
                                   "warm_start_mult_bound_push": 1e-6, "mu_init": 1e-3,
                                   **self.solver_options}})
            self._nlpsol = ca.nlpsol("mpc_ipopt", "ipopt", nlp, opts)
            return
        if self.solver == "fatrop":
            if not self.compiled:
                warnings.warn("fatrop without codegen uses the exact Hessian (slow)",
                              RuntimeWarning, stacklevel=3)
            opts.update({"print_time": False, "structure_detection": "auto", "equality": eq,
                         "fatrop": {"print_level": 0, "max_iter": self.max_iter, "tol": 1e-6,
                                    "mu_init": 1e-2, "bound_push": 1e-8, "bound_frac": 1e-8,
                                    **self.solver_options}})
            self._nlpsol = ca.nlpsol("mpc_fatrop", "fatrop", nlp, opts)
            return
        # rti / sqp: Gauss-Newton Hessian = the cost's Hessian (constant in w, depends on P)
        ws, ps, _, _, Js, _ = transcribe(ca.SX)
        Hc = ca.Function("mpc_cost_hess", [ws, ps], [ca.hessian(Js, ws)[0]])
        lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", self.ng)
        hess = ca.Function("nlp_hess_l", [w, p, lam_f, lam_g], [lam_f * Hc(w, p)],
                           ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"])
        opts.update({"print_time": False, "print_header": False, "print_iteration": False,
                     "print_status": False, "qpsol": self.qpsol,
                     "qpsol_options": self._qp_options(),
                     "hess_lag": hess, "max_iter": self.max_iter, "tol_pr": 1e-8, "tol_du": 1e-6})
        if self.solver == "rti":
            opts.update({"max_iter_ls": 0, "min_iter": 1})
        opts.update(self.solver_options)
        self._nlpsol = ca.nlpsol(f"mpc_{self.solver}", "sqpmethod", nlp, opts)

    def _qp_options(self):
        N, na, nu = self.N, self.na, self.nu
        if self.qpsol == "qrqp":
            return {"print_iter": False, "print_header": False, "print_info": False,
                    "error_on_fail": False, "max_iter": 200}
        if self.qpsol == "osqp":
            return {"error_on_fail": False, "warm_start_primal": True, "warm_start_dual": True,
                    "osqp": {"verbose": False, "eps_abs": 1e-7, "eps_rel": 1e-7, "polish": True,
                             "max_iter": 20000}}
        # hpipm: the OCP structure, stage-local by construction
        nr = nu if self._has_rate else 0
        return {"error_on_fail": False, "N": N, "nx": [na] * (N + 1), "nu": [nu] * N + [0],
                "ng": [na + nr] + [nr] * (N - 1) + [0],
                "hpipm": {"mode": "speed", "iter_max": 50, "res_g_max": 1e-8, "res_b_max": 1e-8,
                          "res_d_max": 1e-8, "res_m_max": 1e-8}}

    # ------------------------------------------------------------------
    # references and terminal cost
    # ------------------------------------------------------------------
    def target(self, ref) -> tuple:
        """``(x_ref, u_ref)`` of the controlled plant for ``ref = (theta_ref, v0_ref)``.

        Raises
        ------
        UnreachableReference
            If the actuator limits cannot hold the reference in steady state.
        """
        return self._target(ref)[:2]

    def _target(self, ref):
        key = tuple(np.round(np.asarray(ref, dtype=float), 12))
        if key not in self._ref_cache:
            tr = target_trim(self.cplant, self.loop, self.trim, key)
            x_ref, u_ref = self.cplant.equilibrium(tr)
            self._ref_cache[key] = (x_ref, u_ref, self.terminal_weight(x_ref, u_ref))
        return self._ref_cache[key]

    def prepare(self, reference, t_end: float) -> list:
        """Compute the targets of ``reference(t)`` at every sample of ``[0, t_end)``.

        Call before a run: an unreachable reference raises
        :class:`~samara_ctrl.controllers.reachability.UnreachableReference`
        here, before any simulation, and the steady-state solves stay out of
        the loop's timing.  Returns the distinct references.
        """
        refs = []
        for k in range(int(round(t_end / self.dt))):
            r = tuple(np.asarray(reference(k * self.dt), dtype=float))
            if r not in refs:
                refs.append(r)
                self._target(r)
        return refs

    def lifted_linearisation(self, x_ref, u_ref):
        """Discrete lifted model ``(A, B)`` about a target (through the RK4 map)."""
        nx, nu, nz, na, dt = self.nx, self.nu, self.nz, self.na, self.dt
        Ad, Bd = (np.asarray(m) for m in self._F_jac(x_ref, np.asarray(u_ref)[:2]))
        A = np.zeros((na, na))
        B = np.zeros((na, nu))
        A[:nx, :nx] = Ad
        B[:nx] = Bd[:, self.inputs]
        B[nx:nx + nu] = np.eye(nu)
        if nz:
            A[nx + nu:, nx + nu:] = np.eye(nz)
            for r, i in enumerate(self.outputs):
                A[nx + nu + r, i] = dt
        return A, B

    def terminal_weight(self, x_ref, u_ref) -> np.ndarray:
        """Riccati solution ``P`` of the lifted LQ problem about a target."""
        A, B = self.lifted_linearisation(x_ref, u_ref)
        nx, nu, nz = self.nx, self.nu, self.nz
        Ql = np.zeros((self.na, self.na))
        Ql[:nx, :nx] = self.Q
        Ql[nx:nx + nu, nx:nx + nu] = self.S
        if nz:
            Ql[nx + nu:, nx + nu:] = self.Qz
        Nl = np.zeros((self.na, nu))
        Nl[nx:nx + nu] = -self.S                 # (u - v)' S (u - v) cross term
        P = solve_discrete_are(A, B, Ql, self.R + self.S, s=Nl)
        return 0.5 * (P + P.T)

    # ------------------------------------------------------------------
    # solving
    # ------------------------------------------------------------------
    def _params(self, x, v0, z, x_ref, u_ref, P, w=0.0):
        a0 = np.concatenate([x, v0, z])
        return a0, np.concatenate([a0, x_ref, u_ref[:2], P.ravel(order="F"), [float(w)]])

    def _cold_guess(self, a0):
        w = np.zeros(self.nw)
        for k in range(self.N + 1):
            w[self._ia[k]] = a0
        for k in range(self.N):
            w[self._iu[k]] = a0[self.nx:self.nx + self.nu]
        return w

    def _shift(self, w):
        """Shift a solution one stage forward (the last stage repeated)."""
        out = w.copy()
        for k in range(self.N):
            out[self._ia[k]] = w[self._ia[k + 1]]
        for k in range(self.N - 1):
            out[self._iu[k]] = w[self._iu[k + 1]]
        return out

    def _shift_lam_g(self, lam):
        """Shift the constraint multipliers like the primal solution."""
        out = lam.copy()
        for blocks in (self._ig_gap, self._ig_rate):
            for k in range(len(blocks) - 1):
                out[blocks[k]] = lam[blocks[k + 1]]
        return out

    def _solve(self, pv, v0, w0, lam_x0, lam_g0, *, clip: bool = False):
        """One solver call; returns ``(w, lam_x, lam_g, iterations, status, clipped)``.

        Raises :class:`_StepFailure` (kind ``"nan"``, ``"solver"`` or
        ``"move"``).  With ``clip`` a first move outside the limits by at most
        :data:`_CLIP_FRACTION` of the allowed move is clipped into them.
        """
        sol = self._nlpsol(x0=w0, p=pv, lbx=self._lbw, ubx=self._ubw, lbg=self._lbg,
                           ubg=self._ubg, lam_x0=lam_x0, lam_g0=lam_g0)
        st = self._nlpsol.stats()
        status = str(st.get("return_status", ""))
        iters = int(st.get("iter_count", -1))
        self._last_status = status
        w = np.asarray(sol["x"]).ravel()
        if not np.all(np.isfinite(w)):
            raise _StepFailure("nan", f"non-finite solution (solver status {status!r})")
        if status not in _OK_STATUS[self.solver]:
            raise _StepFailure("solver", f"solver status {status!r} after {iters} iterations")
        um = w[self._iu[0]]
        lo, hi = self.lower[self.inputs], self.upper[self.inputs]
        mm = self.max_move[self.inputs]
        excess = np.maximum.reduce([lo - um, um - hi, np.abs(um - v0) - mm])
        if np.any(excess > _MOVE_TOL):
            allowed = _CLIP_FRACTION * np.where(np.isfinite(mm), mm, hi - lo)
            if not clip or np.any(excess > allowed):
                raise _StepFailure("move", f"first move {um} violates the input constraints "
                                           f"(by up to {float(np.max(excess)):.3g})")
            um = np.clip(np.clip(um, lo, hi), v0 - mm, v0 + mm)
            w = w.copy()
            w[self._iu[0]] = um
            clipped = True
        else:
            clipped = False
        return (w, np.asarray(sol["lam_x"]).ravel(), np.asarray(sol["lam_g"]).ravel(), iters,
                status, clipped)

    def plan(self, x, ref, *, u_prev=None, z=None, w: float = 0.0, iterations: int = 1) -> dict:
        """Solve the OCP from ``x`` without touching the controller's state.

        A cold start (the state repeated along the horizon), predicted with the
        vertical wind ``w`` (m/s).  For ``"rti"`` ``iterations`` Gauss-Newton
        steps are taken (each re-linearising at the previous result),
        converging to the NLP solution.

        Returns
        -------
        dict
            ``u`` (the first move, both inputs), ``X`` (6, N+1), ``U`` (2, N),
            ``status``, ``iterations``, ``cost``.
        """
        x = np.asarray(x, dtype=float).ravel()
        x_ref, u_ref, P = self._target(ref)
        up = x[4:6] if u_prev is None else np.asarray(u_prev, dtype=float)
        up = np.clip(up, self.lower, self.upper)
        v0 = up[self.inputs]
        zz = np.zeros(self.nz) if z is None else np.asarray(z, dtype=float)
        a0, pv = self._params(x, v0, zz, x_ref, u_ref, P, w)
        sol, lx, lg = self._cold_guess(a0), np.zeros(self.nw), np.zeros(self.ng)
        total = 0
        for _ in range(max(1, int(iterations)) if self.solver == "rti" else 1):
            sol, lx, lg, it, status, _ = self._solve(pv, v0, sol, lx, lg)
            total += it
        X, U = self._unpack(sol, u_ref)
        return {"u": U[:, 0].copy(), "X": X, "U": U, "status": status, "iterations": total,
                "cost": float(self._cost(sol, pv))}

    def _unpack(self, w, u_ref):
        X = np.column_stack([w[self._ia[k][:self.nx]] for k in range(self.N + 1)])
        U = np.repeat(np.asarray(u_ref, dtype=float)[:2, None], self.N, axis=1)
        U[self.inputs] = np.column_stack([w[self._iu[k]] for k in range(self.N)])
        return X, U

    # ------------------------------------------------------------------
    # the control law
    # ------------------------------------------------------------------
    def reset(self):
        """Forget the warm start, integrators, last input, wind estimate, counters and timings."""
        self.z = np.zeros(self.nz)
        self.u_last = None
        self.k = 0
        self.fallbacks = 0
        self.fallback_log = []
        self.failures = {"solver": 0, "nan": 0, "move": 0, "exception": 0, "injected": 0}
        self.clipped = 0
        self.cold_restarts = 0
        self.saturated_refs = 0
        self._warned_saturation = False
        self.solve_times = []
        self.solver_times = []
        self.iterations = []
        self.statuses = []
        self.wind_estimates = []
        self.w_hat = 0.0
        self._x_prev = None
        self.last_solution = None
        self._last_u_ref = None
        self._w = self._lam_x = self._lam_g = None
        if self._lqr is not None:
            self._lqr.reset()

    def _injected(self, t, x):
        inj = self.inject_failure_at
        if inj is None:
            return False
        if callable(inj):
            return bool(inj(self.k, t, x))
        return self.k in inj

    def _online_target(self, ref):
        """``(x_ref, u_ref, P)`` in the loop: prepared (exact) targets, else the
        reachable-set table, saturating an unreachable reference (warned once
        per run, counted per sample)."""
        key = tuple(np.round(np.asarray(ref, dtype=float), 12))
        if key in self._ref_cache:
            return self._ref_cache[key]
        if key not in self._online_cache:
            th, v0 = key
            if abs(th - self.trim.theta) < 1e-12 and abs(v0 - self.trim.v0) < 1e-12:
                x_ref, u_ref = self.cplant.equilibrium(self.trim)      # the design point
                self._online_cache[key] = (x_ref, u_ref, self.terminal_weight(x_ref, u_ref),
                                           False, key)
            elif self.table is not None:
                x_ref, u_ref, reached, sat = self.table.lookup(key)
                self._online_cache[key] = (x_ref, u_ref, self.terminal_weight(x_ref, u_ref), sat,
                                           tuple(reached))
            else:
                try:
                    self._online_cache[key] = (*self._target(key), False, key)
                except UnreachableReference:
                    if self._last_target is None:
                        raise
                    self._online_cache[key] = (*self._last_target[:3], True,
                                               self._last_target[4])
        entry = self._online_cache[key]
        if entry[3]:
            self.saturated_refs += 1
            if not self._warned_saturation:
                self._warned_saturation = True
                r = entry[4]
                warnings.warn(
                    f"{self.name}: reference theta={math.degrees(key[0]):.3f} deg, "
                    f"v0={key[1]:.4f} m/s is not reachable in steady state through the "
                    f"{self.loop!r} loop of {self.cplant.params.name!r}; saturated to the "
                    f"nearest reachable theta={math.degrees(r[0]):.3f} deg, v0={r[1]:.4f} m/s "
                    "(counted in stats()['saturated_refs'])", RuntimeWarning, stacklevel=3)
        self._last_target = entry
        return entry[:3]

    def _estimate_wind(self, x):
        """Gauss-Newton fit of the wind to the last one-step prediction error."""
        if not self.estimate_wind or self._x_prev is None:
            return
        wh = self.w_hat
        W = np.diag(self.Q)
        for _ in range(2):
            xn, g = (np.asarray(m, dtype=float).ravel()
                     for m in self._F_dw(self._x_prev, self._u_prev, wh))
            den = float(g @ (W * g))
            if not (np.all(np.isfinite(xn)) and np.isfinite(den) and den > 0):
                return
            wh = wh + float(g @ (W * (x - xn))) / den
        if math.isfinite(wh):
            self.w_hat = float(np.clip(wh, -_WIND_MAX, _WIND_MAX))

    def __call__(self, t, x, ref):
        t_start = time.perf_counter()
        x = np.asarray(x, dtype=float).ravel()
        x_ref, u_ref, P = self._online_target(ref)
        self._last_u_ref = u_ref
        self._estimate_wind(x)
        if self.u_last is None:                       # first sample: the actuators' state
            self.u_last = np.clip(x[4:6], self.lower, self.upper)
            self.u_last[self.held] = u_ref[self.held]
        v0 = self.u_last[self.inputs]
        a0, pv = self._params(x, v0, self.z, x_ref, u_ref, P, self.w_hat)
        cold = self._cold_guess(a0)
        if self._w is None or not np.all(np.isfinite(self._w)):
            w0, lx0, lg0 = cold, np.zeros(self.nw), np.zeros(self.ng)
        else:
            w0, lx0, lg0 = self._w, self._lam_x, self._lam_g
        reason, iters, t_solver = None, 0, 0.0
        try:
            if self._injected(t, x):
                raise _InjectedFailure("injected failure (test hook)")
            t1 = time.perf_counter()
            self._last_status = "not solved"
            try:
                try:
                    w, lx, lg, iters, status, clipped = self._solve(pv, v0, w0, lx0, lg0,
                                                                    clip=True)
                except _StepFailure:
                    if w0 is cold:
                        raise
                    # a failed warm start: once more from a cold start (see the module doc)
                    self.cold_restarts += 1
                    w, lx, lg, iters, status, clipped = self._solve(
                        pv, v0, cold, np.zeros(self.nw), np.zeros(self.ng), clip=True)
            finally:
                t_solver = time.perf_counter() - t1
                self.statuses.append(self._last_status)
            u = u_ref[:2].copy()
            u[self.inputs] = w[self._iu[0]]
            self.last_solution = w
            self._w, self._lam_x = self._shift(w), self._shift(lx)
            self._lam_g = self._shift_lam_g(lg)
        except Exception as exc:          # noqa: BLE001 - any failure falls back
            reason = f"{type(exc).__name__}: {exc}"
            kind = (exc.kind if isinstance(exc, _StepFailure) else
                    "injected" if isinstance(exc, _InjectedFailure) else "exception")
            self.failures[kind] += 1
        if reason is not None:
            u = self._fall_back(t, x, ref, reason, x_ref, u_ref)
        elif self.nz:
            self._integrate(x, x_ref, u)
        # the applied command always respects the box and the rate limits
        proposed = np.asarray(u, dtype=float).copy()
        proposed[self.held] = u_ref[self.held]
        u = np.clip(proposed, self.lower, self.upper)
        u = np.clip(u, self.u_last - self.max_move, self.u_last + self.max_move)
        u[self.held] = u_ref[self.held]
        if (reason is None and clipped) or np.any(np.abs(u - proposed) > _MOVE_TOL):
            self.clipped += 1
        self.u_last = u.copy()
        self._x_prev, self._u_prev = x.copy(), u.copy()
        self.wind_estimates.append(self.w_hat)
        self.iterations.append(iters)
        self.solver_times.append(t_solver)
        self.k += 1
        self.solve_times.append(time.perf_counter() - t_start)
        return u

    def _integrate(self, x, x_ref, u):
        ui = u[self.inputs]
        tol = 2 * _BOX_INSET * (self.upper - self.lower)[self.inputs]
        sat = (ui <= self.lower[self.inputs] + tol) | (ui >= self.upper[self.inputs] - tol)
        if not np.any(sat):                       # conditional integration, as the LQR
            self.z = self.z + self.dt * (x[self.outputs] - x_ref[self.outputs])

    def _fall_back(self, t, x, ref, reason, x_ref, u_ref):
        self.fallbacks += 1
        self.fallback_log.append({"k": self.k, "t": float(t), "reason": reason,
                                  "action": self.fallback})
        # the last plan is stale (the fallback moves the plant elsewhere): the next
        # sample starts cold, from the state it measures
        self._w = self._lam_x = self._lam_g = None
        if self._lqr is not None:
            if self.nz:
                self._lqr.z = self.z.copy()       # one integrator state for both laws
            # the same (possibly saturated) target: no trim solve, no UnreachableReference
            self._lqr._ref_cache[tuple(np.round(np.asarray(ref, dtype=float), 12))] = (
                x_ref, u_ref)
            u = np.asarray(self._lqr(t, x, ref), dtype=float)
            if self.nz:
                self.z = np.asarray(self._lqr.z, dtype=float).copy()
            return u
        return self.u_last.copy()

    # ------------------------------------------------------------------
    # reporting
    # ------------------------------------------------------------------
    def predicted(self):
        """The last plan as ``(X (6, N+1), U (2, N))``, or None."""
        if self.last_solution is None:
            return None
        return self._unpack(self.last_solution, self._last_u_ref)

    def stats(self) -> dict:
        """Solve-time statistics (ms) and iteration counts since ``reset()``.

        ``median_ms`` / ``p99_ms`` / ``max_ms`` are the wall time of whole
        calls; ``solver_ms`` the same for the solver call alone.  The
        fallbacks by kind: ``solver_failures`` (solver status), ``nan_steps``
        (non-finite solution), ``infeasible_moves`` (first move clearly
        outside the limits), ``exceptions``, ``injected``; ``clipped`` counts
        samples whose command was clipped into the limits, ``cold_restarts``
        samples whose warm-started solve failed and was retried from a cold
        start (a fallback only if the retry failed too), ``saturated_refs``
        samples whose reference was saturated to the nearest reachable one.
        """
        def summ(a):
            a = np.asarray(a, dtype=float) * 1e3
            if a.size == 0:
                return {"median": math.nan, "p99": math.nan, "max": math.nan, "mean": math.nan}
            return {"median": float(np.median(a)), "p99": float(np.percentile(a, 99)),
                    "max": float(np.max(a)), "mean": float(np.mean(a))}

        s = summ(self.solve_times)
        it = np.asarray(self.iterations, dtype=int)
        return {"name": self.name, "solver": self.solver, "qpsol": self.qpsol, "horizon": self.N,
                "dt": self.dt, "calls": int(it.size), "median_ms": s["median"],
                "p99_ms": s["p99"], "max_ms": s["max"], "mean_ms": s["mean"],
                "solver_ms": summ(self.solver_times),
                "iterations": {"median": float(np.median(it)) if it.size else math.nan,
                               "mean": float(np.mean(it)) if it.size else math.nan,
                               "max": int(it.max()) if it.size else 0,
                               "total": int(it.sum()) if it.size else 0},
                "fallbacks": self.fallbacks, "solver_failures": self.failures["solver"],
                "nan_steps": self.failures["nan"], "infeasible_moves": self.failures["move"],
                "exceptions": self.failures["exception"], "injected": self.failures["injected"],
                "clipped": self.clipped, "cold_restarts": self.cold_restarts,
                "saturated_refs": self.saturated_refs,
                "wind_estimate": {"last": self.w_hat,
                                  "max_abs": float(np.max(np.abs(self.wind_estimates)))
                                  if self.wind_estimates else 0.0},
                "compiled": self.compiled}

    def __repr__(self):
        return (f"MPCController(loop={self.loop!r}, solver={self.solver!r}, qpsol={self.qpsol!r}, "
                f"horizon={self.N}, dt={self.dt})")
