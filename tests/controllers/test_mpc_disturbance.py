"""The MPC under sustained disturbances (issue #15 defect 7): +-3 m/s vertical
wind steps, solver messages as counted statistics, references that become
unreachable mid-run, varying references without trim solves, actuator boxes
that exclude the trim; and (defect 8) a scenario loop that cannot act on the
scenario's channel.
"""

import math
import warnings

import numpy as np
import pytest

from samara_ctrl.closed_loop import (ScenarioLoopError, gust_step, make_controller, run_scenario,
                                     simulate_closed_loop)
from samara_ctrl.controllers import (ActuatorRangeError, DragActuator, FlapServo, LimitedCommands,
                                     StepFailure, controlled_plant, design_lqr)
from samara_ctrl.controllers.mpc import MPCController

DT = 0.02
T_END = 2.5
TOL = 1e-9


@pytest.fixture(scope="module")
def cplant():
    return controlled_plant("norberg")


@pytest.fixture(scope="module")
def tr(cplant):
    from samara_ctrl.plant import trim
    return trim(cplant.params)


def _violations(cplant, ctrl, res, tr):
    """Samples whose applied command leaves the box or moves faster than the rate limit."""
    lo = np.array([cplant.servo.lower, cplant.drag.lower])[:, None]
    hi = np.array([cplant.servo.upper, cplant.drag.upper])[:, None]
    u = res.u_samples
    box = np.any((u < lo - TOL) | (u > hi + TOL), axis=0)
    moves = np.abs(np.diff(np.column_stack([[tr.psi, tr.cd0], u]), axis=1))
    rate = np.any(moves > ctrl.max_move[:, None] + TOL, axis=0)
    return int(np.sum(box)), int(np.sum(rate))


def _dtheta(res, tr):
    return float(np.degrees(np.max(np.abs(res.response.states[0] - tr.theta))))


@pytest.mark.parametrize("loop", ["pitch", "mimo"])
@pytest.mark.parametrize("amp", [3.0, -3.0])
def test_wind_step_inputs_stay_inside_limits(cplant, tr, loop, amp):
    gust = gust_step(0.5, amp)
    ctrl = MPCController(cplant, loop, trim=tr)               # the defaults
    assert ctrl.fallback == "lqr" and ctrl.estimate_wind
    res = simulate_closed_loop(cplant, ctrl, T_END, dt=DT, trim=tr, gust=gust)
    assert _violations(cplant, ctrl, res, tr) == (0, 0)
    st = ctrl.stats()
    # every fallback is counted once, by kind, and in the result
    kinds = ("solver_failures", "nan_steps", "infeasible_moves", "exceptions")
    assert res.fallbacks == ctrl.fallbacks == sum(st[k] for k in kinds) == len(ctrl.fallback_log)
    assert res.stats["fallbacks"] == ctrl.fallbacks
    # the wind estimate found the step
    assert st["wind_estimate"]["last"] == pytest.approx(amp, abs=0.05)
    # a failed warm start is retried cold in the same sample: no RTI failure reaches
    # the LQR fallback (before: 47-97 fallbacks per run on the downdrafts)
    assert st["fallbacks"] == 0, ctrl.fallback_log[:3]


@pytest.mark.parametrize("amp", [3.0, -3.0, 2.0, -2.0])
def test_wind_step_theta_no_worse_than_lqr(cplant, tr, amp):
    gust = gust_step(0.5, amp)
    lqr = design_lqr(cplant, "pitch", dt=DT, trim=tr)
    mpc = MPCController(cplant, "pitch", trim=tr)
    r_lqr = simulate_closed_loop(cplant, lqr, T_END, dt=DT, trim=tr, gust=gust)
    r_mpc = simulate_closed_loop(cplant, mpc, T_END, dt=DT, trim=tr, gust=gust)
    assert _dtheta(r_mpc, tr) <= _dtheta(r_lqr, tr) + 1e-6, (_dtheta(r_mpc, tr),
                                                             _dtheta(r_lqr, tr))
    assert _violations(cplant, mpc, r_mpc, tr) == (0, 0)


def test_solver_messages_do_not_reach_stderr(cplant, tr, capfd):
    # a downdraft whose warm-started RTI steps fail (NaN from the QP, non-regular
    # sensitivities) unless retried cold; without the retry (a hold-fallback MPC
    # that keeps failing would print) nothing reaches stdout / stderr either
    ctrl = MPCController(cplant, "mimo", trim=tr, estimate_wind=True,
                         weights={"v0": 0.005, "int_v0": 0.0015})   # the LQR's v0 scales
    capfd.readouterr()
    res = simulate_closed_loop(cplant, ctrl, T_END, dt=DT, trim=tr, gust=gust_step(0.5, -3.0))
    out, err = capfd.readouterr()
    assert err == "" and out == ""
    st = ctrl.stats()
    assert st["cold_restarts"] + st["fallbacks"] > 0
    assert res.fallbacks == ctrl.fallbacks == (st["nan_steps"] + st["solver_failures"]
                                               + st["infeasible_moves"])


def test_failed_warm_start_is_retried_cold(cplant, tr, monkeypatch):
    """A warm-started solve that fails is solved again from a cold start in the same
    sample; only when that fails too does the LQR take over."""
    ctrl = MPCController(cplant, "mimo", trim=tr)
    real = ctrl.ocp_solver.solve
    calls = []

    def flaky(pv, v0, w0, lx, lg, **kw):
        calls.append(bool(np.any(lx)) or bool(np.any(lg)))
        if len(calls) == 5:                   # one warm-started call fails
            raise StepFailure("nan", "non-finite solution (test)")
        return real(pv, v0, w0, lx, lg, **kw)

    monkeypatch.setattr(ctrl.ocp_solver, "solve", flaky)
    res = simulate_closed_loop(cplant, ctrl, 0.2, dt=DT, trim=tr)
    st = ctrl.stats()
    assert st["cold_restarts"] == 1 and res.fallbacks == 0
    assert len(calls) == 11                   # 10 samples + the retry


@pytest.mark.parametrize("amp", [3.0, -3.0])
def test_mimo_wind_step_acceptance(cplant, tr, amp):
    """Issue #15 acceptance, mimo (the gust scenario's loop), +-3 m/s steps: 0 box / rate
    violations in the applied commands, fallbacks counted; peak theta deviation no worse
    than the LQR's within 0.05 deg on the updraft.  On the downdraft the LQR's first
    command breaks the command rate limit (the flap command jumps to the box bound) and
    no rate-admissible command sequence reaches its peak: the MPC is held to the best
    admissible peak instead (measured by a scan of admissible first moves in
    benchmarks/bench_mpc_wind.py: 60.05 deg against the LQR's 59.67 deg)."""
    gust = gust_step(0.5, amp)
    lqr = design_lqr(cplant, "mimo", dt=DT, trim=tr)
    mpc = MPCController(cplant, "mimo", trim=tr)              # the defaults
    r_lqr = simulate_closed_loop(cplant, lqr, T_END, dt=DT, trim=tr, gust=gust)
    r_mpc = simulate_closed_loop(cplant, mpc, T_END, dt=DT, trim=tr, gust=gust)
    limited = LimitedCommands(design_lqr(cplant, "mimo", dt=DT, trim=tr), cplant, tr, DT)
    r_lim = simulate_closed_loop(cplant, limited, T_END, dt=DT, trim=tr, gust=gust)
    assert _violations(cplant, mpc, r_lim, tr) == (0, 0)
    # at equal applied-input limits the MPC is no worse than the LQR
    assert _dtheta(r_mpc, tr) <= _dtheta(r_lim, tr) + 0.05, (_dtheta(r_mpc, tr),
                                                             _dtheta(r_lim, tr))
    assert _violations(cplant, mpc, r_mpc, tr) == (0, 0)
    st = mpc.stats()
    kinds = ("solver_failures", "nan_steps", "infeasible_moves", "exceptions")
    assert r_mpc.fallbacks == sum(st[k] for k in kinds) == len(mpc.fallback_log) == 0
    # the LQR's command breaks the rate limit at the step (its one violation)
    assert _violations(cplant, mpc, r_lqr, tr)[1] >= 1
    th_m, th_l = _dtheta(r_mpc, tr), _dtheta(r_lqr, tr)
    if amp > 0:
        assert th_m <= th_l + 0.05, (th_m, th_l)
    else:
        assert th_m <= 60.10 and th_m <= th_l + 0.45, (th_m, th_l)
    # and the whole response is better: RMS theta deviation well below the LQR's
    rms = [float(np.sqrt(np.mean(np.degrees(r.response.states[0] - tr.theta) ** 2)))
           for r in (r_mpc, r_lqr)]
    assert rms[0] < 0.6 * rms[1], rms


@pytest.mark.parametrize("loop", ["heave-psi", "mimo"])
def test_unreachable_reference_mid_run_saturates(cplant, tr, loop):
    ctrl = MPCController(cplant, loop, trim=tr)

    def ref(t):              # 10 % slower descent from t = 0.5 s: unreachable for both loops
        return (tr.theta, tr.v0 * (0.9 if t >= 0.5 else 1.0))

    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        res = simulate_closed_loop(cplant, ctrl, 1.5, dt=DT, trim=tr, reference=ref)
    ws = [str(w.message) for w in rec if issubclass(w.category, RuntimeWarning)]
    assert res.t_samples.size == 75                     # the run completed
    assert len(ws) == 1, ws
    assert "not reachable" in ws[0] and "saturated to the nearest reachable" in ws[0]
    assert f"v0={0.9 * tr.v0:.4f} m/s" in ws[0]
    st = ctrl.stats()
    assert st["saturated_refs"] == 50                   # every sample from t = 0.5 s
    x_ref, _, reached, sat = ctrl.table.lookup(ref(1.0))
    assert sat and reached[1] < 0.9 * tr.v0             # faster than asked: the nearest it can
    if loop == "heave-psi":
        lo, hi = ctrl.table.range
        assert reached[1] == pytest.approx(hi)
    assert _violations(cplant, ctrl, res, tr) == (0, 0)


def test_varying_reference_needs_no_trim_solve(cplant, tr, monkeypatch):
    ctrl = MPCController(cplant, "pitch", trim=tr)
    from samara_ctrl.controllers import reachability
    exact = reachability.reference_trim(cplant, "pitch", theta_ref=tr.theta + math.radians(2.0))
    calls = []

    def counting(*a, **k):
        calls.append(a)
        raise AssertionError("a trim solve in the loop")

    monkeypatch.setattr(reachability, "target_trim", counting)

    def ref(t):
        return (tr.theta + math.radians(2.0) * math.sin(2 * math.pi * t), tr.v0)

    res = simulate_closed_loop(cplant, ctrl, 1.0, dt=DT, trim=tr, reference=ref)
    assert calls == [] and res.fallbacks == 0
    assert len(ctrl.targets.online_cache) >= 20         # many distinct references
    # the interpolated target is the exact trim
    x_ref, u_ref, reached, sat = ctrl.table.lookup((exact.theta, tr.v0))
    assert not sat
    x_exact, u_exact = cplant.equilibrium(exact)
    np.testing.assert_allclose(x_ref, x_exact, rtol=0, atol=1e-7)
    np.testing.assert_allclose(u_ref[:2], u_exact[:2], rtol=0, atol=1e-7)


@pytest.mark.parametrize("kind", ["mpc", "lqr"])
def test_actuator_range_excluding_trim_is_refused(tr, kind):
    cp = controlled_plant("norberg", drag=DragActuator(lower=0.2, upper=1.0))
    assert tr.cd0 < 0.2
    with pytest.raises(ActuatorRangeError) as exc:
        make_controller(kind, cp, "pitch", tr)
    msg = str(exc.value)
    assert "drag actuator" in msg and "[0.2, 1]" in msg and f"cd0 = {tr.cd0:.4g}" in msg
    assert "'norberg'" in msg
    cp2 = controlled_plant("norberg", servo=FlapServo(lower=math.radians(2.0),
                                                      upper=math.radians(15.0)))
    with pytest.raises(ActuatorRangeError, match=r"flap servo's range \[2, 15\] deg"):
        MPCController(cp2, "pitch", trim=tr)


def test_scenario_loop_must_act_on_its_channel(capsys):
    with pytest.raises(ScenarioLoopError) as exc:
        run_scenario("norberg", "pitch-step", "lqr", loop="heave")
    msg = str(exc.value)
    assert "'heave'" in msg and "'pitch-step'" in msg and "theta" in msg and "pitch or mimo" in msg
    with pytest.raises(ScenarioLoopError, match="heave-step.*v0"):
        run_scenario("norberg", "heave-step", "lqr", loop="pitch")
    from samara_ctrl.cli import main
    rc = main(["closed-loop", "norberg", "--scenario", "pitch-step", "--loop", "heave"])
    err = capsys.readouterr().err
    assert rc != 0 and err.count("\n") == 1 and "does not act on" in err
