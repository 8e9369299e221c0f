"""Plant quick start: trim every catalogue specimen, compare with the paper's
Table 2, and reproduce the Norberg transients of Figs. 7-8.

Run:  python examples/plant_quickstart.py [--out DIR]
Writes DIR/norberg_fig7_8.png (default DIR: current directory).
"""

import argparse
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402

from samara_ctrl.plant import CATALOGUE, simulate, specimen, specimen_info, trim  # noqa: E402
from samara_ctrl.plots import plot_transient  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=".", help="output folder for the figure")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    print("Steady autorotation (psi = 0) against Table 2's modelled values")
    print(f"{'specimen':9s} {'theta deg':>10s} {'phi_dot rev/s':>14s} {'(paper)':>8s} "
          f"{'v0 m/s':>8s} {'(paper)':>8s} {'lambda':>7s}")
    for name in CATALOGUE:
        tr = trim(specimen(name))
        t2 = specimen_info(name)["table2"]
        print(f"{name:9s} {tr.theta_deg:10.2f} {tr.phi_dot_rev_s:14.2f} "
              f"{t2['phi_dot_mod_rev_s']:8.1f} {tr.v0:8.3f} {t2['v0_mod']:8.2f} {tr.lam:7.4f}")

    p = specimen("norberg")
    tr = trim(p)
    case1 = simulate(p, t_end=2.0)
    case2 = simulate(p, t_end=2.0, x0=[math.radians(45), 0.175, 4 * 2 * math.pi, -0.4])
    for label, r in (("case 1 (rest)", case1), ("case 2", case2)):
        k = int(np.argmin(r.states[3]))
        print(f"Norberg {label}: peak descent {-r.states[3, k]:.3f} m/s at t = {r.time[k]:.3f} s")
    fig = plot_transient([case1, case2], labels=["case 1: from rest", "case 2: theta0 = 45 deg"],
                         trim=tr, title="Norberg transients (paper Figs. 7-8)")
    path = out / "norberg_fig7_8.png"
    fig.savefig(path, dpi=110)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
