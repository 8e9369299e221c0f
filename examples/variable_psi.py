"""Steady autorotation over the feathering (roll) angle, the paper's Figs. 5-6.

Run:  python examples/variable_psi.py [--specimen NAME] [--out DIR]
Writes DIR/variable_psi_<specimen>.png.
"""

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402

from samara_ctrl.plots import plot_psi_sweep  # noqa: E402
from samara_ctrl.stability import psi_sweep  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--specimen", default="norberg")
    ap.add_argument("--out", default=".", help="output folder for the figure")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    sw = psi_sweep(args.specimen, (-15, 15), n=61)
    print(f"{'psi deg':>8s} {'theta deg':>10s} {'phi_dot rev/s':>14s} {'v0 m/s':>8s} "
          f"{'lambda':>7s} stable")
    for k in range(0, sw.psi.size, 5):
        print(f"{np.degrees(sw.psi[k]):8.1f} {np.degrees(sw.theta[k]):10.2f} "
              f"{sw.phi_dot[k] / (2 * np.pi):14.2f} {sw.v0[k]:8.3f} {sw.lam[k]:7.3f} "
              f"{'yes' if sw.stable[k] else 'NO'}")
    slope = np.gradient(np.degrees(sw.theta), np.degrees(sw.psi))[sw.psi.size // 2]
    print(f"d(theta)/d(psi) at psi = 0: {slope:.2f} deg/deg (Fig. 5(b): steep positive)")
    fig = plot_psi_sweep(sw)
    path = out / f"variable_psi_{args.specimen}.png"
    fig.savefig(path, dpi=100)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
