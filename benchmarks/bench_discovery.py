"""Discovery benchmark (issue #5): confusion matrix over hidden-effect datasets.

Datasets: 2 specimens x 6 hidden effects (incl. none) x noise 1, 2, 5 % x
with / without theta_dot = 72, each 3 flights of 1.5 s at 100 Hz.  Prints the
confusion matrix (hidden vs named), the false-discovery rate, the accuracy
per noise level and the median run time.  Asserts nothing.

Run:  python benchmarks/bench_discovery.py [--quick]
"""

import argparse
import itertools
import math
import statistics
import sys
import time


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="1 specimen, 1 %% noise only")
    ap.add_argument("--sizes", action="store_true",
                    help="instead: gap shrink at 0.25, 0.5, 1 and 2 x the default effect size "
                         "(norberg, 1 %% noise)")
    ap.add_argument("--only", nargs="*", default=None, help="with --sizes: these effects only")
    args = ap.parse_args(argv)
    if args.sizes:
        return sizes(args.only)

    from samara_ctrl.discovery import CANDIDATES, Discovery
    from samara_ctrl.flightdata import generate_flight

    specimens = ["norberg"] if args.quick else ["norberg", "holden-1"]
    noises = [0.01] if args.quick else [0.01, 0.02, 0.05]
    drops = [(), ("theta_dot",)]
    effects = list(CANDIDATES)
    x0s = [None, [math.radians(30), 0.0, 2 * 2 * math.pi, -0.2],
           [math.radians(10), 0.5, 8 * 2 * math.pi, -1.0]]
    conf = {(h, n): 0 for h in effects for n in effects}
    by_noise = {nz: [0, 0] for nz in noises}
    times, shrink, equivalent = [], {e: [] for e in effects}, [0]
    cases = list(itertools.product(specimens, effects, noises, drops))
    for k, (sp, eff, nz, drop) in enumerate(cases):
        seed0 = 10 * k
        flights = [generate_flight(sp, eff, seed=seed0 + j, x0=x0s[j], noise=nz, drop=drop)
                   for j in range(3)]
        t0 = time.perf_counter()
        d = Discovery(sp).fit(flights)
        times.append(time.perf_counter() - t0)
        r = d.report()
        conf[(eff, r["effect"])] += 1
        # a name the report gives as exactly equivalent to the hidden effect is not false
        equiv = {e for q in r.get("equivalences") or [] if eff in q.get("effects", [])
                 for e in q["effects"]}
        if r["effect"] != eff and r["effect"] in equiv:
            equivalent[0] += 1
        by_noise[nz][0] += r["effect"] == eff
        by_noise[nz][1] += 1
        if r["gap_vs_truth"] and eff != "none" and r["effect"] == eff:
            shrink[eff].append(r["gap_vs_truth"]["before"]["all"] / r["gap_vs_truth"]["after"]["all"])
        print(f"[{k + 1}/{len(cases)}] {sp:9s} hidden {eff:12s} noise {100 * nz:.0f}% "
              f"{'no theta_dot' if drop else 'all states':12s} -> {r['effect']:12s} "
              f"({times[-1]:.1f} s)", file=sys.stderr, flush=True)
    print(f"\nconfusion matrix over {len(cases)} datasets (rows hidden, columns named):")
    print(" " * 13 + "".join(f"{n[:11]:>12s}" for n in effects))
    for h in effects:
        print(f"{h:13s}" + "".join(f"{conf[(h, n)]:12d}" for n in effects))
    named = sum(conf[(h, n)] for h in effects for n in effects if n != "none")
    false = sum(conf[(h, n)] for h in effects for n in effects if n != "none" and n != h)
    print(f"\nfalse-discovery rate: {false}/{named} = {false / max(named, 1):.3f} "
          f"(named an effect that was not the hidden one); of them {equivalent[0]} reported "
          f"as exactly equivalent to it (v0 bias = updraft), so "
          f"{false - equivalent[0]}/{named} wrong")
    print(f"false discoveries on 'none' data: "
          f"{sum(conf[('none', n)] for n in effects if n != 'none')}")
    for nz, (ok, tot) in by_noise.items():
        print(f"accuracy at {100 * nz:.0f}% noise: {ok}/{tot}")
    print("held-out gap shrink against the clean signal, correct namings (median / min):")
    for e, v in shrink.items():
        if v:
            print(f"  {e:12s} {statistics.median(v):8.1f} / {min(v):.1f}")
    print(f"run time per dataset: median {statistics.median(times):.1f} s, max {max(times):.1f} s "
          f"({len(effects) - 1} candidates, 3 flights of 1.5 s at 100 Hz)")
    return 0


def sizes(only=None):
    from samara_ctrl.discovery import CANDIDATES, Discovery
    from samara_ctrl.flightdata import DEFAULT_EFFECT_SIZE, generate_flight

    x0s = [None, [math.radians(30), 0.0, 2 * 2 * math.pi, -0.2],
           [math.radians(10), 0.5, 8 * 2 * math.pi, -1.0]]
    print("gap shrink (held-out, against the clean signal) by effect size, norberg, 1 % noise")
    print(f"{'effect':12s} {'x default':>9s} {'size':>10s} {'named':>12s} {'shrink':>8s}")
    for eff in [e for e in CANDIDATES if e != "none" and (only is None or e in only)]:
        for factor in (0.25, 0.5, 1.0, 2.0):
            d = DEFAULT_EFFECT_SIZE[eff]
            # lev_lift's size is the gain k itself: scale its departure from 1
            size = 1.0 + factor * (d - 1.0) if eff == "lev_lift" else factor * d
            fl = [generate_flight("norberg", eff, size, seed=j, x0=x0s[j]) for j in range(3)]
            r = Discovery("norberg").fit(fl).report()
            g = r["gap_vs_truth"]
            shrink = g["before"]["all"] / g["after"]["all"]
            print(f"{eff:12s} {factor:9.2f} {size:10.4g} {r['effect']:>12s} {shrink:8.1f}"
                  + ("" if r["effect"] == eff else f"   ({r['verdict']})"), flush=True)
    return 0


if __name__ == "__main__":
    import os
    print("load average before: %.2f %.2f %.2f (%d CPUs)" % (*os.getloadavg(), os.cpu_count()))
    rc = main()
    print("load average after:  %.2f %.2f %.2f" % os.getloadavg())
    sys.exit(rc)
