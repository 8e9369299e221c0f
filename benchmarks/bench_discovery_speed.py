"""Discovery speed (issue #10, item 8): cost against the number of flights, and the CLI.

1. ``Discovery.fit`` on k = 2, 3, 4, 6 flights (norberg, a hidden 0.1 m/s updraft,
   1 % noise; written by ``independent_flights.py``, the separately written model, not
   the toolbox's generator), held-out folds by one Gauss-Newton step (the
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

def _uptime() -> str:
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    except OSError:
        return "uptime unavailable"


def flights(k, folder):
    """``k`` flights of the independent model (3 per seed), read back from CSV."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import independent_flights as gen
    from samara_ctrl.flightdata import read_data_csv
    out, paths, seed = [], [], 0
    while len(out) < k:
        ds = gen.make_dataset({"id": seed, "specimen": "norberg", "form": "updraft",
                               "size": 0.1, "noise": 0.01, "rho": 0.0, "seed": 100 + seed})
        for p in gen.write_dataset(ds, Path(folder) / f"seed{seed}"):
            if len(out) < k:
                out += read_data_csv(p)
                paths.append(str(p))
        seed += 1
    return out, paths


def scaling(ks, repeat):
    """Median time per k; the rounds are interleaved over k (and the two fold schemes),
    so a drift of the shared machine's speed does not bend the power law."""
    from samara_ctrl.discovery import Discovery
    tmp = tempfile.mkdtemp(prefix="samara_speed_")
    data = {k: flights(k, Path(tmp) / f"k{k}")[0] for k in ks}
    for k in ks:
        Discovery("norberg").fit(data[k])                  # warm the integrator caches
    times = {k: {"step": [], "refit": []} for k in ks}
    effect = {}
    for _ in range(repeat):
        for k in ks:
            for mode in ("step", "refit"):
                t0 = time.perf_counter()
                d = Discovery("norberg", refit_folds=(mode == "refit")).fit(data[k])
                times[k][mode].append(time.perf_counter() - t0)
                effect[k] = d.effect_
    rows = {}
    for k in ks:
        rows[k] = {m: statistics.median(v) for m, v in times[k].items()}
        rows[k]["effect"] = effect[k]
        print(f"  k = {k}: one-step folds {rows[k]['step']:6.2f} s, refitted folds "
              f"{rows[k]['refit']:6.2f} s (median of {repeat}, rounds interleaved over k; "
              f"named {effect[k]})", flush=True)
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
        _, paths = flights(3, tmp)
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
