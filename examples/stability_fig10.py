"""Reproduce the paper's Fig. 10 and settle its claim that A_e* approximates A_e
better than A_bar_e; check the Sec. 5 statements about Norberg.

Run:  python examples/stability_fig10.py [--out DIR]
Writes DIR/fig10_norberg.png.
"""

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

from samara_ctrl.plant import CATALOGUE  # noqa: E402
from samara_ctrl.plots import plot_eigen_sweep  # noqa: E402
from samara_ctrl.stability import analyse, eigen_sweep  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=".", help="output folder for the figure")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    sa = analyse("norberg")
    print(sa)
    print(f"\nSec. 5 claim: dominant eigenvalue 'around -9' -> measured "
          f"{sa.dominant.value.real:.2f}; rise time 'about 0.2 s' -> measured {sa.rise_time:.3f} s")

    print("\nFig. 10 metric: largest bottleneck distance between eig(A_e) and the substitute,")
    print("over +-30 % one-at-a-time sweeps of m, R, f, C_D0 (61 points each)")
    print(f"{'specimen':9s} {'A_e* abs':>9s} {'A_e* rel':>9s} {'A_bar abs':>10s} {'A_bar rel':>10s} "
          f"{'A_e* closer':>12s}")
    worst = {"A_star": 0.0, "A_bar": 0.0}
    for name in CATALOGUE:
        s = eigen_sweep(name).summary()
        worst = {k: max(worst[k], s[k]["max_relative"]) for k in worst}
        print(f"{name:9s} {s['A_star']['max_distance']:9.2f} {s['A_star']['max_relative']:9.3f} "
              f"{s['A_bar']['max_distance']:10.2f} {s['A_bar']['max_relative']:10.3f} "
              f"{100 * s['fraction_A_star_better']:11.0f}%")
    verdict = "holds" if worst["A_star"] < worst["A_bar"] else "does NOT hold"
    print(f"over all 8 specimens: worst relative distance A_e* {worst['A_star']:.3f}, "
          f"A_bar_e {worst['A_bar']:.3f} -> the paper's claim {verdict}")
    fig = plot_eigen_sweep(eigen_sweep("norberg"))
    path = out / "fig10_norberg.png"
    fig.savefig(path, dpi=100)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
