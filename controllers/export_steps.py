"""The MPC and EKF steps of the C export: their functions, contracts and recorded inputs.

``samara_mpc_step`` is :meth:`MPCSolver.step_function
<samara_ctrl.controllers.mpc_solver.MPCSolver.step_function>` (the compiled
RTI step) and ``samara_ekf_step`` the ``function`` of
:class:`samara_ctrl.estimation.ekf.EKF`; :func:`record_mpc_inputs` and
:func:`record_ekf_inputs` record their inputs in a Python closed-loop run
(the harness's sample inputs and the tests' recorded inputs).  Used by
:mod:`samara_ctrl.controllers.export`.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from samara_ctrl.errors import InputError

__all__ = ["MPCExportUnavailable", "mpc_step", "mpc_target_step", "ekf_step",
           "record_mpc_inputs", "record_ekf_inputs"]

#: A reference within this of a stored one (each component) is that one: the Python
#: controller's target cache rounds references to 1e-12.
TARGET_MATCH = 5e-13


class MPCExportUnavailable(InputError):
    """``controller="mpc"`` without a code-generatable MPC step (the message says what)."""


def _generic_step(fn: ca.Function, title: str, labels: dict, samples, notes=()) -> dict:
    def ports(n, name_of, size_of):
        out = []
        for k in range(n):
            nm = name_of(k)
            el = labels.get(nm) or [(f"{nm}[{i}]", "see the Python API") for i in range(size_of(k))]
            out.append((nm, list(el)))
        return out
    return {"name": fn.name(), "function": fn, "title": title,
            "inputs": ports(fn.n_in(), fn.name_in, fn.nnz_in),
            "outputs": ports(fn.n_out(), fn.name_out, fn.nnz_out),
            "notes": ["Inputs and outputs are dense, column-major (matrices column by column).",
                      *notes],
            "samples": samples}


def _renamed(fn: ca.Function, name: str) -> ca.Function:
    """``fn`` under the C symbol ``name``, with dense inputs and outputs."""
    ins = [ca.MX.sym(fn.name_in(i), *fn.size_in(i)) for i in range(fn.n_in())]
    outs = [ca.densify(o) for o in fn.call(ins)]
    return ca.Function(name, ins, outs, fn.name_in(), fn.name_out())


def _matrix(name, n, unit):
    return [(f"{name}[{i},{j}]", unit) for j in range(n) for i in range(n)]


def mpc_step(cplant, loop: str, dt: float, qpsol: str = "hpipm", *, t_end: float = 1.0,
             riccati: bool = True) -> dict:
    """The MPC's compiled RTI step as an exported step (function, contract, recorded inputs).

    Parameters
    ----------
    cplant : ControlledPlant
        The plant.
    loop : str
        The loop.
    dt : float
        Sample time (s).
    qpsol : {"hpipm", "qrqp"}, optional
        The QP solver inside the step (default HPIPM, the Python step's: links
        ``libhpipm``/``libblasfeo`` and allocates its workspace with
        ``malloc`` in every call; qrqp is plain generated C without heap).
    t_end : float
        Length of the heave-step run whose step inputs are the sample inputs (s).
    riccati : bool, optional
        Solve each QP first by the Riccati recursion without its
        inequalities, the QP solver only when that violates one (default;
        :mod:`~samara_ctrl.controllers.riccati`); False: the QP solver on
        every call.

    Returns
    -------
    dict

    Raises
    ------
    MPCExportUnavailable
        When the MPC solver has no ``step_function``.
    """
    from . import mpc_solver
    from .actuators import CL_STATES
    from .loops import INPUT_NAMES, OUTPUT_NAMES
    if not hasattr(mpc_solver.MPCSolver, "step_function"):
        raise MPCExportUnavailable(
            "--controller mpc needs the compiled RTI solver (MPCSolver.step_function(), one "
            "CasADi function per RTI step); today's MPC step is a CasADi nlpsol plus Python "
            "target handling, warm starts and fallback, not one code-generatable function; "
            "export the LQR (--controller lqr) instead")
    if qpsol not in ("hpipm", "qrqp"):
        raise InputError(f"the exported MPC step's QP solver must be 'hpipm' or 'qrqp', "
                         f"got {qpsol!r}")
    from .export_lqr import UNITS
    from .mpc import MPCController
    from .rti import hpipm_flags
    ctrl = MPCController(cplant, loop, dt=dt, solver="rti-compiled", qpsol=qpsol, codegen=False,
                         solver_options={"riccati": bool(riccati)})
    s = ctrl.ocp_solver
    fn = _renamed(s.step_function(), "samara_mpc_step")
    states = [(n, UNITS[n]) for n in CL_STATES]
    v = [(f"last_{INPUT_NAMES[j]}", UNITS[INPUT_NAMES[j]]) for j in s.inputs]
    z = [(f"int_{OUTPUT_NAMES[i]}_err", "rad s" if i == 0 else "m") for i in s.outputs]
    labels = {"a0": states + v + z, "x_ref": states,
              "u_ref": [("psi_ref", "rad"), ("cd0_ref", "1")],
              "P": _matrix("P", s.na, "terminal weight"), "wind": [("w", "m/s")]}
    labels["u0"] = [(INPUT_NAMES[j], UNITS[INPUT_NAMES[j]]) for j in s.inputs]
    labels["status"] = [("status", "0 ok, 1 QP infeasible, 2 non-finite: fall back")]
    notes = [f"Horizon N = {s.N}, {s.nw} decision variables, {s.ng} constraints, QP solver "
             f"{qpsol}" + (", called only when the Riccati recursion's solution of the QP"
                           " without its inequalities violates one (then that solution is"
                           " the QP's)." if riccati else " on every call."), "Warm start: w0, lam_x0, lam_g0 = the previous call's w_next,",
             "lam_x_next, lam_g_next; cold start w0 = a0 held along the horizon, zero",
             "multipliers.  x_ref, u_ref, P: the target of the reference and its terminal",
             "weight (from the Python MPC's target table; constant for a constant reference).",
             "FAILED CALL: a non-zero return (the QP solver gave up) or status != 0 means:",
             "discard every output, apply the fallback (the LQR law) this sample, and",
             "cold-start the next call (w0 = a0 held, zero multipliers)."]
    if qpsol == "qrqp":
        notes += ["qrqp's generated C returns an error on about 0.5 % of the recorded inputs",
                  "(5 of 1,000 here) where CasADi's Python qrqp returns its last iterate: those",
                  "samples take the fallback.  Warm-start it only with its own previous",
                  "outputs: started from HPIPM's interior-point multipliers it needs ~0.2 s",
                  "a call (measured)."]
    st = _generic_step(fn, f"MPC RTI step (loop {loop}) of {cplant.params.name!r}", labels,
                       record_mpc_inputs(ctrl, t_end=t_end), notes)
    st["controller"] = ctrl
    if qpsol == "hpipm":
        flags = hpipm_flags().split()
        st["cflags"] = [f for f in flags if f.startswith("-I")]
        st["ldflags"] = [f for f in flags if not f.startswith("-I")]
        st["libraries"] = [
            "samara_mpc_step calls HPIPM (d_ocp_qp_ipm_*) and BLASFEO: link libhpipm and",
            "libblasfeo (here those of CasADi's package folder: -lhpipm -lblasfeo, the",
            "build lines of README.txt).  For a flight computer build HPIPM and BLASFEO from source for",
            "the target (github.com/giaf/hpipm, github.com/giaf/blasfeo; BLASFEO's",
            "TARGET matching the CPU, e.g. GENERIC or ARMV7A_ARM_CORTEX_A7) and link",
            "those; the headers are CasADi's include/hpipm_*.h, blasfeo_*.h."]
        st["heap"] = [
            "samara_mpc_step calls malloc and free in every call that reaches HPIPM",
            "(CasADi's HPIPM interface allocates HPIPM's workspace, 5 blocks, and frees",
            "it before it returns; the harness's 'heap:' line gives the peak bytes)." +
            (" With the Riccati branch that is only a call where an inequality binds." if
             riccati else ""),
            "The target needs a heap of at least that size and a malloc safe at the",
            "control rate."]
    return st


def mpc_target_step(ctrl, references) -> dict:
    """The MPC's targets of stored references as an exported step (a lookup table).

    ``samara_mpc_target(ref[2]) -> (x_ref[6], u_ref[2], P[na x na], found[1])``:
    for a reference within :data:`TARGET_MATCH` of the design point or of one
    of ``references``, the target the Python controller uses in its loop
    (``targets.online``: the steady state, input and terminal weight, bit for
    bit) and ``found = 1``; otherwise zeros and ``found = 0`` (the terminal
    weight needs a Riccati equation the flight code does not solve: store
    the reference at export time).

    Parameters
    ----------
    ctrl : MPCController
        The controller whose step is exported.
    references : iterable of (float, float)
        ``(theta_ref, v0_ref)``.

    Returns
    -------
    dict
    """
    tr, na = ctrl.trim, ctrl.ocp_solver.na
    refs = []
    for r in [(tr.theta, tr.v0), *references]:
        key = ctrl.targets.key(r)
        if key not in refs:
            refs.append(key)
    ref = ca.SX.sym("ref", 2)
    x_o, u_o, P_o, found = ca.SX.zeros(6), ca.SX.zeros(2), ca.SX.zeros(na, na), ca.SX(0)
    for key in reversed(refs):
        x_ref, u_ref, P = ctrl.targets.online(key)[:3]
        hit = ca.logic_and(ca.fabs(ref[0] - key[0]) <= TARGET_MATCH,
                           ca.fabs(ref[1] - key[1]) <= TARGET_MATCH)
        x_o = ca.if_else(hit, ca.DM(np.asarray(x_ref, dtype=float)), x_o)
        u_o = ca.if_else(hit, ca.DM(np.asarray(u_ref, dtype=float)[:2]), u_o)
        P_o = ca.if_else(hit, ca.DM(np.asarray(P, dtype=float)), P_o)
        found = ca.if_else(hit, 1, found)
    fn = ca.Function("samara_mpc_target", [ref], [ca.densify(v) for v in (x_o, u_o, P_o,
                                                                           found)],
                     ["ref"], ["x_ref", "u_ref", "P"] + ["found"])
    from .actuators import CL_STATES
    from .export_lqr import UNITS
    states = [(n, UNITS[n]) for n in CL_STATES]
    labels = {"ref": [("theta_ref", "rad"), ("v0_ref", "m/s")], "x_ref": states,
              "u_ref": [("psi_ref", "rad"), ("cd0_ref", "1")],
              "P": _matrix("P", na, "terminal weight"),
              "found": [("found", "1: a stored reference, 0: not stored")]}
    stored = ", ".join(f"({k[0]:.12g} rad, {k[1]:.12g} m/s)" for k in refs)
    notes = [f"Stored references (theta_ref, v0_ref): {stored}.",
             "Feed x_ref, u_ref, P to samara_mpc_step.  found = 0: the reference is not",
             "stored (its terminal weight needs a Riccati equation): keep the last target."]
    rng = np.random.default_rng(0)
    samples = np.array([list(k) for k in refs]
                       + [[k[0] + 1e-3 * rng.standard_normal(), k[1]] for k in refs])
    return _generic_step(fn, "MPC targets of the stored references", labels, samples, notes)


def record_mpc_inputs(ctrl, scenario: str = "heave-step", t_end: float = 1.0) -> np.ndarray:
    """The inputs of every RTI step in a Python closed-loop run, one row per call.

    Parameters
    ----------
    ctrl : MPCController
        With ``solver="rti-compiled"`` (its step is called once per sample).
    scenario : str, optional
        Reference of the run (default the heave step).
    t_end : float, optional
        Length (s).

    Returns
    -------
    ndarray, shape (calls, sum of input sizes)
        The step's inputs concatenated in order (matrices column-major).
    """
    from samara_ctrl.closed_loop import simulate_closed_loop
    from samara_ctrl.closed_loop.scenarios import scenario_reference
    solver = ctrl.ocp_solver
    inner, rows = solver._step, []

    def rec(*args):
        rows.append(np.concatenate([np.asarray(a, dtype=float).ravel(order="F") for a in args]))
        return inner(*args)

    ref, _ = scenario_reference(scenario, ctrl.cplant, ctrl.trim, ctrl.loop)
    solver._step = rec
    try:
        simulate_closed_loop(ctrl.cplant, ctrl, t_end, dt=ctrl.dt, trim=ctrl.trim, reference=ref)
    finally:
        solver._step = inner
    return np.array(rows)


def ekf_step(cplant, dt: float, *, t_end: float = 2.0) -> dict:
    """The EKF step (:class:`samara_ctrl.estimation.ekf.EKF`) as an exported step.

    Parameters
    ----------
    cplant : ControlledPlant
        The plant.
    dt : float
        Sample time (s).
    t_end : float
        Length of the recorded run that gives the sample inputs (s).

    Returns
    -------
    dict

    Raises
    ------
    InputError
        When this installation has no ``samara_ctrl.estimation.ekf``.
    """
    try:
        from samara_ctrl.estimation.ekf import EKF
    except ImportError:
        raise InputError("--estimator ekf needs samara_ctrl.estimation.ekf, which this "
                         "installation does not have") from None
    est = EKF(cplant, None, dt)
    fn = _renamed(est.function, "samara_ekf_step")
    xs = [(n, "filter state") for n in est.state_names]
    ys = [(c, "sensor unit") for c in est.channels]
    labels = {"xhat": xs, "xhat_next": xs, "P": _matrix("P", est.n, "covariance"),
              "P_next": _matrix("P_next", est.n, "covariance"),
              "u": [("psi_cmd", "rad"), ("cd0_cmd", "1")], "y": ys, "innovation": ys,
              "q": [(f"q_{n}", "unit^2/s") for n in est.state_names],
              "r": [(f"r_{c}", "unit^2; <= 0: no new sample") for c in est.channels],
              "S": _matrix("S", est.m, "innovation covariance")}
    notes = [f"Sensors {est.sensors.name!r}; filter states {', '.join(est.state_names)}.",
             "A channel without a new sample: r <= 0 and y = 0 (its row is masked)."]
    return _generic_step(fn, f"EKF step of {cplant.params.name!r}", labels,
                         record_ekf_inputs(est, t_end=t_end), notes)


def record_ekf_inputs(est, t_end: float = 2.0, seed: int = 0) -> np.ndarray:
    """The EKF's step inputs in an output-feedback heave step of the LQR (mimo).

    The closed loop of :func:`samara_ctrl.closed_loop.simulate_closed_loop`
    with ``estimator=est``: the sensors measure the truth, the filter
    estimates, the LQR acts on the estimate.

    Parameters
    ----------
    est : EKF
        The filter (its ``function`` is called once per sample; reset after).
    t_end : float, optional
        Length (s).
    seed : int, optional
        Sensor-noise seed.

    Returns
    -------
    ndarray, shape (samples, sum of input sizes)
    """
    from samara_ctrl.closed_loop import simulate_closed_loop
    from samara_ctrl.closed_loop.scenarios import scenario_reference
    from .lqr import design_lqr
    cplant = est.cplant
    ctrl = design_lqr(cplant, "mimo", dt=est.dt)
    ref, _ = scenario_reference("heave-step", cplant, ctrl.trim, "mimo")
    inner, rows = est.function, []

    def rec(*args):
        rows.append(np.concatenate([np.asarray(a, dtype=float).ravel(order="F") for a in args]))
        return inner(*args)

    est.function = rec
    try:
        simulate_closed_loop(cplant, ctrl, t_end, dt=est.dt, trim=ctrl.trim, reference=ref,
                             estimator=est, sensor_seed=seed)
    finally:
        est.function = inner
        est.reset()
    return np.array(rows)
