"""Refit the paper's tunables (Table 1: f, C_D0; Table 4: f, C_D0, psi) to the
Table 2 experimental steady states of all eight catalogue specimens.

Objective (stated; the paper does not give its own): the sum of squared
relative errors of the steady state,

    J = sum_k w_k ((y_k,model - y_k,exp) / |y_k,exp|)^2,  y = (theta, phi_dot, v0),

with equal weights w_k = 1, minimised by scipy.optimize.least_squares from the
Table 1 values (and psi = 0); every model value is a verified
samara_ctrl.plant.trim.

Run:  python examples/fit_table1_table4.py [--out DIR]
Writes DIR/fit_table1_table4.png (default DIR: current directory).
"""

import argparse
import math
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from samara_ctrl.discovery.calibration import fit_catalogue, paper_objective, paper_steady  # noqa: E402
from samara_ctrl.plant import CATALOGUE, specimen, specimen_info  # noqa: E402

TWO_PI = 2 * math.pi


def _pe(model, exp):
    """Percentage error as in the paper's Table 2: (exp - mod) / exp * 100."""
    return round(100.0 * (exp - model) / exp, 2) + 0.0   # + 0.0: no "-0.00"


def _steady_rows(title, fits, which):
    print(f"\n{title}")
    print("  PE = (exp - mod)/exp * 100, the paper's Table 2 convention; "
          "'paper' = the paper's printed modelled value")
    print(f"  {'specimen':9s} | {'theta deg: exp':>14s} {'mod':>6s} {'PE%':>6s} {'paper':>6s} | "
          f"{'phi_dot rev/s: exp':>18s} {'mod':>6s} {'PE%':>6s} {'paper':>6s} | "
          f"{'v0 m/s: exp':>11s} {'mod':>7s} {'PE%':>6s} {'paper':>6s} | "
          f"{'J fit':>9s} {'J paper':>9s}")
    for ft in fits:
        e, m = ft.experimental, ft.model
        pth, pph, pv = paper_steady(ft.specimen, which)
        print(f"  {ft.specimen:9s} | "
              f"{math.degrees(e['theta']):14.2f} {math.degrees(m['theta']):6.2f} "
              f"{_pe(m['theta'], e['theta']):6.2f} {math.degrees(pth):6.1f} | "
              f"{e['phi_dot'] / TWO_PI:18.2f} {m['phi_dot'] / TWO_PI:6.2f} "
              f"{_pe(m['phi_dot'], e['phi_dot']):6.2f} {pph / TWO_PI:6.1f} | "
              f"{e['v0']:11.3f} {m['v0']:7.3f} {_pe(m['v0'], e['v0']):6.2f} {pv:6.2f} | "
              f"{ft.objective:9.2e} {paper_objective(ft.specimen, which):9.2e}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=".", help="output folder for the figure")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    t0 = time.perf_counter()
    fits2 = fit_catalogue("table2")
    fits4 = fit_catalogue("table4")
    elapsed = time.perf_counter() - t0

    print("Objective: J = sum over (theta, phi_dot, v0) of ((model - exp)/|exp|)^2, equal weights,")
    print("           against the Table 2 EXPERIMENTAL values; least_squares from Table 1 values.")
    print("           Chord, m, R, r0/R, rf/R fixed at the catalogue values.")

    print("\nFitted parameters beside the paper's (Table 1: psi = 0 fit; Table 4: psi free)")
    print(f"  {'specimen':9s} | {'f fit':>7s} {'T1':>6s} | {'CD0 fit':>7s} {'T1':>6s} || "
          f"{'f fit':>7s} {'T4':>6s} | {'CD0 fit':>7s} {'T4':>6s} | {'psi fit':>8s} {'T4':>7s} "
          f"| {'cond':>5s} note")
    for ft2, ft4 in zip(fits2, fits4):
        p = specimen(ft2.specimen)
        t4 = specimen_info(ft2.specimen)["table4"]
        note = ("psi on its 15 deg bound" if "psi" in ft4.active_bounds else "") + \
            ("" if ft2.success and ft4.success else " NOT CONVERGED")
        print(f"  {ft2.specimen:9s} | {ft2.fitted['f']:7.3f} {p.f:6.3f} | "
              f"{ft2.fitted['cd0']:7.3f} {p.cd0:6.3f} || "
              f"{ft4.fitted['f']:7.3f} {t4['f_opt']:6.3f} | {ft4.fitted['cd0']:7.3f} "
              f"{t4['cd0_opt']:6.3f} | {math.degrees(ft4.fitted['psi']):8.3f} "
              f"{t4['psi_opt_deg']:7.3f} | {ft4.condition:5.0f} {note}")
    print("  (psi in deg; cond = condition number of the 3-parameter fit's Jacobian "
          "in (f/f0, cd0/cd0_0, psi/deg))")

    _steady_rows("Steady states, 2-parameter fit (psi = 0) vs Table 2", fits2, "table2")
    _steady_rows("Steady states, 3-parameter fit (psi free) vs Table 4's modelled values",
                 fits4, "table4")

    n_better = sum(ft.objective <= paper_objective(ft.specimen, "table2") for ft in fits2)
    print(f"\n2-parameter fit: J below the paper's Table 2 J for {n_better}/8 specimens.")
    print("Identifiability: at trim lambda = -v0/(phi_dot R) depends on C_D0 (and psi) only and "
          "f enters only tan(theta) (as chord/f),\nso with the chord fixed C_D0 is set by "
          "v0/phi_dot and f by theta; the third channel is then determined.")
    print(f"All {2 * len(CATALOGUE)} fits took {elapsed:.2f} s.")

    # ---- figure ------------------------------------------------------------
    names = [ft.specimen for ft in fits2]
    x = np.arange(len(names))
    t1_f = [specimen(n).f for n in names]
    t1_cd0 = [specimen(n).cd0 for n in names]
    t4s = [specimen_info(n)["table4"] for n in names]
    fig, axes = plt.subplots(2, 2, figsize=(12, 8))
    wbar = 0.2
    panels = ((axes[0, 0], "f", t1_f, "f_opt", "inertia factor f"),
              (axes[0, 1], "cd0", t1_cd0, "cd0_opt", "drag coefficient $C_{D0}$"))
    for ax, key, t1, t4key, label in panels:
        ax.bar(x - 1.5 * wbar, t1, wbar, label="paper Table 1 (psi = 0)", color="0.6")
        ax.bar(x - 0.5 * wbar, [ft.fitted[key] for ft in fits2], wbar, label="fit, psi = 0",
               color="C0")
        ax.bar(x + 0.5 * wbar, [t[t4key] for t in t4s], wbar, label="paper Table 4 (psi free)",
               color="0.35")
        ax.bar(x + 1.5 * wbar, [ft.fitted[key] for ft in fits4], wbar, label="fit, psi free",
               color="C1")
        ax.set_xticks(x, names, rotation=30)
        ax.set_xlabel("specimen")
        ax.set_ylabel(label)
        ax.set_title(f"fitted vs paper {label}")
        ax.legend(fontsize=8)
    ax = axes[1, 0]
    ax.bar(x - 0.2, [t["psi_opt_deg"] for t in t4s], 0.4, label="paper Table 4", color="0.35")
    ax.bar(x + 0.2, [math.degrees(ft.fitted["psi"]) for ft in fits4], 0.4, label="fit, psi free",
           color="C1")
    ax.axhline(0, color="k", lw=0.8)
    ax.set_xticks(x, names, rotation=30)
    ax.set_xlabel("specimen")
    ax.set_ylabel("feathering angle psi (deg)")
    ax.set_title("fitted vs Table 4 psi (bound |psi| < 15 deg)")
    ax.legend(fontsize=8)
    ax = axes[1, 1]
    floor = 1e-8   # exact 3-parameter fits reach J ~ 1e-31; drawn at this floor
    series = (("paper Table 2", [paper_objective(n, "table2") for n in names], "0.6"),
              ("fit, psi = 0", [ft.objective for ft in fits2], "C0"),
              ("paper Table 4", [paper_objective(n, "table4") for n in names], "0.35"),
              ("fit, psi free", [ft.objective for ft in fits4], "C1"))
    for i, (lab, vals, col) in enumerate(series):
        ax.bar(x + (i - 1.5) * wbar, np.maximum(vals, floor), wbar, label=lab, color=col)
    ax.set_yscale("log")
    ax.set_xticks(x, names, rotation=30)
    ax.set_xlabel("specimen")
    ax.set_ylabel("objective J = sum of squared relative errors")
    ax.set_title(f"misfit to Table 2 experiment (values < {floor:g} drawn at {floor:g})")
    ax.legend(fontsize=8, loc="center")
    fig.suptitle("McConnell & Das 2023: refit of f, $C_{D0}$ (and psi) to the Table 2 experiments")
    fig.tight_layout()
    path = out / "fit_table1_table4.png"
    fig.savefig(path, dpi=120)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
