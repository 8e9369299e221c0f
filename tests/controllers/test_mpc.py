"""Nonlinear MPC (samara_ctrl.controllers.mpc): closed-loop tracking with the
fast solver, constraints, agreement with the LQR and with IPOPT, unreachable
references and the fallback path.

All closed loops run on the Norberg specimen at 50 Hz with N = 20.
"""

import math

import numpy as np
import pytest

from samara_ctrl.closed_loop import simulate_closed_loop
from samara_ctrl.controllers import UnreachableReference, controlled_plant, design_lqr
from samara_ctrl.controllers.mpc import DEFAULT_SOLVER, MPCController

DT = 0.02
T_STEP = 0.5
TOL_BOX = 1e-9          # applied commands: exactly inside the box
TOL_RATE = 1e-9         # applied moves: exactly inside the rate limit
TOL_ACT = 1e-6          # actuator states (integrated by CVODES)


@pytest.fixture(scope="module")
def cplant():
    return controlled_plant("norberg")


@pytest.fixture(scope="module")
def tr(cplant):
    from samara_ctrl.plant import trim
    return trim(cplant.params)


@pytest.fixture(scope="module")
def mpc_pitch(cplant, tr):
    return MPCController(cplant, "pitch", dt=DT, horizon=20, trim=tr)


@pytest.fixture(scope="module")
def mpc_heave(cplant, tr):
    return MPCController(cplant, "heave", dt=DT, horizon=20, trim=tr)


def pitch_step(tr, deg):
    return lambda t: (tr.theta + (math.radians(deg) if t >= T_STEP else 0.0), tr.v0)


def heave_step(tr, factor):
    return lambda t: (tr.theta, tr.v0 * (factor if t >= T_STEP else 1.0))


def assert_inputs_feasible(cplant, ctrl, res, x0_act):
    """Applied commands and actuator states inside the limits, moves inside the rate limits."""
    lo = np.array([cplant.servo.lower, cplant.drag.lower])
    hi = np.array([cplant.servo.upper, cplant.drag.upper])
    u = res.u_samples
    assert np.all(u >= lo[:, None] - TOL_BOX) and np.all(u <= hi[:, None] + TOL_BOX)
    act = res.response.states[4:6]
    assert np.all(act >= lo[:, None] - TOL_ACT) and np.all(act <= hi[:, None] + TOL_ACT)
    moves = np.diff(np.column_stack([x0_act, u]), axis=1)
    limit = ctrl.max_move[:, None]
    assert np.all(np.abs(moves) <= limit + TOL_RATE), np.abs(moves).max(axis=1)


def test_default_is_a_compiled_fast_solver(mpc_pitch):
    assert DEFAULT_SOLVER == "rti"
    assert mpc_pitch.solver == DEFAULT_SOLVER and mpc_pitch.N >= 20
    assert mpc_pitch.nw == 20 * (mpc_pitch.na + mpc_pitch.nu) + mpc_pitch.na
    assert mpc_pitch.name.startswith("mpc-rti")


def test_pitch_step_tracks(cplant, tr, mpc_pitch):
    ref = pitch_step(tr, 5.0)
    mpc_pitch.prepare(ref, 3.0)
    res = simulate_closed_loop(cplant, mpc_pitch, 3.0, dt=DT, trim=tr, reference=ref)
    t, th = res.response.time, res.response.states[0]
    target = tr.theta + math.radians(5.0) * (t >= T_STEP)
    late = t >= 2.0
    assert np.max(np.abs(th[late] - target[late])) <= math.radians(0.5)
    assert res.fallbacks == 0
    # the loop moved the flap and held the drag input
    assert np.ptp(res.u_samples[0]) > math.radians(1.0)
    np.testing.assert_allclose(res.u_samples[1], tr.cd0, atol=0)
    assert_inputs_feasible(cplant, mpc_pitch, res, np.array([tr.psi, tr.cd0]))
    st = mpc_pitch.stats()
    assert st["calls"] == 150 and st["iterations"]["max"] == 1
    assert np.isfinite(st["median_ms"]) and st["p99_ms"] >= st["median_ms"]


def test_heave_step_tracks_with_active_bound(cplant, tr, mpc_heave):
    ref = heave_step(tr, 0.9)
    mpc_heave.prepare(ref, 3.0)
    res = simulate_closed_loop(cplant, mpc_heave, 3.0, dt=DT, trim=tr, reference=ref)
    t, v0 = res.response.time, res.response.states[3]
    target = tr.v0 * np.where(t >= T_STEP, 0.9, 1.0)
    late = t >= 2.0
    assert np.max(np.abs(v0[late] - target[late])) <= 0.02 * np.abs(target[late]).min()
    assert res.fallbacks == 0
    np.testing.assert_allclose(res.u_samples[0], tr.psi, atol=0)
    # the transient drives cd0_cmd onto its lower limit (a constraint MPC must respect)
    assert res.u_samples[1].min() <= cplant.drag.lower + 1e-4
    assert_inputs_feasible(cplant, mpc_heave, res, np.array([tr.psi, tr.cd0]))


def test_rate_limit_is_respected_when_active(cplant, tr):
    # a slow servo (1 rad/s = 1.15 deg per sample) makes the rate constraint bind
    ctrl = MPCController(cplant, "pitch", trim=tr, rate_limits=(1.0, cplant.drag.rate_limit))
    ref = pitch_step(tr, 5.0)
    res = simulate_closed_loop(cplant, ctrl, 1.5, dt=DT, trim=tr, reference=ref)
    moves = np.abs(np.diff(res.u_samples[0]))
    assert moves.max() == pytest.approx(1.0 * DT, rel=1e-6)    # active ...
    assert_inputs_feasible(cplant, ctrl, res, np.array([tr.psi, tr.cd0]))  # ... and respected
    assert res.fallbacks == 0


def test_small_step_matches_lqr(cplant, tr, mpc_pitch):
    """No constraint active: the MPC (same Q, R, integrator, Riccati terminal
    cost) follows the LQR; without the increment weight it *is* the LQR."""
    ref = pitch_step(tr, 0.5)
    lqr = design_lqr(cplant, "pitch", dt=DT, trim=tr)
    mpc_pitch.prepare(ref, 2.0)
    r_lqr = simulate_closed_loop(cplant, lqr, 2.0, dt=DT, trim=tr, reference=ref)
    r_mpc = simulate_closed_loop(cplant, mpc_pitch, 2.0, dt=DT, trim=tr, reference=ref)
    d = np.abs(r_mpc.response.states[0] - r_lqr.response.states[0])
    assert np.max(d) < math.radians(0.1)
    assert np.max(d) < math.radians(0.05)
    pure = MPCController(cplant, "pitch", trim=tr, weights={"dpsi_cmd": math.inf})
    r_pure = simulate_closed_loop(cplant, pure, 2.0, dt=DT, trim=tr, reference=ref)
    d_pure = np.abs(r_pure.response.states[0] - r_lqr.response.states[0])
    assert np.max(d_pure) < math.radians(0.01)
    assert np.max(np.abs(r_pure.u_samples - r_lqr.u_samples)) < math.radians(0.05)


@pytest.mark.parametrize("loop, factor", [("heave-psi", 0.9), ("mimo", 0.9)])
def test_unreachable_reference_raises_before_simulation(cplant, tr, loop, factor):
    ctrl = MPCController(cplant, loop, trim=tr)
    ref = heave_step(tr, factor)
    with pytest.raises(UnreachableReference, match="reachable") as exc:
        ctrl.prepare(ref, 2.0)                           # before any simulation
    msg = str(exc.value)
    assert "m/s" in msg and ("range" in msg or "spans" in msg)
    assert ctrl.k == 0                                   # the controller never ran
    with pytest.raises(UnreachableReference):
        ctrl.target(ref(1.0))


def inject_failures(monkeypatch, ctrl, when):
    """Declare the solves of some samples failed: the solver call raises there.

    ``when`` is a set of sample indices (counted from ``reset()``) or
    ``fn(k) -> bool``.  The failure goes through the controller's own path
    (an exception from the solver call -> fallback), as a crashed solver would.
    """
    real = ctrl.ocp_solver.solve
    hit = when if callable(when) else (lambda k: k in when)

    def solve(*args, **kwargs):
        if hit(ctrl.k):
            raise RuntimeError(f"injected failure at sample {ctrl.k} (test)")
        return real(*args, **kwargs)

    monkeypatch.setattr(ctrl.ocp_solver, "solve", solve)


@pytest.mark.parametrize("fallback", ["hold", "lqr"])
def test_injected_failure_falls_back(cplant, tr, fallback, monkeypatch):
    bad = {30, 31, 32, 60}
    ctrl = MPCController(cplant, "pitch", trim=tr, fallback=fallback)
    inject_failures(monkeypatch, ctrl, bad)
    ref = pitch_step(tr, 2.0)
    res = simulate_closed_loop(cplant, ctrl, 2.0, dt=DT, trim=tr, reference=ref)
    assert res.fallbacks == len(bad) == ctrl.fallbacks == ctrl.stats()["exceptions"]
    assert [e["k"] for e in ctrl.fallback_log] == sorted(bad)
    assert all("injected" in e["reason"] and e["action"] == fallback for e in ctrl.fallback_log)
    assert res.t_samples.size == 100                     # the run completed
    if fallback == "hold":
        for k in (30, 31, 32, 60):
            np.testing.assert_array_equal(res.u_samples[:, k], res.u_samples[:, k - 1])
    assert_inputs_feasible(cplant, ctrl, res, np.array([tr.psi, tr.cd0]))
    th = res.response.states[0]
    assert abs(th[-1] - (tr.theta + math.radians(2.0))) < math.radians(0.1)
    # a predicate too
    ctrl2 = MPCController(cplant, "pitch", trim=tr)
    inject_failures(monkeypatch, ctrl2, lambda k: k == 5)
    res2 = simulate_closed_loop(cplant, ctrl2, 0.2, dt=DT, trim=tr)
    assert res2.fallbacks == 1


def test_no_failure_injection_hook_in_the_library(cplant, tr):
    with pytest.raises(TypeError, match="inject_failure_at.*valid"):
        MPCController(cplant, "pitch", trim=tr, inject_failure_at={3})


def test_solver_failure_is_caught(cplant, tr, monkeypatch):
    ctrl = MPCController(cplant, "pitch", trim=tr)

    def boom(*args, **kwargs):
        raise RuntimeError("solver exploded")

    ctrl.reset()
    x, _ = cplant.equilibrium(tr)
    monkeypatch.setattr(ctrl.ocp_solver, "nlpsol", boom)
    u = ctrl(0.0, x, (tr.theta, tr.v0))
    np.testing.assert_array_equal(u, [tr.psi, tr.cd0])
    assert ctrl.fallbacks == 1 and "exploded" in ctrl.fallback_log[0]["reason"]


def test_ipopt_and_fast_solver_agree_on_first_move(cplant, tr, mpc_pitch):
    ip = MPCController(cplant, "pitch", solver="ipopt", trim=tr)
    x, _ = cplant.equilibrium(tr)
    x = x.copy()
    x[0] += math.radians(3.0)
    x[1] += 0.5
    ref = (tr.theta + math.radians(1.0), tr.v0)
    a = ip.plan(x, ref)
    assert a["status"] == "Solve_Succeeded"
    # RTI iterated at one state converges to the NLP solution ...
    b = mpc_pitch.plan(x, ref, iterations=4)
    assert abs(a["u"][0] - b["u"][0]) < math.radians(1e-3)
    assert a["cost"] == pytest.approx(b["cost"], rel=1e-6)
    np.testing.assert_allclose(a["X"], b["X"], atol=1e-6)
    # ... and its single real-time step is already close
    c = mpc_pitch.plan(x, ref, iterations=1)
    assert abs(a["u"][0] - c["u"][0]) < math.radians(0.1)
    # converged SQP with the same QP solver
    sq = MPCController(cplant, "pitch", solver="sqp", trim=tr)
    d = sq.plan(x, ref)
    assert abs(a["u"][0] - d["u"][0]) < math.radians(1e-3)


@pytest.fixture(scope="module")
def ipopt_mimo(cplant, tr):
    return MPCController(cplant, "mimo", solver="ipopt", trim=tr)


@pytest.mark.parametrize("solver, qpsol", [("rti", "qrqp"), ("rti", "osqp"), ("fatrop", None)])
def test_other_fast_options_agree_with_ipopt(cplant, tr, ipopt_mimo, solver, qpsol):
    ip = ipopt_mimo
    fast = MPCController(cplant, "mimo", solver=solver, qpsol=qpsol, trim=tr)
    x, _ = cplant.equilibrium(tr)
    x = x.copy()
    x[0] -= math.radians(2.0)
    ref = (tr.theta, tr.v0 * 1.03)
    a = ip.plan(x, ref)
    b = fast.plan(x, ref, iterations=10)
    np.testing.assert_allclose(b["u"], a["u"], atol=2e-5)


def test_bad_arguments(cplant):
    with pytest.raises(ValueError, match="loop"):
        MPCController(cplant, "yaw")
    with pytest.raises(ValueError, match="solver"):
        MPCController(cplant, "pitch", solver="snopt")
    with pytest.raises(ValueError, match="qpsol"):
        MPCController(cplant, "pitch", solver="rti", qpsol="gurobi")
    with pytest.raises(ValueError, match="weight"):
        MPCController(cplant, "pitch", weights={"thetaa": 1.0})
    with pytest.raises(ValueError, match="horizon"):
        MPCController(cplant, "pitch", horizon=0)
    with pytest.raises(ValueError, match="fallback"):
        MPCController(cplant, "pitch", fallback="pray")


def test_problem_and_settings_objects_equal_keyword_overrides(cplant, tr):
    from samara_ctrl.controllers import MPCProblem, SolverSettings, build_solver
    kw = MPCController(cplant, "mimo", dt=DT, horizon=10, solver="ipopt", fallback="hold",
                       trim=tr)
    obj = MPCController(problem=MPCProblem(cplant, "mimo", dt=DT, horizon=10, trim=tr),
                        settings=SolverSettings(solver="ipopt", fallback="hold"))
    assert kw.problem == obj.problem and kw.settings == obj.settings
    assert kw.name == obj.name == "mpc-ipopt-mimo" and kw.qpsol is None
    x, _ = cplant.equilibrium(tr)
    x = x.copy()
    x[0] += math.radians(1.0)
    a, b = kw.plan(x, (tr.theta, tr.v0)), obj.plan(x, (tr.theta, tr.v0))
    np.testing.assert_array_equal(a["u"], b["u"])
    # overrides on top of the objects; the solver alone from the builder
    sq = MPCController(problem=obj.problem, settings=obj.settings, solver="sqp", fallback="lqr")
    assert sq.settings.qp_solver == "hpipm" and sq.fallback == "lqr" and sq.N == 10
    s = build_solver(obj.problem)
    assert s.settings.solver == "rti" and s.nw == obj.nw


def test_unknown_option_is_named_with_the_valid_ones(cplant, tr):
    from samara_ctrl.errors import SamaraError
    with pytest.raises(TypeError) as exc:
        MPCController(cplant, "pitch", trim=tr, horizn=10)
    msg = str(exc.value)
    assert isinstance(exc.value, SamaraError)
    assert "'horizn'" in msg and "'horizon'" in msg and "'solver'" in msg
