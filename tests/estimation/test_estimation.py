"""State estimation (issue #13): the EKF on the model's own AD Jacobians, observability
of each sensor set, NEES/NIS consistency, and output feedback in the closed loop."""

import dataclasses
import math

import casadi as ca
import numpy as np
import pytest

from samara_ctrl.closed_loop import OpenLoop, run_scenario, simulate_closed_loop
from samara_ctrl.controllers import controlled_plant
from samara_ctrl.errors import InputError
from samara_ctrl.estimation import (EKF, SENSOR_SETS, SensorSet, nees_nis, observability,
                                    require_observable)
from samara_ctrl.plant import trim


@pytest.fixture(scope="module")
def cp():
    return controlled_plant("norberg")


@pytest.fixture(scope="module")
def tr(cp):
    return trim(cp.params)


@pytest.fixture(scope="module")
def ekf(cp, tr):
    return EKF(cp, "imu-baro", 0.02, trim=tr, compiled=False)


def test_ekf_function_is_one_sx_function_with_the_documented_signature(ekf):
    f = ekf.function
    assert f.is_a("SXFunction") and f.name() == "ekf_step"
    assert f.name_in() == ["xhat", "P", "u", "y", "q", "r"]
    assert f.name_out() == ["xhat_next", "P_next", "innovation", "S"]
    n, m = ekf.n, ekf.m
    assert [f.size_in(i) for i in range(6)] == [(n, 1), (n, n), (2, 1), (m, 1), (n, 1), (m, 1)]
    assert [f.size_out(i) for i in range(4)] == [(n, 1), (n, n), (m, 1), (m, m)]
    assert not f.has_free()
    assert ekf.state_names == ["theta", "theta_dot", "phi_dot", "v0", "psi", "cd0", "z", "w",
                               "gyro_x_bias", "gyro_y_bias", "gyro_z_bias"]
    assert ekf.channels == ["gyro_x", "gyro_y", "gyro_z", "attitude", "baro"]


def test_transition_jacobian_is_the_derivative_of_the_rk4_step(ekf, cp, tr):
    xe, ue = cp.equilibrium(tr)
    x = np.concatenate([xe, [1.0, 0.1, 0.002, -0.001, 0.003]])
    x[:4] += [0.01, 0.2, -1.0, 0.02]
    u = ue[:2] + [0.01, 0.02]
    J = np.asarray(ekf.transition_jacobian(x, u))
    fd = np.zeros_like(J)
    for j in range(ekf.n):
        h = 1e-6 * max(1.0, abs(x[j]))
        d = np.zeros(ekf.n)
        d[j] = h
        fd[:, j] = (np.asarray(ekf.transition(x + d, u)) - np.asarray(ekf.transition(x - d, u))
                    ).ravel() / (2 * h)
    assert np.allclose(J, fd, rtol=1e-5, atol=1e-6 * np.abs(J).max())
    # and one sample of the RK4 agrees with the model integrated accurately
    from samara_ctrl.plant.simulation import zoh_integrator
    F = zoh_integrator(cp.f, 0.02, 1, 1e-10, 1e-12)
    xf = np.asarray(F(x0=x[:6], p=np.concatenate([u, [x[7], x[7]], cp.p]))["xf"]).ravel()
    step = np.asarray(ekf.transition(x, u)).ravel()[:6]
    assert np.all(np.abs(step - xf) <= 1e-3 * np.abs(xf - x[:6]) + 1e-9), (step - xf, xf - x[:6])


def test_body_rates_are_the_models_own_kinematics(cp):
    """Euler's equations with I_x = 0 and these body rates give back the model's Eq. 11."""
    from samara_ctrl.estimation import body_rates
    from samara_ctrl.plant import PARAM_NAMES, get_model
    model = get_model(cp.n_nodes)
    x = np.array([0.3, 0.4, 80.0, -0.8])
    u = np.array([0.05, 0.15, 0.1])
    p = cp.p
    xdot = np.asarray(model.f(x, u, p)).ravel()
    xs = ca.SX.sym("x", 4)
    om = body_rates()(xs[0], xs[1], xs[2], u[0] + p[PARAM_NAMES.index("psi0")])
    omdot = np.asarray(ca.Function("d", [xs], [ca.jtimes(om, xs, ca.DM(xdot))])(x)).ravel()
    w = np.asarray(ca.Function("o", [xs], [om])(x)).ravel()
    _, _, my, mz = np.asarray(model.loads(x, u, p)).ravel()
    pr = dict(zip(PARAM_NAMES, p))
    inertia = pr["f"] * pr["mass"] * pr["radius"] ** 2 / 3
    assert inertia * (omdot[1] - w[2] * w[0]) == pytest.approx(my, rel=1e-9)
    assert inertia * (omdot[2] + w[0] * w[1]) == pytest.approx(mz, rel=1e-9)


def test_ekf_on_noise_free_data_converges_to_the_truth(cp, tr):
    clean = SensorSet("clean", tuple(dataclasses.replace(
        s, bias=0.0, bias_rw=0.0, quantum=0.0,
        **({"noise_sd": 0.0} if s.noise_sd is not None else {"noise_density": 0.0}))
        for s in SENSOR_SETS["imu-range"]))
    xe, _ = cp.equilibrium(tr)
    x0 = np.concatenate([xe, np.zeros(5)])
    x0[:4] += [math.radians(0.2), 0.05, 0.2, 0.02]            # about one prior sd off
    est = EKF(cp, clean, 0.02, trim=tr, x0=x0[:8], r=SENSOR_SETS["imu-range"].variance(0.02),
              biases=False)      # (gyro biases are weakly observable: they settle over minutes)
    res = simulate_closed_loop(cp, OpenLoop(cp, tr), 3.0, trim=tr, estimator=est)
    h = res.estimates
    err = np.abs(h.x[:6, -1] - h.truth[:6, -1])
    # the gyros pin theta, the rates and v0 - w at once; the range finder splits v0 from w
    assert np.all(err < [1e-5, 1e-3, 1e-3, 1e-3, 1e-5, 1e-5]), err
    assert abs(h.x[7, -1] - h.truth[7, -1]) < 1e-3
    v_rel = (h.x[3] - h.x[7]) - (h.truth[3] - h.truth[7])
    assert np.all(np.abs(v_rel[25:]) < 2e-4)


def test_observability_names_the_unobservable_states(cp, tr):
    full = observability(cp, "imu-baro", tr)
    assert full.observable and full.rank == full.n == 11 and full.unobservable == ()
    gyro = observability(cp, "gyro-only", tr)
    assert not gyro.observable and gyro.rank == 9
    assert set(gyro.unobservable) == {"v0", "w", "z"}
    assert any(set(d) == {"v0", "w"} for d in gyro.directions)       # only v0 - w is seen
    assert gyro.singular_values[-1] < 1e-12 * gyro.singular_values[0]
    with pytest.raises(InputError, match=r"sensor set 'gyro-only' leaves the controlled "
                                         r"state\(s\) v0 unobservable.*v0.*w.*altimeter"):
        require_observable(gyro)
    # without the wind state the aerodynamics tell v0 from the gyros (z stays unknown)
    still = observability(cp, "gyro-only", tr, wind=False)
    assert still.unobservable == ("z",)
    require_observable(still)
    with pytest.raises(InputError, match="unknown state"):
        require_observable(still, ("theta", "altitude"))


def test_closed_loop_refuses_a_sensor_set_that_hides_a_controlled_state(cp, tr):
    with pytest.raises(InputError, match="'gyro-only' leaves the controlled state.*v0"):
        simulate_closed_loop(cp, OpenLoop(cp, tr), 0.1, trim=tr, sensors="gyro-only")


def test_nees_and_nis_inside_the_95_percent_band(cp, tr):
    res = nees_nis(cp, "imu-baro", runs=50, t_end=1.0, trim=tr, seed=1)
    assert res.runs == 50 and res.steps == 50 and res.n == 11
    lo, hi = res.nees_band
    assert lo < 11 < hi and hi - lo < 3
    assert res.consistent, res.summary()
    assert res.nees_in_band > 0.8 and res.nis_in_band > 0.75, res.summary()


def test_nees_test_catches_an_overconfident_filter(cp, tr):
    """The same Monte Carlo with a filter that trusts its sensors 10 x too much fails."""
    bad = EKF(cp, "imu-baro", 0.02, trim=tr, r=SENSOR_SETS["imu-baro"].variance(0.02) / 10)
    res = nees_nis(cp, runs=20, t_end=0.5, trim=tr, seed=2, ekf=bad)
    assert not res.consistent and res.nis_mean > res.nis_band[1], res.summary()


def test_latency_compensation_and_skipped_channels(ekf, cp, tr):
    xe, ue = cp.equilibrium(tr)
    x = np.concatenate([xe, [3.0, 0.0, 0.0, 0.0, 0.0]])
    y = np.asarray(ekf.output(x, ue[:2])).ravel()
    assert y[4] == pytest.approx(3.0 - 0.02 * xe[3])          # z 20 ms ago: z - L v0
    ekf.reset(x0=x)
    meas = y.copy()
    meas[4] = np.nan                                           # no baro sample this time
    ekf.step(ue[:2], meas + [0.01, 0, 0, 0, 0])
    assert ekf.innovation[4] == 0.0 and ekf.innovation[0] != 0.0
    assert np.allclose(ekf.P, ekf.P.T) and np.all(np.linalg.eigvalsh(ekf.P) > 0)
    ekf.reset()


@pytest.mark.parametrize("scenario", ["heave-step", "pitch-step", "gust"])
def test_output_feedback_lqr_meets_the_scenario_criteria(scenario):
    out = run_scenario("norberg", scenario, "lqr", sensors="imu-baro")
    m = out["metrics"]
    assert m["criteria_hold"], m
    assert m["sensors"] == "imu-baro"
    rms = m["estimation_rms"]
    assert set(rms) == {"theta", "theta_dot", "phi_dot", "v0", "psi", "cd0", "w"}
    assert rms["v0"] < 0.5 * m["tolerance"] if scenario == "heave-step" else rms["theta"] < 1e-3
    res = out["result"]
    assert res.estimates.x.shape == (11, res.t_samples.size)


def test_state_feedback_is_unchanged_by_default(cp, tr):
    res = simulate_closed_loop(cp, OpenLoop(cp, tr), 0.1, trim=tr)
    assert res.estimates is None and res.estimation_rms is None
