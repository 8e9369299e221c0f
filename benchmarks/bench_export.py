"""Exported controllers (issue #13): code size, static work, stack, heap, C step time and
failed calls per exported step, beside the Python step; prints measured figures, asserts
nothing.

For Norberg's samara at 50 Hz, ``export_controller`` writes and compiles (system C
compiler, -O2) the LQR law (heave and mimo loops), the EKF step (default sensors; its
code size is the mimo export's with the EKF minus the one without) and the compiled RTI
MPC step (mimo, N = 20) with HPIPM (the default: the Riccati recursion first, HPIPM only
when its solution violates an inequality), with HPIPM on every call (the baseline) and
with qrqp.  The generated harness
times every C call with ``clock_gettime`` (median and p99 over all calls) and counts the
step's own heap use (``-Wl,--wrap=malloc``) and the calls that returned non-zero: on the
export's sample inputs for the LQR and the EKF, on 1,000 recorded MPC inputs (a
heave-step closed loop, then perturbed states, as in the tests) for the MPC.  Beside
each C time the same function in Python (CasADi's virtual machine,
``Function.__call__``) on the same inputs, and for the MPC also the Python
``"rti-compiled"`` step (-O1 -march=native, called through ``BufferedCall``).  For the
MPC the linearisation part of the step (gradient, constraints, their Jacobian and the
Gauss-Newton Hessian at the warm start) is also built alone at -O2 and timed, so the
rest of the C step is the QP (HPIPM or qrqp, with CasADi's setup and malloc around it);
the default step is also timed on the rows that take each branch apart.

Targets: EKF step <= 50 us in C; exported MPC step <= 0.5 ms median.  The machine is
shared (``uptime`` before and after): read the p99 with that in mind.

Run:  python benchmarks/bench_export.py  [--repeats N] [--no-mpc]
"""

import argparse
import os
import re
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


def _args(fn, r):
    out, k = [], 0
    for i in range(fn.n_in()):
        m = fn.nnz_in(i)
        out.append(np.asarray(r[k:k + m]).reshape(fn.size_in(i), order="F"))
        k += m
    return out


def _python_time(fn, rows, n=200):
    """Median (us) of ``fn`` (a CasADi function or a BufferedCall) on up to ``n`` rows."""
    base = getattr(fn, "fn", fn)
    ts = []
    for r in rows[:n]:
        a = _args(base, r)
        t0 = time.perf_counter()
        try:
            fn(*a)
        except RuntimeError:
            pass
        ts.append((time.perf_counter() - t0) * 1e6)
    return float(np.median(ts))


def _harness(folder, rows, repeats):
    """The harness on ``rows``: (median, p99, failed rows per pass) of samara_mpc_step."""
    inp, outp = Path(folder, "bench_in.csv"), Path(folder, "bench_out.csv")
    np.savetxt(inp, rows, delimiter=",", fmt="%.17g")
    r = subprocess.run([str(Path(folder, "harness")), "samara_mpc_step", str(inp), str(outp),
                        str(repeats)], capture_output=True, text=True, check=True,
                       timeout=600)
    m = re.search(r"median ([0-9.]+) us, p99 ([0-9.]+) us, (\d+) failed", r.stdout)
    return float(m.group(1)), float(m.group(2)), int(m.group(3)) // max(int(repeats), 1)


def _mpc_rows(ctrl, n_min=1000, seed=3):
    from samara_ctrl.controllers.export_steps import record_mpc_inputs
    base = record_mpc_inputs(ctrl, t_end=2.0)
    rng = np.random.default_rng(seed)
    rows = [base]
    while sum(len(r) for r in rows) < n_min:
        p = base.copy()
        p[:, :6] += 0.2 * np.array([0.01, 0.05, 1.0, 0.005, 0.005, 0.01]) \
            * rng.standard_normal((len(p), 6))
        rows.append(p)
    return np.vstack(rows)[:n_min]


def _linearisation_us(solver, tmp, rows, n=300):
    """Median (us) of the step's linearisation part alone, generated C at -O2, at the
    warm starts and parameters of the recorded step inputs ``rows``."""
    import casadi as ca
    from samara_ctrl.controllers import codegen
    from samara_ctrl.controllers.rti import BufferedCall, stage_linearisation
    lin = stage_linearisation(lambda fm: solver._transcribe(fm, 1.0)[0], solver.F, solver.N)
    hess = solver._gn_hessian(solver.F.map(solver.N, "serial"), 1.0)
    w, p = ca.MX.sym("w", lin.size1_in(0)), ca.MX.sym("p", lin.size1_in(1))
    f = ca.Function("bench_lin", [w, p], [*lin(w, p), hess(w, p)])   # sparse, as in the step
    src = Path(tmp, "bench_lin.c")
    src.write_text(codegen.generate_source([f], "bench_lin"))
    lib = Path(tmp, "bench_lin.so")
    subprocess.run([os.environ.get("CC") or "gcc", "-O2", "-std=c99", "-fPIC", "-shared",
                    str(src), "-o", str(lib)], check=True)
    call = BufferedCall(ca.external("bench_lin", str(lib)))
    npar, nw = f.size1_in(1), f.size1_in(0)          # a row: [p (a0 .. wind), w0, ...]
    ts = []
    for r in rows[:n]:
        p0, w0 = r[:npar], r[npar:npar + nw]
        t0 = time.perf_counter()
        call(w0, p0)
        ts.append((time.perf_counter() - t0) * 1e6)
    return float(np.median(ts))


def _row(table, label, res, step, py_us, extra_py=None, code=None, timing=None):
    c = res.code_size
    text = code if code is not None else (c.get("text") if c else None)
    med, p99 = res.step_time_us.get(step, (float("nan"), float("nan")))
    failed = res.failed_calls.get(step, 0)
    if timing is not None:
        med, p99, failed = timing
    heap = res.heap.get(step)
    table.append((label, text, res.work_bytes[step], res.stack_bytes.get(step),
                  "0" if heap and heap[0] == 0 else (f"{heap[0]} ({heap[1]} malloc)" if heap
                                                      else "?"),
                  med, p99, failed, py_us, extra_py))


def _print_table(table):
    head = ("step", "code B", "static B", "stack B", "heap B/call", "C med us", "C p99 us",
            "failed", "Py VM us", "Py comp us")
    fmt = "{:<16} {:>9} {:>9} {:>8} {:>17} {:>9} {:>9} {:>10} {:>9} {:>10}"
    print(fmt.format(*head))
    for r in table:
        cells = [r[0], r[1] if r[1] is not None else "?", r[2],
                 r[3] if r[3] is not None else "?", r[4], f"{r[5]:.1f}", f"{r[6]:.1f}",
                 r[7], f"{r[8]:.1f}", "-" if r[9] is None else f"{r[9]:.1f}"]
        print(fmt.format(*[str(v) for v in cells]))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=20, help="harness passes (LQR, EKF)")
    ap.add_argument("--mpc-repeats", type=int, default=3,
                    help="harness passes over the 1,000 MPC inputs")
    ap.add_argument("--no-mpc", action="store_true", help="skip the MPC steps")
    args = ap.parse_args(argv)
    import casadi as ca
    from samara_ctrl.controllers import controlled_plant, design_lqr
    from samara_ctrl.controllers.export import export_controller, lqr_step_function
    from samara_ctrl.controllers.export import scenario_references
    print(f"uptime before: {_uptime()}")
    print(f"CasADi {ca.__version__}, CC={os.environ.get('CC') or 'gcc'}, -O2, {os.cpu_count()} "
          f"CPUs")
    cp = controlled_plant("norberg")
    table, notes = [], []
    with tempfile.TemporaryDirectory() as tmp:
        text = {}
        for loop, est in (("heave", None), ("mimo", None), ("mimo", "ekf")):
            if est and not _has("samara_ctrl.estimation.ekf"):
                notes.append("no samara_ctrl.estimation.ekf: EKF skipped")
                continue
            out = Path(tmp, f"{loop}_{est}")
            t0 = time.perf_counter()
            res = export_controller("norberg", "lqr", loop=loop, estimator=est, out=out,
                                    repeats=args.repeats)
            notes.append(f"LQR {loop}{' + EKF' if est else ''}: export {time.perf_counter() - t0:.1f} s")
            text[(loop, est)] = res.code_size.get("text")
            if est is None:
                ctrl = design_lqr(cp, loop)
                rows = np.loadtxt(out / "samara_lqr_step_inputs.csv", delimiter=",",
                                  skiprows=1)
                py = _python_time(lqr_step_function(ctrl, scenario_references(cp, ctrl)), rows)
                _row(table, f"LQR {loop}", res, "samara_lqr_step", py)
            else:
                from samara_ctrl.estimation.ekf import EKF
                erows = np.loadtxt(out / "samara_ekf_step_inputs.csv", delimiter=",",
                                   skiprows=1)
                py = _python_time(EKF(cp, None, 0.02).function, erows)
                code = (text[(loop, est)] - text[(loop, None)]
                        if text[(loop, est)] and text[(loop, None)] else None)
                _row(table, "EKF", res, "samara_ekf_step", py, code=code)
        if not args.no_mpc:
            from samara_ctrl.controllers import mpc_solver
            if not hasattr(mpc_solver.MPCSolver, "step_function"):
                notes.append("MPC: no MPCSolver.step_function (the compiled RTI solver) here")
            else:
                _bench_mpc(cp, tmp, args, table, notes)
    for r in table:
        if r[0] == "EKF":
            notes.append(f"target EKF C median <= 50 us: {'MET' if r[5] <= 50 else 'MISSED'} "
                         f"({r[5]:.1f} us)")
    print()
    _print_table(table)
    print("\ncode B: text of the object (EKF: the mimo object with it minus without)\n"
          "static B: CasADi's work arrays (8 sz_w + 8 sz_iw + 8 (sz_arg + sz_res))\n"
          "stack B: gcc -fstack-usage, deepest generated call chain (libhpipm/libblasfeo "
          "frames not counted)\n"
          "heap: peak bytes the step's own code mallocs per call (freed before it returns)\n"
          "failed: calls returning non-zero (MPC: of 1,000 recorded inputs; LQR/EKF: of the "
          "export's samples)\n"
          "Py VM: Function.__call__ in CasADi's virtual machine; Py comp: the Python "
          "rti-compiled step (-O1 -march=native, BufferedCall)")
    for n in notes:
        print("  " + n)
    print(f"\nuptime after: {_uptime()}")
    print("targets: EKF step <= 50 us in C; exported MPC step <= 0.5 ms median")


def _paths(step, rows):
    """Per row: True where the compiled step took the Riccati branch (zero bound
    multipliers), from the same inputs as the harness."""
    base = getattr(step, "fn", step)
    out = []
    for r in rows:
        try:
            res = step(*_args(base, r))
        except RuntimeError:
            out.append(False)
            continue
        out.append(not np.any(np.asarray(res[6])))
    return np.array(out)


def _bench_mpc(cp, tmp, args, table, notes):
    from samara_ctrl.controllers.export import export_controller
    from samara_ctrl.controllers.mpc import MPCController
    for qpsol, riccati in (("hpipm", True), ("hpipm", False), ("qrqp", True)):
        tag = f"{qpsol}{'' if riccati else ', QP every call'}"
        out = Path(tmp, f"mpc_{qpsol}_{int(riccati)}")
        t0 = time.perf_counter()
        try:
            res = export_controller("norberg", "mpc", loop="mimo", out=out, qpsol=qpsol,
                                    repeats=1, riccati=riccati)
        except Exception as exc:      # noqa: BLE001 - a benchmark reports and goes on
            notes.append(f"MPC {tag} export failed: {type(exc).__name__}: {exc}")
            continue
        notes.append(f"MPC {tag}: export {time.perf_counter() - t0:.1f} s")
        opts = {"riccati": riccati}
        vm = MPCController(cp, "mimo", dt=0.02, solver="rti-compiled", qpsol=qpsol,
                           codegen=False, solver_options=opts)
        rows = _mpc_rows(vm)       # its own warm starts: qrqp warm-started with HPIPM's
        timing = _harness(out, rows, args.mpc_repeats)   # multipliers takes ~0.2 s a call
        py = _python_time(vm.ocp_solver.step_function(), rows)
        comp = MPCController(cp, "mimo", dt=0.02, solver="rti-compiled", qpsol=qpsol,
                             solver_options=opts)
        py_c = _python_time(comp.ocp_solver._step, rows) if comp.ocp_solver.compiled else None
        _row(table, f"MPC {tag}", res, "samara_mpc_step", py, extra_py=py_c, timing=timing)
        if qpsol == "hpipm" and riccati:
            fast = _paths(comp.ocp_solver._step, rows)
            parts = []
            for name, sel in (("Riccati branch", fast), ("HPIPM branch", ~fast)):
                if sel.sum() >= 10:
                    t = _harness(out, rows[sel], args.mpc_repeats)
                    parts.append(f"{name} {int(sel.sum())} rows: median {t[0]:.0f} us, "
                                 f"p99 {t[1]:.0f} us")
                else:
                    parts.append(f"{name} {int(sel.sum())} rows (too few to time)")
            notes.append("MPC hpipm C step by branch: " + "; ".join(parts))
            verdict = "MET" if timing[0] <= 500 else "MISSED"
            notes.append(f"target MPC C median <= 500 us: {verdict} ({timing[0]:.0f} us)")
        if qpsol == "hpipm" and not riccati:
            lin = _linearisation_us(vm.ocp_solver, tmp, rows)
            notes.append(f"MPC hpipm, QP every call: of the {timing[0]:.0f} us C median the "
                         f"linearisation part alone takes {lin:.0f} us (-O2, timed through "
                         f"Python: ~5 us call overhead), the rest ({timing[0] - lin:.0f} us) "
                         f"is the QP: CasADi's HPIPM setup, 5 mallocs and HPIPM's iterations")


def _has(module):
    import importlib.util
    try:
        return importlib.util.find_spec(module) is not None
    except ModuleNotFoundError:
        return False


if __name__ == "__main__":
    main()
