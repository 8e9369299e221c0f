"""The real-time iteration as one compiled function: linearise, solve the QP, shift.

:func:`build_rti_step` turns the multiple-shooting NLP of an
:class:`~samara_ctrl.controllers.mpc_solver.MPCSolver` into ONE CasADi
function, the whole RTI step of ``"rti-compiled"``, generated as C and
compiled once through :mod:`samara_ctrl.controllers.codegen`:

1. the linearisation at the warm start ``w0`` (:func:`stage_linearisation`):
   the cost gradient, the constraint values and their sparse Jacobian from
   one ``(F, dF/dx, dF/du)`` per stage, mapped over the N intervals, and the
   Gauss-Newton Hessian (the cost's Hessian, constant in ``w``);
2. the QP in the step ``dw`` - exactly the QP of ``sqpmethod``'s first
   iteration (today's ``"rti"``): ``min 1/2 dw' H dw + grad' dw`` subject to
   ``lbg - g <= Jg dw <= ubg - g`` and ``lbw - w0 <= dw <= ubw - w0`` -
   solved by HPIPM (``conic("hpipm")``; Riccati recursion on the stage
   structure, no condensing) or qrqp.  CasADi 3.7 generates C for both;
   HPIPM's C code links against the ``libhpipm`` / ``libblasfeo`` shipped
   in CasADi's package folder (:func:`hpipm_flags`) and needs
   :func:`fix_hpipm_source`;
3. the full step ``w = w0 + dw`` with the QP multipliers as the new
   multipliers (what ``sqpmethod`` does without a line search), the first
   move, the shifted warm start and a status flag.

Signature (stable; the C export calls the same function)::

    rti_step(a0[na], x_ref[6], u_ref[2], P[na x na], wind[1],
             w0[nw], lam_x0[nw], lam_g0[ng])
        -> (u0[nu], w_next[nw], lam_x_next[nw], lam_g_next[ng], status[1],
            w[nw], lam_x[nw], lam_g[ng])

``a0 = [x (6), v (nu, last applied command of the moving inputs), z (nz,
integrators)]``; ``P`` column-major; ``w0, lam_x0, lam_g0`` the warm start
(the previous call's ``*_next``, or a cold start: ``a0`` repeated, zero
multipliers); ``w, lam_x, lam_g`` the unshifted solution and multipliers.
``status``: 0 a usable step, 1 the QP solution violates its constraints by
more than :data:`QP_FEAS_TOL` (a failed or infeasible QP), 2 non-finite
numbers in the step.  In generated C a QP solver that does not converge
makes the call itself fail (non-zero return; from Python a
``RuntimeError``, which :func:`call_step` reports as status 3).  The
controller falls back to the LQR on any of them.  From Python the step is
called through :class:`BufferedCall` (``Function.buffer``: no DM
conversions, ~60 us saved per call).
"""

from __future__ import annotations

import hashlib
import os
import platform
import re
import warnings

import casadi as ca
import numpy as np

from . import codegen, riccati

__all__ = ["build_rti_step", "stage_linearisation", "compile_rti_step", "generate_step_source",
           "fix_hpipm_source", "hpipm_flags", "STATUS", "QP_FEAS_TOL", "STEP_INPUTS",
           "STEP_OUTPUTS", "wind_fit_function", "call_step", "BufferedCall",
           "HPIPM_UNSET_DEFAULTS", "cpu_flags"]

#: Largest violation of the QP's constraints by its solution for a usable step.
QP_FEAS_TOL = 1e-6
#: Meaning of the ``status`` output (3: the QP solver failed the call).
STATUS = {0: "Solve_Succeeded", 1: "QP_infeasible_solution", 2: "non_finite_step",
          3: "QP_failure"}
#: Input names of the step function, in order.
STEP_INPUTS = ("a0", "x_ref", "u_ref", "P", "wind", "w0", "lam_x0", "lam_g0")
#: Output names of the step function, in order.
STEP_OUTPUTS = ("u0", "w_next", "lam_x_next", "lam_g_next", "status", "w", "lam_x", "lam_g")


def hpipm_flags() -> str:
    """Compiler flags that let generated HPIPM code build and load.

    The include folder and the shared libraries ``libhpipm`` / ``libblasfeo``
    of CasADi's own package (``-Wl,--no-as-needed`` keeps them linked
    whatever their place on the command line, ``-rpath`` finds them at load
    time).

    Returns
    -------
    str
    """
    d = os.path.dirname(ca.__file__)
    return (f"-I{d}/include -Wl,--no-as-needed -L{d} -lhpipm -lblasfeo -Wl,-rpath,{d}")


#: HPIPM options that CasADi 3.7's generated C leaves unset (a stack struct, so
#: garbage - with ``dual_gap_max`` unset HPIPM never meets its tolerances and
#: fails at its iteration limit), set to HPIPM's own defaults of the "speed" mode
#: (``d_ocp_qp_ipm_arg_set_default``, which the interpreted plugin calls).
HPIPM_UNSET_DEFAULTS = {"dual_gap_max": "1e15", "lam0_min": "1e-9", "t0_min": "1e-9",
                        "t0_init": "2", "update_fact_exit": "1"}


def fix_hpipm_source(source: str) -> str:
    """Generated C with the HPIPM options that CasADi 3.7 leaves unset, set.

    The options of :data:`HPIPM_UNSET_DEFAULTS`.

    Inserted after each generated ``p.hpipm_options.mode = ...;``; a field
    the generator already sets is left alone; a source without HPIPM comes
    back unchanged.  Any C generated from a function that contains the
    HPIPM step (also one wrapping it) needs it: unpatched, HPIPM does not
    converge and the call fails.

    Parameters
    ----------
    source : str
        C source from CasADi's code generator.

    Returns
    -------
    str
    """
    missing = [k for k in HPIPM_UNSET_DEFAULTS if f"hpipm_options.{k} =" not in source]
    if not missing:
        return source

    def fix(m):
        return m.group(0) + "".join(f"{m.group(1)}p.hpipm_options.{k} = "
                                    f"{HPIPM_UNSET_DEFAULTS[k]};\n" for k in missing)

    return re.sub(r"^([ \t]*)p\.hpipm_options\.mode = [^;\n]*;\n", fix, source, flags=re.M)


def generate_step_source(step: ca.Function) -> str:
    """C source of the step function (:func:`fix_hpipm_source` applied).

    Use this (or :func:`fix_hpipm_source` on your own generated source),
    not ``step.generate()``, to export the step.

    Parameters
    ----------
    step : casadi.Function
        From :func:`build_rti_step` (or any function calling it).

    Returns
    -------
    str
    """
    return fix_hpipm_source(codegen.generate_source([step], step.name()))


def stage_linearisation(transcribe, F: ca.Function, N: int) -> tuple:
    """The constraint values and Jacobian of the NLP from one Jacobian per stage.

    ``ca.jacobian`` of the whole multiple-shooting NLP colours its columns
    with ``na + nu`` (12 for "mimo") forward directions through the stage
    map, though a stage map sees only its ``x`` and ``u`` (8): here each
    stage's ``(F, dF/dx, dF/du)`` is one SX function (mapped over the N
    intervals, about 45 % fewer operations), and the NLP is transcribed a
    second time with the stage map replaced by its affine model about the
    linearisation point, whose value and Jacobian at that point are the
    NLP's own.

    Parameters
    ----------
    transcribe : callable
        ``transcribe(stage_map) -> nlp`` (``{"x", "p", "f", "g"}``, MX) for a
        stage map ``(X (6 x N), U (2 x N), W (1 x N)) -> X+``.
    F : casadi.Function
        The stage map ``F(x, u, w)`` (SX).
    N : int
        Intervals.

    Returns
    -------
    casadi.Function
        ``rti_lin(w, p) -> (grad J, g, dg/dw)``.
    """
    rec = {}

    def record(X, U, W):
        rec["args"] = (X, U, W)
        return X

    nlp0 = transcribe(record)
    points = ca.Function("rti_points", [nlp0["x"], nlp0["p"]], list(rec["args"]))
    x, u, wd = ca.SX.sym("x", 6), ca.SX.sym("u", 2), ca.SX.sym("w")
    xn = F(x, u, wd)
    fab = ca.Function("rti_stage_lin", [x, u, wd],           # cse: 5 % fewer operations
                      ca.cse([xn, ca.jacobian(xn, x), ca.jacobian(xn, u)])).map(N, "serial")
    fb, A, B, dx, du = (ca.SX.sym(n, *sh) for n, sh in
                        (("fb", (6, 1)), ("A", (6, 6)), ("B", (6, 2)), ("dx", (6, 1)),
                         ("du", (2, 1))))
    aff = ca.Function("rti_affine", [fb, A, B, dx, du],
                      [fb + ca.mtimes(A, dx) + ca.mtimes(B, du)]).map(N, "serial")
    Fb, As, Bs = ca.MX.sym("Fb", 6, N), ca.MX.sym("A", 6, 6 * N), ca.MX.sym("B", 6, 2 * N)
    Xb, Ub = ca.MX.sym("Xb", 6, N), ca.MX.sym("Ub", 2, N)
    nlp = transcribe(lambda X, U, W: aff(Fb, As, Bs, X - Xb, U - Ub))
    w, p, J, g = nlp["x"], nlp["p"], nlp["f"], nlp["g"]
    # expanded to SX: the affine transcription's derivatives as plain scalar operations
    # (bit-identical; the MX form's AD sweeps kept 0.55 MB of work and took ~45 us more)
    lin_aff = ca.Function("rti_lin_affine", [w, p, Fb, As, Bs, Xb, Ub],
                          [ca.gradient(J, w), g, ca.jacobian(g, w)]).expand()
    w0, p0 = ca.MX.sym("w", w.numel()), ca.MX.sym("p", p.numel())
    X0, U0, W0 = points(w0, p0)
    F0, A0, B0 = fab(X0, U0, W0)
    return ca.Function("rti_lin", [w0, p0], lin_aff(w0, p0, F0, A0, B0, X0, U0))


def build_rti_step(lin, hess, bounds, layout, qpsol: str, qp_options: dict, *,
                   use_riccati: bool = True) -> ca.Function:
    """The RTI step of a transcribed problem as one (code-generatable) CasADi function.

    Parameters
    ----------
    lin : casadi.Function
        ``(w, p) -> (grad J, g, dg/dw)`` (:func:`stage_linearisation`; gap
        sign +1).
    hess : casadi.Function
        ``(w, p) -> H``: the Gauss-Newton Hessian (the cost's).
    bounds : (ndarray, ndarray, ndarray, ndarray)
        ``(lbw, ubw, lbg, ubg)``.
    layout : ShootingLayout
        The variable layout (first move, shifts).
    qpsol : {"hpipm", "qrqp"}
        The QP solver.
    qp_options : dict
        Its options (for HPIPM the OCP structure ``N, nx, nu, ng``).
    use_riccati : bool, optional
        First solve the QP without its inequalities by the Riccati
        recursion (:mod:`~samara_ctrl.controllers.riccati`) and call the QP
        solver only if that solution violates one (default True; the
        answer is the QP's solution either way).

    Returns
    -------
    casadi.Function
        ``rti_step`` with the signature of the module doc.
    """
    lbw, ubw, lbg, ubg = (ca.DM(np.asarray(b, dtype=float)) for b in bounds)
    nw, ng, na, nx = layout.nw, lin.size1_out(1), layout.na, layout.nx
    Hsp = hess.sparsity_out(0)
    Asp = lin.sparsity_out(2)
    qp = ca.conic("rti_qp", qpsol, {"h": Hsp, "a": Asp}, dict(qp_options))

    a0 = ca.MX.sym("a0", na)
    x_ref = ca.MX.sym("x_ref", nx)
    u_ref = ca.MX.sym("u_ref", 2)
    P = ca.MX.sym("P", na, na)
    wind = ca.MX.sym("wind")
    w0 = ca.MX.sym("w0", nw)
    lam_x0 = ca.MX.sym("lam_x0", nw)
    lam_g0 = ca.MX.sym("lam_g0", ng)
    pv = ca.vertcat(a0, x_ref, u_ref, ca.vec(P), wind)
    grad, g0, Jg = lin(w0, pv)
    H = hess(w0, pv)
    lba, uba, lbx, ubx = lbg - g0, ubg - g0, lbw - w0, ubw - w0
    blocks = (riccati.stage_blocks(layout, Asp, Hsp, bounds[2], bounds[3])
              if use_riccati else None)
    if blocks is not None and not _unit_blocks(lin, blocks, layout):
        blocks = None
    if blocks is None:
        sol = qp(h=H, g=grad, a=Jg, lba=lba, uba=uba, lbx=lbx, ubx=ubx,
                 x0=ca.DM.zeros(nw), lam_x0=lam_x0, lam_a0=lam_g0)
        dw, lam_x, lam_g = sol["x"], sol["lam_x"], sol["lam_a"]
    else:
        dw, lam_x, lam_g = _riccati_or_qp(qp, blocks, layout, (H, grad, Jg, g0),
                                          (lba, uba, lbx, ubx), (lam_x0, lam_g0))
    wn = w0 + dw
    Adw = ca.mtimes(Jg, dw)
    viol = ca.mmax(ca.vertcat(lba - Adw, Adw - uba, lbx - dw, dw - ubx))
    total = ca.sum1(wn) + ca.sum1(lam_x) + ca.sum1(lam_g) + viol
    finite = ca.fabs(total) < 1e300                  # false for NaN and inf
    status = ca.if_else(finite, ca.if_else(viol > QP_FEAS_TOL, 1, 0), 2)
    perm_w, perm_g = layout.shift_index(), layout.shift_multipliers_index()
    outs = [ca.densify(o) for o in (
        wn[layout._iu[0].tolist()], wn[perm_w.tolist()], lam_x[perm_w.tolist()],
        lam_g[perm_g.tolist()], status, wn, lam_x, lam_g)]
    return ca.Function("rti_step", [a0, x_ref, u_ref, P, wind, w0, lam_x0, lam_g0], outs,
                       list(STEP_INPUTS), list(STEP_OUTPUTS))


def _unit_blocks(lin, blocks, layout) -> bool:
    """Whether the gap rows carry ``-I`` on ``a_{k+1}`` and the initial rows ``I`` on
    ``a_0`` (evaluated once at a random point: the blocks are constant)."""
    rng = np.random.default_rng(0)
    J = lin(rng.normal(size=lin.size1_in(0)), rng.normal(size=lin.size1_in(1)))[2]
    J = np.asarray(ca.densify(J))
    eye = np.eye(layout.na)
    ok = np.array_equal(J[np.ix_(blocks["init"], layout._ia[0])], eye)
    for k, r in enumerate(blocks["gap"]):
        ok = ok and np.array_equal(J[np.ix_(r, layout._ia[k + 1])], -eye)
    return bool(ok)


def _riccati_or_qp(qp, blocks, layout, data, qp_bounds, warm):
    """The QP's solution: the Riccati recursion's if it meets every inequality, else
    the QP solver's (a ``Switch``: one branch runs)."""
    H, grad, Jg, g0 = data
    eqp = riccati.equality_qp(blocks, layout, H.sparsity(), Jg.sparsity())
    ins = [ca.MX.sym(n, e.sparsity()) for n, e in
           zip(("H", "grad", "Jg", "lba", "uba", "lbx", "ubx", "lam_x0", "lam_g0"),
               (H, grad, Jg) + tuple(qp_bounds) + tuple(warm))]
    fast = [ca.MX.sym(n, layout.nw if n != "lam_g" else Jg.size1()) for n in ("dw", "lam_x",
                                                                            "lam_g")]
    sol = qp(h=ins[0], g=ins[1], a=ins[2], lba=ins[3], uba=ins[4], lbx=ins[5], ubx=ins[6],
             x0=ca.DM.zeros(layout.nw), lam_x0=ins[7], lam_a0=ins[8])
    solver = ca.Function("rti_qp_solver", ins + fast, [sol["x"], sol["lam_x"], sol["lam_a"]])
    passed = ca.Function("rti_qp_riccati", ins + fast, fast)
    select = ca.Function.if_else("rti_qp_select", passed, solver)
    dwf, lxf, lgf = eqp(H, grad, Jg, g0)
    lba, uba, lbx, ubx = qp_bounds
    ineq = blocks["ineq"].tolist()
    Adw = ca.mtimes(Jg, dwf)
    margin = ca.mmin(ca.vertcat(dwf - lbx, ubx - dwf, Adw[ineq] - lba[ineq],
                                uba[ineq] - Adw[ineq]))
    out = select(margin >= 0, H, grad, Jg, *qp_bounds, *warm, dwf, lxf, lgf)  # NaN: solver
    return out[0], out[1], out[2]


def cpu_flags() -> str:
    """``-march=native`` with a define naming this CPU (so the cache key names it too).

    The compiled-code cache keys an artefact by its compiler command line,
    not by the processor, so a library built for this CPU's instruction set
    must carry the CPU's identity in its flags: ``-DSAMARA_CPU=<hash of the
    model name and feature flags of /proc/cpuinfo>`` (or of
    :func:`platform.processor`).

    Returns
    -------
    str
    """
    ident = platform.processor() + platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
            lines = [ln for ln in f if ln.startswith(("model name", "flags", "Features",
                                                     "CPU part"))]
        ident += "".join(sorted(set(lines)))
    except OSError:
        pass
    return f"-march=native -DSAMARA_CPU={hashlib.sha256(ident.encode()).hexdigest()[:16]}"


def compile_rti_step(step: ca.Function, qpsol: str, cflags: str = "-O1", *,
                     native: bool = True) -> ca.Function:
    """``step`` generated as C, compiled once and loaded from the verified cache.

    :mod:`samara_ctrl.controllers.codegen` keys, verifies and loads it; for
    HPIPM the flags of :func:`hpipm_flags` are added, and with ``native``
    :func:`cpu_flags` (the linearisation runs about 30 % faster with the
    CPU's vector instructions; a compiler that refuses them gets a second
    build without).  Without a compiler or a private cache folder the
    interpreted function comes back (one warning; same numbers, slower).

    Parameters
    ----------
    step : casadi.Function
        From :func:`build_rti_step`.
    qpsol : {"hpipm", "qrqp"}
        Its QP solver.
    cflags : str, optional
        Compiler flags (default ``"-O1"``).
    native : bool, optional
        Build for this CPU (default True).

    Returns
    -------
    casadi.Function
    """
    flags = cflags + (" " + hpipm_flags() if qpsol == "hpipm" else "")
    source = generate_step_source(step)
    if native:
        with warnings.catch_warnings(record=True):
            warnings.simplefilter("always")
            out = codegen.compile_source(step.name(), source, step, f"{flags} {cpu_flags()}",
                                         what="MPC RTI step")
        if out is not step:
            return out
    return codegen.compile_source(step.name(), source, step, flags, what="MPC RTI step")


def wind_fit_function(F_dw: ca.Function, W) -> ca.Function:
    """The controller's wind estimate as one function: two Gauss-Newton steps.

    ``wind_fit(x_prev[6], u_prev[2], w_hat, x[6]) -> (w_new, ok)``: each step
    ``w += g' W (x - F(x_prev, u_prev, w)) / (g' W g)`` with ``g = dF/dw``;
    ``ok`` is 0 when a step met non-finite numbers or ``g' W g <= 0`` (the
    caller keeps its estimate), as in
    :meth:`~samara_ctrl.controllers.mpc_solver.MPCSolver.fit_wind`.

    Parameters
    ----------
    F_dw : casadi.Function
        ``(x, u, w) -> (x+, dx+/dw)``
        (:func:`~samara_ctrl.controllers.prediction.wind_sensitivity`).
    W : array_like
        The state weights (6).

    Returns
    -------
    casadi.Function
    """
    xp, up, wh, x = ca.SX.sym("x_prev", 6), ca.SX.sym("u_prev", 2), ca.SX.sym("w_hat"), \
        ca.SX.sym("x", 6)
    W = ca.DM(np.asarray(W, dtype=float))
    w, ok = wh, ca.SX(1)
    for _ in range(2):
        xn, g = F_dw(xp, up, w)
        den = ca.dot(g, W * g)
        ok = ok * (ca.fabs(ca.sum1(xn) + den) < 1e300) * (den > 0)
        w = w + ca.dot(g, W * (x - xn)) / den
    return ca.Function("mpc_wind_fit", [xp, up, wh, x], [w, ok],
                       ["x_prev", "u_prev", "w_hat", "x"], ["w_new", "ok"])


class BufferedCall:
    """A CasADi function called on preallocated numpy buffers (``Function.buffer``).

    A plain ``fn(*args)`` from Python converts every argument to a DM and
    every result back (about 60 us for the step, more than its QP's
    iteration); this copies the arguments into fixed arrays and evaluates in
    place (a few us).

    Parameters
    ----------
    fn : casadi.Function
        Dense inputs and outputs.

    Attributes
    ----------
    res : list of ndarray
        The outputs of the last call (overwritten by the next one: copy what
        you keep).
    """

    def __init__(self, fn: ca.Function):
        self.fn = fn
        self.args = [np.zeros(fn.nnz_in(i)) for i in range(fn.n_in())]
        self.res = [np.zeros(fn.nnz_out(i)) for i in range(fn.n_out())]
        self._buf, self._eval = fn.buffer()
        for i, a in enumerate(self.args):
            self._buf.set_arg(i, memoryview(a))
        for i, r in enumerate(self.res):
            self._buf.set_res(i, memoryview(r))

    def __call__(self, *args):
        for dst, src in zip(self.args, args):
            dst[:] = np.ravel(src, order="F")
        rc = self._eval()
        if rc:
            raise RuntimeError(f"{self.fn.name()}: evaluation failed (return code {rc})")
        return self.res


def call_step(step, pv, na: int, nx: int, w0, lam_x0, lam_g0) -> tuple:
    """Call the step function with the solver's parameter vector.

    Parameters
    ----------
    step : casadi.Function or BufferedCall
        The step (compiled or not).
    pv : ndarray
        ``[a0, x_ref, u_ref, vec(P), wind]``
        (:meth:`~samara_ctrl.controllers.transcription.ShootingLayout.parameters`).
    na, nx : int
        Lifted-state and state sizes.
    w0, lam_x0, lam_g0 : ndarray
        The warm start.

    Returns
    -------
    tuple
        ``(w, lam_x, lam_g, flag, status)``: the unshifted solution (NaN
        when the call failed), the status flag (3 for a failed call) and its
        name (:data:`STATUS`).
    """
    i = na + nx + 2
    try:
        out = step(pv[:na], pv[na:na + nx], pv[na + nx:i],
                   pv[i:i + na * na].reshape(na, na, order="F"), pv[-1], w0, lam_x0, lam_g0)
    except RuntimeError:                 # the QP solver's failure ends the generated call
        nan = np.full(np.size(w0), np.nan)
        return nan, nan, np.full(np.size(lam_g0), np.nan), 3, STATUS[3]
    flag = int(np.ravel(out[4])[0])
    return (np.array(out[5], dtype=float).ravel(), np.array(out[6], dtype=float).ravel(),
            np.array(out[7], dtype=float).ravel(), flag, STATUS.get(flag, f"status {flag}"))
