"""Nonlinear model-predictive control of the controlled samara plant: the runtime.

Three objects, as in acados' Python interface and do-mpc:

* :class:`~samara_ctrl.controllers.ocp.MPCProblem` - the description (plant,
  loop, sample time, horizon, weights, constraints, prediction substeps,
  wind model);
* :class:`~samara_ctrl.controllers.ocp.SolverSettings` - the solver, its QP
  solver, iterations, fallback, cold retry, code generation;
* :func:`~samara_ctrl.controllers.ocp.build_solver` - the transcription and
  the CasADi solver built from them, once
  (:class:`~samara_ctrl.controllers.mpc_solver.MPCSolver`).

:class:`MPCController` is the small runtime called in the loop: ``u =
ctrl(t, x, ref)``, ``reset()``, the fallback, ``stats()`` and ``plan()``.
Its keyword options are the fields of the two dataclasses, so
``MPCController(cp, "mimo", dt=0.02, solver="ipopt", fallback="hold")`` is
``MPCController(problem=MPCProblem(cp, "mimo", dt=0.02),
settings=SolverSettings(solver="ipopt", fallback="hold"))``.

Without active constraints the MPC is the infinite-horizon LQR of the
lifted model (its terminal cost is that problem's Riccati solution); with
zero increment weight it is the LQR of
:func:`~samara_ctrl.controllers.lqr.design_lqr` (same Q, R, integrators).

Robustness under sustained disturbances (issue #15):

* the wind model (``estimate_wind``, on by default): the prediction carries
  the vertical wind as a parameter, estimated each sample by a Gauss-Newton
  fit of ``w`` through the stage map to the last one-step prediction error.
  In ``"mimo"`` it goes with the looser v0 scale of
  :data:`~samara_ctrl.controllers.loops.MIMO_SCALES`;
* a warm start that fails is retried once, in the same sample, from a cold
  start (``cold_retry``, counted in ``cold_restarts``).  Measured on the
  -3 m/s step in ``"mimo"``: the shifted guess lies far from the new
  trajectory, the Gauss-Newton QP about it is degenerate (NaN from HPIPM),
  and without the retry 96 of 100 samples went to the LQR.  A fallback
  drops the stale plan, so the next sample starts cold;
* a failed solve (solver status, exception, non-finite solution, a first
  move clearly outside the limits) never reaches the plant: the controller
  falls back (``fallback="lqr"``, the LQR of the same loop, or ``"hold"``),
  counts it by kind and records why in ``fallback_log``.  The solvers print
  nothing;
* the applied command is always inside the box and the rate limits (a first
  move slightly outside by QP tolerance, and every fallback command, are
  clipped and counted in ``clipped``);
* a reference met in the loop that was not prepared comes from the
  reachable-set table (:class:`~samara_ctrl.controllers.reachability.ReachableTable`),
  with no trim solve per sample; an unreachable one saturates to the nearest
  reachable reference, with one warning and a count (``saturated_refs``).
  :meth:`MPCController.target` and :meth:`~MPCController.prepare` solve
  exactly and raise :class:`~samara_ctrl.controllers.reachability.UnreachableReference`;
* an actuator box that excludes the trim input is refused at construction
  (:class:`~samara_ctrl.controllers.loops.ActuatorRangeError`).
"""

from __future__ import annotations

import dataclasses
import math
import time
import warnings

import numpy as np

from samara_ctrl.errors import InputTypeError

from .loops import (DEFAULT_MPC_SCALES, MIMO_SCALES, ActuatorRangeError,  # noqa: F401
                    check_actuator_range)
from .mpc_solver import BOX_INSET, MOVE_TOL, StepFailure
from .ocp import (DEFAULT_QPSOL, DEFAULT_SOLVER, QP_SOLVERS, SOLVERS, MPCProblem,  # noqa: F401
                  SolverSettings, build_solver, resolve_trim, split_options)
from .prediction import compiled_stage_function, stage_function  # noqa: F401
from .reachability import ReachableTable, ReferenceTargets, _Targeting

__all__ = ["MPCController", "MPCProblem", "SolverSettings", "build_solver",
           "DEFAULT_MPC_SCALES", "MIMO_SCALES", "SOLVERS", "DEFAULT_SOLVER", "QP_SOLVERS",
           "DEFAULT_QPSOL", "stage_function", "compiled_stage_function", "ActuatorRangeError",
           "check_actuator_range", "ReachableTable"]

#: Bound on the wind estimate (m/s).
_WIND_MAX = 10.0


#: read-only attributes of the controller, by their familiar names: ``name: (owner, attr)``
_DELEGATED = {
    **{k: ("problem", k) for k in ("cplant", "loop", "dt", "trim", "substeps", "integral",
                                    "estimate_wind", "scales")},
    "N": ("problem", "horizon"),
    **{k: ("settings", k) for k in ("solver", "fallback", "codegen", "cflags", "threads",
                                     "solver_options")},
    "qpsol": ("settings", "qp_solver"), "max_iter": ("settings", "iteration_limit"),
    **{k: ("ocp_solver", k) for k in ("outputs", "inputs", "held", "lower", "upper",
                                       "rate_limits", "max_move", "compiled", "Q", "R", "S",
                                       "Qz", "nx", "nu", "nz", "na", "nw", "ng",
                                       "lifted_linearisation", "terminal_weight")},
}


def _delegate(owner: str, attr: str) -> property:
    return property(lambda self: getattr(getattr(self, owner), attr),
                    doc=f"``{owner}.{attr}`` (read-only).")


class MPCController(_Targeting):
    """Nonlinear MPC for one loop of the controlled plant: the runtime.

    Same protocol as :class:`~samara_ctrl.controllers.lqr.LQRController`:
    ``u = ctrl(t, x, ref)`` with ``x`` the 6-state and ``ref = (theta_ref,
    v0_ref)``; ``reset()``; ``name``; ``fallbacks``; ``target(ref)``.

    Parameters
    ----------
    cplant : ControlledPlant, optional
        The plant (required unless ``problem`` gives it).
    loop : {"pitch", "heave", "heave-psi", "mimo"}, optional
        Which inputs move and which outputs are tracked (default ``"mimo"``,
        or the problem's).
    problem : MPCProblem, optional
        The description; built from ``cplant``, ``loop`` and the problem
        fields among ``overrides`` if not given.
    settings : SolverSettings, optional
        The solver settings; built from the settings fields among
        ``overrides`` if not given.
    name : str, optional
        Label (default ``"mpc-<solver>[<qpsol>]-<loop>"``).
    **overrides
        Fields of :class:`~samara_ctrl.controllers.ocp.MPCProblem` (``dt``,
        ``horizon``, ``weights``, ``trim``, ``rate_limits``, ``substeps``,
        ``integral``, ``estimate_wind``, ``theta_max``) and of
        :class:`~samara_ctrl.controllers.ocp.SolverSettings` (``solver``,
        ``qpsol``, ``max_iter``, ``fallback``, ``cold_retry``, ``codegen``,
        ``cflags``, ``threads``, ``solver_options``), applied on top of
        ``problem`` / ``settings``.

    Attributes
    ----------
    problem : MPCProblem
        The description (its ``trim`` resolved).
    settings : SolverSettings
        The solver settings.
    ocp_solver : MPCSolver
        The built solver (transcription and CasADi NLP solver).
    fallbacks : int
        Failed solves since ``reset()`` (see :meth:`stats` for the kinds).
    fallback_log : list of dict
        ``{"k", "t", "reason", "action"}`` per fallback.
    solve_times : list of float
        Wall time of each call (s), reference lookup included.

    Raises
    ------
    InputTypeError
        For an unknown keyword option (the message lists the valid ones).
    InputError
        For a bad option value.
    ActuatorRangeError
        If the actuator box excludes the trim input.
    """

    def __init__(self, cplant=None, loop: str | None = None, *, problem: MPCProblem | None = None,
                 settings: SolverSettings | None = None, name: str | None = None, **overrides):
        pkw, skw = split_options(overrides)
        if problem is None:
            if cplant is None:
                raise InputTypeError("MPCController needs a controlled plant (cplant) or a "
                                     "problem (MPCProblem)")
            problem = MPCProblem(cplant, "mimo" if loop is None else loop, **pkw)
        else:
            if not isinstance(problem, MPCProblem):
                raise InputTypeError(f"MPCController: 'problem' must be an MPCProblem, "
                                     f"got {problem!r}")
            pkw.update({k: v for k, v in (("cplant", cplant), ("loop", loop)) if v is not None})
            problem = dataclasses.replace(problem, **pkw) if pkw else problem
        if settings is None:
            settings = SolverSettings(**skw)
        elif not isinstance(settings, SolverSettings):
            raise InputTypeError(f"MPCController: 'settings' must be SolverSettings, "
                                 f"got {settings!r}")
        elif skw:
            settings = dataclasses.replace(settings, **skw)
        problem = resolve_trim(problem)          # the design point, checked against the box
        self.problem, self.settings = problem, settings
        qp = settings.qp_solver
        self.name = name or (f"mpc-{settings.solver}" + (f"[{qp}]" if qp else "")
                             + f"-{problem.loop}")

        self._lqr = None
        if settings.fallback == "lqr":
            from .lqr import design_lqr
            self._lqr = design_lqr(problem.cplant, problem.loop, dt=problem.dt, trim=problem.trim)

        t0 = time.perf_counter()
        self.ocp_solver = build_solver(problem, settings)
        try:
            sc = (problem.scales["theta"], problem.scales["v0"])
            self.table = ReachableTable(problem.cplant, problem.loop, problem.trim, scales=sc)
        except Exception as exc:            # noqa: BLE001 - then the exact solve per new reference
            warnings.warn(f"no reachable-set table for {problem.cplant.params.name!r} ({exc}); "
                          "new references in the loop are solved exactly", RuntimeWarning,
                          stacklevel=2)
            self.table = None
        self.targets = ReferenceTargets(problem.cplant, problem.loop, problem.trim, self.table,
                                        self.ocp_solver.terminal_weight)
        self.build_time = time.perf_counter() - t0
        self.reset()

    # ------------------------------------------------------------------
    # references and terminal cost
    # ------------------------------------------------------------------
    def prepare(self, reference, t_end: float) -> list:
        """Compute the targets of ``reference(t)`` at every sample of ``[0, t_end)``.

        Call before a run: an unreachable reference raises
        :class:`~samara_ctrl.controllers.reachability.UnreachableReference`
        here, before any simulation, and the steady-state solves stay out of
        the loop's timing.

        Parameters
        ----------
        reference : callable
            ``reference(t) -> (theta_ref, v0_ref)``.
        t_end : float
            End of the run (s).

        Returns
        -------
        list of tuple
            The distinct references.
        """
        refs = []
        for k in range(int(round(t_end / self.dt))):
            r = tuple(np.asarray(reference(k * self.dt), dtype=float))
            if r not in refs:
                refs.append(r)
                self.targets.exact(r)
        return refs

    # ------------------------------------------------------------------
    # planning without the controller's state
    # ------------------------------------------------------------------
    def plan(self, x, ref, *, u_prev=None, z=None, w: float = 0.0, iterations: int = 1) -> dict:
        """Solve the OCP from ``x`` without touching the controller's state.

        A cold start (the state repeated along the horizon), predicted with the
        vertical wind ``w``.  For ``"rti"`` / ``"rti-compiled"`` ``iterations``
        Gauss-Newton steps are taken (each re-linearising at the previous result), converging to
        the NLP solution.

        Parameters
        ----------
        x : array_like
            State (6).
        ref : (float, float)
            ``(theta_ref, v0_ref)``.
        u_prev : array_like, optional
            The last applied command (default: the actuator states ``x[4:6]``).
        z : array_like, optional
            Integrator states (default zero).
        w : float, optional
            Vertical wind of the prediction (m/s).
        iterations : int, optional
            Gauss-Newton steps for ``"rti"`` (default 1).

        Returns
        -------
        dict
            ``u`` (the first move, both inputs), ``X`` (6, N+1), ``U`` (2, N),
            ``status``, ``iterations``, ``cost``.
        """
        s = self.ocp_solver
        x = np.asarray(x, dtype=float).ravel()
        x_ref, u_ref, P = self.targets.exact(ref)
        up = x[4:6] if u_prev is None else np.asarray(u_prev, dtype=float)
        up = np.clip(up, s.lower, s.upper)
        v0 = up[s.inputs]
        zz = np.zeros(s.nz) if z is None else np.asarray(z, dtype=float)
        a0, pv = s.layout.parameters(x, v0, zz, x_ref, u_ref, P, w)
        sol, lx, lg = s.layout.cold_guess(a0), np.zeros(s.nw), np.zeros(s.ng)
        total = 0
        for _ in range(max(1, int(iterations)) if self.solver in ("rti", "rti-compiled") else 1):
            sol, lx, lg, it, status, _ = s.solve(pv, v0, sol, lx, lg)
            total += it
        X, U = s.layout.unpack(sol, u_ref)
        return {"u": U[:, 0].copy(), "X": X, "U": U, "status": status, "iterations": total,
                "cost": float(s.cost(sol, pv))}

    # ------------------------------------------------------------------
    # the control law
    # ------------------------------------------------------------------
    def reset(self):
        """Forget the warm start, integrators, last input, wind estimate, counters and timings."""
        self.z = np.zeros(self.ocp_solver.nz)
        self.u_last = None
        self.k = 0
        self.fallbacks = 0
        self.fallback_log = []
        self.failures = {"solver": 0, "nan": 0, "move": 0, "exception": 0}
        self.clipped = 0
        self.cold_restarts = 0
        self.saturated_refs = 0
        self._warned_saturation = False
        self.solve_times = []
        self.solver_times = []
        self.iterations = []
        self.statuses = []
        self.qp_paths = {"riccati": 0, "qp": 0}
        self.wind_estimates = []
        self.w_hat = 0.0
        self._x_prev = None
        self.last_solution = None
        self._w = self._lam_x = self._lam_g = None
        if self._lqr is not None:
            self._lqr.reset()

    def _online_target(self, ref):
        """``(x_ref, u_ref, P)`` in the loop (:meth:`ReferenceTargets.online`); a
        saturated reference is warned once per run and counted per sample."""
        x_ref, u_ref, P, sat, r = self.targets.online(ref)
        if sat:
            self.saturated_refs += 1
            if not self._warned_saturation:
                self._warned_saturation = True
                key = self.targets.key(ref)
                warnings.warn(
                    f"{self.name}: reference theta={math.degrees(key[0]):.3f} deg, "
                    f"v0={key[1]:.4f} m/s is not reachable in steady state through the "
                    f"{self.loop!r} loop of {self.cplant.params.name!r}; saturated to the "
                    f"nearest reachable theta={math.degrees(r[0]):.3f} deg, v0={r[1]:.4f} m/s "
                    "(counted in stats()['saturated_refs'])", RuntimeWarning, stacklevel=3)
        return x_ref, u_ref, P

    def _estimate_wind(self, x):
        """Gauss-Newton fit of the wind to the last one-step prediction error."""
        if not self.problem.estimate_wind or self._x_prev is None:
            return
        wh = self.ocp_solver.fit_wind(self._x_prev, self._u_prev, self.w_hat, x)
        if wh is not None and math.isfinite(wh):
            self.w_hat = float(np.clip(wh, -_WIND_MAX, _WIND_MAX))

    def _solve_step(self, pv, v0, cold):
        """The sample's solve: warm-started, retried once cold if that fails."""
        s = self.ocp_solver
        if self._w is None or not np.all(np.isfinite(self._w)):
            w0, lx0, lg0 = cold, np.zeros(s.nw), np.zeros(s.ng)
        else:
            w0, lx0, lg0 = self._w, self._lam_x, self._lam_g
        try:
            return s.solve(pv, v0, w0, lx0, lg0, clip=True)
        except StepFailure:
            if w0 is cold or not self.settings.cold_retry:
                raise
            # a failed warm start: once more from a cold start (see the module doc)
            self.cold_restarts += 1
            return s.solve(pv, v0, cold, np.zeros(s.nw), np.zeros(s.ng), clip=True)

    def __call__(self, t, x, ref):
        t_start = time.perf_counter()
        s = self.ocp_solver
        lower, upper, held, max_move = s.lower, s.upper, s.held, s.max_move
        x = np.asarray(x, dtype=float).ravel()
        x_ref, u_ref, P = self._online_target(ref)
        self._estimate_wind(x)
        if self.u_last is None:                       # first sample: the actuators' state
            self.u_last = np.clip(x[4:6], lower, upper)
            self.u_last[held] = u_ref[held]
        v0 = self.u_last[s.inputs]
        a0, pv = s.layout.parameters(x, v0, self.z, x_ref, u_ref, P, self.w_hat)
        cold = s.layout.cold_guess(a0)
        reason, iters, t_solver, clipped = None, 0, 0.0, False
        try:
            t1 = time.perf_counter()
            s.last_status, s.last_qp_path = "not solved", None
            try:
                w, lx, lg, iters, status, clipped = self._solve_step(pv, v0, cold)
            finally:
                t_solver = time.perf_counter() - t1
                self.statuses.append(s.last_status)
                if s.last_qp_path is not None:
                    self.qp_paths[s.last_qp_path] += 1
            u = u_ref[:2].copy()
            u[s.inputs] = s.layout.first_move(w)
            self.last_solution = w
            self._w, self._lam_x = s.layout.shift(w), s.layout.shift(lx)
            self._lam_g = s.layout.shift_multipliers(lg)
        except Exception as exc:          # noqa: BLE001 - any failure falls back
            reason = f"{type(exc).__name__}: {exc}"
            self.failures[exc.kind if isinstance(exc, StepFailure) else "exception"] += 1
        if reason is not None:
            u = self._fall_back(t, x, ref, reason, x_ref, u_ref)
        elif s.nz:
            self._integrate(x, x_ref, u)
        # the applied command always respects the box and the rate limits
        proposed = np.asarray(u, dtype=float).copy()
        proposed[held] = u_ref[held]
        u = np.clip(proposed, lower, upper)
        u = np.clip(u, self.u_last - max_move, self.u_last + max_move)
        u[held] = u_ref[held]
        if (reason is None and clipped) or np.any(np.abs(u - proposed) > MOVE_TOL):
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
        s = self.ocp_solver
        ui = u[s.inputs]
        tol = 2 * BOX_INSET * (s.upper - s.lower)[s.inputs]
        sat = (ui <= s.lower[s.inputs] + tol) | (ui >= s.upper[s.inputs] - tol)
        if not np.any(sat):                       # conditional integration, as the LQR
            self.z = self.z + self.dt * (x[s.outputs] - x_ref[s.outputs])

    def _fall_back(self, t, x, ref, reason, x_ref, u_ref):
        self.fallbacks += 1
        self.fallback_log.append({"k": self.k, "t": float(t), "reason": reason,
                                  "action": self.fallback})
        # the last plan is stale (the fallback moves the plant elsewhere): the next
        # sample starts cold, from the state it measures
        self._w = self._lam_x = self._lam_g = None
        if self._lqr is not None:
            nz = self.ocp_solver.nz
            if nz:
                self._lqr.z = self.z.copy()       # one integrator state for both laws
            # the same (possibly saturated) target: no trim solve, no UnreachableReference
            self._lqr.targets.exact_cache[self.targets.key(ref)] = (x_ref, u_ref, None)
            u = np.asarray(self._lqr(t, x, ref), dtype=float)
            if nz:
                self.z = np.asarray(self._lqr.z, dtype=float).copy()
            return u
        return self.u_last.copy()

    def iosystem(self, *, name: str | None = None):
        """This controller as a discrete python-control system for ``ct.interconnect``.

        :func:`~samara_ctrl.controllers.iosys.sampled_iosystem`: inputs the
        six states and ``theta_ref, v0_ref``, outputs ``psi_cmd, cd0_cmd``,
        one call of this controller per sample; connect it with
        :func:`~samara_ctrl.controllers.iosys.discrete_plant`.

        Parameters
        ----------
        name : str, optional
            System name (default :attr:`name`).

        Returns
        -------
        control.NonlinearIOSystem
        """
        from .iosys import sampled_iosystem
        return sampled_iosystem(self, name=name)

    # ------------------------------------------------------------------
    # reporting
    # ------------------------------------------------------------------
    def stats(self) -> dict:
        """Solve-time statistics (ms) and iteration counts since ``reset()``.

        ``median_ms`` / ``p99_ms`` / ``max_ms`` are the wall time of whole
        calls; ``solver_ms`` the same for the solver call alone.  The
        fallbacks by kind: ``solver_failures`` (solver status), ``nan_steps``
        (non-finite solution), ``infeasible_moves`` (first move clearly
        outside the limits), ``exceptions`` (anything else raised);
        ``clipped`` counts samples whose command was clipped into the limits,
        ``cold_restarts`` samples whose warm-started solve failed and was
        retried from a cold start (a fallback only if the retry failed too),
        ``saturated_refs`` samples whose reference was saturated to the
        nearest reachable one; ``qp_paths`` (``"rti-compiled"``) the samples
        whose QP the Riccati recursion solved (no inequality active,
        :mod:`~samara_ctrl.controllers.riccati`) and those that needed the
        QP solver.

        Returns
        -------
        dict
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
                "exceptions": self.failures["exception"],
                "clipped": self.clipped, "cold_restarts": self.cold_restarts,
                "saturated_refs": self.saturated_refs,
                "wind_estimate": {"last": self.w_hat,
                                  "max_abs": float(np.max(np.abs(self.wind_estimates)))
                                  if self.wind_estimates else 0.0},
                "qp_paths": dict(self.qp_paths),
                "compiled": self.compiled}

    def __repr__(self):
        return (f"MPCController(loop={self.loop!r}, solver={self.solver!r}, qpsol={self.qpsol!r}, "
                f"horizon={self.N}, dt={self.dt})")


for _name, (_owner, _attr) in _DELEGATED.items():
    setattr(MPCController, _name, _delegate(_owner, _attr))
del _name, _owner, _attr
