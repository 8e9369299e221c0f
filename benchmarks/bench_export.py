"""Exported controllers (issue #13): code size, stack/heap and the C step time; prints
measured figures, asserts nothing.

For Norberg's samara at 50 Hz, ``export_controller`` writes and compiles (system C
compiler, -O2) the LQR law (heave and mimo loops), the EKF step (default sensors) and the
compiled RTI MPC step (mimo, N = 20, qrqp or HPIPM; when ``MPCSolver.step_function`` exists), then
the generated harness times every C call on the sample inputs (recorded in a Python
closed-loop run for the MPC and the EKF, the trim perturbed for the LQR) with
``clock_gettime``: median and p99 over all calls.  Beside each C time the same step in
Python (CasADi's virtual machine, ``Function.__call__``) on the same inputs.

Targets: EKF step <= 50 us in C; exported MPC step <= 0.5 ms median.  The machine is
shared (``uptime`` before and after): read the p99 with that in mind.

Run:  python benchmarks/bench_export.py  [--repeats N] [--no-mpc] [--qpsol qrqp|hpipm]
"""

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _uptime():
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    except OSError:
        return "uptime unavailable"


def _python_time(fn, rows, n=200):
    """Median and p99 (us) of ``fn`` called by CasADi in Python on up to ``n`` rows."""
    sizes = [fn.nnz_in(i) for i in range(fn.n_in())]
    ts = []
    for r in rows[:n]:
        args, k = [], 0
        for i, m in enumerate(sizes):
            args.append(np.asarray(r[k:k + m]).reshape(fn.size_in(i), order="F"))
            k += m
        t0 = time.perf_counter()
        try:
            fn(*args)
        except RuntimeError:
            pass
        ts.append((time.perf_counter() - t0) * 1e6)
    return float(np.median(ts)), float(np.percentile(ts, 99))


def _report(label, res, python_fns):
    print(f"\n== {label}: {res.out}")
    c = res.code_size
    if c:
        print(f"  code size: text {c['text']} B, data {c['data']} B, bss {c['bss']} B "
              f"(object file {c['object_bytes']} B)")
    for s in res.steps:
        w = res.work[s]
        print(f"  {s}:")
        print(f"    work  sz_arg={w[0]} sz_res={w[1]} sz_iw={w[2]} sz_w={w[3]} -> "
              f"{res.work_bytes[s]} B static arrays; "
              + ("heap 0 B (no malloc in the generated code)" if res.heap_free
                 else "the generated code calls malloc"))
        if s in res.stack_bytes:
            print(f"    stack {res.stack_bytes[s]} B (gcc -fstack-usage, deepest generated "
                  f"call chain)")
        if s in res.step_time_us:
            med, p99 = res.step_time_us[s]
            print(f"    C step      median {med:9.2f} us   p99 {p99:9.2f} us"
                  + (f"   ({res.failed_calls[s]} calls FAILED)" if res.failed_calls.get(s) else ""))
        if s in python_fns:
            med, p99 = python_fns[s]
            print(f"    Python (VM) median {med:9.2f} us   p99 {p99:9.2f} us")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=20, help="harness passes over the inputs")
    ap.add_argument("--no-mpc", action="store_true", help="skip the MPC step")
    ap.add_argument("--qpsol", default="qrqp", choices=["qrqp", "hpipm"])
    args = ap.parse_args(argv)
    import casadi as ca
    from samara_ctrl.controllers import controlled_plant, design_lqr
    from samara_ctrl.controllers import export_steps
    from samara_ctrl.controllers.export import export_controller, lqr_step_function
    from samara_ctrl.controllers.export import scenario_references
    print(f"uptime before: {_uptime()}")
    print(f"CasADi {ca.__version__}, CC={os.environ.get('CC') or 'gcc'}, -O2, {os.cpu_count()} "
          f"CPUs")
    cp = controlled_plant("norberg")
    with tempfile.TemporaryDirectory() as tmp:
        for loop in ("heave", "mimo"):
            has_ekf = loop == "mimo" and _has("samara_ctrl.estimation.ekf")
            t0 = time.perf_counter()
            res = export_controller("norberg", "lqr", loop=loop, estimator="ekf" if has_ekf
                                    else None, out=Path(tmp, loop), repeats=args.repeats)
            wall = time.perf_counter() - t0
            ctrl = design_lqr(cp, loop)
            rows = np.loadtxt(Path(tmp, loop, "samara_lqr_step_inputs.csv"), delimiter=",",
                              skiprows=1)
            py = {"samara_lqr_step": _python_time(
                lqr_step_function(ctrl, scenario_references(cp, ctrl)), rows)}
            if has_ekf:
                from samara_ctrl.estimation.ekf import EKF
                erows = np.loadtxt(Path(tmp, loop, "samara_ekf_step_inputs.csv"),
                                   delimiter=",", skiprows=1)
                py["samara_ekf_step"] = _python_time(EKF(cp, None, 0.02).function, erows)
            _report(f"LQR {loop}" + (" + EKF" if has_ekf else "") + f" (export {wall:.1f} s)",
                    res, py)
        if not args.no_mpc:
            from samara_ctrl.controllers import mpc_solver
            if not hasattr(mpc_solver.MPCSolver, "step_function"):
                print("\n== MPC: no MPCSolver.step_function (the compiled RTI solver) here")
            else:
                t0 = time.perf_counter()
                try:
                    res = export_controller("norberg", "mpc", loop="mimo", out=Path(tmp, "mpc"),
                                            qpsol=args.qpsol, repeats=args.repeats)
                except Exception as exc:      # noqa: BLE001 - a benchmark reports and goes on
                    print(f"\n== MPC export failed: {type(exc).__name__}: {exc}")
                else:
                    wall = time.perf_counter() - t0
                    from samara_ctrl.controllers.mpc import MPCController
                    ctrl = MPCController(cp, "mimo", dt=0.02, solver="rti-compiled",
                                         qpsol=args.qpsol, codegen=False)
                    rows = np.loadtxt(Path(tmp, "mpc", "samara_mpc_step_inputs.csv"),
                                      delimiter=",", skiprows=1, ndmin=2)
                    py = {"samara_mpc_step": _python_time(ctrl.ocp_solver.step_function(),
                                                          rows)}
                    _report(f"MPC mimo N=20 {args.qpsol} (export {wall:.1f} s)", res, py)
        del export_steps
    print(f"\nuptime after: {_uptime()}")
    print("targets: EKF step <= 50 us in C; exported MPC step <= 0.5 ms median")


def _has(module):
    import importlib.util
    try:
        return importlib.util.find_spec(module) is not None
    except ModuleNotFoundError:
        return False


if __name__ == "__main__":
    main()
