"""simulate() against its integrator's floor (issue #14): prints measured figures, asserts nothing.

One 3 s transient of Norberg's samara from rest (rtol 1e-8, atol 1e-10, 3,001
output times), CPU and wall medians over interleaved rounds:

* ``floor``: the compiled CVODES integrator alone (the model library of
  ``model_library()``), states only, called through a CasADi buffer;
* ``simulate``: the full call, compiled (validation, integration, outputs,
  the python-control TimeResponseData);
* ``simulate_arrays``: the same without python-control's result object;
* ``simulate (interpreted)``: ``compiled=False``, the fallback without a
  compiler;
* ``old simulate``: the call sequence before issue #14 (a tuple of the
  3,001 times built as the cache key on every call, the interpreted
  integrator, outputs converted from DM), kept here as the baseline.

Targets: simulate <= 4 ms median CPU and <= 1.2x the floor of the same run.

Run:  python benchmarks/bench_simulate.py  [--rounds N]
"""

import argparse
import os
import statistics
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
    ap.add_argument("--rounds", type=int, default=15, help="interleaved rounds (>= 7)")
    ap.add_argument("--reps", type=int, default=5, help="calls per case per round")
    args = ap.parse_args(argv)
    print("uptime before:", _uptime())

    import control as ct

    from samara_ctrl.plant import specimen
    from samara_ctrl.plant.model import INPUTS, get_model
    from samara_ctrl.plant.simulation import (cvodes, integrator, model_library, simulate,
                                              simulate_arrays)

    p = specimen("norberg")
    model = get_model()
    t_end, n = 3.0, 3001
    t = np.linspace(0.0, t_end, n)
    u = np.array([0.0, p.cd0_input(None), 0.0])
    up = np.concatenate([u, p.vector()])
    x0 = np.zeros(model.nx)
    dae, h_block = model_library()
    if h_block is None:
        print("NOTE: no compiler or no private cache folder: the floor is interpreted too")
    floor_F = cvodes("samara_floor", dae, t[1:], rtol=1e-8, atol=1e-10)

    def floor():
        X = np.empty((n - 1, model.nx))
        buf, run = floor_F.buffer()
        buf.set_arg(0, memoryview(x0))
        buf.set_arg(floor_F.index_in("p"), memoryview(up))
        buf.set_res(0, memoryview(X))
        run()
        return X

    def old_simulate():
        F = integrator(tuple(float(v) for v in np.linspace(0.0, t_end, n)), compiled=False)
        X, Y = F(x0, np.concatenate([u, p.vector()]))
        xs, ys = np.asarray(X), np.asarray(Y)
        assert np.all(np.isfinite(xs)) and not np.any(np.abs(xs[0]) >= np.pi / 2)
        return ct.TimeResponseData(t, ys, xs, np.repeat(u[:, None], n, axis=1),
                                   output_labels=list(model.outputs),
                                   state_labels=list(model.states), input_labels=list(INPUTS),
                                   sysname=p.name, params=p.params_dict(),
                                   title=f"Samara {p.name} transient")

    cases = {
        "floor (compiled CVODES, states only)": floor,
        "simulate": lambda: simulate(p, t_end),
        "simulate_arrays": lambda: simulate_arrays(p, t_end),
        "simulate (interpreted, compiled=False)": lambda: simulate(p, t_end, compiled=False),
        "old simulate (pre-#14 call sequence)": old_simulate,
    }
    # warm every cache, and check the answers agree
    ref = old_simulate()
    for name, fn in cases.items():
        out = fn()
        if name.startswith("floor"):
            err = np.max(np.abs(out.T - ref.states[:, 1:]))
        else:
            err = max(np.max(np.abs(out.states - ref.states)),
                      np.max(np.abs(out.outputs - ref.outputs)))
        print(f"  max |{name} - old simulate| = {err:.3g}")

    cpu = {k: [] for k in cases}
    wall = {k: [] for k in cases}
    for _ in range(max(args.rounds, 7)):
        for name, fn in cases.items():
            c0, w0 = time.process_time(), time.perf_counter()
            for _ in range(args.reps):
                fn()
            cpu[name].append((time.process_time() - c0) / args.reps)
            wall[name].append((time.perf_counter() - w0) / args.reps)
    med = {k: (statistics.median(cpu[k]) * 1e3, statistics.median(wall[k]) * 1e3) for k in cases}
    fl = med["floor (compiled CVODES, states only)"]
    print(f"\n== 3 s transient from rest, {n} output times; medians of "
          f"{max(args.rounds, 7)} interleaved rounds x {args.reps} calls ==")
    print(f"{'case':42s} {'CPU ms':>8s} {'wall ms':>8s} {'CPU/floor':>10s}")
    for k, (c, w) in med.items():
        print(f"{k:42s} {c:8.3f} {w:8.3f} {c / fl[0]:10.2f}")
    s, old = med["simulate"], med["old simulate (pre-#14 call sequence)"]
    print(f"\nsimulate: {s[0]:.3f} ms CPU (target <= 4 ms), {s[0] / fl[0]:.3f}x the floor "
          f"(target <= 1.2x), {old[0] / s[0]:.2f}x faster than the old call sequence "
          f"({old[0]:.3f} ms)")
    print("uptime after:", _uptime())


if __name__ == "__main__":
    main()
