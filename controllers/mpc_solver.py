"""The MPC solver: a problem description and settings turned into one CasADi solver.

:class:`MPCSolver` is what :func:`samara_ctrl.controllers.ocp.build_solver`
returns, and what the controller runtime (:class:`~.mpc.MPCController`)
calls once per sample.  It holds the transcription, built once:

* **multiple shooting** over ``N = horizon`` intervals of the prediction
  model (:func:`~.prediction.stage_function`, compiled for the fast
  solvers).  The decision variables are the states ``X`` (6 x N+1) and the
  moving inputs ``U`` (``nu`` x N: 2 for ``"mimo"``, 1 for the single loops,
  whose other input is held at its target value ``u_ref`` as in the LQR
  loops).  Two lifted states per stage make every constraint stage-local -
  the form the structure-exploiting solvers (HPIPM, FATROP) need: ``V_k =
  U_{k-1}`` (``V_0`` = the last applied input) turns the rate constraint
  into ``|U_k - V_k| <= rate dt``, and ``Z_k`` is the integrated tracking
  error (integral action; off with ``integral=False``);
* **constraints** - initial state = the measurement (with ``V_0``, ``Z_0``),
  dynamics continuity, the actuator box, the rate limits and ``|theta| <=
  theta_max`` on ``X_1..X_N``;
* **cost** - Bryson-weighted deviations of the states from ``x_ref``, of the
  inputs from ``u_ref``, of the input increments and of the integrated
  error, plus the terminal cost ``e_N' P e_N`` with ``P`` the discrete
  Riccati solution of the same lifted problem (:meth:`MPCSolver.terminal_weight`);
* **parameters** ``(a_0, x_ref, u_ref, P, w)`` - lifted initial state,
  target, terminal weight and the vertical-wind estimate.

:meth:`MPCSolver.solve` makes one solver call and raises :class:`StepFailure`
for a result that must not reach the plant.
"""

from __future__ import annotations

import warnings
from typing import NamedTuple

import casadi as ca
import numpy as np
from scipy.linalg import solve_discrete_are

from samara_ctrl.errors import SolverError

from .actuators import CL_STATES
from .loops import INPUT_NAMES, OUTPUT_NAMES, box_limits, channels, rate_limits
from .transcription import ShootingLayout
from . import codegen, riccati
from .ocp import CODEGEN_QP_SOLVERS, DEFAULT_QPSOL
from .prediction import compiled_stage_function, stage_function, stage_jacobian, wind_sensitivity
from .rti import (BufferedCall, build_rti_step, call_step, compile_rti_step,
                  stage_linearisation, wind_fit_function)

__all__ = ["MPCSolver", "StepFailure", "StepSolution"]

#: Relative inset of the MPC's input box: the actuator model saturates its
#: command with fmin/fmax, whose derivative at the kink is 1/2, so an active
#: bound exactly on the limit would hand the solver a wrong Jacobian.
BOX_INSET = 1e-6
# solver statuses that count as a usable solution
_OK_STATUS = {
    "ipopt": {"Solve_Succeeded", "Solved_To_Acceptable_Level"},
    "sqp": {"Solve_Succeeded", "Search_Direction_Becomes_Too_Small"},
    "rti": {"Solve_Succeeded", "Maximum_Iterations_Exceeded"},
    "fatrop": {"0"},
    "rti-compiled": {"Solve_Succeeded"},
}
MOVE_TOL = 1e-6
#: HPIPM's residual tolerances in the compiled RTI step: at ``1e-8`` (``"rti"``)
#: HPIPM stalls at its iteration limit on hard steps (its complementarity
#: residual stops at 1e-8; a status ``"rti"`` ignores, a failed call in
#: generated code); at ``1e-7`` it converges (median 4-7 iterations in the
#: scenarios, 12 from a cold start) to the same first move (1e-14..5e-10 apart).
RTI_QP_TOL = 1e-7
_HPIPM_RES = ("res_g_max", "res_b_max", "res_d_max", "res_m_max")
#: A first move outside the limits by at most this fraction of the per-sample
#: move (or of the box width without a rate limit) is a QP tolerance: clipped
#: and counted; beyond it the step has failed (fallback).
CLIP_FRACTION = 0.05


class StepFailure(SolverError):
    """A solve whose result must not reach the plant.

    Parameters
    ----------
    kind : {"nan", "solver", "move"}
        Counted by kind: a non-finite solution, a solver status that is not
        a usable solution, a first move clearly outside the limits.
    message : str
        What happened.
    """

    def __init__(self, kind, message):
        super().__init__(message)
        self.kind = kind


class StepSolution(NamedTuple):
    """One solver call's result (:meth:`MPCSolver.solve`)."""

    w: np.ndarray
    lam_x: np.ndarray
    lam_g: np.ndarray
    iterations: int
    status: str
    clipped: bool


class MPCSolver:
    """The transcribed optimal-control problem and its CasADi solver (built once).

    Build it with :func:`samara_ctrl.controllers.ocp.build_solver`.

    Parameters
    ----------
    problem : MPCProblem
        The description, with its ``trim`` resolved.
    settings : SolverSettings
        Which solver, and how.

    Attributes
    ----------
    nlpsol : casadi.Function
        The NLP solver.
    Q, R, S, Qz : ndarray
        Weights of the states, inputs, input increments, integrated errors.
    nx, nu, nz, na, nw, ng : int
        Sizes: states, moving inputs, integrators, lifted stage state,
        decision variables, constraints.
    compiled : bool
        Whether the prediction model runs as compiled code.
    """

    def __init__(self, problem, settings):
        self.problem, self.settings = problem, settings
        cplant = problem.cplant
        self.solver = settings.solver
        self.N, self.dt = int(problem.horizon), float(problem.dt)
        self.outputs, self.inputs = channels(problem.loop)
        self.held = [i for i in (0, 1) if i not in self.inputs]
        self.lower, self.upper = box_limits(cplant)
        self.rate_limits = (rate_limits(cplant) if problem.rate_limits is None
                            else np.array(problem.rate_limits, dtype=float))
        self.max_move = self.rate_limits * self.dt          # per sample (inf allowed)
        self.last_status, self.last_qp_path = "not solved", None
        self._build()

    # ------------------------------------------------------------------
    # transcription (once)
    # ------------------------------------------------------------------
    def _weights(self):
        sc = self.problem.scales
        q = np.array([sc[s] for s in CL_STATES], dtype=float)
        for i in (0, 3):                       # untracked outputs: lighter, like the LQR
            if i not in self.outputs:
                q[i] *= 10.0
        Q = np.diag(1.0 / q**2)
        R = np.diag([1.0 / sc[INPUT_NAMES[i]] ** 2 for i in self.inputs])
        S = np.diag([1.0 / sc["d" + INPUT_NAMES[i]] ** 2 for i in self.inputs])
        Qz = (np.diag([1.0 / sc[f"int_{OUTPUT_NAMES[i]}"] ** 2 for i in self.outputs])
              if self.problem.integral else np.zeros((0, 0)))
        return Q, R, S, Qz

    def _build(self):
        st, pb = self.settings, self.problem
        N = self.N
        # lifted stage state a = [x, v (= u_prev), z]; w = [a_0 u_0 ... a_{N-1} u_{N-1} a_N]
        lay = self.layout = ShootingLayout(N, 6, self.inputs, self.outputs, pb.integral, self.dt)
        nx, nu, nz, na = lay.nx, lay.nu, lay.nz, lay.na
        self.nx, self.nu, self.nz, self.na, self.nw = nx, nu, nz, na, lay.nw
        weights = self._wts = self._weights()
        self.Q, self.R, self.S, self.Qz = weights

        # one interval of the prediction (RK4 substeps of the one model, wind a parameter)
        F_sx = stage_function(pb.cplant, self.dt, pb.substeps, wind=True)
        self.F = F_sx
        self.F_jac = stage_jacobian(F_sx)
        self.F_dw = wind_sensitivity(F_sx)
        fast = self.solver not in ("ipopt", "rti-compiled") and st.codegen
        F = compiled_stage_function(F_sx, st.cflags) if fast else F_sx
        self.compiled = F is not F_sx
        threads = 1 if self.solver == "rti-compiled" else max(1, int(st.threads))
        Fmap = F.map(N, "serial") if threads == 1 else F.map(N, "thread", threads)

        # FATROP wants x_{k+1} - F(x_k, u_k), HPIPM F(x_k, u_k) - x_{k+1}
        gap_sign = -1.0 if self.solver == "fatrop" else 1.0
        nlp, eq = self._transcribe(Fmap, gap_sign)
        self.cost = ca.Function("mpc_cost", [nlp["x"], nlp["p"]], [nlp["f"]])
        self._step = self._step_sym = self._wind_fit = None
        if self.solver == "rti-compiled":
            self.nlpsol = None
            self._step_sym = self._build_step(Fmap)
            self._step = self._step_sym
            if st.codegen:
                self._step = compile_rti_step(self._step_sym, st.qp_solver, st.cflags)
                self.compiled = self._step is not self._step_sym
                fit = wind_fit_function(self.F_dw, np.diag(self.Q))
                self._wind_fit = BufferedCall(codegen.compile_source(
                    fit.name(), codegen.generate_source([fit], fit.name()), fit, st.cflags,
                    what="wind estimate"))
            self._step = BufferedCall(self._step)
        else:
            self.nlpsol = self._nlpsol(nlp, eq, Fmap, gap_sign)

    def _transcribe(self, Fmap, gap_sign):
        """The NLP ``{"x", "p", "f", "g"}`` (MX) and which rows of ``g`` are equalities;
        sets the bounds and the layout's constraint rows."""
        pb, lay, N = self.problem, self.layout, self.N
        nx, nu, na = lay.nx, lay.nu, lay.na
        has_rate = bool(np.any(np.isfinite(self.max_move[self.inputs])))
        mm = self.max_move[self.inputs]
        w, p, G, dV, J, init = lay.transcribe(ca.MX, Fmap, gap_sign, self._wts)
        # stage-wise constraint order (as HPIPM / FATROP need): gap_k, [init], [rate_k]
        g, lbg, ubg, eq = [], [], [], []
        lay.ig_gap, lay.ig_rate = [], []
        row = 0
        for k in range(N):
            g.append(G[:, k])
            lay.ig_gap.append(np.arange(row, row + na))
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
                lay.ig_rate.append(np.arange(row, row + nu))
                row += nu
                lbg += list(-mm)
                ubg += list(mm)
                eq += [False] * nu
        g = ca.vertcat(*g)
        self.ng = g.numel()
        self._lbg, self._ubg = np.array(lbg), np.array(ubg)
        self._ineq, self._has_rate = np.flatnonzero(~np.array(eq)), has_rate  # inequality rows

        # variable bounds: input box on U and V, |theta| <= theta_max on X_1..X_N
        lbw, ubw = np.full(self.nw, -np.inf), np.full(self.nw, np.inf)
        inset = BOX_INSET * (self.upper - self.lower)
        lo_m, hi_m = (self.lower + inset)[self.inputs], (self.upper - inset)[self.inputs]
        for k in range(N + 1):
            ia = lay._ia[k]
            if k > 0:
                lbw[ia[0]], ubw[ia[0]] = -pb.theta_max, pb.theta_max
            lbw[ia[nx:nx + nu]] = self.lower[self.inputs]
            ubw[ia[nx:nx + nu]] = self.upper[self.inputs]
            if k < N:
                lbw[lay._iu[k]], ubw[lay._iu[k]] = lo_m, hi_m
        self._lbw, self._ubw = lbw, ubw
        return {"x": w, "p": p, "f": J, "g": g}, eq

    def _gn_hessian(self, Fmap, gap_sign):
        """``(w, p) -> H``: the Gauss-Newton Hessian (the cost's; constant in w)."""
        ws, ps, _, _, Js, _ = self.layout.transcribe(ca.SX, Fmap, gap_sign, self._wts)
        return ca.Function("mpc_cost_hess", [ws, ps], [ca.hessian(Js, ws)[0]])

    def _build_step(self, Fmap):
        qpsol = self.settings.qp_solver if self.settings.qp_solver in CODEGEN_QP_SOLVERS \
            else DEFAULT_QPSOL
        opts = self._qp_options(qpsol)
        if qpsol == "hpipm":         # a generated HPIPM fails the call unless it converged
            opts["hpipm"].update({k: RTI_QP_TOL for k in _HPIPM_RES})
        if self.solver == "rti-compiled":
            opts.update(self.settings.solver_options or {})
        use_riccati = bool(opts.pop("riccati", True))
        lin = stage_linearisation(lambda fm: self._transcribe(fm, 1.0)[0], self.F, self.N)
        return build_rti_step(lin, self._gn_hessian(Fmap, 1.0),
                              (self._lbw, self._ubw, self._lbg, self._ubg), self.layout,
                              qpsol, opts, use_riccati=use_riccati)

    def fit_wind(self, x_prev, u_prev, w_hat, x):
        """Two Gauss-Newton steps fitting the wind to the last one-step prediction error.

        Parameters
        ----------
        x_prev, u_prev : ndarray
            The last sample's state and applied command.
        w_hat : float
            The current estimate (m/s), the first iterate.
        x : ndarray
            The state measured now.

        Returns
        -------
        float or None
            The new estimate, None when a step met non-finite numbers or a
            zero sensitivity (keep the old one).
        """
        if self._wind_fit is not None:
            wh, ok = self._wind_fit(x_prev, u_prev, w_hat, x)
            return float(wh[0]) if ok[0] else None
        wh = w_hat
        W = np.diag(self.Q)
        for _ in range(2):
            xn, g = (np.asarray(m, dtype=float).ravel() for m in self.F_dw(x_prev, u_prev, wh))
            den = float(g @ (W * g))
            if not (np.all(np.isfinite(xn)) and np.isfinite(den) and den > 0):
                return None
            wh = wh + float(g @ (W * (x - xn))) / den
        return wh

    def step_function(self) -> ca.Function:
        """The RTI step as one code-generatable CasADi function (built on first call).

        Linearisation at the warm start, the QP (HPIPM, or qrqp if that is
        the settings' QP solver) and the shift, for any solver setting of
        this problem (``"rti-compiled"`` runs its compiled form).  No
        compiled externals inside: export it with
        :func:`~samara_ctrl.controllers.rti.generate_step_source` (not
        ``.generate()``: see there) and build with
        :func:`~samara_ctrl.controllers.rti.hpipm_flags`.  Signature (module
        doc of :mod:`samara_ctrl.controllers.rti`)::

            rti_step(a0[na], x_ref[6], u_ref[2], P[na x na], wind[1],
                     w0[nw], lam_x0[nw], lam_g0[ng])
                -> (u0[nu], w_next[nw], lam_x_next[nw], lam_g_next[ng], status[1],
                    w[nw], lam_x[nw], lam_g[ng])

        Returns
        -------
        casadi.Function
        """
        if self._step_sym is None:
            self._step_sym = self._build_step(self.F.map(self.N, "serial"))
        return self._step_sym

    def _nlpsol(self, nlp, eq, Fmap, gap_sign):
        st = self.settings
        max_iter, extra = st.iteration_limit, dict(st.solver_options or {})
        # the solvers print nothing: failures and NaN evaluations become counted statistics
        # (calc_lam_p would re-evaluate the gradient at a failed iterate and warn)
        opts = {"error_on_fail": False, "show_eval_warnings": False, "calc_lam_p": False}
        if not self.compiled:
            opts["expand"] = True                 # evaluate as SX (the model is SX)
        if self.solver == "ipopt":
            opts.update({"print_time": False,
                         "ipopt": {"print_level": 0, "sb": "yes", "max_iter": max_iter,
                                   "tol": 1e-8, "acceptable_tol": 1e-6,
                                   "warm_start_init_point": "yes", "warm_start_bound_push": 1e-6,
                                   "warm_start_mult_bound_push": 1e-6, "mu_init": 1e-3,
                                   **extra}})
            return ca.nlpsol("mpc_ipopt", "ipopt", nlp, opts)
        if self.solver == "fatrop":
            if not self.compiled:
                warnings.warn("fatrop without codegen uses the exact Hessian (slow)",
                              RuntimeWarning, stacklevel=5)
            opts.update({"print_time": False, "structure_detection": "auto", "equality": eq,
                         "fatrop": {"print_level": 0, "max_iter": max_iter, "tol": 1e-6,
                                    "mu_init": 1e-2, "bound_push": 1e-8, "bound_frac": 1e-8,
                                    **extra}})
            return ca.nlpsol("mpc_fatrop", "fatrop", nlp, opts)
        # rti / sqp: Gauss-Newton Hessian = the cost's Hessian (constant in w, depends on P)
        w, p = nlp["x"], nlp["p"]
        Hc = self._gn_hessian(Fmap, gap_sign)
        lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", self.ng)
        hess = ca.Function("nlp_hess_l", [w, p, lam_f, lam_g], [lam_f * Hc(w, p)],
                           ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"])
        opts.update({"print_time": False, "print_header": False, "print_iteration": False,
                     "print_status": False, "qpsol": st.qp_solver,
                     "qpsol_options": self._qp_options(),
                     "hess_lag": hess, "max_iter": max_iter, "tol_pr": 1e-8, "tol_du": 1e-6})
        if self.solver == "rti":
            opts.update({"max_iter_ls": 0, "min_iter": 1})
        opts.update(extra)
        return ca.nlpsol(f"mpc_{self.solver}", "sqpmethod", nlp, opts)

    def _qp_options(self, qpsol=None):
        N, na, nu = self.N, self.na, self.nu
        qpsol = qpsol or self.settings.qp_solver
        if qpsol == "qrqp":
            return {"print_iter": False, "print_header": False, "print_info": False,
                    "error_on_fail": False, "max_iter": 200}
        if qpsol == "osqp":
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
    # terminal cost
    # ------------------------------------------------------------------
    def lifted_linearisation(self, x_ref, u_ref) -> tuple:
        """Discrete lifted model ``(A, B)`` about a target (through the RK4 map).

        Parameters
        ----------
        x_ref : array_like
            Target state (6).
        u_ref : array_like
            Target input (its first two entries are the commands).

        Returns
        -------
        (ndarray, ndarray)
        """
        nx, nu, nz, na, dt = self.nx, self.nu, self.nz, self.na, self.dt
        Ad, Bd = (np.asarray(m) for m in self.F_jac(x_ref, np.asarray(u_ref)[:2]))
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
        """Riccati solution ``P`` of the lifted LQ problem about a target.

        Parameters
        ----------
        x_ref : array_like
            Target state (6).
        u_ref : array_like
            Target input.

        Returns
        -------
        ndarray
            ``(na, na)``, symmetric.
        """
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
    # one call
    # ------------------------------------------------------------------
    def solve(self, pv, v0, w0, lam_x0, lam_g0, *, clip: bool = False) -> StepSolution:
        """One solver call.

        Parameters
        ----------
        pv : ndarray
            Parameter vector (:meth:`parameters`).
        v0 : ndarray
            Last applied command of the moving inputs (for the rate check).
        w0, lam_x0, lam_g0 : ndarray
            Initial guess: primal, bound and constraint multipliers.
        clip : bool, optional
            Clip a first move outside the limits by at most
            :data:`CLIP_FRACTION` of the allowed move into them.

        Returns
        -------
        StepSolution

        Raises
        ------
        StepFailure
            Kind ``"nan"``, ``"solver"`` or ``"move"``.
        """
        if self._step is not None:
            w, lam_x, lam_g, iters, status = self._rti_step(pv, w0, lam_x0, lam_g0)
        else:
            sol = self.nlpsol(x0=w0, p=pv, lbx=self._lbw, ubx=self._ubw, lbg=self._lbg,
                              ubg=self._ubg, lam_x0=lam_x0, lam_g0=lam_g0)
            st = self.nlpsol.stats()
            status = str(st.get("return_status", ""))
            iters = int(st.get("iter_count", -1))
            self.last_status = status
            w = np.asarray(sol["x"]).ravel()
            lam_x, lam_g = np.asarray(sol["lam_x"]).ravel(), np.asarray(sol["lam_g"]).ravel()
            if not np.all(np.isfinite(w)):
                raise StepFailure("nan", f"non-finite solution (solver status {status!r})")
            if status not in _OK_STATUS[self.solver]:
                raise StepFailure("solver", f"solver status {status!r} after {iters} iterations")
        um = w[self.layout._iu[0]]
        lo, hi = self.lower[self.inputs], self.upper[self.inputs]
        mm = self.max_move[self.inputs]
        excess = np.maximum.reduce([lo - um, um - hi, np.abs(um - v0) - mm])
        if np.any(excess > MOVE_TOL):
            allowed = CLIP_FRACTION * np.where(np.isfinite(mm), mm, hi - lo)
            if not clip or np.any(excess > allowed):
                raise StepFailure("move", f"first move {um} violates the input constraints "
                                          f"(by up to {float(np.max(excess)):.3g})")
            um = np.clip(np.clip(um, lo, hi), v0 - mm, v0 + mm)
            w = w.copy()
            w[self.layout._iu[0]] = um
            clipped = True
        else:
            clipped = False
        return StepSolution(w, lam_x, lam_g, iters, status, clipped)

    def _rti_step(self, pv, w0, lam_x0, lam_g0):
        """One call of the compiled RTI step; its failure raises :class:`StepFailure`."""
        w, lam_x, lam_g, flag, status = call_step(self._step, pv, self.na, self.nx, w0, lam_x0,
                                                  lam_g0)
        self.last_status = status
        self.last_qp_path = riccati.branch_taken(flag, lam_x, lam_g[self._ineq])
        if flag not in (0, 2):
            raise StepFailure("solver", f"RTI step status {status!r} (flag {flag})")
        if flag == 2 or not np.all(np.isfinite(w)):
            raise StepFailure("nan", f"non-finite RTI step (status {status!r})")
        return w, lam_x, lam_g, 1, status

    def __repr__(self):
        qp = self.settings.qp_solver
        return (f"MPCSolver(loop={self.problem.loop!r}, solver={self.solver!r}"
                + (f", qpsol={qp!r}" if qp else "") + f", horizon={self.N}, dt={self.dt}, "
                f"compiled={self.compiled})")

