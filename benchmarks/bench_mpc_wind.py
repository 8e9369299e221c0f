"""MPC under sustained vertical wind steps: prints measured figures, asserts nothing.

For each loop (pitch, mimo) and wind step (+-2, +-3 m/s at t = 0.5 s, a
2.5 s run on the Norberg specimen at 50 Hz), open loop, the LQR of the loop
(raw, and with its commands clipped to the actuators' box and rate limits by
:class:`samara_ctrl.controllers.LimitedCommands` - the comparison at equal
applied-input limits) and the default MPC (RTI + hpipm, LQR fallback, wind estimate, cold retry
of a failed warm start) are run in the same process, and for each:

* peak and RMS theta deviation from the trim (deg), peak v0 deviation (m/s);
* samples whose applied command leaves the box or breaks the rate limit
  (``rate * dt`` per sample, from the trim input at t = 0);
* MPC fallbacks by kind, clipped commands, cold restarts, the final wind estimate;
* per-step controller time median / p99 (ms).

And per wind step the best peak theta deviation any rate-admissible command
sequence can reach ("best admissible"): the peak of a step comes within 1 -
1.25 samples of the first sample that sees it, so it is set by the first two
commands; they are scanned (constant-rate ramps of both inputs from the trim,
each move within ``rate * dt``, clipped to the box, 17 x 5 rates) and the
peak over the first two samples after the step is minimised.  The LQR's first
command breaks the rate limit (its one rate violation), so on the downdrafts
it is below this bound.

The 1-minute load average (``uptime``) is printed with the figures.

Run:  python benchmarks/bench_mpc_wind.py [--loops pitch mimo] [--amps 3 -3 2 -2] [--t-end 2.5]
"""

import argparse
import math
import os
import subprocess
import sys
import warnings

import numpy as np


def _uptime():
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "load average %.2f, %.2f, %.2f" % os.getloadavg()


def _violations(cp, res, tr, dt):
    lo = np.array([cp.servo.lower, cp.drag.lower])[:, None]
    hi = np.array([cp.servo.upper, cp.drag.upper])[:, None]
    mm = np.array([cp.servo.rate_limit, cp.drag.rate_limit])[:, None] * dt
    u = res.u_samples
    box = int(np.sum(np.any((u < lo - 1e-9) | (u > hi + 1e-9), axis=0)))
    moves = np.abs(np.diff(np.column_stack([[tr.psi, tr.cd0], u]), axis=1))
    rate = int(np.sum(np.any(moves > mm + 1e-9, axis=0)))
    return box, rate


def _best_admissible(cp, tr, dt, gust, t_step=0.5):
    """Smallest peak theta deviation (deg) over ``[0, t_step + 2 dt]`` of the scanned
    rate-admissible ramps (see the module doc)."""
    from samara_ctrl.closed_loop import simulate_closed_loop

    lo = np.array([cp.servo.lower, cp.drag.lower])
    hi = np.array([cp.servo.upper, cp.drag.upper])
    mm = np.array([cp.servo.rate_limit, cp.drag.rate_limit]) * dt
    u0 = np.array([tr.psi, tr.cd0])
    k0 = int(round(t_step / dt))
    best = math.inf
    for a in np.linspace(-1.0, 1.0, 17):
        for b in np.linspace(-1.0, 1.0, 5):
            d = np.array([a, b]) * mm

            def ramp(t, x, ref, d=d):
                k = int(round(t / dt)) - k0 + 1
                return np.clip(u0 + max(k, 0) * d, lo, hi)

            res = simulate_closed_loop(cp, ramp, t_step + 2 * dt + 1e-9, dt=dt, trim=tr,
                                       gust=gust)
            best = min(best, float(np.degrees(np.max(np.abs(res.response.states[0]
                                                              - tr.theta)))))
    return best


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--loops", nargs="+", default=["pitch", "mimo"],
                    choices=["pitch", "heave", "mimo"])
    ap.add_argument("--amps", nargs="+", type=float, default=[3.0, -3.0, 2.0, -2.0])
    ap.add_argument("--t-end", type=float, default=2.5)
    args = ap.parse_args(argv)

    from samara_ctrl.closed_loop import OpenLoop, gust_step, simulate_closed_loop
    from samara_ctrl.controllers import LimitedCommands, MPCController, controlled_plant, design_lqr
    from samara_ctrl.plant import trim

    cp = controlled_plant("norberg")
    tr = trim(cp.params)
    dt = 0.02
    print(f"== wind steps at t = 0.5 s on 'norberg', {args.t_end:g} s at {1 / dt:g} Hz "
          f"({os.cpu_count()} CPUs) ==")
    print(f"before: {_uptime()}")
    summary = []
    bounds = {}
    for loop in args.loops:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")      # saturation warnings are counted below
            mpc = MPCController(cp, loop, dt=dt, trim=tr)
        ctrls = [OpenLoop(cp, tr), design_lqr(cp, loop, dt=dt, trim=tr),
                 LimitedCommands(design_lqr(cp, loop, dt=dt, trim=tr), cp, tr, dt), mpc]
        print(f"\nloop {loop!r}:")
        print(f"  {'wind':>5s} {'controller':24s} {'dtheta pk':>9s} {'rms':>6s} {'dv0 pk':>7s} "
              f"{'box/rate viol':>13s} {'fallbacks (solver/nan/move)':>28s} {'clipped':>7s} "
              f"{'restarts':>8s} {'w_hat':>6s} {'ms med/p99':>12s}")
        for amp in args.amps:
            gust = gust_step(0.5, amp)
            peaks = {}
            for c in ctrls:
                try:
                    res = simulate_closed_loop(cp, c, args.t_end, dt=dt, trim=tr, gust=gust)
                except RuntimeError as exc:
                    print(f"  {amp:+5.1f} {c.name:24s} run failed: {exc}")
                    continue
                dth = np.degrees(res.response.states[0] - tr.theta)
                pk, rms = float(np.max(np.abs(dth))), float(np.sqrt(np.mean(dth ** 2)))
                dv = float(np.max(np.abs(res.response.states[3] - tr.v0)))
                box, rate = _violations(cp, res, tr, dt)
                peaks[c.name] = pk
                st = res.stats
                if st:
                    fb = (f"{res.fallbacks} ({st['solver_failures']}/{st['nan_steps']}/"
                          f"{st['infeasible_moves']})")
                    extra = (f"{st['clipped']:7d} {st.get('cold_restarts', 0):8d} "
                             f"{st['wind_estimate']['last']:+6.2f}")
                else:
                    fb, extra = f"{res.fallbacks}", f"{'':7s} {'':8s} {'':6s}"
                ms = res.solve_times * 1e3
                print(f"  {amp:+5.1f} {c.name:24s} {pk:9.2f} {rms:6.2f} {dv:7.3f} "
                      f"{box:6d}/{rate:<6d} {fb:>28s} {extra} "
                      f"{np.median(ms):5.2f}/{np.percentile(ms, 99):<6.2f}")
            if amp not in bounds:                # the same for every loop
                bounds[amp] = _best_admissible(cp, tr, dt, gust)
            print(f"  {amp:+5.1f} {'best admissible':24s} {bounds[amp]:9.2f}")
            lq = next((n for n in peaks if n.startswith("lqr") and "limited" not in n), None)
            ll = next((n for n in peaks if n.startswith("lqr") and "limited" in n), None)
            if lq and ll and mpc.name in peaks:
                summary.append((loop, amp, peaks[mpc.name], peaks[lq], peaks[ll], bounds[amp]))
    print("\nMPC peak theta deviation vs the LQR's, raw and with limited commands (same run), "
          "and the best admissible:")
    for loop, amp, m, lq, ll, b in summary:
        verdict = ("no worse" if m <= ll + 1e-6 else
                   "within 0.05 deg" if m <= ll + 0.05 else "WORSE")
        print(f"  {loop:6s} {amp:+5.1f} m/s: MPC {m:6.2f} deg, LQR {lq:6.2f} deg (limited "
              f"{ll:6.2f} deg), best admissible {b:6.2f} deg -> {verdict} than the limited LQR")
    print(f"after: {_uptime()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
