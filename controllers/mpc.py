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

A failed solve (solver status, exception, non-finite or constraint-violating
first move, or an injected failure) never reaches the plant: the controller
falls back (``fallback="hold"`` holds the last applied input; ``"lqr"``
applies the LQR of the same loop), counts it in ``fallbacks`` and records why
in ``fallback_log``.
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
from .reachability import LOOPS, reference_trim, target_trim

__all__ = ["MPCController", "DEFAULT_MPC_SCALES", "SOLVERS", "FAST_SOLVERS", "DEFAULT_SOLVER",
           "QP_SOLVERS", "DEFAULT_QPSOL", "stage_function", "compiled_stage_function"]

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
#: gust scenario: peak dtheta 6.4 -> 4.2 deg, open loop 5.7 deg).
MIMO_SCALES = {"theta": math.radians(0.25)}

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


# ----------------------------------------------------------------------
# the prediction model: one sample interval, built once per plant
# ----------------------------------------------------------------------
_STAGE_CACHE: dict = {}
_SOURCE_CACHE: dict = {}


def stage_function(cplant, dt: float, substeps: int = 2) -> ca.Function:
    """``F(x, u) -> x+``: ``substeps`` RK4 steps of the controlled-plant RHS over ``dt``.

    ``u = (psi_cmd, cd0_cmd)``, wind ``w = 0``; built from :func:`expr` (the
    one model) with the specimen's parameters folded in (SX).
    """
    key = (cplant.servo, cplant.drag, tuple(np.asarray(cplant.p, dtype=float)), cplant.n_nodes,
           float(dt), int(substeps))
    if key not in _STAGE_CACHE:
        x = ca.SX.sym("x", 6)
        u = ca.SX.sym("u", 2)
        pnum = ca.DM(cplant.p)

        def f(xx):
            return expr(cplant.servo, cplant.drag, xx, ca.vertcat(u, 0.0), pnum, cplant.n_nodes)

        h = dt / substeps
        xn = x
        for _ in range(int(substeps)):
            k1 = f(xn)
            k2 = f(xn + 0.5 * h * k1)
            k3 = f(xn + 0.5 * h * k2)
            k4 = f(xn + h * k3)
            xn = xn + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
        _STAGE_CACHE[key] = ca.Function("mpc_step", [x, u], [xn], ["x", "u"], ["xn"])
    return _STAGE_CACHE[key]


def _stage_jacobian(F):
    x, u = ca.SX.sym("x", 6), ca.SX.sym("u", 2)
    xn = F(x, u)
    return ca.Function("mpc_step_AB", [x, u], [ca.jacobian(xn, x), ca.jacobian(xn, u)])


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


class _InjectedFailure(RuntimeError):
    pass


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
    fallback : {"hold", "lqr"}
        On a failed solve: hold the last applied input, or apply the LQR of
        the same loop (:func:`~samara_ctrl.controllers.lqr.design_lqr`).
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
        Failed solves since ``reset()``.
    fallback_log : list of dict
        ``{"k", "t", "reason", "action"}`` per fallback.
    solve_times : list of float
        Wall time of each call (s), reference lookup included.
    """

    def __init__(self, cplant, loop: str = "mimo", *, dt: float = 0.02, horizon: int = 20,
                 solver: str = DEFAULT_SOLVER, weights: dict | None = None, trim=None,
                 rate_limits=None, substeps: int = 2, integral: bool = True,
                 qpsol: str | None = None, max_iter: int | None = None, fallback: str = "hold",
                 inject_failure_at=None, codegen: bool = True, cflags: str = "-O1",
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
        self.build_time = time.perf_counter() - t0
        self._ref_cache = {}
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
        F_sx = stage_function(self.cplant, dt, self.substeps)
        self._F = F_sx
        self._F_jac = _stage_jacobian(F_sx)
        F = compiled_stage_function(F_sx, self.cflags) if (
            self.solver != "ipopt" and self.codegen) else F_sx
        self.compiled = F is not F_sx
        Fmap = F.map(N, "serial") if self.threads == 1 else F.map(N, "thread", self.threads)

        # layout: w = [a_0 u_0 a_1 u_1 ... a_{N-1} u_{N-1} a_N]
        stride = na + nu
        self._ia = [np.arange(k * stride, k * stride + na) for k in range(N + 1)]
        self._iu = [np.arange(k * stride + na, k * stride + na + nu) for k in range(N)]
        self.nw = N * stride + na
        npar = na + nx + 2 + na * na           # a_0, x_ref, u_ref, P
        self.np_ = npar
        # FATROP wants x_{k+1} - F(x_k, u_k), HPIPM F(x_k, u_k) - x_{k+1}
        gap_sign = -1.0 if self.solver == "fatrop" else 1.0

        def transcribe(sym):
            w = sym.sym("w", self.nw)
            p = sym.sym("p", npar)
            p_a0, p_xr, p_ur = p[:na], p[na:na + nx], p[na + nx:na + nx + 2]
            p_P = ca.reshape(p[na + nx + 2:], na, na)
            Wm = ca.reshape(w[:N * stride], stride, N)           # one column per stage
            Xk, Vk, Zk, Uk = Wm[:nx, :], Wm[nx:nx + nu, :], Wm[nx + nu:na, :], Wm[na:, :]
            aN = w[N * stride:]
            nxt = ca.horzcat(Wm[:na, 1:], aN) if N > 1 else aN
            Xn, Vn, Zn = nxt[:nx, :], nxt[nx:nx + nu, :], nxt[nx + nu:, :]
            rows = [Uk[self.inputs.index(i), :] if i in self.inputs else ca.repmat(p_ur[i], 1, N)
                    for i in (0, 1)]
            gaps = [Fmap(Xk, ca.vertcat(*rows)) - Xn, Uk - Vn]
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
        opts = {"error_on_fail": False}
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
    def _params(self, x, v0, z, x_ref, u_ref, P):
        a0 = np.concatenate([x, v0, z])
        return a0, np.concatenate([a0, x_ref, u_ref[:2], P.ravel(order="F")])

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

    def _solve(self, pv, v0, w0, lam_x0, lam_g0):
        """One solver call; returns ``(w, lam_x, lam_g, iterations, status)`` or raises."""
        sol = self._nlpsol(x0=w0, p=pv, lbx=self._lbw, ubx=self._ubw, lbg=self._lbg,
                           ubg=self._ubg, lam_x0=lam_x0, lam_g0=lam_g0)
        st = self._nlpsol.stats()
        status = str(st.get("return_status", ""))
        iters = int(st.get("iter_count", -1))
        self._last_status = status
        w = np.asarray(sol["x"]).ravel()
        if status not in _OK_STATUS[self.solver]:
            raise RuntimeError(f"solver status {status!r} after {iters} iterations")
        if not np.all(np.isfinite(w)):
            raise RuntimeError("non-finite solution")
        um = w[self._iu[0]]
        lo, hi = self.lower[self.inputs], self.upper[self.inputs]
        if (np.any(um < lo - _MOVE_TOL) or np.any(um > hi + _MOVE_TOL)
                or np.any(np.abs(um - v0) > self.max_move[self.inputs] + _MOVE_TOL)):
            raise RuntimeError(f"first move {um} violates the input constraints")
        return (w, np.asarray(sol["lam_x"]).ravel(), np.asarray(sol["lam_g"]).ravel(), iters,
                status)

    def plan(self, x, ref, *, u_prev=None, z=None, iterations: int = 1) -> dict:
        """Solve the OCP from ``x`` without touching the controller's state.

        A cold start (the state repeated along the horizon).  For ``"rti"``
        ``iterations`` Gauss-Newton steps are taken (each re-linearising at
        the previous result), converging to the NLP solution.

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
        a0, pv = self._params(x, v0, zz, x_ref, u_ref, P)
        w, lx, lg = self._cold_guess(a0), np.zeros(self.nw), np.zeros(self.ng)
        total = 0
        for _ in range(max(1, int(iterations)) if self.solver == "rti" else 1):
            w, lx, lg, it, status = self._solve(pv, v0, w, lx, lg)
            total += it
        X, U = self._unpack(w, u_ref)
        return {"u": U[:, 0].copy(), "X": X, "U": U, "status": status, "iterations": total,
                "cost": float(self._cost(w, pv))}

    def _unpack(self, w, u_ref):
        X = np.column_stack([w[self._ia[k][:self.nx]] for k in range(self.N + 1)])
        U = np.repeat(np.asarray(u_ref, dtype=float)[:2, None], self.N, axis=1)
        U[self.inputs] = np.column_stack([w[self._iu[k]] for k in range(self.N)])
        return X, U

    # ------------------------------------------------------------------
    # the control law
    # ------------------------------------------------------------------
    def reset(self):
        """Forget the warm start, integrators, last input, counters and timings."""
        self.z = np.zeros(self.nz)
        self.u_last = None
        self.k = 0
        self.fallbacks = 0
        self.fallback_log = []
        self.solve_times = []
        self.solver_times = []
        self.iterations = []
        self.statuses = []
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

    def __call__(self, t, x, ref):
        t_start = time.perf_counter()
        x = np.asarray(x, dtype=float).ravel()
        x_ref, u_ref, P = self._target(ref)
        self._last_u_ref = u_ref
        if self.u_last is None:                       # first sample: the actuators' state
            self.u_last = np.clip(x[4:6], self.lower, self.upper)
            self.u_last[self.held] = u_ref[self.held]
        v0 = self.u_last[self.inputs]
        a0, pv = self._params(x, v0, self.z, x_ref, u_ref, P)
        if self._w is None or not np.all(np.isfinite(self._w)):
            w0, lx0, lg0 = self._cold_guess(a0), np.zeros(self.nw), np.zeros(self.ng)
        else:
            w0, lx0, lg0 = self._w, self._lam_x, self._lam_g
        reason, iters, t_solver = None, 0, 0.0
        try:
            if self._injected(t, x):
                raise _InjectedFailure("injected failure (test hook)")
            t1 = time.perf_counter()
            self._last_status = "not solved"
            try:
                w, lx, lg, iters, status = self._solve(pv, v0, w0, lx0, lg0)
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
        if reason is not None:
            u = self._fall_back(t, x, ref, reason)
        elif self.nz:
            self._integrate(x, x_ref, u)
        # the applied command always respects the box and the rate limits
        u = np.clip(u, self.lower, self.upper)
        u = np.clip(u, self.u_last - self.max_move, self.u_last + self.max_move)
        u[self.held] = u_ref[self.held]
        self.u_last = u.copy()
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

    def _fall_back(self, t, x, ref, reason):
        self.fallbacks += 1
        self.fallback_log.append({"k": self.k, "t": float(t), "reason": reason,
                                  "action": self.fallback})
        if self._w is not None:                   # keep the last good plan, shifted once more
            self._w = self._shift(self._w)
            self._lam_x, self._lam_g = np.zeros(self.nw), np.zeros(self.ng)
        if self._lqr is not None:
            if self.nz:
                self._lqr.z = self.z.copy()       # one integrator state for both laws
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
        calls; ``solver_ms`` the same for the solver call alone.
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
                "fallbacks": self.fallbacks, "compiled": self.compiled}

    def __repr__(self):
        return (f"MPCController(loop={self.loop!r}, solver={self.solver!r}, qpsol={self.qpsol!r}, "
                f"horizon={self.N}, dt={self.dt})")
