"""Population studies at scale (issue #12): prints measured figures beside their baselines.

1. **100,000-member trim + stability study, serial engine** (Norberg with
   mass 10 %, chord 5 %, f lognormal 10 %, C_D0 10 %, psi 1 deg): wall and
   CPU time, per member, against the obvious baseline in the same process,
   interleaved round by round: one ``trim_batch`` + ``linearize_batch`` +
   ``numpy.linalg.eigvals`` over all 100,000 columns at once (no records,
   no criteria, no error handling).  Target: <= 5 s, <= 2x the baseline.
2. **Process engine speed-up** on the transient study (3 s from rest, 2,000
   members) and the closed-loop study (LQR, heave step and a Dryden gust,
   24 members): serial against ``n_jobs=2`` with the pool kept from an
   earlier study (the engine keeps it alive, as joblib does), and the first
   call with the pool's and the workers' start-up.  Target: >= 0.8 x workers
   = 1.6.
3. **Dask LocalCluster overhead** on the 100k trim study (2 worker processes,
   1 thread each, started before the clock like a running cluster) against
   the process engine (2 workers, its pool start-up included).  Target:
   <= 20 %.  Also printed: the cluster's start-up.
4. **Memory O(chunk)**: the peak resident memory of the worker processes
   (``VmHWM`` of every descendant of this process, read while they run) for
   20,000 and 200,000 members at the same chunk size, and for two chunk
   sizes at 200,000 members.

The load average is printed before and after; on a shared machine the
ratios in the same run are the figures to read.

Run:  python benchmarks/bench_population.py [--rounds 5] [--part study,processes,dask,memory]
"""

import argparse
import os
import statistics
import subprocess
import threading
import time

import numpy as np

VARY = "mass=10%,chord=5%,f=lognormal:10%,cd0=10%,psi=normal:1deg"


def _uptime():
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    except OSError:
        return "load average: %.2f %.2f %.2f" % os.getloadavg()


def _clock(fn):
    c0, w0 = time.process_time(), time.perf_counter()
    out = fn()
    return time.process_time() - c0, time.perf_counter() - w0, out


def part_study(rounds):
    from samara_ctrl.plant import linearize_batch, trim_batch
    from samara_ctrl.population import Population, run_study
    pop = Population.sample("norberg", 100_000, VARY, seed=1)
    run_study(Population.sample("norberg", 5000, VARY, seed=2))        # compile/load once

    def baseline():
        bt = trim_batch(pop.p, pop.u[0], pop.u[1], pop.u[2])
        A, _ = linearize_batch(bt)
        return np.linalg.eigvals(A)

    st, bl = [], []
    for _ in range(rounds):
        st.append(_clock(lambda: run_study(pop, "trim,stability", engine="serial"))[:2])
        bl.append(_clock(baseline)[:2])
    res = run_study(pop, "trim,stability", engine="serial")
    sw = statistics.median(w for _, w in st)
    sc = statistics.median(c for c, _ in st)
    bw = statistics.median(w for _, w in bl)
    bc = statistics.median(c for c, _ in bl)
    print(f"1. 100k trim+stability study (serial, {res.info['chunks']} chunks of "
          f"{res.info['chunk_size']}), median of {rounds}:")
    print(f"   study    wall {sw:.3f} s  CPU {sc:.3f} s  = {sw / len(pop) * 1e6:.2f} us/member")
    print(f"   baseline wall {bw:.3f} s  CPU {bc:.3f} s  = {bw / len(pop) * 1e6:.2f} us/member "
          f"(trim_batch + linearize_batch + eigvals, one batch)")
    print(f"   ratio study/baseline: wall {sw / bw:.2f}x, CPU {sc / bc:.2f}x  (target <= 2x; "
          f"study target <= 5 s)")
    print(f"   members with errors: {res.n_failed}; {res.fraction('stable')}")


def part_processes(rounds):
    from samara_ctrl.population import Population, run_study
    cases = [("transient", Population.sample("norberg", 2000, VARY, seed=3), {}),
             ("closed-loop", Population.sample("norberg", 24, VARY, seed=4),
              {"controllers": ("lqr",), "scenarios": ("heave-step", "gust")})]
    from samara_ctrl.population.engines import shutdown_pools
    print("2. process engine speed-up (n_jobs=2):")
    for name, pop, opt in cases:
        run_study(Population.sample("norberg", 4, VARY, seed=9), f"trim,{name}", options=opt)
        shutdown_pools()
        cold = _clock(lambda: run_study(pop, f"trim,{name}", options=opt, engine="processes",
                                        n_jobs=2))[1]
        ser, par = [], []
        for _ in range(rounds):
            ser.append(_clock(lambda: run_study(pop, f"trim,{name}", options=opt,
                                                engine="serial"))[1])
            par.append(_clock(lambda: run_study(pop, f"trim,{name}", options=opt,
                                                engine="processes", n_jobs=2))[1])
        a = run_study(pop, f"trim,{name}", options=opt, engine="serial")
        b = run_study(pop, f"trim,{name}", options=opt, engine="processes", n_jobs=2)
        same = all(np.array_equal(a[k], b[k], equal_nan=a[k].dtype.kind == "f")
                   for k in a.columns)
        s, p = statistics.median(ser), statistics.median(par)
        print(f"   {name:11s} {len(pop):5d} members: serial {s:.2f} s, processes {p:.2f} s "
              f"(pool warm), speed-up {s / p:.2f} (target >= 1.6); first call with the pool's "
              f"and workers' start-up {cold:.2f} s, speed-up {s / cold:.2f}; "
              f"{len(pop) / s:.1f} members/s serial; records identical: {same}")


def part_dask(rounds):
    import logging

    from distributed import Client, LocalCluster

    from samara_ctrl.population import Population, run_study
    pop = Population.sample("norberg", 100_000, VARY, seed=1)
    t0 = time.perf_counter()
    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                           dashboard_address=None, silence_logs=logging.ERROR)
    client = Client(cluster)
    start = time.perf_counter() - t0
    try:
        run_study(pop, "trim,stability", scheduler=client)               # workers load code
        pr, dk = [], []
        for _ in range(rounds):
            pr.append(_clock(lambda: run_study(pop, "trim,stability", engine="processes",
                                               n_jobs=2))[1])
            dk.append(_clock(lambda: run_study(pop, "trim,stability", scheduler=client))[1])
        a = run_study(pop, "trim,stability", engine="serial")
        b = run_study(pop, "trim,stability", scheduler=client)
        same = all(np.array_equal(a[k], b[k], equal_nan=a[k].dtype.kind == "f")
                   for k in a.columns)
    finally:
        client.close()
        cluster.close()
    p, d = statistics.median(pr), statistics.median(dk)
    print(f"3. 100k trim+stability: processes (2) {p:.3f} s, Dask LocalCluster (2 workers) "
          f"{d:.3f} s, overhead {100 * (d / p - 1):+.1f} % (target <= 20 %); cluster start-up "
          f"{start:.2f} s (not in the figure); records identical to serial: {same}")


def _descendants_hwm(stop, out):
    me = os.getpid()
    while not stop.is_set():
        kids = {}
        for d in os.listdir("/proc"):
            if d.isdigit():
                try:
                    with open(f"/proc/{d}/stat") as fh:
                        kids[int(d)] = int(fh.read().rsplit(")", 1)[1].split()[1])
                except OSError:
                    pass
        for pid in kids:
            q, seen = pid, 0
            while q in kids and q != me and seen < 20:
                q, seen = kids[q], seen + 1
            if q == me and pid != me:
                try:
                    with open(f"/proc/{pid}/status") as fh:
                        for line in fh:
                            if line.startswith("VmHWM"):
                                out[pid] = max(out.get(pid, 0), int(line.split()[1]))
                except OSError:
                    pass
        time.sleep(0.05)


def part_memory(rounds):
    from samara_ctrl.population import Population, run_study
    print("4. peak resident memory of a worker process (processes engine, 2 workers):")
    for n, chunk in ((20_000, 4096), (200_000, 4096), (200_000, 1024)):
        pop = Population.sample("norberg", n, VARY, seed=5)
        stop, hwm = threading.Event(), {}
        th = threading.Thread(target=_descendants_hwm, args=(stop, hwm), daemon=True)
        th.start()
        run_study(pop, "trim,stability", engine="processes", n_jobs=2, chunk_size=chunk)
        stop.set()
        th.join()
        top = sorted(hwm.values())[-2:] if hwm else [0]
        print(f"   {n:7d} members, chunk {chunk:5d}: worker peak RSS {max(top) / 1024:.0f} MiB "
              f"(largest two processes: {', '.join(f'{v / 1024:.0f}' for v in top)} MiB)")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--part", default="study,processes,dask,memory")
    args = ap.parse_args()
    print(f"before: {_uptime()}")
    parts = {"study": part_study, "processes": part_processes, "dask": part_dask,
             "memory": part_memory}
    for name in args.part.split(","):
        parts[name](args.rounds)
    print(f"after:  {_uptime()}")


if __name__ == "__main__":
    main()
