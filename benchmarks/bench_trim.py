"""Trim speed (issue #14): prints measured figures beside their baselines, asserts nothing.

1. One ``trim(p)`` (Norberg, psi = 0): the compiled trim (one CasADi call)
   against, in the same process and interleaved round by round,
   * the Python procedure it replaced (``trim`` with the compiled path off:
     the scan and Newton loop of ``solve_lambda``, ~11 CasADi calls an
     iteration), and
   * ``scipy.optimize.fsolve`` on the same equations, the model's own CasADi
     residual ``f`` (theta_ddot, phi_ddot, v0_dot = 0 for theta, phi_dot,
     v0), started 5 % off the answer, with the exact AD Jacobian
     (``fprime``, the faster baseline) and with fsolve's finite differences.
   Each round times every call on its own; the figure is the median over
   the rounds of the per-call median.
2. ``trim_batch`` + ``linearize_batch`` on the 10,000 specimens of
   ``bench_plant.py`` (+-30 % in m, R, f and C_D0 around Norberg), and on a
   batch where psi, r0 and the wind vary too (several directions for the
   seeds): compiled and seeded against the Python procedure
   (``equilibrium._paper_python``, the old ``trim_batch``), same
   ``linearize_batch``; in between, the seeded path with everything on
   CasADi's virtual machine (no compiled code).

CPU is process time (both map threads count), wall is perf_counter.  The
load average is printed before and after: on a loaded machine the ratios
are the figures to read.

Run:  python benchmarks/bench_trim.py  [--rounds 7] [--calls 200]
"""

import argparse
import contextlib
import statistics
import subprocess
import sys
import time

import numpy as np


def _uptime():
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    except OSError:
        import os
        return "load average: %.2f %.2f %.2f" % os.getloadavg()


def _clock(fn):
    c0, w0 = time.process_time(), time.perf_counter()
    out = fn()
    return time.process_time() - c0, time.perf_counter() - w0, out


@contextlib.contextmanager
def _python_path():
    """``trim`` with the compiled path switched off (the pre-#14 procedure)."""
    from samara_ctrl.plant import _trim_fused
    keep = _trim_fused.trim_one

    def refuse(p, psi, cd0, w, n_nodes):
        return None, np.array([psi, cd0, w]), None, None

    _trim_fused.trim_one = refuse
    try:
        yield
    finally:
        _trim_fused.trim_one = keep


def _per_call(fn, calls):
    cpu, wall = [], []
    for _ in range(calls):
        c, w, _ = _clock(fn)
        cpu.append(c)
        wall.append(w)
    return statistics.median(cpu), statistics.median(wall)


def _row(label, cpu, wall, base=None, unit=1e3, u="ms"):
    line = f"  {label:<44s} CPU {cpu * unit:8.4f} {u}   wall {wall * unit:8.4f} {u}"
    if base is not None:
        line += f"   x{base[0] / cpu:6.1f} CPU, x{base[1] / wall:6.1f} wall"
    print(line)


def single(rounds, calls):
    from scipy.optimize import fsolve

    from samara_ctrl.plant import specimen, trim
    from samara_ctrl.plant.equilibrium import scaled_residual
    from samara_ctrl.plant.model import get_model

    base = specimen("norberg")
    model = get_model()
    pv = base.vector()
    u = np.array([0.0, base.cd0, 0.0])
    c, w, tr = _clock(lambda: trim(base))
    print(f"  first call (builds the compiled trim): CPU {c * 1e3:.1f} ms, wall {w * 1e3:.1f} ms")
    with _python_path():
        ref = trim(base)
    z0 = tr.x[[0, 2, 3]] * np.array([1.05, 0.95, 1.05])

    def full(z):
        return np.array([z[0], 0.0, z[1], z[2]])

    def fun(z):
        return np.asarray(model.f(full(z), u, pv)).ravel()[1:]

    def jac(z):
        return np.asarray(model.jac(full(z), u, pv)[0])[1:][:, [0, 2, 3]]

    def fs_ad():
        return fsolve(fun, z0, fprime=jac, xtol=1e-13)

    def fs_fd():
        return fsolve(fun, z0, xtol=1e-13)

    def old():
        with _python_path():
            return trim(base)

    methods = {"compiled trim(p)": lambda: trim(base), "Python procedure (old trim)": old,
               "fsolve, AD Jacobian": fs_ad, "fsolve, finite differences": fs_fd}
    got = {k: [] for k in methods}
    for _ in range(rounds):                       # interleaved rounds
        for k, fn in methods.items():
            got[k].append(_per_call(fn, calls))
    med = {k: (statistics.median(c for c, _ in v), statistics.median(w for _, w in v))
           for k, v in got.items()}
    print(f"  median over {rounds} interleaved rounds of the per-call median ({calls} calls each):")
    new = med["compiled trim(p)"]
    _row("compiled trim(p)", *new)
    for k in list(methods)[1:]:
        _row(k, *med[k])
        print(f"  {'':<44s} compiled trim is x{med[k][0] / new[0]:.1f} faster (CPU), "
              f"x{med[k][1] / new[1]:.1f} (wall)")
    fastest_fs = min(med["fsolve, AD Jacobian"][0], med["fsolve, finite differences"][0])
    print(f"  target: <= 0.2 ms median -> {new[0] * 1e3:.4f} ms CPU; >= 5x the faster fsolve -> "
          f"x{fastest_fs / new[0]:.1f}")
    for name, z in (("fsolve AD", fs_ad()), ("fsolve FD", fs_fd())):
        x = full(z)
        r = scaled_residual(np.asarray(model.f(x, u, pv)).ravel(), x, pv)[0]
        print(f"  {name}: scaled residual {r:.1e}, max |x - trim| / |x| "
              f"{np.max(np.abs(x - tr.x) / np.maximum(np.abs(tr.x), 1e-300)):.1e}")
    d = np.max(np.abs(tr.x - ref.x) / np.maximum(np.abs(ref.x), 1e-300))
    print(f"  compiled vs Python procedure: max |dx|/|x| {d:.1e}, |dlam|/lam "
          f"{abs(tr.lam - ref.lam) / ref.lam:.1e}")


def _specimens(n, several):
    from samara_ctrl.plant import specimen
    from samara_ctrl.plant.model import PARAM_NAMES

    base = specimen("norberg")
    rng = np.random.default_rng(0)
    P = np.repeat(base.vector()[:, None], n, axis=1)
    for key in ("mass", "radius", "f"):
        P[PARAM_NAMES.index(key)] *= rng.uniform(0.7, 1.3, n)
    U = np.vstack([np.zeros(n), base.cd0 * rng.uniform(0.7, 1.3, n), np.zeros(n)])
    if several:
        P[PARAM_NAMES.index("r0")] *= rng.uniform(0.8, 1.2, n)
        U[0] = rng.uniform(-0.2, 0.2, n)
        U[2] = rng.uniform(-0.5, 0.5, n)
    return P, U


def batch(rounds, n, several):
    from samara_ctrl.plant import linearize_batch, trim_batch
    from samara_ctrl.plant.equilibrium import _paper_python

    P, U = _specimens(n, several)
    c, w, _ = _clock(lambda: linearize_batch(trim_batch(P, *U)))
    print(f"  first call (builds the mapped functions; compiles them when the disk cache "
          f"has none): CPU {c:.3f} s, wall {w:.3f} s")
    _paper_python(P, U, 12, None)
    from samara_ctrl.plant import _trim_fused

    def vm(fn):                   # the seeded functions on CasADi's virtual machine
        def run():
            keep = _trim_fused._COMPILE_MIN
            _trim_fused._COMPILE_MIN = 10 ** 12
            try:
                return fn()
            finally:
                _trim_fused._COMPILE_MIN = keep
        return run

    runs = {"compiled trim_batch + linearize_batch": lambda: linearize_batch(trim_batch(P, *U)),
            "compiled trim_batch alone": lambda: trim_batch(P, *U),
            "seeded, virtual machine: trim + linearize": vm(lambda: linearize_batch(trim_batch(P, *U))),
            "seeded, virtual machine: trim alone": vm(lambda: trim_batch(P, *U)),
            "Python procedure + linearize_batch": lambda: linearize_batch(_paper_python(P, U, 12,
                                                                                        None)),
            "Python procedure alone": lambda: _paper_python(P, U, 12, None)}
    got = {k: [] for k in runs}
    for _ in range(rounds):
        for k, fn in runs.items():
            c, w, _ = _clock(fn)
            got[k].append((c, w))
    med = {k: (statistics.median(c for c, _ in v), statistics.median(w for _, w in v))
           for k, v in got.items()}
    print(f"  median of {rounds} interleaved rounds:")
    keys = list(runs)
    for new, mid, old in ((keys[0], keys[2], keys[4]), (keys[1], keys[3], keys[5])):
        _row(old, *med[old], unit=1, u="s")
        _row(mid, *med[mid], base=med[old], unit=1, u="s")
        _row(new, *med[new], base=med[old], unit=1, u="s")
    print(f"  target: 10k trim_batch + linearize_batch <= 0.4 s -> {med[keys[0]][0]:.3f} s CPU, "
          f"{med[keys[0]][1]:.3f} s wall")
    new, old = trim_batch(P, *U), _paper_python(P, U, 12, None)
    (A, B), (A0, B0) = linearize_batch(new), linearize_batch(old)
    print(f"  agreement: max |dx|/|x| {np.max(np.abs(new.x - old.x) / np.maximum(np.abs(old.x), 1e-300)):.1e},"
          f" |dlam|/lam {np.max(np.abs(new.lam - old.lam) / old.lam):.1e}, max |dA|/max(|A|,1) "
          f"{np.max(np.abs(A - A0) / np.maximum(np.abs(A0), 1)):.1e}, |dB| "
          f"{np.max(np.abs(B - B0) / np.maximum(np.abs(B0), 1)):.1e}; "
          f"max residual {new.residual.max():.1e}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=7, help="interleaved rounds (default 7)")
    ap.add_argument("--calls", type=int, default=200, help="single-trim calls a round")
    ap.add_argument("--n", type=int, default=10_000, help="batch size")
    args = ap.parse_args(argv)
    print("uptime before:", _uptime())
    print("== 1. one trim(p), Norberg, psi = 0 ==")
    single(args.rounds, args.calls)
    print(f"\n== 2. {args.n:,} specimens, +-30 % m, R, f, C_D0 (bench_plant's batch) ==")
    batch(args.rounds, args.n, several=False)
    print(f"\n== 3. {args.n:,} specimens, + psi, r0 and wind varied (seeds in several directions) ==")
    batch(args.rounds, args.n, several=True)
    print("uptime after: ", _uptime())
    return 0


if __name__ == "__main__":
    sys.exit(main())
