"""State estimation (issue #13): prints measured figures, asserts nothing.

* the 1-minute load average (``uptime``) - the machine is shared;
* the EKF step (``EKF.step``, one call of the ``ekf_step`` CasADi function
  with numpy arrays) in Python: median and p99 (us), compiled through the
  verified cache and as the SX function, on the default sensor set
  (Norberg, 50 Hz, 11 states, 5 channels);
* NEES / NIS averages over ``--runs`` Monte-Carlo runs of ``--t-end`` s
  (:func:`samara_ctrl.estimation.nees_nis`) with their 95 % chi^2 band;
* per-state RMS estimation error of the output-feedback LQR and MPC in the
  heave-step, pitch-step and gust scenarios with the default sensors, beside
  the scenario's criteria.

Run:  python benchmarks/bench_estimation.py [--runs 50] [--t-end 1.0] [--steps 2000]
"""

import argparse
import os
import subprocess
import time

import numpy as np


def _uptime():
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "load average %.2f, %.2f, %.2f" % os.getloadavg()


def _step_times(ekf, cp, tr, steps):
    from samara_ctrl.estimation import SensorBank, measure
    bank = SensorBank(ekf.sensors, cp, ekf.dt)
    rng = np.random.default_rng(0)
    xe, ue = cp.equilibrium(tr)
    truth = np.concatenate([xe, [0.0, 0.0]])
    ys = []
    for k in range(steps):
        truth[6] = xe[3] * k * ekf.dt
        ys.append(measure(bank, truth, k * ekf.dt, rng))
    ekf.reset()
    times = []
    for y in ys:
        t0 = time.perf_counter()
        ekf.step(ue[:2], y)
        times.append(time.perf_counter() - t0)
    t = np.asarray(times) * 1e6
    return float(np.median(t)), float(np.percentile(t, 99))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=50)
    ap.add_argument("--t-end", type=float, default=1.0)
    ap.add_argument("--steps", type=int, default=2000)
    args = ap.parse_args()

    from samara_ctrl.closed_loop import run_scenario
    from samara_ctrl.controllers import controlled_plant
    from samara_ctrl.estimation import DEFAULT_SENSORS, EKF, nees_nis
    from samara_ctrl.plant import trim

    print(f"uptime: {_uptime()}")
    cp = controlled_plant("norberg")
    tr = trim(cp.params)
    print(f"sensor set: {DEFAULT_SENSORS}")
    for compiled in (True, False):
        ekf = EKF(cp, DEFAULT_SENSORS, 0.02, trim=tr, compiled=compiled)
        med, p99 = _step_times(ekf, cp, tr, args.steps)
        kind = "compiled C (verified cache)" if compiled else "SX virtual machine"
        print(f"EKF step, {kind}: median {med:.0f} us, p99 {p99:.0f} us "
              f"({ekf.n} states, {ekf.m} channels, {args.steps} steps)")
    t0 = time.perf_counter()
    res = nees_nis(cp, DEFAULT_SENSORS, runs=args.runs, t_end=args.t_end, trim=tr)
    print(f"consistency ({time.perf_counter() - t0:.1f} s): {res.summary()}; "
          f"{'inside' if res.consistent else 'OUTSIDE'} the band")
    for controller in ("lqr", "mpc"):
        for scenario in ("heave-step", "pitch-step", "gust"):
            out = run_scenario("norberg", scenario, controller, sensors=DEFAULT_SENSORS)
            m = out["metrics"]
            rms = ", ".join(f"{k} {v:.2e}" for k, v in m["estimation_rms"].items())
            print(f"{controller.upper()} {scenario} with {DEFAULT_SENSORS}: criteria hold "
                  f"{m['criteria_hold']}, fallbacks {m['fallbacks']}; RMS estimation error (SI) "
                  f"{rms}")


if __name__ == "__main__":
    main()
