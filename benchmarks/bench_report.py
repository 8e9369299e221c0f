"""The report's figures and the whole `samara-ctrl report` command (issue #14): prints measured
figures, asserts nothing.

1. The three report figures of Norberg's samara (Fig. 10 eigenvalue sweep, psi sweep,
   transient), each round in a fresh interpreter (a CLI run draws them once per process),
   the analysis done beforehand and not timed:

   * ``new``: what ``build_report`` does now: kept figures (``fig=REUSE``, no pyplot, the
     psi and transient figures are one figure object), fixed layouts, one draw each,
     encoded as RGB PNG;
   * ``old``: what it did before issue #14, kept here as the baseline: a new pyplot figure
     per plot, ``tight_layout``, ``savefig(dpi=90)`` (which draws the figure twice once a
     layout engine has run), ``plt.close``.

2. The whole command ``python -m samara_ctrl report norberg --out DIR --force`` from the
   checkout, wall and CPU (user + system of the child), beside ``python -c "import casadi,
   numpy, matplotlib.figure"`` (the imports no report can avoid) in the same rounds.
   Target: <= 2 s wall on an idle machine.

Medians over interleaved rounds (>= 7); ``uptime`` before and after.

Run:  python benchmarks/bench_report.py  [--rounds N]
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

_FIGURES = r'''
import json, sys, time, io
sys.path.insert(0, {root!r})
import matplotlib
matplotlib.use("Agg")
from samara_ctrl.plant import trim, specimen
from samara_ctrl.plant.simulation import simulate_arrays
from samara_ctrl.stability import eigen_sweep, psi_sweep
from samara_ctrl import plots
p = specimen("norberg"); tr = trim(p, 0.0, None)
sweep, psis = eigen_sweep(p, psi=0.0), psi_sweep(p)
tra = simulate_arrays(p, t_end=2.0)
title = "norberg: transient from rest at psi = 0 deg"
c0, w0 = time.process_time(), time.perf_counter()
if {mode!r} == "new":
    from samara_ctrl.report import _png
    out = [_png(plots.plot_eigen_sweep(sweep, fig=plots.REUSE)),
           _png(plots.plot_psi_sweep(psis, fig=plots.REUSE)),
           _png(plots.plot_transient(tra, labels=["from rest"], trim=tr, title=title,
                                     fig=plots.REUSE))]
else:
    import matplotlib.pyplot as plt
    def png(fig):
        fig.tight_layout()
        buf = io.BytesIO(); fig.savefig(buf, format="png", dpi=90); plt.close(fig)
        return buf.getvalue()
    out = [png(plots.plot_eigen_sweep(sweep)), png(plots.plot_psi_sweep(psis)),
           png(plots.plot_transient(tra, labels=["from rest"], trim=tr, title=title))]
print(json.dumps({{"cpu": time.process_time() - c0, "wall": time.perf_counter() - w0,
                   "bytes": [len(b) for b in out]}}))
'''


def _uptime():
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    except OSError:
        return f"load average {os.getloadavg()}"


def _child(cmd, cwd):
    """Run ``cmd``; (wall s, child CPU s, stdout)."""
    r0 = os.times()
    w0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=600)
    wall = time.perf_counter() - w0
    r1 = os.times()
    if proc.returncode != 0:
        raise SystemExit(f"{cmd} failed: {proc.stderr[-2000:]}")
    cpu = (r1.children_user - r0.children_user) + (r1.children_system - r0.children_system)
    return wall, cpu, proc.stdout


def _med(xs):
    return statistics.median(xs)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=7, help="interleaved rounds (>= 7)")
    args = ap.parse_args(argv)
    rounds = max(args.rounds, 7)
    print("uptime before:", _uptime())

    # 1. the figures, in fresh interpreters
    fig = {"new": {"cpu": [], "wall": []}, "old": {"cpu": [], "wall": []}}
    sizes = {}
    for _ in range(rounds):
        for mode in ("new", "old"):
            code = _FIGURES.format(root=str(ROOT), mode=mode)
            _, _, out = _child([sys.executable, "-c", code], ROOT)
            m = json.loads(out.splitlines()[-1])
            fig[mode]["cpu"].append(m["cpu"])
            fig[mode]["wall"].append(m["wall"])
            sizes[mode] = m["bytes"]
    print(f"\n== 1. the three report figures (first draw in a process), medians of {rounds} "
          "interleaved rounds ==")
    print(f"{'':44s} {'CPU s':>7s} {'wall s':>7s}  PNG bytes (fig10, psi, transient)")
    for mode, label in (("new", "new: kept figures, fixed layout, one draw"),
                        ("old", "old: pyplot, tight_layout, savefig")):
        print(f"{label:44s} {_med(fig[mode]['cpu']):7.3f} {_med(fig[mode]['wall']):7.3f}  "
              f"{sizes[mode]}")
    print(f"ratio old/new: CPU {_med(fig['old']['cpu']) / _med(fig['new']['cpu']):.2f}x, "
          f"wall {_med(fig['old']['wall']) / _med(fig['new']['wall']):.2f}x")

    # 2. the whole command
    cmd = {"report": {"wall": [], "cpu": []}, "imports": {"wall": [], "cpu": []}}
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "report"
        for _ in range(rounds):
            w, c, _ = _child([sys.executable, "-m", "samara_ctrl", "report", "norberg", "--out",
                              str(out), "--force"], ROOT)
            cmd["report"]["wall"].append(w)
            cmd["report"]["cpu"].append(c)
            w, c, _ = _child([sys.executable, "-c", "import casadi, numpy, matplotlib.figure"],
                             ROOT)
            cmd["imports"]["wall"].append(w)
            cmd["imports"]["cpu"].append(c)
    print(f"\n== 2. the whole command, medians of {rounds} interleaved rounds ==")
    print(f"{'':58s} {'wall s':>7s} {'CPU s':>7s}")
    rep, imp = cmd["report"], cmd["imports"]
    for label, m in (("python -m samara_ctrl report norberg --out DIR --force", rep),
                     ('python -c "import casadi, numpy, matplotlib.figure"', imp)):
        print(f"{label:58s} {_med(m['wall']):7.3f} {_med(m['cpu']):7.3f}")
    print(f"report: {_med(rep['wall']):.2f} s wall (target <= 2 s idle), "
          f"{_med(rep['wall']) / _med(imp['wall']):.2f}x the unavoidable imports")
    print("uptime after:", _uptime())


if __name__ == "__main__":
    main()
