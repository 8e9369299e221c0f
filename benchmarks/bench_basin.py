"""The release-basin map (issue #12): prints measured figures, asserts nothing.

A 100 x 100 map of Norberg's samara (theta0 x phi_dot0, released with
theta_dot0 = v0 = 0, 3 s each, 1 ms output spacing, the map's default
tolerances rtol 1e-6, atol 1e-8)
through :func:`samara_ctrl.population.basin.basin` -- chunks of one CasADi
``map`` over CVODES on the machine's threads -- against the obvious
baseline in the same process: a Python loop of ``simulate_arrays`` (with
the position states, on the same output times and tolerances) over a sample
of the same release states, scaled to the whole grid.  The baseline
integrates only; the map also classifies.  Then a 64 x 40 map on one and on two
threads: the threads' gain needs a free core (note the load that ``uptime`` prints).

Target: the 100 x 100 map in <= 30 s wall on this 2-core machine.

Run:  python benchmarks/bench_basin.py  [--n 100] [--baseline 200] [--figure PATH]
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
        return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    except OSError:
        return f"load average {os.getloadavg()}"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=100, help="grid points per axis (default 100)")
    ap.add_argument("--t-end", type=float, default=3.0, help="duration of each run (s)")
    ap.add_argument("--baseline", type=int, default=200,
                    help="release states of the simulate_arrays loop (default 200)")
    ap.add_argument("--jobs", type=int, default=None, help="threads (default: the CPUs)")
    ap.add_argument("--figure", default="/tmp/basin_norberg.png", help="where to save the map")
    args = ap.parse_args(argv)
    print("uptime before:", _uptime())

    from samara_ctrl.plant import simulate_arrays, specimen
    from samara_ctrl.population.basin import basin

    p = specimen("norberg")
    basin(p, n=(4, 4), t_end=0.1)                       # load the compiled model once
    n_states = args.n * args.n
    w0, c0 = time.perf_counter(), time.process_time()
    bm = basin(p, n=(args.n, args.n), t_end=args.t_end, n_jobs=args.jobs)
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    print(f"basin {args.n} x {args.n} = {n_states} release states, {args.t_end:g} s each "
          f"({bm.settings['dt'] * 1e3:g} ms output spacing, rtol {bm.settings['rtol']:g}, atol "
          f"{bm.settings['atol']:g}, {args.jobs or 'all CPU'} thread(s)):")
    print(f"  wall {wall:.2f} s, CPU {cpu:.2f} s (all threads); per state "
          f"{wall / n_states * 1e3:.3f} ms wall, {cpu / n_states * 1e3:.3f} ms CPU")
    print(f"  classes: {bm.counts}")
    ta = bm.time_to_autorotation[np.isfinite(bm.time_to_autorotation)]
    if ta.size:
        print(f"  time to autorotation {ta.min():.3f} .. {ta.max():.3f} s (median "
              f"{np.median(ta):.3f}); height lost up to "
              f"{np.nanmax(bm.height_lost[bm.code == 0]):.3f} m; failed integrations "
              f"{int(bm.failed.sum())}")

    rng = np.random.default_rng(0)
    cells = rng.choice(n_states, size=min(args.baseline, n_states), replace=False)
    t = np.linspace(0.0, args.t_end, int(round(args.t_end / bm.settings["dt"])) + 1)
    tol = dict(rtol=bm.settings["rtol"], atol=bm.settings["atol"])
    simulate_arrays(p, x0=np.zeros(6), t_eval=t, with_position=True, **tol)   # warm
    w0, c0 = time.perf_counter(), time.process_time()
    fails = 0
    for k in cells:
        x0 = np.concatenate([bm.release_state(k // args.n, k % args.n), [0.0, 0.0]])
        try:
            simulate_arrays(p, x0=x0, t_eval=t, with_position=True, **tol)
        except Exception:                                # noqa: BLE001 - counted, as the map does
            fails += 1
    bw, bc = time.perf_counter() - w0, time.process_time() - c0
    scale = n_states / cells.size
    print(f"baseline: Python loop of simulate_arrays (same tolerances) over {cells.size} of "
          f"the states ({fails} failed): {bw:.2f} s wall, {bc:.2f} s CPU -> "
          f"{bw * scale:.1f} s wall, {bc * scale:.1f} s CPU scaled to {n_states}")
    print(f"  per state {bw / cells.size * 1e3:.3f} ms wall; map speed-up "
          f"{bw * scale / wall:.2f}x wall, {bc * scale / cpu:.2f}x CPU")

    sub = dict(n=(64, 40), t_end=args.t_end)            # 2,560 of the states: thread scaling
    for jobs in (1, 2):
        w0, c0 = time.perf_counter(), time.process_time()
        basin(p, n_jobs=jobs, **sub)
        print(f"  64 x 40 map on {jobs} thread(s): {time.perf_counter() - w0:.2f} s wall, "
              f"{time.process_time() - c0:.2f} s CPU")

    import matplotlib
    matplotlib.use("Agg")
    from samara_ctrl.output_files import save_figure
    save_figure(bm.plot(), args.figure, dpi=110)
    print(f"figure: {args.figure}")
    print("uptime after:", _uptime())


if __name__ == "__main__":
    main()
