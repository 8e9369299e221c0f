"""Sensor models (bias, random walk, quantisation, rates, latency, saturation) and
bad inputs of the estimation wing, with their messages."""

import math

import numpy as np
import pytest

from samara_ctrl.closed_loop import OpenLoop, simulate_closed_loop
from samara_ctrl.controllers import controlled_plant
from samara_ctrl.errors import InputError, InputTypeError
from samara_ctrl.estimation import (DEFAULT_SENSORS, EKF, SENSOR_SETS, Sensor, SensorBank,
                                    SensorSet, measure, sensor_set)
from samara_ctrl.plant import trim


@pytest.fixture(scope="module")
def cp():
    return controlled_plant("norberg")


def _truth(z, k=0):
    return np.array([0.35, 0.0, 83.6, -0.83, 0.0, 0.124, z, 0.0])


def test_altimeter_bias_quantisation_rate_and_latency(cp):
    alt = Sensor("alt", "altitude", noise_sd=0.0, bias=0.5, quantum=0.01, rate_hz=25.0,
                 latency=0.04)
    bank = SensorBank(SensorSet("s", (alt,)), cp, 0.02)
    rng = np.random.default_rng(0)
    zs = 0.1234 * np.arange(10)
    ys = np.array([measure(bank, _truth(z), k * 0.02, rng)[0] for k, z in enumerate(zs)])
    assert np.all(np.isnan(ys[1::2]))                 # 25 Hz in a 50 Hz loop
    got = ys[::2]
    # two loop samples late (the first ones repeat the oldest truth), biased, on the 1 cm grid
    delayed = zs[np.maximum(np.arange(0, 10, 2) - 2, 0)]
    assert got == pytest.approx(np.round((delayed + 0.5) / 0.01) * 0.01, abs=1e-12)
    assert np.allclose(got / 0.01, np.round(got / 0.01), atol=1e-9)


def test_gyro_measures_the_body_rates_with_bias_noise_and_saturation(cp):
    from samara_ctrl.estimation import body_rates
    g = Sensor("g", "body_rates", noise_density=0.0, bias=(0.01, -0.02, 0.03),
               full_scale=math.radians(2000.0))
    bank = SensorBank(SensorSet("s", (g,)), cp, 0.02)
    y = measure(bank, _truth(0.0), 0.0, np.random.default_rng(0))
    om = np.asarray(body_rates()(0.35, 0.0, 83.6, 0.0)).ravel()
    assert y[0] == pytest.approx(om[0] + 0.01)
    assert y[1] == pytest.approx(-0.02)
    assert om[2] > math.radians(2000) and y[2] == pytest.approx(math.radians(2000.0))  # clipped
    # a consumer MEMS range saturates on the spin axis: the default gyro is a high-rate one
    assert SENSOR_SETS["imu-baro"]["gyro"].full_scale > 2 * om[2]


def test_noise_averaging_and_bias_random_walk_statistics(cp):
    g = Sensor("g", "theta", noise_density=0.01, rate_hz=1000.0, bias_rw=0.05)
    assert g.sample_sd == pytest.approx(0.01 * math.sqrt(500))
    assert g.variance(0.02)[0] == pytest.approx(g.sample_sd ** 2 / 20)   # 20 samples averaged
    banks = [SensorBank(SensorSet("s", (Sensor("w", "theta", noise_sd=0.0, bias_rw=0.05),)),
                        cp, 0.02) for _ in range(200)]
    rng = np.random.default_rng(3)
    for k in range(101):
        for b in banks:
            measure(b, _truth(0.0), k * 0.02, rng)
    walks = np.array([b.bias[0] for b in banks])
    assert np.std(walks) == pytest.approx(0.05 * math.sqrt(2.0), rel=0.15)   # sd b(2 s)


def test_sensor_set_names_and_default():
    assert DEFAULT_SENSORS == "imu-baro" and sensor_set() is SENSOR_SETS["imu-baro"]
    assert set(SENSOR_SETS) >= {"full-state", "imu-baro", "imu-range", "gyro-only"}
    s = SENSOR_SETS["imu-baro"]
    assert s.channels == ["gyro_x", "gyro_y", "gyro_z", "attitude", "baro"]
    assert sensor_set(s) is s and s["baro"].measures == "altitude"


@pytest.mark.parametrize("call, exc, msg", [
    (lambda: sensor_set("lidar"), InputError,
     r"unknown sensor set 'lidar'; use one of \('full-state', 'imu-baro', 'imu-range', "),
    (lambda: Sensor("g", "body_rates", noise_density=-1.0), InputError,
     r"sensor 'g' 'noise_density' must be a number >= 0, got -1.0"),
    (lambda: Sensor("b", "altitude", noise_sd=0.1, quantum=-0.01), InputError,
     r"sensor 'b' 'quantum' must be a number >= 0"),
    (lambda: Sensor("b", "altitude", noise_sd=0.1, rate_hz=0.0), InputError,
     r"sensor 'b' 'rate_hz' must be a number > 0 \(Hz\)"),
    (lambda: Sensor("b", "airspeed", noise_sd=0.1), InputError,
     r"sensor 'b': unknown measurement 'airspeed'; use one of \('body_rates'"),
    (lambda: Sensor("b", "altitude"), InputError, "give exactly one of noise_density and noise_sd"),
    (lambda: Sensor("g", "body_rates", noise_sd=0.1, bias=(1.0, 2.0)), InputError,
     r"sensor 'g': 'bias' must be a finite number or 3 numbers"),
    (lambda: SensorSet("s", ()), InputTypeError, "needs one or more Sensor objects"),
])
def test_bad_sensor_inputs(call, exc, msg):
    with pytest.raises(exc, match=msg):
        call()


def test_rates_and_latencies_that_do_not_fit_the_loop(cp):
    odd = SensorSet("odd", (Sensor("baro", "altitude", noise_sd=0.1, rate_hz=30.0),))
    with pytest.raises(InputError, match=r"sensor 'baro': sample rate 30 Hz is not an integer "
                                         r"multiple or divisor of the loop rate 50 Hz"):
        SensorBank(odd, cp, 0.02)
    late = SensorSet("late", (Sensor("baro", "altitude", noise_sd=0.1, latency=0.03),))
    with pytest.raises(InputError, match=r"latency 0.03 s is not a whole number of loop "
                                         r"samples \(dt = 0.02 s\)"):
        EKF(cp, late, 0.02)


def test_bad_measure_and_filter_inputs(cp):
    bank = SensorBank("imu-baro", cp, 0.02)
    rng = np.random.default_rng(0)
    with pytest.raises(InputError, match=r"x_true must have 8 entries"):
        measure(bank, np.zeros(6), 0.0, rng)
    with pytest.raises(InputError, match=r"measure: call 0 expected t = 0 s, got 0.5"):
        measure(bank, _truth(0.0), 0.5, rng)
    with pytest.raises(InputTypeError, match="measure needs a SensorBank"):
        measure(SENSOR_SETS["imu-baro"], _truth(0.0), 0.0, rng)
    with pytest.raises(InputError, match=r"EKF q: unknown state\(s\) \['wind'\]"):
        EKF(cp, q={"wind": 1.0})
    with pytest.raises(InputError, match=r"EKF p0 must be standard deviations or 'steady'"):
        EKF(cp, p0="converged")
    with pytest.raises(InputError, match=r"EKF r must be 5 finite variances > 0"):
        EKF(cp, r=[1.0, 1.0])
    ekf = EKF(cp)
    with pytest.raises(InputError, match=r"EKF measurement must have 5 entries"):
        ekf.step([0.0, 0.124], np.zeros(3))
    tr = trim(cp.params)
    with pytest.raises(InputError, match=r"sensors 'imu-range' differ from the estimator's "
                                         r"'imu-baro'"):
        simulate_closed_loop(cp, OpenLoop(cp, tr), 0.1, trim=tr, sensors="imu-range",
                             estimator=ekf)
    with pytest.raises(InputError, match=r"the estimator runs at dt = 0.02 s, the loop at 0.01 s"):
        simulate_closed_loop(cp, OpenLoop(cp, tr), 0.1, dt=0.01, trim=tr, estimator=ekf)
