"""Stability benchmarks (issue #3): prints measured figures, asserts nothing.

1. The Fig. 10 sweep: 4 parameters x 61 points x 3 matrices (trims, exact
   Jacobians, eigenvalues of A_e, A_e*, A_bar_e).  Baseline: the same with a
   Python loop of analyse() per point.
2. The full stability margin report, figures included (write_report).

Run:  python benchmarks/bench_stability.py [--quick]
"""

import argparse
import statistics
import subprocess
import sys
import tempfile
import time


def _median(fn, repeats):
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    reps = 3 if args.quick else 7

    import numpy as np

    from samara_ctrl.plant import specimen
    from samara_ctrl.report import write_report
    from samara_ctrl.stability import analyse, eigen_sweep

    p = specimen("norberg")
    print("== 1. Fig. 10 sweep: 4 parameters x 61 points x 3 matrices ==")
    t0 = time.perf_counter()
    eigen_sweep(p)
    print(f"  first call: {time.perf_counter() - t0:.3f} s")
    t = _median(lambda: eigen_sweep(p), reps)
    print(f"  median of {reps}: {t * 1e3:.1f} ms   target < 1 s")
    factors = np.linspace(0.7, 1.3, 61)

    def loop():
        for name in ("mass", "radius", "f"):
            for fac in factors:
                analyse(p.replace(**{name: getattr(p, name) * fac}))
        for fac in factors:
            analyse(p, cd0=p.cd0 * fac)

    tl = _median(loop, 1)
    print(f"  baseline Python loop of analyse(): {tl:.3f} s ({tl / t:.0f}x slower)")

    print("\n== 2. full stability margin report (HTML + Markdown + JSON, 3 figures) ==")
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        write_report("norberg", tmp)
        print(f"  first call (imports, function builds): {time.perf_counter() - t0:.2f} s")
        t = _median(lambda: write_report("norberg", tmp), max(3, reps // 2))
        print(f"  median in-process: {t:.2f} s   target < 10 s")
        cmd = [sys.executable, "-m", "samara_ctrl.cli", "report", "norberg", "--out", tmp]
        tc = _median(lambda: subprocess.run(cmd, check=True, capture_output=True), 3)
    print(f"  median of the whole command 'samara-ctrl report norberg' (new process): {tc:.2f} s")
    return 0


if __name__ == "__main__":
    import os
    print("load average before: %.2f %.2f %.2f (%d CPUs)" % (*os.getloadavg(), os.cpu_count()))
    rc = main()
    print("load average after:  %.2f %.2f %.2f" % os.getloadavg())
    sys.exit(rc)
