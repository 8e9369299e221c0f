"""How do descent speed, spin and stability spread over a population of real seeds?

A population of 20,000 samaras around the Norberg specimen, with the spread a
measured batch of seeds might have (mass 10 %, chord 5 %, the inertia factor f
lognormal 10 %, the profile drag C_D0 15 %), is trimmed and its stability
analysed; then 200 of them are released at rest and timed to autorotation on
two local worker processes.  The figures go to ``--out``.

Run:  python examples/population_study.py --out figures/

A script that runs a study on worker processes (``n_jobs > 1``) must keep the
study under ``if __name__ == "__main__":``: each worker imports the script.
"""

import argparse
from pathlib import Path

from samara_ctrl.population import (Population, plot_distributions, plot_fractions,
                                    plot_scatter, run_study)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=".", help="folder for the figures")
    out = Path(ap.parse_args().out)

    pop = Population.sample("norberg", 20_000, "mass=10%,chord=5%,f=lognormal:10%,cd0=15%",
                            seed=2023)
    res = run_study(pop, "trim,stability")
    print(res)
    print(res.fraction("stable"))
    d = res.describe("descent_speed")
    print(f"descent speed: median {d['median']:.3f} m/s, 90 % of members within "
          f"{d['p5']:.3f} .. {d['p95']:.3f} m/s")
    print(f"Eq. 44 bound holds for {res.fraction('margin_eq44_cd0')}")
    plot_distributions(res).savefig(out / "population_distributions.png", dpi=100)
    plot_scatter(res, "descent_speed", "phi_dot_rev_s").savefig(out / "population_scatter.png",
                                                                dpi=100)
    plot_fractions(res).savefig(out / "population_fractions.png", dpi=100)

    # released at rest (theta = 0, no spin, no speed): how long until autorotation?
    few = Population.sample("norberg", 200, "mass=10%,chord=5%,f=lognormal:10%,cd0=15%",
                            seed=2024)
    tr = run_study(few, "trim,transient", n_jobs=2)
    t = tr.describe("tr_time_to_autorotation")
    h = tr.describe("tr_height_lost")
    print(f"released at rest: {tr.fraction('tr_autorotates')}; time to autorotation median "
          f"{t['median']:.3f} s (max {t['max']:.3f} s), height lost median {h['median']:.3f} m "
          f"({tr.info['engine']}, {tr.info['workers']} workers, {tr.info['wall_s']:.2f} s)")
    plot_distributions(tr, ["tr_time_to_autorotation", "tr_height_lost",
                            "tr_peak_descent_speed"]).savefig(out / "population_release.png",
                                                              dpi=100)


if __name__ == "__main__":
    main()
