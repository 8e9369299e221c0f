"""MPC benchmarks: prints measured figures, asserts nothing.

For IPOPT (the baseline) and each fast option - RTI and converged SQP with
the QP solvers hpipm / qrqp / osqp, and FATROP - at N = 20 and 50 Hz, over a
4 s pitch-step closed loop on the Norberg specimen (+5 deg at t = 0.5 s):

* per-step solve time (the whole controller call) median / p99 / max, and
  the solver call alone; iterations per step; fallbacks;
* the closed-loop cost: the MPC stage cost summed over the run (the same
  weights for every row, the LQR included), and the RMS / final theta error;
* the real-time factor of the whole closed-loop run (simulated time / wall
  time, the CVODES plant integration included).

The runs are interleaved (repeat r of every option, then repeat r + 1) so
that load from other processes on the machine spreads over all options; the
1-minute load average is printed with the figures.

Run:  python benchmarks/bench_mpc.py [--quick] [--loop pitch|heave|mimo] [--repeats R]
"""

import argparse
import math
import os
import sys
import time

import numpy as np

OPTIONS = [("ipopt", None), ("rti", "hpipm"), ("rti", "qrqp"), ("rti", "osqp"),
           ("sqp", "hpipm"), ("sqp", "qrqp"), ("sqp", "osqp"), ("fatrop", None)]


def _stage_cost(ctrl, res):
    """Sum over the samples of the MPC stage cost (without the integrator term)."""
    n = res.t_samples.size
    every = (res.response.time.size - 1) // n
    X = res.response.states[:, :-1:every][:, :n]
    U = res.u_samples
    J = 0.0
    u_prev = U[:, 0]
    for k in range(n):
        x_ref, u_ref = ctrl.target(res.ref_samples[:, k])
        dx = X[:, k] - x_ref
        du = (U[:, k] - u_ref[:2])[ctrl.inputs]
        dd = (U[:, k] - u_prev)[ctrl.inputs]
        J += dx @ ctrl.Q @ dx + du @ ctrl.R @ du + dd @ ctrl.S @ dd
        u_prev = U[:, k]
    return float(J)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="1 repeat, 2 s runs")
    ap.add_argument("--loop", default="pitch", choices=["pitch", "heave", "mimo"])
    ap.add_argument("--horizon", type=int, default=20)
    ap.add_argument("--gust-sigma", type=float, default=0.0,
                    help="add seeded Dryden turbulence of this RMS (m/s) to the run")
    ap.add_argument("--repeats", type=int, default=None,
                    help="closed-loop runs per fast option (default 3; IPOPT runs once)")
    args = ap.parse_args(argv)
    reps = args.repeats or (1 if args.quick else 3)
    t_end = 2.0 if args.quick else 4.0

    from samara_ctrl.closed_loop import dryden_turbulence, simulate_closed_loop
    from samara_ctrl.controllers import (DEFAULT_QPSOL, DEFAULT_SOLVER, MPCController,
                                         controlled_plant, design_lqr)
    from samara_ctrl.plant import trim

    cp = controlled_plant("norberg")
    tr = trim(cp.params)
    dt = 0.02
    if args.loop == "heave":
        def reference(t):
            return (tr.theta, tr.v0 * (0.9 if t >= 0.5 else 1.0))
        what = "heave step to 0.9 x trim v0"
    else:
        step = 5.0 if args.loop == "pitch" else 2.0
        def reference(t):
            return (tr.theta + (math.radians(step) if t >= 0.5 else 0.0), tr.v0)
        what = f"pitch step of +{step:g} deg"
    gust = (dryden_turbulence(args.gust_sigma, t_end=t_end + 1.0, seed=1) if args.gust_sigma
            else None)
    if gust is not None:
        what += f", {gust.description}"
    print(f"== MPC on 'norberg', loop {args.loop!r}: {what} at t = 0.5 s, {t_end:g} s, "
          f"{1 / dt:g} Hz, N = {args.horizon} ({os.cpu_count()} CPUs) ==")

    ctrls = {}
    print("\nbuild (once per controller; the first fast one compiles the model unless cached):")
    for solver, qp in OPTIONS:
        t0 = time.perf_counter()
        c = MPCController(cp, args.loop, dt=dt, horizon=args.horizon, solver=solver, qpsol=qp,
                          trim=tr)
        c.prepare(reference, t_end)
        ctrls[c.name] = c
        print(f"  {c.name:26s} {time.perf_counter() - t0:6.2f} s"
              + ("  (compiled model)" if c.compiled else ""))

    samples = {name: [] for name in ctrls}
    solver_samples = {name: [] for name in ctrls}
    iters = {name: [] for name in ctrls}
    rtf = {name: [] for name in ctrls}
    fallbacks = {name: 0 for name in ctrls}
    results = {}
    loads = []
    for r in range(reps):
        for name, c in ctrls.items():
            if c.solver == "ipopt" and r > 0:
                continue
            try:
                res = simulate_closed_loop(cp, c, t_end, dt=dt, trim=tr, reference=reference,
                                           gust=gust)
            except RuntimeError as exc:           # e.g. the seed lost (|theta| >= 90 deg)
                print(f"  ({name}: run {r + 1} failed: {exc})")
                fallbacks[name] += c.fallbacks
                continue
            loads.append(os.getloadavg()[0])
            samples[name] += list(c.solve_times)
            solver_samples[name] += list(c.solver_times)
            iters[name] += list(c.iterations)
            rtf[name].append(res.real_time_factor)
            fallbacks[name] += res.fallbacks
            results[name] = res
    lqr = design_lqr(cp, args.loop, dt=dt, trim=tr)
    try:
        res_lqr = simulate_closed_loop(cp, lqr, t_end, dt=dt, trim=tr, reference=reference,
                                       gust=gust)
    except RuntimeError as exc:               # the LQR may lose the seed in strong gusts
        print(f"\n(LQR run failed: {exc})")
        res_lqr = None

    load = f"{min(loads):.1f}-{max(loads):.1f}" if loads else "n/a"
    print(f"\nper-step solve time over {reps} run(s) x {int(round(t_end / dt))} steps "
          f"(1-min load average during the runs {load}):")
    print(f"  {'controller':26s} {'median':>7s} {'p99':>7s} {'max':>7s}   "
          f"{'solver median/p99':>17s}   {'iter mean/max':>13s} {'fallbacks':>9s} "
          f"{'real-time':>9s}")
    for name in ctrls:
        if not samples[name]:
            print(f"  {name:26s} (no completed run)")
            continue
        t = np.asarray(samples[name]) * 1e3
        ts = np.asarray(solver_samples[name]) * 1e3
        it = np.asarray(iters[name])
        print(f"  {name:26s} {np.median(t):7.2f} {np.percentile(t, 99):7.2f} {t.max():7.2f}   "
              f"{np.median(ts):8.2f}/{np.percentile(ts, 99):<8.2f}   "
              f"{it.mean():6.2f}/{it.max():<6d} {fallbacks[name]:9d} "
              f"{np.median(rtf[name]):8.2f}x")
    if res_lqr is not None:
        print(f"  {'lqr-' + args.loop:26s} {'(a matrix product)':>23s}   {'':17s}   {'':13s} "
              f"{res_lqr.fallbacks:9d} {res_lqr.real_time_factor:8.2f}x")
    print("  (ms; 'real-time' = simulated time / wall time of the whole closed-loop run)")

    out = 0 if args.loop in ("pitch", "mimo") else 3
    ref_ctrl = next(iter(ctrls.values()))
    print("\nclosed-loop cost (MPC stage cost summed over the run, same weights for all) and "
          f"{'theta' if out == 0 else 'v0'} tracking:")
    print(f"  {'controller':26s} {'cost':>10s} {'vs IPOPT':>9s} {'RMS err':>10s} "
          f"{'|err| t>=2s':>11s}")
    ip_name = "mpc-ipopt-" + args.loop
    J_ip = _stage_cost(ref_ctrl, results[ip_name]) if ip_name in results else math.nan
    rows = [(name, ctrls[name], results[name]) for name in ctrls if name in results]
    if res_lqr is not None:
        rows.append((lqr.name, ref_ctrl, res_lqr))
    for name, c, res in rows:
        J = _stage_cost(ref_ctrl, res)
        t = res.response.time
        y = res.response.states[out]
        yr = np.array([reference(tt)[1 if out == 3 else 0] for tt in t])
        err = y - yr
        sel = t >= 0.5
        late = t >= 2.0
        if out == 0:
            rms, fin, unit = math.degrees(np.sqrt(np.mean(err[sel] ** 2))), \
                math.degrees(np.max(np.abs(err[late])) if late.any() else math.nan), "deg"
        else:
            rms, fin, unit = 1e3 * np.sqrt(np.mean(err[sel] ** 2)), \
                1e3 * (np.max(np.abs(err[late])) if late.any() else math.nan), "mm/s"
        print(f"  {name:26s} {J:10.1f} {J / J_ip - 1:+9.2%} {rms:7.4f} {unit:4s} {fin:8.4f} {unit}")

    fast = [n for n in ctrls if ctrls[n].solver != "ipopt" and samples[n] and not fallbacks[n]]
    if fast:
        best = min(fast, key=lambda n: (np.median(samples[n]), np.percentile(samples[n], 99)))
        print(f"\nfastest option without fallbacks in this run (median, then p99): {best}")
    print(f"the default is solver={DEFAULT_SOLVER!r}, qpsol={DEFAULT_QPSOL!r}: one QP per sample "
          "bounds the time; hpipm rather than qrqp because qrqp returns constraint-violating QP\n"
          "solutions (-> fallbacks) once bounds stay active under large disturbances "
          "(try --loop mimo --gust-sigma 0.3)")
    print("target: median < 5 ms, p99 < 20 ms for the fastest option")
    return 0


if __name__ == "__main__":
    sys.exit(main())
