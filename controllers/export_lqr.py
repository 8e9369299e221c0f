"""The LQR law as ONE code-generatable CasADi function (the C export's ``samara_lqr_step``).

:func:`lqr_step_function` rebuilds :meth:`LQRController.__call__
<samara_ctrl.controllers.lqr.LQRController.__call__>` from the design's own
numbers: the gain ``K``, the sample time, the actuator box, the loop's
channels and the targets ``(x_ref, u_ref)`` of the references the Python
controller solved (stored bit for bit), with Newton's method on the
model's equilibrium equations for any other reference.  Used by
:mod:`samara_ctrl.controllers.export`.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .actuators import CL_STATES
from .loops import INPUT_NAMES, OUTPUT_NAMES, box_limits

__all__ = ["lqr_step_function", "scenario_references", "lqr_step", "NEWTON_ITERATIONS"]

#: Newton iterations of the LQR's target solve (converged to round-off in 5
#: for a 10 % heave step; the rest cost a few microseconds).
NEWTON_ITERATIONS = 10
_NEWTON_TOL = 1e-9
_KEY_TOL = 5e-13                       # the Python targets' cache key rounds to 1e-12
#: Units of the controlled plant's states and commands.
UNITS = {"theta": "rad", "theta_dot": "rad/s", "phi_dot": "rad/s", "v0": "m/s, < 0 descending",
         "psi": "rad", "cd0": "1", "psi_cmd": "rad", "cd0_cmd": "1", "w": "m/s"}
_INT_UNITS = {"theta": "rad s", "v0": "m"}


def lqr_step_function(ctrl, references=(), *, iterations: int = NEWTON_ITERATIONS,
                      name: str = "samara_lqr_step") -> ca.Function:
    """The LQR controller's ``__call__`` as one code-generatable CasADi function.

    Parameters
    ----------
    ctrl : LQRController
        The design (its ``K``, ``dt``, trim, loop and the plant's limits).
    references : iterable of (float, float), optional
        References ``(theta_ref, v0_ref)`` whose targets are taken from the
        Python controller (``ctrl.target``) and stored in the function: a
        reference within the controller's cache rounding (5e-13) of one of
        them, or of the design point, uses that target, bit for bit the
        Python numbers; any other reference is solved by Newton's method (to
        round-off, which can differ from the Python trim solvers' own
        tolerance in the last 1e-10 to 1e-8 relative).
    iterations : int, optional
        Newton iterations of the target solve (default
        :data:`NEWTON_ITERATIONS`).
    name : str, optional
        Function (C symbol) name.

    Returns
    -------
    casadi.Function
        ``(x[6], ref[2], z[nz]) -> (u[2], z_next[nz], status[1])``; see the
        module docstring.
    """
    from samara_ctrl.plant.model import PARAM_NAMES, get_model
    model = get_model(ctrl.cplant.n_nodes)
    pv = ca.DM(np.asarray(ctrl.cplant.p, dtype=float))
    g = float(ctrl.cplant.p[PARAM_NAMES.index("g")])
    tr, outs, ins = ctrl.trim, list(ctrl.outputs), list(ctrl.inputs)
    xe = np.concatenate([tr.x, [tr.psi, tr.cd0]])
    free = [i for i in (0, 2, 3) if i not in outs]     # untracked steady states
    nz = len(outs)
    ref = ca.SX.sym("ref", 2)
    xi = ca.SX.sym("xi", len(free) + len(ins))

    def steady(xi_, ref_):
        x4 = [None, 0, None, None]
        u = [float(tr.psi), float(tr.cd0)]
        k = 0
        for i in free:
            x4[i] = xi_[k]
            k += 1
        for j in ins:
            u[j] = xi_[k]
            k += 1
        for i in outs:
            x4[i] = ref_[0 if i == 0 else 1]
        return ca.vertcat(*x4), ca.vertcat(*u)

    x4, u2 = steady(xi, ref)
    xd = model.f(x4, ca.vertcat(u2, 0), pv)
    w2 = x4[2] ** 2
    r = ca.vertcat(xd[1] / w2, xd[2] / w2, xd[3] / g)          # the trim's scaled residual
    newton = ca.Function(f"{name}_newton", [xi, ref],
                         [xi - ca.solve(ca.jacobian(r, xi), r)])
    resid = ca.Function(f"{name}_residual", [xi, ref], [ca.norm_inf(r)])
    target = ca.Function(f"{name}_target", [xi, ref], [ca.vertcat(*steady(xi, ref))])

    x = ca.MX.sym("x", 6)
    refm = ca.MX.sym("ref", 2)
    z = ca.MX.sym("z", nz)
    sol = ca.DM([xe[i] for i in free] + [xe[4 + j] for j in ins])
    sol = ca.MX(sol)
    for _ in range(int(iterations)):
        sol = newton(sol, refm)
    res = resid(sol, refm)
    st = target(sol, refm)                             # theta, theta_dot, phi_dot, v0, psi, cd0
    known = 0
    table = [((float(tr.theta), float(tr.v0)), xe)]
    table += [(tuple(float(v) for v in rf), np.asarray(ctrl.target(rf)[0], dtype=float))
              for rf in references]
    for rf, xt in reversed(table):
        hit = ca.logic_and(ca.fabs(refm[0] - rf[0]) <= _KEY_TOL,
                           ca.fabs(refm[1] - rf[1]) <= _KEY_TOL)
        st = ca.if_else(hit, ca.DM(xt), st)
        known = ca.if_else(hit, 1, known)
    x_ref = ca.vertcat(st[0], st[1], st[2], st[3], st[4], st[5])
    u = ca.vertcat(st[4], st[5])
    K = ca.DM(np.asarray(ctrl.K, dtype=float))
    du = -ca.mtimes(K, ca.vertcat(x - x_ref, z))
    lo, hi = (np.asarray(v, dtype=float) for v in box_limits(ctrl.cplant))
    comps = [u[0], u[1]]
    for k, j in enumerate(ins):
        comps[j] = comps[j] + du[k]
    sat = 0
    for j in ins:
        sat = sat + (comps[j] < lo[j]) + (comps[j] > hi[j])
    u_out = ca.vertcat(*[ca.fmin(ca.fmax(comps[j], lo[j]), hi[j]) for j in range(2)])
    err = ca.vertcat(*[x[i] - x_ref[i] for i in outs])
    z_next = ca.if_else(sat == 0, z + float(ctrl.dt) * err, z)
    outside = 0
    for j in ins:
        outside = outside + (u[j] < lo[j]) + (u[j] > hi[j])
    status = ca.if_else(known, 0, ca.if_else(outside > 0, 1, ca.if_else(res <= _NEWTON_TOL, 0, 2)))
    return ca.Function(name, [x, refm, z], [u_out, z_next, status], ["x", "ref", "z"],
                       ["u", "z_next", "status"])


def scenario_references(cplant, ctrl) -> list:
    """The step targets of the closed-loop scenarios the loop tracks (reachable ones).

    Parameters
    ----------
    cplant : ControlledPlant
        The plant.
    ctrl : LQRController
        The design (its loop and trim).

    Returns
    -------
    list of (float, float)
        ``(theta_ref, v0_ref)`` of the heave and pitch steps.
    """
    from samara_ctrl.closed_loop.scenarios import check_scenario_loop, scenario_reference
    from samara_ctrl.errors import SamaraError
    refs = []
    for scen in ("heave-step", "pitch-step"):
        try:
            check_scenario_loop(scen, ctrl.loop)
            refs.append(tuple(float(v) for v in scenario_reference(scen, cplant, ctrl.trim,
                                                                   ctrl.loop)[1]))
        except SamaraError:
            continue
    return refs


def lqr_step(ctrl, references) -> dict:
    """The exported step of an LQR design: the function, its I/O contract, sample inputs.

    Parameters
    ----------
    ctrl : LQRController
        The design.
    references : list of (float, float)
        References with stored Python targets (:func:`lqr_step_function`).

    Returns
    -------
    dict
        ``name, function, title, inputs, outputs, notes, samples`` (see
        :mod:`samara_ctrl.controllers.export_c`).
    """
    outs, ins = list(ctrl.outputs), list(ctrl.inputs)
    fn = lqr_step_function(ctrl, references)
    shown = ", ".join(f"({a!r}, {b!r})" for a, b in references) or "none"
    names = [OUTPUT_NAMES[i] for i in outs]
    z_el = [(f"int_{n}_err", _INT_UNITS[n]) for n in names]
    notes = [f"Loop {ctrl.loop!r}: moves {', '.join(INPUT_NAMES[j] for j in ins)}; tracks "
             f"{', '.join(names)}.  Design point psi = {ctrl.trim.psi!r} rad, "
             f"cd0 = {ctrl.trim.cd0!r}.",
             "u = clip(u_ref - K [x - x_ref; z]) with (x_ref, u_ref) the steady state that",
             f"holds ref (Newton, {NEWTON_ITERATIONS} iterations from the design point, on the",
             "model's equilibrium equations); z_next = z + dt (y - ref) unless a moved input",
             "saturated (conditional anti-windup), else z_next = z.  Keep z = z_next between",
             "samples; z = 0 at start.",
             "status: 0 ok; 1 the reference is not reachable within the actuator limits",
             "(the Python controller raises UnreachableReference); 2 the target solve did",
             "not converge.  u is the clipped law in every case: fall back when status != 0.",
             "Targets stored from the Python controller (bit for bit its numbers) for the",
             "design point and the references (theta_ref, v0_ref): " + shown + ";",
             "any other reference is solved by the Newton iterations.",
             "K = " + np.array2string(np.asarray(ctrl.K), precision=17, separator=", ",
                                      max_line_width=76).replace("\n", "\n *     ")]
    return {"name": fn.name(), "function": fn,
            "title": f"LQR law (loop {ctrl.loop}) of {ctrl.cplant.params.name!r}",
            "inputs": [("x", [(s, UNITS[s]) for s in CL_STATES]),
                       ("ref", [("theta_ref", "rad"), ("v0_ref", "m/s")]), ("z", z_el)],
            "outputs": [("u", [(s, UNITS[s]) for s in (INPUT_NAMES[0], INPUT_NAMES[1])]),
                        ("z_next", z_el),
                        ("status", [("status", "0 ok, 1 unreachable, 2 not converged")])],
            "notes": notes, "samples": _lqr_samples(ctrl)}


def _lqr_samples(ctrl, n: int = 1000, seed: int = 0) -> np.ndarray:
    """Timing inputs: the trim perturbed, the trim's reference, random integrators."""
    rng = np.random.default_rng(seed)
    xe, _ = ctrl.cplant.equilibrium(ctrl.trim)
    scale = np.array([0.05, 0.2, 2.0, 0.02, 0.02, 0.02])
    x = xe + scale * rng.standard_normal((n, 6))
    ref = np.tile([ctrl.trim.theta, ctrl.trim.v0], (n, 1))
    z = 0.01 * rng.standard_normal((n, len(ctrl.outputs)))
    return np.hstack([x, ref, z])
