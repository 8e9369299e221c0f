"""The RTI step's QP when no inequality binds: one Riccati recursion, exact.

The QP of a real-time iteration (:mod:`samara_ctrl.controllers.rti`) has the
multiple-shooting stage structure: ``w = [a_0 u_0 ... a_{N-1} u_{N-1} a_N]``,
the Gauss-Newton Hessian block-diagonal by stage, the gap rows
``A_k da_k + B_k du_k - da_{k+1} = -g_k`` and the initial rows
``da_0 = -g_init``.  Its inequalities are the input and pitch boxes and the
move (rate) rows.  In most samples of a closed loop none of them binds
(194 of 200 in the Norberg heave step): then the solution of the
*equality-constrained* QP, with zero inequality multipliers, satisfies every
KKT condition of the full QP and *is* its solution.

:func:`equality_qp` builds that solution as one CasADi function - a backward
Riccati recursion over the stages and a forward roll-out, with the gap and
initial-state multipliers from the costates - and
:func:`~samara_ctrl.controllers.rti.build_rti_step` evaluates it first and
calls HPIPM only when the result violates an inequality (a CasADi ``Switch``:
generated C runs one branch).  The recursion costs one backward and one
forward pass (about a tenth of one HPIPM interior-point iteration here); the
answer is the QP's exact optimum, not an approximation of it, and a test holds
it to HPIPM's solution and to the KKT conditions.

:func:`stage_blocks` reads the stage structure from the sparsity of the
constraint Jacobian and the Hessian and returns None when the problem does
not have it (then the step is HPIPM alone).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

__all__ = ["stage_blocks", "equality_qp", "riccati_stage", "branch_taken"]


def branch_taken(flag: int, lam_x, lam_ineq) -> str:
    """Which branch of the step solved its QP, from the step's outputs.

    The Riccati branch returns exactly zero bound and inequality multipliers;
    the QP solver's branch runs only when an inequality binds, so one of its
    multipliers is nonzero.

    Parameters
    ----------
    flag : int
        The step's status flag (not 0: the QP solver's, failed).
    lam_x : ndarray
        Bound multipliers.
    lam_ineq : ndarray
        Multipliers of the inequality rows.

    Returns
    -------
    {"riccati", "qp"}
    """
    return "qp" if flag != 0 or np.any(lam_x) or np.any(lam_ineq) else "riccati"


def stage_blocks(layout, Jg_sp: ca.Sparsity, H_sp: ca.Sparsity, lbg, ubg) -> dict | None:
    """Rows and columns of each stage, if the QP has the structure the recursion needs.

    Checks, from the sparsity patterns: the gap rows of stage ``k``
    (``layout.ig_gap[k]``) touch only ``a_k``, ``u_k`` and ``a_{k+1}``, the
    latter on the diagonal; the remaining equality rows (``lbg == ubg``) are
    ``na`` rows on the diagonal of ``a_0`` (the initial state); the Hessian
    has no entry between stages.  (The values of the diagonal blocks, ``-I``
    and ``I``, are checked by :func:`equality_qp`'s caller at build time.)

    Parameters
    ----------
    layout : ShootingLayout
        The variable layout, with its constraint rows set.
    Jg_sp, H_sp : casadi.Sparsity
        Sparsity of the constraint Jacobian and of the Hessian.
    lbg, ubg : array_like
        Constraint bounds (equality rows: equal bounds).

    Returns
    -------
    dict or None
        ``{"gap": [rows], "init": rows, "ineq": rows, "stage": [cols]}``;
        None without the structure.
    """
    N, na = layout.N, layout.na
    lbg, ubg = np.asarray(lbg, dtype=float), np.asarray(ubg, dtype=float)
    eq = np.flatnonzero(lbg == ubg)
    if len(layout.ig_gap) != N:
        return None
    gap = [np.asarray(r, dtype=int) for r in layout.ig_gap]
    in_gap = np.zeros(lbg.size, dtype=bool)
    for r in gap:
        in_gap[r] = True
    init = np.array([i for i in eq if not in_gap[i]], dtype=int)
    if init.size != na or not np.all(lbg[np.concatenate(gap)] == ubg[np.concatenate(gap)]):
        return None
    rows, cols = (np.asarray(v) for v in Jg_sp.get_triplet())
    owner = np.full(lbg.size, -1)
    for k, r in enumerate(gap):
        owner[r] = k
    stage = [np.concatenate([layout._ia[k], layout._iu[k]]) for k in range(N)]
    stage.append(np.asarray(layout._ia[N]))
    col_stage = np.full(layout.nw, -1)
    for k, c in enumerate(stage):
        col_stage[c] = k
    for r, c in zip(rows, cols):
        k = owner[r]
        if k >= 0:
            if col_stage[c] == k + 1:                      # the -I block: diagonal only
                if c - layout._ia[k + 1][0] != r - gap[k][0]:
                    return None
            elif col_stage[c] != k:
                return None
        elif r in init:
            if col_stage[c] != 0 or c - layout._ia[0][0] != int(np.searchsorted(init, r)):
                return None
    hr, hc = (np.asarray(v) for v in H_sp.get_triplet())
    if np.any(col_stage[hr] != col_stage[hc]):
        return None
    ineq = np.flatnonzero(lbg != ubg)
    return {"gap": gap, "init": init, "ineq": ineq, "stage": stage}


def riccati_stage(na: int, nu: int) -> ca.Function:
    """One backward step of the Riccati recursion (SX, called once per stage).

    For the stage cost ``1/2 [a; u]' [[Q, S'], [S, R]] [a; u] + q' a + r' u``,
    the dynamics ``a+ = A a + B u + c`` and the cost-to-go
    ``1/2 a+' P a+ + p' a+``: the feedback ``u = K a + k`` and the cost-to-go
    ``(P_new, p_new)`` before the stage.

    Parameters
    ----------
    na, nu : int
        Stage state and input sizes.

    Returns
    -------
    casadi.Function
        ``riccati_stage(P, p, A, B, c, Q, S, R, q, r) -> (P_new, p_new, K, k)``.
    """
    P, A, Q = (ca.SX.sym(n, na, na) for n in ("P", "A", "Q"))
    B, S, R = ca.SX.sym("B", na, nu), ca.SX.sym("S", nu, na), ca.SX.sym("R", nu, nu)
    p, c, q, r = ca.SX.sym("p", na), ca.SX.sym("c", na), ca.SX.sym("q", na), ca.SX.sym("r", nu)
    PA, PB = ca.mtimes(P, A), ca.mtimes(P, B)
    Qaa = Q + ca.mtimes(A.T, PA)
    Qua = S + ca.mtimes(B.T, PA)
    Quu = R + ca.mtimes(B.T, PB)
    pc = ca.mtimes(P, c) + p
    qa, qu = q + ca.mtimes(A.T, pc), r + ca.mtimes(B.T, pc)
    L = ca.chol(Quu)                       # Quu = L' L, L upper triangular
    K = -ca.solve(L, ca.solve(L.T, Qua))
    k = -ca.solve(L, ca.solve(L.T, qu))
    Pn = Qaa + ca.mtimes(Qua.T, K)
    Pn = 0.5 * (Pn + Pn.T)
    pn = qa + ca.mtimes(Qua.T, k)
    return ca.Function("riccati_stage", [P, p, A, B, c, Q, S, R, q, r], [Pn, pn, K, k],
                       ["P", "p", "A", "B", "c", "Q", "S", "R", "q", "r"],
                       ["P_new", "p_new", "K", "k"])


def equality_qp(blocks: dict, layout, H_sp: ca.Sparsity, Jg_sp: ca.Sparsity) -> ca.Function:
    """The equality-constrained QP's solution and multipliers, by the Riccati recursion.

    ``min 1/2 dw' H dw + grad' dw`` subject to the gap and initial rows of
    ``Jg dw = -g`` (the inequality rows and the bounds are left out: the
    caller checks them).  The multipliers follow CasADi's convention
    ``H dw + grad + Jg' lam_g + lam_x = 0``: the gap rows' multipliers are
    the costates ``P_{k+1} da_{k+1} + p_{k+1}``, the initial rows' from the
    stationarity in ``a_0``, every inequality and bound multiplier zero.

    Parameters
    ----------
    blocks : dict
        From :func:`stage_blocks`.
    layout : ShootingLayout
        The variable layout.
    H_sp, Jg_sp : casadi.Sparsity
        Sparsity of the Hessian and of the constraint Jacobian.

    Returns
    -------
    casadi.Function
        ``rti_eqp(H, grad, Jg, g) -> (dw, lam_x, lam_g)``.
    """
    N, na, nu = layout.N, layout.na, layout.nu
    ng = Jg_sp.size1()
    H, Jg = ca.MX.sym("H", H_sp), ca.MX.sym("Jg", Jg_sp)
    grad, g = ca.MX.sym("grad", layout.nw), ca.MX.sym("g", ng)
    ia, iu, gap = layout._ia, layout._iu, blocks["gap"]
    back = riccati_stage(na, nu)

    def blk(M, r, c):
        return ca.densify(M[r.tolist(), c.tolist()])

    A = [blk(Jg, gap[k], ia[k]) for k in range(N)]
    Bm = [blk(Jg, gap[k], iu[k]) for k in range(N)]
    c = [g[gap[k].tolist()] for k in range(N)]
    Pk, pk = blk(H, ia[N], ia[N]), grad[ia[N].tolist()]
    Ps, ps, Ks, ks = [None] * (N + 1), [None] * (N + 1), [None] * N, [None] * N
    Ps[N], ps[N] = Pk, pk
    for k in range(N - 1, -1, -1):
        Q, S, R = blk(H, ia[k], ia[k]), blk(H, iu[k], ia[k]), blk(H, iu[k], iu[k])
        Pk, pk, Ks[k], ks[k] = back(Pk, pk, A[k], Bm[k], c[k], Q, S, R,
                                    grad[ia[k].tolist()], grad[iu[k].tolist()])
        Ps[k], ps[k] = Pk, pk
    da = -g[blocks["init"].tolist()]
    parts, lam_parts, lam_rows = [], [], []
    da0, du0 = da, None
    for k in range(N):
        du = ca.mtimes(Ks[k], da) + ks[k]
        if k == 0:
            du0 = du
        parts += [da, du]
        da = ca.mtimes(A[k], da) + ca.mtimes(Bm[k], du) + c[k]
        lam_parts.append(ca.mtimes(Ps[k + 1], da) + ps[k + 1])       # gap k's costate
        lam_rows.append(gap[k])
    parts.append(da)
    dw = ca.vertcat(*parts)
    # stationarity in a_0: Q_0 da_0 + S_0' du_0 + q_0 + A_0' lam_0 + lam_init = 0
    H0a = blk(H, ia[0], ia[0])
    S0 = blk(H, iu[0], ia[0])
    mu = -(ca.mtimes(H0a, da0) + ca.mtimes(S0.T, du0) + grad[ia[0].tolist()]
           + ca.mtimes(A[0].T, lam_parts[0]))
    lam_parts.append(mu)
    lam_rows.append(blocks["init"])
    rows = np.concatenate(lam_rows + [blocks["ineq"]])
    vals = ca.vertcat(*lam_parts, ca.MX.zeros(blocks["ineq"].size))
    order = np.argsort(rows)
    lam_g = vals[order.tolist()]
    return ca.Function("rti_eqp", [H, grad, Jg, g], [dw, ca.MX.zeros(layout.nw), lam_g],
                       ["H", "grad", "Jg", "g"], ["dw", "lam_x", "lam_g"])
