"""The discrepancy workflow on real data: the paper's Table 2.

Table 2 of McConnell & Das (2023) gives the measured steady autorotation
(theta, phi_dot, v0) of eight samaras (five of the authors', three from the
literature).  Here each measurement is one steady row of its own specimen
(catalogue parameters; the chords were inferred from the paper's modelled
theta, see ``samara_ctrl.plant.specimens``), and the workflow

1. recalibrates f and C_D0 per specimen (the paper's own calibration),
2. localises what is left (by channel and by specimen),
3. tests each candidate effect as ONE parameter shared by all eight
   specimens, selected by leave-one-specimen-out prediction and BIC,
4. solves, per specimen, for the size each candidate would need to explain
   that specimen alone, and asks whether those sizes are physical and
   consistent.

Nothing about the outcome is assumed here: every sentence of the summary is
computed from the fits.  The measurement noise is not published, so it is
profiled out (relative errors, common unknown scale).

Run:  python examples/discover_table2.py [--out DIR]
Writes DIR/discover_table2.png (default DIR: current directory).
"""

import argparse
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from samara_ctrl.discovery import Discovery  # noqa: E402
from samara_ctrl.discovery.calibration import experimental_rows  # noqa: E402
from samara_ctrl.plant import CATALOGUE  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=".", help="folder for discover_table2.png")
    args = ap.parse_args(argv)
    out = Path(args.out)

    specs = list(CATALOGUE)
    rows = experimental_rows(specs)                # one steady row per specimen, SI units
    d = Discovery(specs[0]).fit(rows, specimens=specs)
    rep = d.report()

    print("1. Baseline: f and C_D0 refitted per specimen (relative error model - measured)")
    print(f"   {'specimen':10s} {'theta':>8s} {'phi_dot':>8s} {'v0':>8s}")
    loc = rep["localisation"]
    for name, row in zip(specs, rows):
        e = loc["rows"][row.source]
        print(f"   {name:10s} " + " ".join(f"{100 * e[c]:+7.2f}%" for c in ("theta", "phi_dot", "v0")))
    ch = loc["channels"]
    print("   RMS: " + ", ".join(f"{c} {100 * v:.2f} %" for c, v in ch.items())
          + f"; largest in {loc['worst_channel']} (the {loc['worst_equation']} equation)")
    slow = [n for n, r in zip(specs, rows) if loc["rows"][r.source]["v0"] > 0]
    print(f"   the model descends too slowly for {len(slow)} of {len(specs)} specimens "
          f"({', '.join(slow)}) and too fast for the others")

    print("\n2. Candidates, one shared parameter, leave one specimen out")
    print(f"   {'candidate':12s} {'estimate':>22s} {'dBIC':>7s} {'held-out gain':>14s}")
    for c in rep["candidates"]:
        if c.get("identifiable") is False:
            print(f"   {c['name']:12s} {c['note']}")
            continue
        par = {k: v for k, v in (c["parameters"] or {}).items() if "[" not in k}
        est = ", ".join(f"{k} = {v:.4g}" if abs(v) > 1e-12 else f"{k} = 0 (bound)"
                        for k, v in par.items()) or "-"
        print(f"   {c['name']:12s} {est:>22s} {c['delta_bic']:7.2f} "
              f"{100 * c['holdout_improvement']:13.1f}%")
    rule = rep["selection_rule"]
    print(f"   rule: dBIC < {rule['delta_bic_max']:g} and held-out gain > "
          f"{100 * rule['holdout_improvement_min']:.0f} %")
    print(f"   -> effect: {rep['effect']} ({rep['verdict']})")

    print("\n3. What each candidate would need to explain each specimen alone")
    req = d.required_effect(rows, specs)
    cands = [c for c in next(iter(req.values())) if c != "none"]
    units = {"k_lev": "", "psi0": " deg", "cds": " cm^2", "w": " m/s"}
    conv = {"k_lev": 1.0, "psi0": 180 / math.pi, "cds": 1e4, "w": 1.0}
    print(f"   {'specimen':10s} " + " ".join(f"{c:>18s}" for c in cands))
    for name, res in req.items():
        cells = []
        for c in cands:
            e = res[c]
            v = e["value"] * conv.get(e["parameter"], 1.0)
            tag = " (bound)" if e["at_bound"] else ""
            if e["at_bound"] and abs(v) < 1e-12:
                v = 0.0
            cells.append(f"{v:.3g}{units.get(e['parameter'], '')}{tag}")
        print(f"   {name:10s} " + " ".join(f"{s:>18s}" for s in cells))
    print("   (cds: C_d S of the seed body; (bound): cannot explain it within the physical "
          "range, e.g. cds >= 0)")

    print("\n4. Summary (computed)")
    bound = [n for n, r in req.items() if r["seed_drag"]["at_bound"]]
    print(f"   - seed_drag: for {len(bound)} of {len(req)} specimens ({', '.join(bound)}) only "
          f"a negative drag would close the gap, so for them the missing physics is not extra "
          f"heave drag.")
    w = np.array([r["updraft"]["value"] for r in req.values()])
    print(f"   - updraft: the needed air speed ranges {w.min():+.3f} to {w.max():+.3f} m/s, "
          f"{int((w < 0).sum())} downdrafts and {int((w > 0).sum())} updrafts: not one "
          f"common room draft.")
    k = np.array([r["lev_lift"]["value"] for r in req.values()])
    print(f"   - lev_lift: the needed lift gain is {np.median(k):.3f} (median; "
          f"{k.min():.3f}-{k.max():.3f}); {int((k < 1).sum())} of {k.size} specimens need LESS "
          f"lift than modelled, which a leading-edge vortex (gain > 1) cannot give.")
    p0 = np.degrees([r["roll_offset"]["value"] for r in req.values()])
    signs = "both signs" if p0.min() < 0 < p0.max() else "one sign"
    print(f"   - roll_offset: psi0 from {p0.min():+.1f} to {p0.max():+.1f} deg, {signs} "
          f"(the paper's Table 4 also finds a specimen-specific psi of varying sign).")
    n_obs = sum(len(r.channels) for r in rows)
    n_tun = 2 * len(specs)
    verdict = (f"Table 2 cannot confirm any candidate with {n_obs} measured values and "
               f"{n_tun} per-specimen tunables" if rep["effect"] == "none"
               else f"Table 2 supports {rep['effect']}")
    print(f"   - one value shared by all specimens: {rep['effect']}.  {verdict}; what it does "
          f"show is the pattern: the worst channel is {loc['worst_channel']}, with the model "
          f"descending too slowly for {len(slow)} of {len(specs)} specimens.")

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
    xs = np.arange(len(specs))
    for j, c in enumerate(("theta", "phi_dot", "v0")):
        axes[0].bar(xs + (j - 1) * 0.27, [100 * loc["rows"][r.source][c] for r in rows], 0.27,
                    label=c)
    axes[0].axhline(0, color="0.3", lw=0.8)
    axes[0].set_xticks(xs, specs, rotation=30, ha="right")
    axes[0].set_ylabel("model - measured (% of measured)")
    axes[0].set_title("Table 2 after recalibrating f and C_D0")
    axes[0].legend()
    cv = d.heldout_relative_errors_
    names = [n for n in cv]
    gaps = [100 * float(np.sqrt(np.nanmean(cv[n] ** 2))) for n in names]
    axes[1].bar(names, gaps, color=["tab:red"] + ["tab:blue"] * (len(names) - 1))
    axes[1].set_ylabel("held-out RMS relative error (%)")
    axes[1].set_title("leave one specimen out, shared effect parameter")
    axes[1].tick_params(axis="x", rotation=30)
    for ax in axes:
        ax.grid(True, axis="y", alpha=0.3)
    fig.tight_layout()
    path = out / "discover_table2.png"
    fig.savefig(path, dpi=110)
    print(f"\nwrote {path}")
    return d


if __name__ == "__main__":
    main()
