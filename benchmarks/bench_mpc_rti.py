"""The compiled RTI step against today's RTI and IPOPT: prints measured figures, asserts nothing.

For ``solver="rti-compiled"`` (the whole real-time iteration - linearisation,
the QP by one Riccati recursion when no inequality binds and by HPIPM when one
does, shift - as one compiled CasADi function per sample), the same step with
HPIPM on every sample (``rti-comp/QP``, the baseline of the Riccati branch), today's
``"rti"`` (``sqpmethod`` with one iteration) and ``"ipopt"`` (converged), on
the Norberg specimen, MIMO loop, N = 20, 50 Hz, in the closed-loop
scenarios ``heave-step`` and ``pitch-step`` (and ``gust`` with ``--gust``),
through :func:`samara_ctrl.closed_loop.scenarios.run_scenario`:

* per-step time of the whole controller call (what the scenarios report as
  ``solve_time_ms``): median / p99 / max over all repeats;
* fallbacks, and whether the scenario's criteria hold (every repeat);
* the closed-loop difference against today's RTI in the same scenario: the
  largest |delta theta| (deg), |delta v0| (mm/s) and |delta u| over the
  sampled trajectory.

Runs are interleaved (repeat r of every solver, then repeat r + 1) so that
load from other processes spreads over all solvers; ``uptime`` is printed
before and after.  The targets (issue #13): median <= 1 ms, p99 <= 3 ms.

Run:  python benchmarks/bench_mpc_rti.py [--repeats R] [--gust] [--cflags FLAGS]
"""

import argparse
import math
import subprocess
import sys
import time

import numpy as np

#: label -> (solver, extra MPC options); "QP every call": the compiled step without its
#: Riccati branch (HPIPM on every sample), the baseline of the Riccati branch
VARIANTS = {"rti-compiled": ("rti-compiled", {}),
            "rti-comp/QP": ("rti-compiled", {"solver_options": {"riccati": False}}),
            "rti": ("rti", {}), "ipopt": ("ipopt", {})}
SOLVERS = tuple(VARIANTS)


def _uptime():
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    except OSError:
        import os
        return "load average " + ", ".join(f"{x:.2f}" for x in os.getloadavg())


def _samples(res):
    n = res.t_samples.size
    every = (res.response.time.size - 1) // n
    return res.response.states[:, :-1:every][:, :n], res.u_samples


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3, help="runs per fast solver (IPOPT: 1)")
    ap.add_argument("--gust", action="store_true", help="also the gust scenario")
    ap.add_argument("--cflags", default=None,
                    help="compiler flags of the compiled step (default the settings' -O1)")
    args = ap.parse_args(argv)

    from samara_ctrl.closed_loop.scenarios import run_scenario

    scenarios = ("heave-step", "pitch-step") + (("gust",) if args.gust else ())
    def opts(label):
        o = dict(VARIANTS[label][1])
        if args.cflags and VARIANTS[label][0] == "rti-compiled":
            o["cflags"] = args.cflags
        return o

    def run(label, sc, **kw):
        return run_scenario("norberg", sc, "mpc", loop="mimo", solver=VARIANTS[label][0],
                            mpc_options=opts(label), **kw)

    print(f"uptime (start): {_uptime()}")
    print(f"== MPC step on 'norberg', loop 'mimo', N = 20, 50 Hz: {', '.join(SOLVERS)}; "
          f"{args.repeats} repeat(s) interleaved (IPOPT once) ==")
    t0 = time.perf_counter()
    for s in SOLVERS:                     # build / compile once outside the timing
        run(s, scenarios[0], t_end=2.1)
    print(f"warm-up (builds, compiles unless cached): {time.perf_counter() - t0:.1f} s")

    times = {(sc, s): [] for sc in scenarios for s in SOLVERS}
    falls = {k: 0 for k in times}
    crit = {k: [] for k in times}
    last, paths = {}, {}
    for r in range(args.repeats):
        for sc in scenarios:
            for s in SOLVERS:
                if s == "ipopt" and r > 0:
                    continue
                out = run(s, sc)
                times[sc, s] += list(out["result"].solve_times * 1e3)
                falls[sc, s] += int(out["metrics"]["fallbacks"])
                crit[sc, s].append(bool(out["metrics"]["criteria_hold"]))
                last[sc, s] = out["result"]
                qp = out["controller"].stats().get("qp_paths", {})
                for kk, vv in qp.items():
                    paths.setdefault((sc, s), {}).setdefault(kk, 0)
                    paths[sc, s][kk] += vv

    print(f"\nper-step time of the whole controller call (ms), all repeats; closed-loop "
          f"difference against today's 'rti' in the same scenario:")
    print(f"  {'scenario':11s} {'solver':13s} {'median':>7s} {'p99':>7s} {'max':>7s} "
          f"{'steps':>6s} {'fallbacks':>9s} {'criteria':>8s}   {'|dtheta| deg':>12s} "
          f"{'|dv0| mm/s':>10s} {'|du|':>9s}")
    for sc in scenarios:
        Xr, Ur = _samples(last[sc, "rti"])
        for s in SOLVERS:
            t = np.asarray(times[sc, s])
            X, U = _samples(last[sc, s])
            dth = math.degrees(np.max(np.abs(X[0] - Xr[0])))
            dv = 1e3 * np.max(np.abs(X[3] - Xr[3]))
            du = np.max(np.abs(U - Ur))
            ok = "yes" if all(crit[sc, s]) else f"{sum(crit[sc, s])}/{len(crit[sc, s])}"
            print(f"  {sc:11s} {s:13s} {np.median(t):7.3f} {np.percentile(t, 99):7.3f} "
                  f"{t.max():7.3f} {t.size:6d} {falls[sc, s]:9d} {ok:>8s}   {dth:12.2e} "
                  f"{dv:10.2e} {du:9.2e}")
    fast = np.concatenate([times[sc, "rti-compiled"] for sc in scenarios])
    base = np.concatenate([times[sc, "rti"] for sc in scenarios])
    print(f"\nrti-compiled over {'/'.join(scenarios)}: median {np.median(fast):.3f} ms "
          f"(target <= 1), p99 {np.percentile(fast, 99):.3f} ms (target <= 3); today's rti: "
          f"median {np.median(base):.3f} ms, p99 {np.percentile(base, 99):.3f} ms "
          f"({np.median(base) / np.median(fast):.1f}x)")
    qpe = np.concatenate([times[sc, "rti-comp/QP"] for sc in scenarios])
    print(f"rti-compiled with HPIPM on every sample (no Riccati branch): median "
          f"{np.median(qpe):.3f} ms, p99 {np.percentile(qpe, 99):.3f} ms "
          f"({np.median(qpe) / np.median(fast):.2f}x the default)")
    for sc in scenarios:
        p = paths.get((sc, "rti-compiled"), {})
        if p:
            n = sum(p.values())
            print(f"  {sc}: QP solved by the Riccati recursion in {p.get('riccati', 0)} of {n} "
                  f"samples ({100 * p.get('riccati', 0) / max(n, 1):.1f} %), by HPIPM in "
                  f"{p.get('qp', 0)}")
    print(f"uptime (end):   {_uptime()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
