"""The moving-horizon estimator (issue #13): prints measured figures, asserts nothing.

* the 1-minute load average (``uptime``) - the machine is shared;
* the step time in Python (``MHE.step`` / ``EKF.step`` on the same noisy
  default-sensor samples of the trimmed descent, Norberg, 50 Hz, 11 states,
  5 channels): median and p99 (ms) of the EKF and of the MHE for a few
  horizons and Gauss-Newton iterations, and with ``--compiled`` the
  C-compiled node functions (the first build compiles for ~20 s, then the
  verified cache loads them);
* the per-state RMS estimation error of the output-feedback LQR in the
  heave-step and gust scenarios with the MHE and with the EKF (same sensor
  seed, the loop's default prior ``p0="steady"``), and their ratio.

Run:  python benchmarks/bench_mhe.py [--steps 500] [--compiled]
"""

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))   # the checkout, not an install

import numpy as np  # noqa: E402


def _uptime():
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "load average %.2f, %.2f, %.2f" % os.getloadavg()


def _samples(cp, tr, steps, dt=0.02):
    from samara_ctrl.estimation import DEFAULT_SENSORS, SensorBank, measure
    bank, rng = SensorBank(DEFAULT_SENSORS, cp, dt), np.random.default_rng(0)
    xe, _ = cp.equilibrium(tr)
    truth = np.concatenate([xe, [0.0, 0.0]])
    ys = []
    for k in range(steps):
        truth[6] = xe[3] * k * dt
        ys.append(measure(bank, truth, k * dt, rng))
    return ys


def _step_times(est, u, ys):
    est.reset()
    times = []
    for y in ys:
        t0 = time.perf_counter()
        est.step(u, y)
        times.append(time.perf_counter() - t0)
    t = np.asarray(times) * 1e3
    return float(np.median(t)), float(np.percentile(t, 99))


def _rms(cp, tr, scenario, est):
    from samara_ctrl.closed_loop import (DEFAULT_LOOP, gust_one_minus_cos, make_controller,
                                         no_gust, scenario_reference, simulate_closed_loop)
    from samara_ctrl.closed_loop.scenarios import T_STEP
    loop = DEFAULT_LOOP[scenario]
    ref, target = scenario_reference(scenario, cp, tr, loop)
    ctrl = make_controller("lqr", cp, loop, tr)
    gust = gust_one_minus_cos(T_STEP, 0.4, 0.5) if scenario == "gust" else no_gust()
    res = simulate_closed_loop(cp, ctrl, 4.0, trim=tr, gust=gust, reference=ref, estimator=est)
    return res.estimation_rms


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=500)
    ap.add_argument("--compiled", action="store_true", help="also the compiled node functions")
    args = ap.parse_args()

    from samara_ctrl.controllers import controlled_plant
    from samara_ctrl.estimation import DEFAULT_SENSORS, EKF, MHE
    from samara_ctrl.plant import trim

    print(f"uptime: {_uptime()}")
    cp = controlled_plant("norberg")
    tr = trim(cp.params)
    ys = _samples(cp, tr, args.steps)
    ekf = EKF(cp, DEFAULT_SENSORS, 0.02, trim=tr)
    u = ekf.u_trim
    med, p99 = _step_times(ekf, u, ys)
    print(f"EKF step (SX, 2 iterations): median {med:.2f} ms, p99 {p99:.2f} ms "
          f"({args.steps} steps)")
    runs = [(10, 2, False), (10, 1, False), (5, 2, False), (20, 2, False)]
    runs += [(10, 2, True), (10, 1, True)] if args.compiled else []
    for horizon, iterations, compiled in runs:
        t0 = time.perf_counter()
        mhe = MHE(cp, DEFAULT_SENSORS, 0.02, trim=tr, horizon=horizon, iterations=iterations,
                  compiled=compiled)
        build = time.perf_counter() - t0
        med, p99 = _step_times(mhe, u, ys)
        kind = "compiled C" if compiled else "VM"
        print(f"MHE step (horizon {horizon}, {iterations} iteration(s), {kind}): median "
              f"{med:.2f} ms, p99 {p99:.2f} ms (built in {build:.1f} s)")
    print(f"uptime: {_uptime()}")
    for scenario in ("heave-step", "gust"):
        e = _rms(cp, tr, scenario, EKF(cp, DEFAULT_SENSORS, 0.02, trim=tr, p0="steady"))
        m = _rms(cp, tr, scenario, MHE(cp, DEFAULT_SENSORS, 0.02, trim=tr, p0="steady"))
        print(f"{scenario}, LQR, {DEFAULT_SENSORS}: RMS error MHE (horizon 10, 2 iterations) / EKF")
        for k in e:
            print(f"  {k:10s} MHE {m[k]:.3g}  EKF {e[k]:.3g}  ratio {m[k] / e[k]:.3f}")


if __name__ == "__main__":
    main()
