"""Startup cost of the command line (issue #14), beside its floor from the same run.

Times whole commands, each in a fresh interpreter (``sys.executable``, started
in the repository root so the checkout's code runs, not an installed copy):

* baseline: ``python -c "import casadi, numpy"`` (the floor any command pays);
* ``samara-ctrl trim norberg --json`` (``python -m samara_ctrl ...``);
* ``samara-ctrl report norberg --out DIR`` (a fresh DIR per round).

The commands are run in interleaved rounds (baseline, trim, report, baseline,
...) so a change in the machine's load hits all of them alike; the medians of
wall time and of CPU time (user + system of the child) are printed with the
trim/baseline ratio.  Targets (#14): trim <= 0.6 s wall on an idle machine and
<= 3x the baseline; report <= 2 s wall.  The load is printed first (``uptime``):
on a loaded machine the ratios are the figures to read.

Usage::

    python benchmarks/bench_startup.py [--rounds 7] [--no-report]
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _run(argv: list[str]) -> tuple[float, float]:
    """Wall and CPU (user + system) seconds of one child process running ``argv``."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(argv, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                          env={**os.environ, "MPLBACKEND": "Agg"})
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode not in (0, 3):         # 3: the command ran, its verdict is negative
        raise SystemExit(f"{' '.join(argv)} failed ({proc.returncode}):\n{proc.stderr.decode()}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def main(argv=None) -> None:
    """Run the benchmark and print its table.

    Parameters
    ----------
    argv : list of str, optional
        Command-line arguments (default ``sys.argv[1:]``).
    """
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=7, help="interleaved rounds (>= 7)")
    ap.add_argument("--no-report", action="store_true", help="skip the report command")
    args = ap.parse_args(argv)
    py = sys.executable
    up = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    print(f"uptime: {up}")
    print(f"python: {py} ({sys.version.split()[0]}), cwd {ROOT}, {os.cpu_count()} cores")
    with tempfile.TemporaryDirectory() as tmp:
        commands = {
            "baseline: import casadi, numpy": lambda k: [py, "-c", "import casadi, numpy"],
            "samara-ctrl trim norberg --json": lambda k: [py, "-m", "samara_ctrl", "trim",
                                                          "norberg", "--json"],
        }
        if not args.no_report:
            commands["samara-ctrl report norberg --out DIR"] = lambda k: [
                py, "-m", "samara_ctrl", "report", "norberg", "--out", f"{tmp}/report-{k}"]
        for make in commands.values():          # warm the file cache and the bytecode
            _run(make("warm"))
        times = {name: [] for name in commands}
        for k in range(args.rounds):
            for name, make in commands.items():
                times[name].append(_run(make(k)))
    print(f"\nmedians over {args.rounds} interleaved rounds")
    print(f"{'command':<40} {'wall s':>8} {'CPU s':>8}")
    med = {}
    for name, runs in times.items():
        med[name] = (statistics.median(w for w, _ in runs), statistics.median(c for _, c in runs))
        print(f"{name:<40} {med[name][0]:8.3f} {med[name][1]:8.3f}")
    base, trim = med["baseline: import casadi, numpy"], med["samara-ctrl trim norberg --json"]
    print(f"\ntrim / baseline: wall {trim[0] / base[0]:.2f}x, CPU {trim[1] / base[1]:.2f}x "
          f"(target <= 3x; trim wall target <= 0.6 s idle)")
    if not args.no_report:
        rep = med["samara-ctrl report norberg --out DIR"]
        print(f"report: wall {rep[0]:.2f} s (target <= 2 s idle), {rep[0] / base[0]:.1f}x baseline")


if __name__ == "__main__":
    main()
