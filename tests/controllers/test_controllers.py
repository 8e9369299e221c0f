"""Actuators, the controlled plant, the sampled-data loop, LQR designs,
margins, scenarios and unreachable references."""

import json
import math

import numpy as np
import pytest

from samara_ctrl.closed_loop import (dryden_turbulence, gust_one_minus_cos, gust_step,
                                     simulate_closed_loop)
from samara_ctrl.controllers import (DragActuator, FlapServo, UnreachableReference,
                                     controlled_plant, design_lqr, reference_trim, steady_map)
from samara_ctrl.plant import get_model, simulate, trim
from samara_ctrl.closed_loop import OpenLoop, run_scenario


@pytest.fixture(scope="module")
def cp():
    return controlled_plant("norberg")


@pytest.fixture(scope="module")
def tr(cp):
    return trim(cp.params)


# ---------------------------------------------------------------- actuators
def test_servo_lag_rate_limit_and_saturation():
    s = FlapServo()
    import casadi as ca
    x, c = ca.SX.sym("x"), ca.SX.sym("c")
    f = ca.Function("f", [x, c], [s.rhs(x, c)])
    assert float(f(0.0, 0.001)) == pytest.approx(0.001 / 0.02)          # linear lag
    assert float(f(0.0, 1.0)) == pytest.approx(s.rate_limit)            # rate limited
    assert float(f(s.upper, 1.0)) == pytest.approx(0.0)                 # saturated command
    assert s.upper == pytest.approx(math.radians(15)) and s.tau == 0.02
    d = DragActuator()
    assert (d.lower, d.upper) == (0.02, 1.0)


def test_actuators_are_python_control_systems():
    import control as ct
    sys = FlapServo().nlsys()
    assert isinstance(sys, ct.NonlinearIOSystem)
    assert sys.input_labels == ["psi_cmd"] and sys.state_labels == ["psi"]
    r = ct.input_output_response(sys, np.linspace(0, 0.2, 201), 0.05, 0.0)
    assert r.outputs[-1] == pytest.approx(0.05, rel=1e-3)
    assert r.outputs[20] == pytest.approx(0.05 * (1 - math.exp(-0.02 / 0.02)), rel=2e-2)


@pytest.mark.parametrize("kw, msg", [({"tau": 0.0}, "'tau' must be a positive"),
                                     ({"lower": 0.3, "upper": 0.1}, "need finite lower < upper")])
def test_bad_actuator_parameters(kw, msg):
    with pytest.raises(ValueError, match=msg):
        FlapServo(**kw)


def test_controlled_plant_reuses_the_model(cp, tr):
    x = np.array([0.3, 0.1, 80.0, -0.8, 0.02, 0.15])
    u = np.array([0.05, 0.2, 0.1])
    xd = np.asarray(cp.f(x, u, cp.p)).ravel()
    xd4 = np.asarray(get_model().f(x[:4], [x[4], x[5], u[2]], cp.p)).ravel()
    assert np.allclose(xd[:4], xd4, rtol=1e-14)
    assert xd[4] == pytest.approx((0.05 - 0.02) / 0.02)
    assert xd[5] == pytest.approx((0.2 - 0.15) / 0.05)
    xe, ue = cp.equilibrium(tr)
    assert np.max(np.abs(np.asarray(cp.f(xe, ue, cp.p)))) < 1e-8


def test_interconnected_blocks_match_compiled(cp, tr):
    sys = cp.interconnected()
    x = np.array([0.3, 0.1, 80.0, -0.8, 0.02, 0.15])
    u = np.array([0.05, 0.2, 0.1])
    assert np.allclose(sys._rhs(0, x, u), np.asarray(cp.f(x, u, cp.p)).ravel(), rtol=1e-12)


def test_sampled_loop_open_loop_matches_simulator(cp, tr):
    res = simulate_closed_loop(cp, OpenLoop(cp, tr), 1.0, x0=np.concatenate(
        [[0.5, 0.0, 60.0, -0.5], [tr.psi, tr.cd0]]), trim=tr)
    ref = simulate(cp.params, t_eval=res.response.time, x0=[0.5, 0.0, 60.0, -0.5])
    assert np.allclose(res.response.states[:4], ref.states, rtol=1e-6, atol=1e-5)
    assert res.response.state_labels == ["theta", "theta_dot", "phi_dot", "v0", "psi", "cd0"]
    assert res.response.input_labels == ["psi_cmd", "cd0_cmd", "w"]


def test_gusts():
    g = gust_one_minus_cos(0.5, 0.4, 0.5)
    assert g(0.7) == pytest.approx(0.5) and g(0.4) == 0 and g(1.0) == 0
    assert gust_step(1.0, 0.2)(1.5) == 0.2
    d1, d2 = dryden_turbulence(0.3, seed=1), dryden_turbulence(0.3, seed=1)
    t = np.linspace(0, 10, 2001)
    assert np.array_equal(d1(t), d2(t))
    assert np.std(d1(t)) == pytest.approx(0.3, rel=0.5)


# ---------------------------------------------------------------- reachability
def test_steady_maps_and_unreachable_heave_through_psi(cp, tr):
    m = steady_map(cp, "cd0")
    assert np.all(np.diff(m.v0) < 0)                      # monotonic: more drag, faster descent
    mp = steady_map(cp, "psi")
    lo, hi = mp.range("v0")
    assert hi < 0.9 * tr.v0          # even the slowest psi-trim descends faster than the target
    with pytest.raises(UnreachableReference,
                       match=r"not reachable in steady state through psi.*reachable v0 range is "
                             r"\[-1\.4\d+, -0\.77\d+\] m/s"):
        reference_trim(cp, "heave-psi", v0_ref=0.9 * tr.v0)
    t1 = reference_trim(cp, "heave", v0_ref=0.9 * tr.v0)
    assert t1.v0 == pytest.approx(0.9 * tr.v0, rel=1e-9) and 0.02 < t1.cd0 < tr.cd0


def test_mimo_reference_that_needs_too_little_drag(cp, tr):
    with pytest.raises(UnreachableReference, match="not reachable in steady state.*cd0 in"):
        reference_trim(cp, "mimo", theta_ref=tr.theta, v0_ref=0.9 * tr.v0)


# ---------------------------------------------------------------- LQR
@pytest.mark.parametrize("loop", ["pitch", "heave", "mimo"])
def test_lqr_designs_stable_with_margins(cp, loop):
    c = design_lqr(cp, loop)
    assert np.all(np.abs(c.closed_loop_eigenvalues) < 1)
    m = c.margins()
    for ch in c.summary()["inputs"]:
        assert m[ch]["phase_margin_deg"] > 30
        assert m[ch]["disk_margin"] > 0.3
    if loop == "mimo":
        assert m["mimo_disk_margin"]["disk_margin"] > 0.2
    ss = c.ss
    assert ss.dt == 0.02 and ss.noutputs == len(c.inputs)


@pytest.mark.parametrize("loop", ["pitch", "heave", "mimo"])
def test_lqr_gain_margins_are_conventional(cp, loop):
    """No -179 dB round-off at the integrator's pole z = 1: an unbounded margin is None
    with an 'inf' note, and a finite upper margin is where k L puts a closed-loop pole
    on the unit circle."""
    import control as ct
    from samara_ctrl.controllers.margins import channel_loop
    c = design_lqr(cp, loop)
    m = c.margins()
    for j, ch in enumerate(c.summary()["inputs"]):
        down, up = m[ch]["gain_margin_down_db"], m[ch]["gain_margin_up_db"]
        assert down is None and m[ch]["notes"]["gain_margin_down_db"].startswith("inf")
        assert up is not None and 0 < up < 40
        L = channel_loop(c, j)
        for k, stable in ((0.999, True), (1.001, False)):
            g = 10 ** (up / 20) * k
            poles = ct.feedback(g * L, 1).poles()
            assert bool(np.all(np.abs(poles) < 1)) is stable, (ch, k)


@pytest.mark.parametrize("controller", ["lqr", "mpc"])
@pytest.mark.parametrize("scenario", ["heave-step", "pitch-step", "gust"])
def test_scenarios_hold(scenario, controller):
    out = run_scenario("norberg", scenario, controller)
    m = out["metrics"]
    assert m["criteria_hold"], m
    assert m["input_limit_violation"] == 0.0
    for key in ("settled", "settling_time", "overshoot", "steady_error", "peak_deviation",
                "input_limit_violation", "fallbacks", "solve_time_ms"):
        assert key in m
    json.dumps(m)


def test_open_loop_fails_the_steps():
    assert not run_scenario("norberg", "pitch-step", "open")["metrics"]["criteria_hold"]


def test_cli_closed_loop_outputs(tmp_path, capsys):
    from samara_ctrl.cli import main
    js, cs, pn = tmp_path / "m.json", tmp_path / "r.csv", tmp_path / "p.png"
    rc = main(["closed-loop", "norberg", "--controller", "lqr", "--scenario", "pitch-step",
               "--t-end", "2.5", "--json", str(js), "--csv", str(cs), "--plot", str(pn)])
    assert rc == 0 and "criteria HOLD" in capsys.readouterr().out
    m = json.loads(js.read_text())
    for key in ("settled", "settling_time", "overshoot", "steady_error", "peak_deviation",
                "input_limit_violation", "fallbacks", "solve_time_ms"):
        assert key in m
    assert set(m["solve_time_ms"]) == {"median", "p99", "max"}
    assert cs.read_text().splitlines()[0] == "t,theta,theta_dot,phi_dot,v0,psi,cd0,psi_cmd,cd0_cmd,w"
    assert pn.stat().st_size > 10_000


def test_cli_unreachable_reference_is_one_line_error(capsys):
    from samara_ctrl.cli import main
    rc = main(["closed-loop", "norberg", "--controller", "lqr", "--scenario", "heave-step",
               "--loop", "heave-psi"])
    err = capsys.readouterr().err
    assert rc == 1 and err.count("\n") == 1
    assert "not reachable" in err and "reachable v0 range is [" in err


def test_lqr_without_a_riccati_solution_is_a_clear_error():
    """psi = -17 deg, C_D0 = 4e-4 (norberg): the 312 rad/s pitch mode at 50 Hz has no
    finite DARE solution; the toolbox says so instead of numpy's LinAlgError."""
    import math
    from samara_ctrl.controllers.lqr import LQRDesignError
    from samara_ctrl.errors import SolverError
    from samara_ctrl.plant import trim
    cp = controlled_plant("norberg")
    tr = trim(cp.params, math.radians(-17), 4e-4)
    with pytest.raises(LQRDesignError, match=r"no pitch LQR for 'norberg' at psi = -17 deg.*"
                                             r"Riccati.*312 rad/s") as e:
        design_lqr(cp, "pitch", trim=tr)
    assert isinstance(e.value, SolverError)
