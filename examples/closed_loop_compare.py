"""Compare open loop, LQR and MPC on the three closed-loop scenarios
(heave-step, pitch-step, gust) for one specimen, with plots.

Run:  python examples/closed_loop_compare.py [--specimen NAME] [--out DIR]
Writes DIR/closed_loop_<scenario>.png and prints a table of the criteria.
"""

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

from samara_ctrl.controllers import controlled_plant  # noqa: E402
from samara_ctrl.plots import plot_closed_loop  # noqa: E402
from samara_ctrl.closed_loop import SCENARIOS, run_scenario  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--specimen", default="norberg")
    ap.add_argument("--out", default=".", help="output folder for the figures")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    cp = controlled_plant(args.specimen)

    print(f"{'scenario':11s} {'controller':12s} {'holds':>5s} {'settle s':>9s} {'overshoot %':>12s} "
          f"{'peak dtheta deg':>16s} {'peak dv0 m/s':>13s} {'solve ms (med/p99)':>19s}")
    for scenario in SCENARIOS:
        runs = []
        for kind in ("open", "lqr", "mpc"):
            o = run_scenario(args.specimen, scenario, kind)
            m = o["metrics"]
            runs.append((m["controller"], o["result"]))
            st = m["settling_time"]
            ov = m["overshoot"]
            s = m["solve_time_ms"]
            print(f"{scenario:11s} {m['controller']:12s} {'yes' if m['criteria_hold'] else 'no':>5s} "
                  f"{'-' if st is None else f'{st:.3f}':>9s} {'-' if ov is None else f'{ov:.1f}':>12s} "
                  f"{m['peak_deviation']['theta_deg']:16.3f} {m['peak_deviation']['v0']:13.4f} "
                  f"{s['median']:9.2f}/{s['p99']:.2f}")
        fig = plot_closed_loop(runs, cp, title=f"{args.specimen}: {scenario}")
        path = out / f"closed_loop_{scenario}.png"
        fig.savefig(path, dpi=90)
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
