"""Discovery speed (issue #10, item 8): cost against the number of flights, and the CLI.

1. ``Discovery.fit`` on k = 2, 3, 4, 6 flights (norberg, a hidden 0.1 m/s updraft,
   1 % noise, 1.5 s at 100 Hz each), held-out folds by one Gauss-Newton step (the
   default) and by refitting every fold (``refit_folds=True``, the previous scheme),
   interleaved, median of ``--repeat`` runs each; the exponent of a power law fitted to
   the medians (target: <= 1.3 for the default).
2. The whole command ``samara-ctrl discover norberg f0.csv f1.csv f2.csv``
   in a fresh process (imports, integrator construction, the fit, the JSON), median of
   ``--repeat`` runs after one warm-up (target: median <= 10 s).

Prints the load average before and after.  Asserts nothing.

Run:  python benchmarks/bench_discovery_speed.py [--repeat 3] [--ks 2,3,4,6]
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

X0S = [None, [math.radians(30), 0.0, 2 * 2 * math.pi, -0.2],
       [math.radians(10), 0.5, 8 * 2 * math.pi, -1.0],
       [math.radians(60), -0.3, 6 * 2 * math.pi, -0.6],
       [math.radians(20), 0.2, 3 * 2 * math.pi, -0.9],
       [math.radians(40), 0.0, 10 * 2 * math.pi, -0.3]]


def _uptime() -> str:
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    except OSError:
        return "uptime unavailable"


def flights(k):
    from samara_ctrl.flightdata import generate_flight
    return [generate_flight("norberg", "updraft", 0.1, seed=j, x0=X0S[j % len(X0S)])
            for j in range(k)]


def scaling(ks, repeat):
    from samara_ctrl.discovery import Discovery
    rows = {}
    for k in ks:
        fl = flights(k)
        Discovery("norberg").fit(fl)                       # warm the integrator caches
        times = {"step": [], "refit": []}
        for _ in range(repeat):
            for mode in ("step", "refit"):
                t0 = time.perf_counter()
                d = Discovery("norberg", refit_folds=(mode == "refit")).fit(fl)
                times[mode].append(time.perf_counter() - t0)
        rows[k] = {m: statistics.median(v) for m, v in times.items()}
        rows[k]["effect"] = d.effect_
        print(f"  k = {k}: one-step folds {rows[k]['step']:6.2f} s, refitted folds "
              f"{rows[k]['refit']:6.2f} s (median of {repeat}; named {d.effect_})", flush=True)
    lk = [math.log(k) for k in ks]
    for m in ("step", "refit"):
        ly = [math.log(rows[k][m]) for k in ks]
        mx, my = statistics.mean(lk), statistics.mean(ly)
        slope = (sum((a - mx) * (b - my) for a, b in zip(lk, ly))
                 / sum((a - mx) ** 2 for a in lk))
        print(f"  power law, {m:5s} folds: time ~ k^{slope:.2f}")
    return rows


def cli(repeat):
    with tempfile.TemporaryDirectory() as tmp:
        paths = []
        for j, fl in enumerate(flights(3)):
            p = Path(tmp) / f"f{j}.csv"
            fl.to_csv(p)
            paths.append(str(p))
        cmd = [sys.executable, "-m", "samara_ctrl", "discover", "norberg",
               *paths, "--quiet", "--json", str(Path(tmp) / "d.json"), "--force"]
        env = dict(os.environ)
        times = []
        for i in range(repeat + 1):
            t0 = time.perf_counter()
            out = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=tmp)
            dt = time.perf_counter() - t0
            if out.returncode != 0:
                print("  CLI failed:", out.stderr.strip().splitlines()[-1:])
                return None
            if i:
                times.append(dt)
        print(f"  samara-ctrl discover, 3 flights, fresh process: median "
              f"{statistics.median(times):.2f} s, max {max(times):.2f} s over {repeat} runs "
              f"(after one warm-up)")
        return times


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--ks", default="2,3,4,6")
    args = ap.parse_args(argv)
    print(f"uptime before: {_uptime()}")
    print("1. cost against the number of flights")
    scaling([int(k) for k in args.ks.split(",")], args.repeat)
    print("2. the whole CLI command")
    cli(args.repeat)
    print(f"uptime after:  {_uptime()}")


if __name__ == "__main__":
    main()
