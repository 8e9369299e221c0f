"""Plant benchmarks (issue #2): prints measured figures, asserts nothing.

1. Batch trim + exact linearisation of 10,000 specimens drawn +-30 % (uniform)
   around Norberg in m, R, f and C_D0; baseline: the same per specimen in a
   Python loop (trim() + linearize()), timed on a subset and scaled.
2. One 3 s transient from rest at rtol 1e-8 with the compiled CasADi model in
   CVODES; baseline: python-control's input_output_response on the same plant
   (samara_system, scipy solve_ivp, same tolerances and output grid).

Run:  python benchmarks/bench_plant.py  [--quick]
"""

import argparse
import statistics
import sys
import time

import numpy as np


def _median_time(fn, repeats):
    times = []
    out = None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats (for CI smoke runs)")
    args = ap.parse_args(argv)
    reps = 3 if args.quick else 7

    import control as ct

    from samara_ctrl.plant import (linearize, linearize_batch, samara_system, simulate, specimen,
                                   trim, trim_batch)
    from samara_ctrl.plant.model import PARAM_NAMES

    base = specimen("norberg")
    rng = np.random.default_rng(0)
    n = 10_000
    P = np.repeat(base.vector()[:, None], n, axis=1)
    for key in ("mass", "radius", "f"):
        P[PARAM_NAMES.index(key)] *= rng.uniform(0.7, 1.3, n)
    cd0 = base.cd0 * rng.uniform(0.7, 1.3, n)

    print("== 1. batch trim + exact linearisation, 10,000 specimens (+-30 % m, R, f, C_D0) ==")
    t0 = time.perf_counter()
    bt = trim_batch(P, 0.0, cd0)
    A, B = linearize_batch(bt)
    cold = time.perf_counter() - t0

    def batch():
        bt = trim_batch(P, 0.0, cd0)
        return bt, linearize_batch(bt)

    warm, (bt, (A, B)) = _median_time(batch, reps)
    t_trim, _ = _median_time(lambda: trim_batch(P, 0.0, cd0), reps)
    print(f"  first call (builds mapped functions): {cold:.3f} s")
    print(f"  median of {reps}: {warm:.3f} s  (trim {t_trim:.3f} s, linearise {warm - t_trim:.3f} s)"
          f"   target < 2 s")
    print(f"  max scaled residual {bt.residual.max():.2e}; "
          f"stable: {int(np.sum(np.all(np.linalg.eigvals(A).real < 0, axis=1)))}/{n}")
    m = 200
    specs = [base.replace(mass=P[0, k], radius=P[1, k], f=P[3, k], cd0=cd0[k]) for k in range(m)]

    def loop():
        for p in specs:
            linearize(trim(p))

    t_loop, _ = _median_time(loop, max(1, reps // 2))
    per = t_loop / m
    print(f"  baseline Python loop trim()+linearize(): {per * 1e3:.3f} ms/specimen -> "
          f"{per * n:.2f} s for 10,000 (scaled from {m})")
    print(f"  speed-up of the batch over the loop: {per * n / warm:.1f}x")

    print("\n== 2. one 3 s transient from rest, rtol 1e-8 (atol 1e-10), 1 kHz output ==")
    simulate(base, 3.0)     # build + warm the cached integrator
    t_cv, resp = _median_time(lambda: simulate(base, 3.0, rtol=1e-8, atol=1e-10), 5 * reps)
    print(f"  CasADi CVODES (compiled model): median {t_cv * 1e3:.2f} ms   target < 10 ms")
    sys_ct = samara_system(base)
    u = np.tile(np.array([0.0, base.cd0, 0.0])[:, None], (1, resp.time.size))

    def ct_run():
        return ct.input_output_response(sys_ct, resp.time, u, np.zeros(4),
                                        solve_ivp_kwargs={"rtol": 1e-8, "atol": 1e-10})

    t_ct, r_ct = _median_time(ct_run, 3)
    err = np.max(np.abs(r_ct.states - resp.states), axis=1) / np.max(np.abs(resp.states), axis=1)
    print(f"  python-control input_output_response (solve_ivp RK45): median {t_ct * 1e3:.1f} ms")
    print(f"  ratio: CVODES is {t_ct / t_cv:.0f}x faster; largest channel difference "
          f"{err.max():.1e} of range")
    return 0


if __name__ == "__main__":
    import os
    print("load average before: %.2f %.2f %.2f (%d CPUs)" % (*os.getloadavg(), os.cpu_count()))
    rc = main()
    print("load average after:  %.2f %.2f %.2f" % os.getloadavg())
    sys.exit(rc)
