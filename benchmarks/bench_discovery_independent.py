"""Discovery benchmark on an INDEPENDENT generator (issue #10, item 7).

The datasets come from :mod:`independent_flights` (a separately written
numpy/scipy blade-element model of the paper, whose effect forms differ
from the toolbox's candidates: lift-only and spanwise LEV, tip loss, a
stall cap, pitch damping, linear+quadratic seed drag, sensor biases, AR(1)
noise, two effects at once; 8 catalogue specimens; sizes down to the
detection limit).  Each of the >= 150 datasets is 3 flights of 1.5 s at
100 Hz, written as CSV, read back with
:func:`samara_ctrl.flightdata.read_data_csv` and given to
``samara_ctrl.discovery.Discovery(spec).fit(flights)``.

Prints (asserts nothing):

* the confusion matrix true family x outcome, with the columns ``none``,
  each named effect (or combination), ``ambiguous`` (indistinguishable or
  equivalent candidates reported), ``partial`` and ``unexplained`` (from
  the verdict, when the toolbox gives ``partially explained`` /
  ``unexplained``), and ``error``;
* the correct-family rate, the confident-wrong-name rate (a named effect
  outside the true family, not flagged ambiguous / partial / unexplained),
  false discoveries on ``none`` (white and AR(1) separately), the
  adequacy-verdict accuracy (when the report carries adequacy verdicts),
  the held-out gap shrink, run time median and max, ``uptime`` before and
  after.

Run:  python benchmarks/bench_discovery_independent.py [--n 20 | --quick] [--jobs 2]
      [--seed 0] [--out DIR] [--json results.json] [--blas-threads 1]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections import Counter, defaultdict
from pathlib import Path

HERE = Path(__file__).resolve().parent
EFFECT_COLUMNS = ("lev_lift", "roll_offset", "seed_drag", "added_mass", "updraft", "theta_bias")


def family_of(name: str) -> str:
    """The benchmark family of a toolbox effect name (from the toolbox's registry).

    Every LEV form (``lev_lift``, ``lev_lift_only``, ``lev_drag``, ``lev_span``:
    registry family ``lev``) is the benchmark's ``lev_lift`` family; both seed
    drags are ``seed_drag``; a sensor bias keeps its own name (``theta_bias``).
    """
    from samara_ctrl.plant.effects import EFFECTS
    e = EFFECTS.get(name)
    if e is None:
        return name
    if e.family == "lev":
        return "lev_lift"
    return e.name if e.family == "sensor_bias" else e.family
FLAG_COLUMNS = ("ambiguous", "partial", "unexplained", "error")
VERDICTS = ("explained", "partially explained", "unexplained")


def _uptime() -> str:
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True, timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "(uptime unavailable)"


def subset(cases, n):
    """A stratified subset of ``n`` cases: round-robin over (form, noise kind) groups.

    The groups are the white-noise cases of each form, the AR(1) ``none``
    cases and the AR(1) cases with an effect.  Within a group the middle case (a middle effect size) comes first, then
    the cases outward from it, so a small subset is not all at the detection
    limit.
    """
    if n is None or n >= len(cases):
        return list(cases)
    groups = {("none", False): [], ("none", True): []}     # the 'none' groups first
    for c in cases:
        key = (c["form"], c["rho"] > 0) if c["form"] == "none" or c["rho"] == 0 else ("AR(1)", True)
        groups.setdefault(key, []).append(c)
    for key, g in groups.items():
        mid = len(g) // 2
        groups[key] = [g[i] for i in sorted(range(len(g)), key=lambda i: (abs(i - mid), i))]
    keys = list(groups)
    out, k = [], 0
    while len(out) < n:
        g = groups[keys[k % len(keys)]]
        i = k // len(keys)
        if i < len(g):
            out.append(g[i])
        k += 1
    return sorted(out, key=lambda c: c["id"])


def verdict_class(report: dict):
    """``explained`` / ``partially explained`` / ``unexplained`` from the report, or None.

    Reads ``report["adequacy"]["verdict"]`` when present, else the leading
    words of ``report["verdict"]`` (the current toolbox's verdict strings
    carry no adequacy and give None).
    """
    cand = []
    adequacy = report.get("adequacy")
    if isinstance(adequacy, dict):
        cand.append(adequacy.get("verdict"))
    cand.append(report.get("verdict"))
    for v in cand:
        if isinstance(v, str):
            s = v.strip().lower()
            for word in ("unexplained", "partially explained", "explained"):
                if s.startswith(word):
                    return word
    return None


def named_effects(report: dict) -> list:
    """The named effects: the report's ``effects`` list when present, else ``[effect]``."""
    effs = report.get("effects")
    names = []
    if isinstance(effs, list) and effs:
        for e in effs:
            n = e if isinstance(e, str) else (e.get("name") or e.get("effect")
                                              if isinstance(e, dict) else None)
            if n and n != "none":
                names.append(str(n))
    else:
        e = report.get("effect")
        if e and e != "none":
            names.append(str(e))
    return sorted(set(names))


def ambiguity_class(report: dict) -> list:
    """Names reported as indistinguishable from / equivalent to the named effect."""
    out = list(report.get("indistinguishable_from") or [])
    eq = report.get("equivalences")
    if isinstance(eq, list):
        for item in eq:
            if isinstance(item, (list, tuple)):
                out += [str(x) for x in item]
            elif isinstance(item, dict):
                members = item.get("members") or item.get("class") or item.get("effects") or []
                out += [str(x) for x in members]
            elif isinstance(item, str):
                out.append(item)
    elif isinstance(eq, dict):
        for k, v in eq.items():
            out.append(str(k))
            if isinstance(v, (list, tuple)):
                out += [str(x) for x in v]
    return sorted(set(out))


def run_case(args):
    """Generate, write, read back and fit one dataset; a JSON-ready summary."""
    case, outdir = args
    sys.path.insert(0, str(HERE))
    import independent_flights as gen
    from samara_ctrl.discovery import Discovery
    from samara_ctrl.flightdata import read_data_csv

    ds = gen.make_dataset(case)
    folder = Path(outdir) / f"ds{case['id']:03d}_{case['form']}"
    paths = gen.write_dataset(ds, folder)
    res = {"truth": ds["truth"], "folder": str(folder)}
    try:
        flights = [f for p in paths for f in read_data_csv(p)]
        t0 = time.perf_counter()
        rep = Discovery(case["specimen"], progress=False).fit(flights).report()
        res["elapsed"] = time.perf_counter() - t0
    except Exception as exc:                       # a benchmark records, never stops
        res.update(error=f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}",
                   elapsed=None)
        return res
    gb, ga = rep.get("gap_before") or {}, rep.get("gap_after") or {}
    res.update(effect=rep.get("effect"), named=named_effects(rep),
               families=sorted({family_of(n) for n in named_effects(rep)}),
               equivalences=rep.get("equivalences"), verdict=rep.get("verdict"),
               verdict_class=verdict_class(rep), ambiguity=ambiguity_class(rep),
               gap_before=gb.get("all"), gap_after=ga.get("all"),
               noise_floor=(rep.get("noise_floor") or {}).get("all"),
               at_bound=rep.get("at_bound"), parameters=rep.get("parameters"))
    return res


def outcome_column(res) -> str:
    if res.get("error"):
        return "error"
    if res["verdict_class"] == "unexplained":
        return "unexplained"
    if res["verdict_class"] == "partially explained":   # nothing named, whatever is open
        return "partial"
    if res["ambiguity"]:
        return "ambiguous"
    fams = res.get("families", res["named"])
    return "+".join(fams) if fams else "none"


def truth_set(family: str) -> set:
    """Effect names that are not a wrong name for this family."""
    if family.startswith("two_effects:"):
        return set(family.split(":", 1)[1].split("+"))
    if family.startswith("equivalent:"):          # v0 bias: updraft or the bias itself
        return {family.split(":", 1)[1], "v0_bias"}
    if family in ("none", "out_of_library"):
        return set()
    return {family}


def judge(res) -> dict:
    """Correct family / confident wrong name / adequacy verdict correct for one result."""
    tr = res["truth"]
    fam, col = tr["family"], outcome_column(res)
    below = tr["detectable"] is False
    out = {"col": col, "correct": False, "wrong_name": False, "adequacy_ok": None,
           "below_limit": below, "both": None, "equivalence_reported": None}
    if col == "error":
        return out
    named = set(res.get("families", res["named"]))
    klass = {family_of(n) for n in res["ambiguity"]} | named
    # a named effect counts as its reported exact equivalents too (v0 bias = updraft)
    equiv = {}
    for q in res.get("equivalences") or []:
        a, b = (family_of(x) for x in q.get("effects", [])[:2])
        equiv.setdefault(a, set()).add(b)
        equiv.setdefault(b, set()).add(a)
    alts = {frozenset(family_of(x) for x in alt.split("+")) for alt in res["ambiguity"]}
    truth = truth_set(fam)
    flagged = col in ("ambiguous", "partial", "unexplained")
    # below the detection limit nothing can be asked of the data but not to name a wrong
    # effect: none, or a residual reported as not explained
    quiet = col in ("none", "partial", "unexplained")
    if fam == "none":
        out["correct"] = col == "none"
    elif fam == "out_of_library":
        out["correct"] = col in ("partial", "unexplained") or (below and col == "none")
    elif fam.startswith("two_effects:"):
        def same(n, t):
            return n == t or t in equiv.get(n, ())
        out["both"] = (len(named) == len(truth)
                       and all(any(same(n, t) for n in named) for t in truth))
        # ambiguous between pairs, the true pair among them: correct family, not "both named"
        out["correct"] = out["both"] or (col == "ambiguous" and frozenset(truth) in alts)
        # the second effect below the detection limit on top of the first: one suffices
        each = tr.get("detectable_each")
        vals = list(each.values()) if isinstance(each, dict) else list(each or [])
        one_ok = bool(vals) and not all(vals)
        out["correct"] = (out["correct"] or (below and quiet)
                          or (one_ok and bool(named) and named <= truth))
    else:
        out["correct"] = ((bool(named) and named <= truth) or
                          (col == "ambiguous" and bool(truth & klass)) or (below and quiet))
        if fam.startswith("equivalent:"):
            out["equivalence_reported"] = any(
                {"updraft", "v0_bias"} <= set(q.get("effects", [])) for q in
                (res.get("equivalences") or []))
    out["wrong_name"] = (bool(named) and not flagged and not named <= truth
                         and not all(n in truth or equiv.get(n, set()) & truth for n in named))
    if res["verdict_class"] is not None:
        ok = list(tr["expected_verdicts"]) + (["explained"] if below else [])
        out["adequacy_ok"] = res["verdict_class"] in ok
    return out


def _rate(k, n):
    return f"{k}/{n} = {k / n:.3f}" if n else "0/0"


def summarise(results, wall, up_before, up_after, n_all):
    js = [(r, judge(r)) for r in results]
    fams = sorted({r["truth"]["family"] for r in results},
                  key=lambda f: (f != "none", f.startswith("two"), f.startswith("equiv"),
                                 f == "out_of_library", f))
    cols = ["none"] + list(EFFECT_COLUMNS)
    extra = sorted({j["col"] for _, j in js} - set(cols) - set(FLAG_COLUMNS))
    cols += extra + list(FLAG_COLUMNS)
    conf = Counter((r["truth"]["family"], j["col"]) for r, j in js)
    w = max(len(f) for f in fams) + 1
    print(f"\n=== discovery on the independent generator: {len(results)} of {n_all} datasets"
          + (" (a SUBSET)" if len(results) < n_all else "") + " ===")
    print("confusion matrix (rows true family, columns outcome):")
    short = {c: c[:10] for c in cols}
    print(" " * w + "".join(f"{short[c]:>11s}" for c in cols) + f"{'total':>7s}")
    for f in fams:
        row = [conf[(f, c)] for c in cols]
        print(f"{f:{w}s}" + "".join(f"{v:11d}" if v else f"{'.':>11s}" for v in row)
              + f"{sum(row):7d}")
    print("\noutcomes by generator form:")
    by_form = defaultdict(list)
    for r, j in js:
        by_form[r["truth"]["form"]].append((r, j))
    for form, items in by_form.items():
        c = Counter(j["col"] for _, j in items)
        print(f"  {form:18s} ({FAMILY_OF(items)}): " + ", ".join(f"{k} {v}" for k, v in c.most_common())
              + f"   [correct {sum(j['correct'] for _, j in items)}/{len(items)}]")

    ok = [(r, j) for r, j in js if j["col"] != "error"]
    n = len(ok)
    print(f"\ncorrect-family rate: {_rate(sum(j['correct'] for _, j in ok), n)}"
          f"  (below the detection limit, 'none' also counts: "
          f"{sum(j['below_limit'] for _, j in ok)} datasets)")
    det = [(r, j) for r, j in ok if not j["below_limit"]]
    print(f"  detectable datasets only: {_rate(sum(j['correct'] for _, j in det), len(det))}")
    listed = [(r, j) for r, j in ok if r["truth"]["family"] in EFFECT_COLUMNS]
    tool_form = [(r, j) for r, j in listed if r["truth"]["form"] in
                 ("updraft", "roll_offset", "added_mass", "lev_toolbox")]
    print(f"  listed effects (any form): {_rate(sum(j['correct'] for _, j in listed), len(listed))};"
          f" in the toolbox's own form: {_rate(sum(j['correct'] for _, j in tool_form), len(tool_form))}")
    for fam in sorted({r["truth"]["family"] for r, _ in ok}):
        items = [j for r, j in ok if r["truth"]["family"] == fam]
        print(f"    {fam:36s} {_rate(sum(j['correct'] for j in items), len(items))}")
    two = [j for r, j in ok if r["truth"]["family"].startswith("two_effects")]
    if two:
        print(f"  two-effect datasets with both effects named: {_rate(sum(bool(j['both']) for j in two), len(two))}")
        each = [(r, j) for r, j in ok if r["truth"]["family"].startswith("two_effects")
                and all((r["truth"].get("detectable_each") or {"?": False}).values())]
        print(f"    of those with each effect detectable on top of the other "
              f"(snr_recal_each >= the limit): {_rate(sum(bool(j['both']) for _, j in each), len(each))}")
    eq = [j for r, j in ok if r["truth"]["family"].startswith("equivalent")]
    if eq:
        print(f"  v0-bias datasets with an equivalence reported: "
              f"{_rate(sum(bool(j['equivalence_reported']) for j in eq), len(eq))}")
    print(f"confident-wrong-name rate (of all datasets): {_rate(sum(j['wrong_name'] for _, j in ok), n)}")
    for kind in ("white", "AR(1)"):
        nn = [(r, j) for r, j in ok if r["truth"]["family"] == "none"
              and (r["truth"]["rho"] > 0) == (kind == "AR(1)")]
        fd = sum(j["col"] != "none" for _, j in nn)
        named = Counter(j["col"] for _, j in nn if j["col"] != "none")
        print(f"false discoveries on 'none' ({kind} noise): {_rate(fd, len(nn))}"
              + (f"  ({dict(named)})" if named else ""))
    av = [j for _, j in ok if j["adequacy_ok"] is not None]
    if av:
        print(f"adequacy-verdict accuracy: {_rate(sum(j['adequacy_ok'] for j in av), len(av))}")
    else:
        print("adequacy-verdict accuracy: n/a (the report's verdicts carry no "
              "explained / partially explained / unexplained)")
    print("held-out gap shrink (gap_before / gap_after, 'all'), and gap_after / noise floor, "
          "median [min, max] by family:")
    for fam in fams:
        items = [r for r, _ in ok if r["truth"]["family"] == fam and r.get("gap_after")]
        if not items:
            continue
        sh = [r["gap_before"] / r["gap_after"] for r in items]
        fl = [r["gap_after"] / r["noise_floor"] for r in items if r.get("noise_floor")]
        print(f"  {fam:36s} shrink {statistics.median(sh):6.2f} [{min(sh):.2f}, {max(sh):.2f}]"
              + (f"   after/noise {statistics.median(fl):6.2f} [{min(fl):.2f}, {max(fl):.2f}]"
                 if fl else ""))
    times = [r["elapsed"] for r, _ in ok if r.get("elapsed")]
    if times:
        print(f"run time per dataset (Discovery.fit): median {statistics.median(times):.1f} s, "
              f"max {max(times):.1f} s; wall {wall:.0f} s for {len(results)} datasets")
    errs = [r for r in results if r.get("error")]
    if errs:
        print(f"errors: {len(errs)}")
        for r in errs[:10]:
            print(f"  ds {r['truth']['id']} {r['truth']['form']}: {r['error']}")
    print(f"uptime before: {up_before}")
    print(f"uptime after:  {up_after}")


def FAMILY_OF(items):
    return items[0][0]["truth"]["family"]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=None, help="a stratified subset of N datasets")
    ap.add_argument("--quick", action="store_true", help="same as --n 20")
    ap.add_argument("--jobs", type=int, default=1, help="worker processes (default 1)")
    ap.add_argument("--seed", type=int, default=0, help="generator seed (default 0)")
    ap.add_argument("--out", default=None, help="folder for the CSV datasets (default a temp dir)")
    ap.add_argument("--json", default=None, help="write every result to this JSON file")
    ap.add_argument("--blas-threads", type=int, default=None,
                    help="set OPENBLAS/OMP/MKL_NUM_THREADS before numpy loads (default: as the "
                         "environment says)")
    ap.add_argument("--forms", default=None,
                    help="only these generator forms (comma-separated, e.g. massroll,v0_bias)")
    args = ap.parse_args(argv)
    if args.blas_threads is not None:
        for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
            os.environ[k] = str(args.blas_threads)
    sys.path.insert(0, str(HERE))
    import independent_flights as gen

    cases = gen.benchmark_cases(args.seed)
    if args.forms:
        want = set(args.forms.split(","))
        cases = [c for c in cases if c["form"] in want]
    n = 20 if args.quick and args.n is None else args.n
    todo = subset(cases, n)
    outdir = args.out or tempfile.mkdtemp(prefix="samara_indep_")
    up_before = _uptime()
    print(f"uptime before: {up_before}", file=sys.stderr)
    print(f"{len(todo)} of {len(cases)} datasets (seed {args.seed}) in {outdir}; "
          f"jobs {args.jobs}; OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}",
          file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    results = []
    work = [(c, outdir) for c in todo]
    if args.jobs > 1:
        import multiprocessing as mp
        with mp.get_context("fork").Pool(args.jobs) as pool:
            it = pool.imap_unordered(run_case, work)
            for r in it:
                results.append(r)
                _progress(r, len(results), len(todo))
    else:
        for w in work:
            r = run_case(w)
            results.append(r)
            _progress(r, len(results), len(todo))
    wall = time.perf_counter() - t0
    results.sort(key=lambda r: r["truth"]["id"])
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1, default=str))
    summarise(results, wall, up_before, _uptime(), len(cases))
    return 0


def _progress(r, k, n):
    tr = r["truth"]
    col = outcome_column(r)
    size = tr["size"]
    size = ("" if size is None else "+".join(f"{v:.3g}" for v in size)
            if isinstance(size, (list, tuple)) else f"{size:.4g}")
    print(f"[{k}/{n}] ds {tr['id']:3d} {tr['specimen']:9s} {tr['form']:18s} {size:>12s} "
          f"{100 * tr['noise']:.0f}% {tr['noise_kind']:14s} snr {tr['snr']:6.1f} -> {col:12s} "
          + (f"({r['elapsed']:.1f} s) " if r.get("elapsed") else "")
          + (r.get("verdict") or r.get("error") or ""), file=sys.stderr, flush=True)


if __name__ == "__main__":
    sys.exit(main())
