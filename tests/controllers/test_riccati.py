"""The RTI step's Riccati branch (samara_ctrl.controllers.riccati).

* the stage structure is read from the sparsity patterns, and a problem
  without it (a Hessian entry between stages) is refused (None);
* the recursion's solution of the equality-constrained QP meets the KKT
  conditions and equals HPIPM's solution of the full QP, primal and dual,
  when no inequality binds (HPIPM at a tight tolerance: 1e-9 primal);
* the whole step takes the Riccati branch (exactly zero bound multipliers)
  when nothing binds and HPIPM's otherwise, and in both cases gives the step
  of HPIPM alone (``solver_options={"riccati": False}``) to 1e-8 on the move;
* the controller counts the branches; the scenario criteria hold.

All on the Norberg specimen, N = 20, 50 Hz; the steps uncompiled (same
function as the compiled one).
"""

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from samara_ctrl.controllers import controlled_plant, riccati
from samara_ctrl.controllers.mpc import MPCController
from samara_ctrl.controllers.rti import stage_linearisation


@pytest.fixture(scope="module")
def cplant():
    return controlled_plant("norberg")


@pytest.fixture(scope="module")
def pair(cplant):
    from samara_ctrl.plant import trim
    tr = trim(cplant.params)
    kw = dict(trim=tr, solver="rti-compiled", codegen=False)
    return (MPCController(cplant, "mimo", **kw),
            MPCController(cplant, "mimo", solver_options={"riccati": False}, **kw))


def _qp(s):
    lin = stage_linearisation(lambda fm: s._transcribe(fm, 1.0)[0], s.F, s.N)
    hess = s._gn_hessian(s.F.map(s.N, "serial"), 1.0)
    return lin, hess


def _data(ctrl, dtheta, v0_factor, wind, ref_factor=0.97):
    tr, s = ctrl.trim, ctrl.ocp_solver
    x = ctrl.targets.exact((tr.theta, tr.v0))[0].copy()
    x[0] += dtheta
    x[3] *= v0_factor
    x_ref, u_ref, P = ctrl.targets.exact((tr.theta, tr.v0 * ref_factor))
    v0 = x[4:6][s.inputs]
    return s.layout.parameters(x, v0, np.zeros(s.nz), x_ref, u_ref, P, wind)


def _step(ctrl, a0, pv):
    s = ctrl.ocp_solver
    i = s.na + s.nx + 2
    out = s.step_function()(a0, pv[s.na:s.na + s.nx], pv[s.na + s.nx:i],
                            pv[i:i + s.na ** 2].reshape(s.na, s.na, order="F"), pv[-1],
                            s.layout.cold_guess(a0), np.zeros(s.nw), np.zeros(s.ng))
    return [np.asarray(o, dtype=float).ravel() for o in out]


def test_stage_structure_found_and_refused(pair):
    s = pair[0].ocp_solver
    lin, hess = _qp(s)
    Hsp, Asp = hess.sparsity_out(0), lin.sparsity_out(2)
    b = riccati.stage_blocks(s.layout, Asp, Hsp, s._lbg, s._ubg)
    assert b is not None
    assert b["init"].size == s.na and len(b["gap"]) == s.N
    assert b["ineq"].size == s.N * s.nu                    # the move rows
    # a Hessian entry coupling stage 0 and stage 1: no stage structure
    i, j = int(s.layout._ia[0][0]), int(s.layout._ia[1][0])
    coupled = Hsp + ca.Sparsity.triplet(s.nw, s.nw, [i, j], [j, i])
    assert riccati.stage_blocks(s.layout, Asp, coupled, s._lbg, s._ubg) is None
    # a gap row that reaches two stages ahead: none either
    r = int(b["gap"][0][0])
    far = Asp + ca.Sparsity.triplet(s.ng, s.nw, [r], [int(s.layout._ia[2][0])])
    assert riccati.stage_blocks(s.layout, far, Hsp, s._lbg, s._ubg) is None


CASES = [(0.0, 1.0, 0.0, 1.0), (0.001, 1.0, 0.0, 1.0), (0.002, 0.999, 0.05, 1.0), (-0.001, 1.002, -0.05, 0.999),
         (0.0, 1.0, 0.0, 0.97), (0.0, 0.6, 0.0, 0.97)]


def _margin(s, dw, Jd, g0, w0):
    ineq = s._lbg != s._ubg
    Adw = Jd @ dw
    return min(np.min(dw - (s._lbw - w0)), np.min((s._ubw - w0) - dw),
               np.min((Adw - (s._lbg - g0))[ineq]), np.min(((s._ubg - g0) - Adw)[ineq]))


@pytest.mark.parametrize("case", CASES)
def test_equality_qp_is_the_qp_solution_iff_nothing_binds(pair, case):
    ctrl = pair[0]
    s = ctrl.ocp_solver
    lin, hess = _qp(s)
    Hsp, Asp = hess.sparsity_out(0), lin.sparsity_out(2)
    b = riccati.stage_blocks(s.layout, Asp, Hsp, s._lbg, s._ubg)
    eqp = riccati.equality_qp(b, s.layout, Hsp, Asp)
    a0, pv = _data(ctrl, *case)
    w0 = s.layout.cold_guess(a0)
    grad, g0, J = lin(w0, pv)
    H = hess(w0, pv)
    dw, lam_x, lam_g = (np.asarray(v).ravel() for v in eqp(H, grad, J, g0))
    Hd, Jd = np.asarray(ca.densify(H)), np.asarray(ca.densify(J))
    g0, grad = np.asarray(g0).ravel(), np.asarray(grad).ravel()
    eq = s._lbg == s._ubg
    # KKT of the equality-constrained QP (CasADi's sign convention)
    assert np.max(np.abs(Hd @ dw + grad + Jd.T @ lam_g + lam_x)) < 1e-9 * (1 + np.abs(grad).max())
    assert np.max(np.abs((Jd @ dw + g0)[eq])) < 1e-12
    assert not np.any(lam_x) and not np.any(lam_g[~eq])
    # HPIPM on the full QP, tight tolerance
    opts = s._qp_options("hpipm")
    opts["hpipm"].update({k: 1e-11 for k in ("res_g_max", "res_b_max", "res_d_max",
                                             "res_m_max")})
    qp = ca.conic("q", "hpipm", {"h": Hsp, "a": Asp}, opts)
    sol = qp(h=H, g=grad, a=J, lba=s._lbg - g0, uba=s._ubg - g0, lbx=s._lbw - w0,
             ubx=s._ubw - w0)
    x = np.asarray(sol["x"]).ravel()
    lam_a = np.asarray(sol["lam_a"]).ravel()
    active = max(np.max(np.abs(np.asarray(sol["lam_x"]))), np.max(np.abs(lam_a[~eq])))
    if _margin(s, dw, Jd, g0, w0) >= 0:        # feasible: it is the QP's solution
        assert active < 1e-7
        np.testing.assert_allclose(dw, x, rtol=0, atol=1e-9)
        np.testing.assert_allclose(lam_g[eq], lam_a[eq], rtol=1e-7, atol=1e-7)
    else:                                      # infeasible: some inequality binds
        assert active > 1e-3


def test_cases_cover_both_branches(pair):
    s = pair[0].ocp_solver
    eq = s._lbg == s._ubg
    flags = []
    for c in CASES:
        out = _step(pair[0], *_data(pair[0], *c))
        flags.append(not np.any(out[6]) and not np.any(out[7][~eq]))
    assert any(flags) and not all(flags)


def test_step_branches_and_same_step_as_hpipm_alone(pair):
    fast, base = pair
    iu = fast.ocp_solver.layout._iu[0]
    # small offset: nothing binds, the Riccati branch (zero bound multipliers)
    a0, pv = _data(fast, 0.001, 1.0, 0.0, 1.0)
    f, h = _step(fast, a0, pv), _step(base, a0, pv)
    assert f[4][0] == 0 and h[4][0] == 0
    assert not np.any(f[6]) and np.any(h[6])
    np.testing.assert_allclose(f[0], h[0], rtol=0, atol=1e-8)
    np.testing.assert_allclose(f[5], h[5], rtol=0, atol=1e-6)
    np.testing.assert_array_equal(f[0], f[5][iu])
    # a large heave error: the move limits bind, the HPIPM branch (the same QP call)
    a0, pv = _data(fast, 0.0, 0.6, 0.0)
    f, h = _step(fast, a0, pv), _step(base, a0, pv)
    assert np.any(f[6])
    np.testing.assert_array_equal(f[5], h[5])


@settings(max_examples=12, deadline=None)
@given(dtheta=st.floats(-0.03, 0.03), v0f=st.floats(0.7, 1.3), wind=st.floats(-0.5, 0.5),
       ref=st.floats(0.95, 1.05))
def test_first_move_equals_hpipm_alone(pair, dtheta, v0f, wind, ref):
    fast, base = pair
    a0, pv = _data(fast, dtheta, v0f, wind, ref)
    f, h = _step(fast, a0, pv), _step(base, a0, pv)
    assert f[4][0] == h[4][0] == 0
    np.testing.assert_allclose(f[0], h[0], rtol=0, atol=1e-8)


def test_controller_counts_branches(cplant):
    from samara_ctrl.closed_loop.scenarios import run_scenario
    out = run_scenario("norberg", "heave-step", "mpc", loop="mimo", solver="rti-compiled")
    st_ = out["controller"].stats()
    paths = st_["qp_paths"]
    assert paths["riccati"] + paths["qp"] == st_["calls"]
    assert paths["riccati"] > 0.5 * st_["calls"]      # the heave step binds only briefly
    assert paths["qp"] > 0                            # ... but it does bind
    assert out["metrics"]["fallbacks"] == 0


@pytest.mark.parametrize("loop, integral", [("heave", True), ("pitch", True),
                                            ("mimo", False)])
def test_other_loops_same_step_as_hpipm_alone(cplant, loop, integral):
    """One input (heave, pitch) and no integrators: the structure is found and the
    step is HPIPM's, on a sample that takes the Riccati branch and on one that does not."""
    from samara_ctrl.plant import trim
    kw = dict(trim=trim(cplant.params), solver="rti-compiled", codegen=False,
              integral=integral)
    fast = MPCController(cplant, loop, **kw)
    base = MPCController(cplant, loop, solver_options={"riccati": False}, **kw)
    s = fast.ocp_solver
    lin, hess = _qp(s)
    assert riccati.stage_blocks(s.layout, lin.sparsity_out(2), hess.sparsity_out(0),
                                s._lbg, s._ubg) is not None
    eq = s._lbg == s._ubg
    branches = set()
    for case in [(0.0005, 1.0, 0.0, 1.0), (0.0, 0.6, 0.0, 0.97)]:
        a0, pv = _data(fast, *case)
        f, h = _step(fast, a0, pv), _step(base, a0, pv)
        branches.add(riccati.branch_taken(int(f[4][0]), f[6], f[7][~eq]))
        assert f[4][0] == h[4][0] == 0
        np.testing.assert_allclose(f[0], h[0], rtol=0, atol=1e-8)
    assert branches == {"riccati", "qp"}
