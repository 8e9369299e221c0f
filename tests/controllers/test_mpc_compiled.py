"""The compiled RTI step (``solver="rti-compiled"``, samara_ctrl.controllers.rti).

* the same first move as today's ``"rti"`` on the same data: both solve the
  same Gauss-Newton QP (same linearisation, same constraints) with HPIPM,
  and differ only in where HPIPM stops (residuals 1e-7 here, 1e-8 or its
  iteration limit in ``"rti"``): measured 1e-14..5e-10 on the first move and
  <= 2.5e-8 on the whole primal step, so the tolerance is 1e-8 on the first
  move and 1e-6 on the plan;
* the scenario criteria hold (heave step, pitch step, gust; MIMO loop) with
  no fallback;
* a failed step (status flag 1 or 2, or the generated QP failing the call)
  falls back to the LQR and is counted by kind;
* bad settings are refused with the option named.

All on the Norberg specimen, N = 20, 50 Hz.
"""

import numpy as np
import pytest

from samara_ctrl.controllers import controlled_plant
from samara_ctrl.controllers import mpc_solver as mpc_solver_mod
from samara_ctrl.controllers.mpc import MPCController, SolverSettings
from samara_ctrl.controllers.rti import (HPIPM_UNSET_DEFAULTS, STEP_INPUTS, STEP_OUTPUTS,
                                         generate_step_source)
from samara_ctrl.errors import InputError

TOL_MOVE = 1e-8
TOL_PLAN = 1e-6


@pytest.fixture(scope="module")
def cplant():
    return controlled_plant("norberg")


@pytest.fixture(scope="module")
def pair(cplant):
    from samara_ctrl.plant import trim
    tr = trim(cplant.params)
    return (MPCController(cplant, "mimo", trim=tr, solver="rti"),
            MPCController(cplant, "mimo", trim=tr, solver="rti-compiled"))


def _data(ctrl, dtheta, v0_factor, wind):
    tr = ctrl.trim
    s = ctrl.ocp_solver
    x = ctrl.targets.exact((tr.theta, tr.v0))[0].copy()
    x[0] += dtheta
    x[3] *= v0_factor
    x_ref, u_ref, P = ctrl.targets.exact((tr.theta, tr.v0 * 0.97))
    v0 = x[4:6][s.inputs]
    a0, pv = s.layout.parameters(x, v0, np.zeros(s.nz), x_ref, u_ref, P, wind)
    return a0, pv, v0


@pytest.mark.parametrize("case", [(0.05, 0.95, 0.3), (-0.02, 1.0, 0.0), (0.0, 1.02, -0.5)])
def test_same_first_move_as_rti(pair, case):
    ref, comp = pair
    sols = []
    for ctrl in pair:
        s = ctrl.ocp_solver
        a0, pv, v0 = _data(ctrl, *case)
        first = s.solve(pv, v0, s.layout.cold_guess(a0), np.zeros(s.nw), np.zeros(s.ng))
        second = s.solve(pv, v0, s.layout.shift(first.w), s.layout.shift(first.lam_x),
                         s.layout.shift_multipliers(first.lam_g))      # a warm-started step
        sols.append((first, second))
    iu = ref.ocp_solver.layout._iu[0]
    for (a, b) in zip(*sols):
        np.testing.assert_allclose(b.w[iu], a.w[iu], rtol=0, atol=TOL_MOVE)
        np.testing.assert_allclose(b.w, a.w, rtol=0, atol=TOL_PLAN)
    assert sols[1][0].status == "Solve_Succeeded"


def test_step_function_signature_and_shift(pair):
    ref, comp = pair
    s = comp.ocp_solver
    f = s.step_function()
    assert tuple(f.name_in()) == STEP_INPUTS and tuple(f.name_out()) == STEP_OUTPUTS
    assert [f.size_in(i) for i in range(f.n_in())] == [
        (s.na, 1), (6, 1), (2, 1), (s.na, s.na), (1, 1), (s.nw, 1), (s.nw, 1), (s.ng, 1)]
    assert f.size_out(0) == (s.nu, 1) and f.size_out(4) == (1, 1)
    a0, pv, v0 = _data(comp, 0.03, 0.98, 0.1)
    x_ref, u_ref, P = comp.targets.exact((comp.trim.theta, comp.trim.v0 * 0.97))
    out = [np.asarray(o).ravel() for o in f(a0, x_ref, u_ref[:2], P, 0.1, s.layout.cold_guess(a0),
                                            np.zeros(s.nw), np.zeros(s.ng))]
    u0, w_next, lx_next, lg_next, status, w, lam_x, lam_g = out
    assert status[0] == 0
    np.testing.assert_array_equal(u0, s.layout.first_move(w))
    np.testing.assert_array_equal(w_next, s.layout.shift(w))
    np.testing.assert_array_equal(lx_next, s.layout.shift(lam_x))
    np.testing.assert_array_equal(lg_next, s.layout.shift_multipliers(lam_g))
    # the compiled form and the interpreted function agree
    sol = s.solve(pv, v0, s.layout.cold_guess(a0), np.zeros(s.nw), np.zeros(s.ng))
    np.testing.assert_allclose(sol.w, w, rtol=0, atol=1e-9)
    # another solver's step_function() builds the same step
    g = ref.ocp_solver.step_function()
    assert g.name_in() == f.name_in() and g.name_out() == f.name_out()


def test_generated_source_sets_hpipm_options(pair):
    src = generate_step_source(pair[1].ocp_solver.step_function())
    for k in HPIPM_UNSET_DEFAULTS:
        assert f"p.hpipm_options.{k} =" in src


def test_compiled_wind_fit_matches_python(pair):
    ref, comp = pair
    x = ref.targets.exact((ref.trim.theta, ref.trim.v0))[0]
    xn = x + np.array([1e-3, -2e-3, 1e-3, 5e-3, 0.0, 0.0])
    a = ref.ocp_solver.fit_wind(x, x[4:6], 0.1, xn)
    b = comp.ocp_solver.fit_wind(x, x[4:6], 0.1, xn)
    assert comp.ocp_solver._wind_fit is not None
    assert b == pytest.approx(a, rel=1e-12, abs=1e-14)


@pytest.mark.parametrize("scenario", ["heave-step", "pitch-step", "gust"])
def test_scenario_criteria_hold(scenario):
    from samara_ctrl.closed_loop.scenarios import run_scenario
    out = run_scenario("norberg", scenario, "mpc", loop="mimo", solver="rti-compiled")
    m = out["metrics"]
    assert m["criteria_hold"], m
    assert m["fallbacks"] == 0
    assert out["controller"].stats()["solver"] == "rti-compiled"


def _flagging(monkeypatch, when, flag):
    real = mpc_solver_mod.call_step

    def call_step(step, pv, na, nx, w0, lam_x0, lam_g0):
        w, lx, lg, fl, st = real(step, pv, na, nx, w0, lam_x0, lam_g0)
        if when():
            return (w * np.nan if flag == 2 else w), lx, lg, flag, f"forced {flag} (test)"
        return w, lx, lg, fl, st

    monkeypatch.setattr(mpc_solver_mod, "call_step", call_step)


@pytest.mark.parametrize("flag, kind", [(1, "solver_failures"), (2, "nan_steps"),
                                        (3, "solver_failures")])
def test_failed_step_falls_back_and_is_counted(cplant, pair, monkeypatch, flag, kind):
    from samara_ctrl.closed_loop import simulate_closed_loop
    ctrl = pair[1]
    tr = ctrl.trim
    bad = {10, 11, 25}
    _flagging(monkeypatch, lambda: ctrl.k in bad, flag)
    res = simulate_closed_loop(cplant, ctrl, 0.6, dt=0.02, trim=tr,
                               reference=lambda t: (tr.theta, tr.v0 * (0.97 if t >= 0.1 else 1)))
    st = ctrl.stats()
    assert res.fallbacks == ctrl.fallbacks == len(bad) == st[kind]
    assert [e["k"] for e in ctrl.fallback_log] == sorted(bad)
    assert all(e["action"] == "lqr" and "forced" in e["reason"] for e in ctrl.fallback_log)
    assert st["cold_restarts"] >= 1                   # a warm start that failed was retried
    assert np.all(np.isfinite(res.u_samples))


def test_qp_failure_of_the_generated_call_falls_back(cplant, pair, monkeypatch):
    ctrl = pair[1]
    ctrl.reset()
    x, _ = cplant.equilibrium(ctrl.trim)

    def failing(*args):
        raise RuntimeError("Error in Function::call for 'rti_step': Evaluation failed")

    monkeypatch.setattr(ctrl.ocp_solver, "_step", failing)
    u = ctrl(0.0, x, (ctrl.trim.theta, ctrl.trim.v0))
    assert np.all(np.isfinite(u))
    assert ctrl.fallbacks == 1 and ctrl.failures["solver"] == 1
    assert "QP" in ctrl.fallback_log[0]["reason"]


@pytest.mark.parametrize("kw, name", [
    ({"solver": "rti-compiled", "qpsol": "osqp"}, "qpsol"),
    ({"solver": "rti-compiled", "max_iter": 3}, "max_iter"),
    ({"solver": "rti-compield"}, "solver"),
    ({"solver": "ipopt", "qpsol": "hpipm"}, "qpsol"),
])
def test_bad_settings_name_the_option(kw, name):
    with pytest.raises(InputError, match=name):
        SolverSettings(**kw)


def test_rti_compiled_settings_defaults():
    st = SolverSettings(solver="rti-compiled")
    assert st.qp_solver == "hpipm" and st.iteration_limit == 1
    assert SolverSettings(solver="rti-compiled", qpsol="qrqp").qp_solver == "qrqp"


def test_plan_iterates_the_compiled_step(pair):
    ref, comp = pair
    x = comp.targets.exact((comp.trim.theta, comp.trim.v0))[0].copy()
    x[0] += 0.03
    target = (comp.trim.theta, comp.trim.v0 * 0.97)
    a, b = ref.plan(x, target, iterations=3), comp.plan(x, target, iterations=3)
    assert b["status"] == "Solve_Succeeded" and b["iterations"] == 3
    np.testing.assert_allclose(b["u"], a["u"], rtol=0, atol=TOL_MOVE)
    assert b["cost"] == pytest.approx(a["cost"], rel=1e-8)
