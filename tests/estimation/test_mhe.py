"""The moving-horizon estimator (issue #13): the EKF's model and arrival cost, a window
solved by Gauss-Newton (iterated Kalman smoother), a drop-in estimator of the closed loop."""

import dataclasses
import math

import numpy as np
import pytest

from samara_ctrl.closed_loop import OpenLoop, run_scenario, simulate_closed_loop
from samara_ctrl.controllers import controlled_plant
from samara_ctrl.errors import InputError, InputTypeError
from samara_ctrl.estimation import (EKF, MHE, SENSOR_SETS, SensorBank, SensorSet, feedback, measure,
                                    nees_nis)
from samara_ctrl.plant import trim


@pytest.fixture(scope="module")
def cp():
    return controlled_plant("norberg")


@pytest.fixture(scope="module")
def tr(cp):
    return trim(cp.params)


@pytest.fixture(scope="module")
def mhe1(cp, tr):
    return MHE(cp, "imu-baro", 0.02, trim=tr, horizon=1, iterations=1)


def _noisy_descent(cp, tr, steps, seed=3):
    """Measurements of an open-loop descent from 1 prior sd off the trim (CVODES truth)."""
    from samara_ctrl.plant.simulation import zoh_integrator
    xe, ue = cp.equilibrium(tr)
    F = zoh_integrator(cp.f, 0.02, 1, 1e-10, 1e-12)
    bank, rng = SensorBank("imu-baro", cp, 0.02), np.random.default_rng(seed)
    x, z, ys = xe + [math.radians(0.2), 0.05, 0.2, 0.02, 0, 0], 0.0, []
    for k in range(steps):
        ys.append(measure(bank, np.concatenate([x, [z, 0.0]]), k * 0.02, rng))
        xn = np.asarray(F(x0=x, p=np.concatenate([ue[:2], [0, 0], cp.p]))["xf"]).ravel()
        z += 0.01 * (x[3] + xn[3])
        x = xn
    return ue[:2], ys


def test_mhe_on_noise_free_data_converges_to_the_truth(cp, tr):
    clean = SensorSet("clean", tuple(dataclasses.replace(
        s, bias=0.0, bias_rw=0.0, quantum=0.0,
        **({"noise_sd": 0.0} if s.noise_sd is not None else {"noise_density": 0.0}))
        for s in SENSOR_SETS["imu-range"]))
    xe, _ = cp.equilibrium(tr)
    x0 = np.concatenate([xe, np.zeros(2)])
    x0[:4] += [math.radians(0.2), 0.05, 0.2, 0.02]            # about one prior sd off
    est = MHE(cp, clean, 0.02, trim=tr, x0=x0, r=SENSOR_SETS["imu-range"].variance(0.02),
              biases=False, horizon=10)
    res = simulate_closed_loop(cp, OpenLoop(cp, tr), 3.0, trim=tr, estimator=est)
    h = res.estimates
    assert h.x.shape == (8, 150) and est.samples == 10
    err = np.abs(h.x[:6, -1] - h.truth[:6, -1])
    assert np.all(err < [1e-5, 1e-3, 1e-3, 1e-3, 1e-5, 1e-5]), err
    assert abs(h.x[7, -1] - h.truth[7, -1]) < 1e-3
    v_rel = (h.x[3] - h.x[7]) - (h.truth[3] - h.truth[7])     # the gyros see v0 - w at once
    assert np.all(np.abs(v_rel[25:]) < 2e-4)
    # the window's older nodes are estimates of the past truth too
    past = np.abs(est.trajectory[:3, 0] - h.truth[:3, -11])
    assert np.all(past < [1e-5, 1e-3, 1e-3]), past


def test_mhe_in_the_closed_loop_meets_the_criteria_and_matches_the_ekf():
    """heave-step on noisy imu-baro: the same seed, the loop's default prior, the MHE as the
    filter (``run_scenario(estimator="mhe")``)."""
    ekf = run_scenario("norberg", "heave-step", "lqr", sensors="imu-baro")["metrics"]
    out = run_scenario("norberg", "heave-step", "lqr", sensors="imu-baro", estimator="mhe")
    m = out["metrics"]
    assert m["estimator"] == "MHE" and ekf["estimator"] == "EKF"
    est = out["result"].estimates
    assert m["criteria_hold"], m
    assert m["estimation_rms"]["v0"] < 0.5 * m["tolerance"]
    assert est.x.shape == (11, out["result"].t_samples.size)
    made = [MHE(out["controller"].cplant, "imu-baro", 0.02, trim=out["controller"].trim)]
    ratio = {k: m["estimation_rms"][k] / v for k, v in ekf["estimation_rms"].items()}
    assert all(r < 1.5 for r in ratio.values()), ratio
    # it estimated: the errors are far below the prior's (not a filter that ignores y)
    sd0 = dict(zip(made[0].state_names, made[0].sd0))
    assert all(m["estimation_rms"][k] < 0.5 * sd0[k] for k in ("theta", "v0", "w")), m


def test_horizon_one_with_one_iteration_is_the_ekf(cp, tr, mhe1):
    """N = 1, one Gauss-Newton step from (xbar, F(xbar)): the EKF's update, and the arrival
    is the EKF's own recursion, so the two agree to round-off at every sample."""
    f = mhe1.function
    assert f.name() == "mhe_step" and not f.has_free()
    assert f.name_in() == ["X", "xbar", "Pbar", "U", "Y", "R", "active", "Qs"]
    ekf = EKF(cp, "imu-baro", 0.02, trim=tr, iterations=1)
    mhe10 = MHE(cp, "imu-baro", 0.02, trim=tr, horizon=10, iterations=1)
    u, ys = _noisy_descent(cp, tr, 40)
    assert np.isnan(ys[1][4])                                   # the baro skips samples
    ekf.reset()
    mhe1.reset()
    for k, y in enumerate(ys):
        ekf.step(u, y)
        mhe1.step(u, y)
        mhe10.step(u, y)
        sd = np.sqrt(np.diag(ekf.P))
        assert np.all(np.abs(mhe1.x - ekf.x) <= 1e-9 * sd), k
        assert np.allclose(mhe1.P, ekf.P, rtol=1e-9, atol=1e-12 * np.abs(ekf.P).max()), k
        assert np.allclose(mhe1.innovation, ekf.innovation, rtol=1e-9, atol=1e-12), k
        assert np.allclose(mhe1.S, ekf.S, rtol=1e-9), k
        if k == 0:        # a longer window's first sample: the inactive nodes are identities
            assert np.all(np.abs(mhe10.x - ekf.x) <= 1e-9 * sd)
        # a 10-sample window on the same data: a different (smoothed) linearisation,
        # the same estimate within a small part of its sd
        assert np.all(np.abs(mhe10.x - ekf.x) <= 0.1 * sd), (k, (mhe10.x - ekf.x) / sd)
    # two iterations: the MHE also relinearises F (the iterated EKF only h): close, not equal
    e2 = EKF(cp, "imu-baro", 0.02, trim=tr, iterations=2)
    m2 = MHE(cp, "imu-baro", 0.02, trim=tr, horizon=1, iterations=2)
    for y in ys[:10]:
        e2.step(u, y)
        m2.step(u, y)
    d = np.max(np.abs(m2.x - e2.x) / np.sqrt(np.diag(e2.P)))
    assert 1e-12 < d < 1e-2, d
    mhe1.reset()


def test_mhe_covariance_is_consistent(cp, tr):
    """The EKF's Monte Carlo with the MHE as the filter: the NEES of its estimate and P and
    the NIS of its innovations inside the 95 % band."""
    res = nees_nis(cp, runs=20, t_end=0.5, trim=tr, seed=4,
                   ekf=MHE(cp, "imu-baro", 0.02, trim=tr, horizon=10))
    assert res.consistent and res.nees_in_band > 0.8, res.summary()


@pytest.mark.parametrize("iterations, tol", [(1, 1e-3), (2, 1e-5)])
def test_the_window_estimate_minimises_the_mhe_cost(cp, tr, iterations, tol):
    """The Kalman-smoother passes are Gauss-Newton on the stated cost (arrival + process
    noise + measurements, evaluated directly by MHE.cost): at the estimate no node moves
    the cost down, and the coordinate-wise Newton offsets are a tiny part of the sd (one
    warm-started iteration per sample already nearly converges)."""
    mhe = MHE(cp, "imu-baro", 0.02, trim=tr, horizon=5, iterations=iterations)
    u, ys = _noisy_descent(cp, tr, 20)
    for y in ys:
        mhe.step(u, y)
    X, J = mhe.trajectory.copy(), mhe.cost()
    sd = np.sqrt(np.diag(mhe.P))
    offsets, rises = [], []
    for j in range(X.shape[1]):
        for i in range(mhe.n):
            h, D = 1e-2 * sd[i], np.zeros_like(X)
            D[i, j] = 1e-2 * sd[i]
            Jp, Jm = mhe.cost(X + D), mhe.cost(X - D)
            offsets.append(abs((Jp - Jm) / (2 * h)) / ((Jp + Jm - 2 * J) / h ** 2) / sd[i])
            rises.append(min(Jp, Jm) - J)
    assert min(rises) > 0 and max(offsets) < tol, (min(rises), max(offsets))


@pytest.mark.parametrize("kw, exc, msg", [
    ({"horizon": 0}, InputError, r"MHE 'horizon' must be an integer >= 1"),
    ({"horizon": 2.5}, InputError, r"MHE 'horizon' must be an integer"),
    ({"horizon": 51}, InputError, r"MHE 'horizon' must be .*<= 50"),
    ({"horizon": "ten"}, InputTypeError, r"MHE 'horizon'"),
    ({"iterations": 0}, InputError, r"MHE 'iterations' must be .*>= 1"),
    ({"iterations": 11}, InputError, r"MHE 'iterations' must be .*<= 10"),
    ({"dt": -0.02}, InputError, r"EKF 'dt'"),
    ({"x0": [1.0, 2.0]}, InputError, r"EKF x0 must have 6 or 11"),
])
def test_bad_mhe_arguments_name_the_parameter(cp, tr, kw, exc, msg):
    args = {"dt": 0.02, **kw}
    with pytest.raises(exc, match=msg):
        MHE(cp, "imu-baro", trim=tr, **args)


def test_bad_mhe_step_inputs(cp, tr, mhe1):
    y = np.zeros(mhe1.m)
    with pytest.raises(InputError, match=r"MHE measurement must have 5 entries .*gyro_x.*\(4,\)"):
        mhe1.step(mhe1.u_trim, y[:4])
    with pytest.raises(InputError, match="MHE u must be 2 finite commands"):
        mhe1.step([0.1], y)
    with pytest.raises(InputError, match="MHE u must be 2 finite commands"):
        mhe1.step([0.1, np.nan], y)
    assert mhe1.samples == 0                                    # nothing entered the window
    with pytest.raises(InputError, match=r"MHE trajectory must be 11 x 2"):
        mhe1.cost(np.zeros((11, 3)))
    with pytest.raises(InputError, match=r"the estimator runs at dt = 0.02 s, the loop at 0.01"):
        simulate_closed_loop(cp, OpenLoop(cp, tr), 0.1, dt=0.01, trim=tr, estimator=mhe1)
    with pytest.raises(InputError, match="'gyro-only' leaves the controlled state.*v0"):
        simulate_closed_loop(cp, OpenLoop(cp, tr), 0.1, trim=tr,
                             estimator=MHE(cp, "gyro-only", 0.02, trim=tr, horizon=2))
