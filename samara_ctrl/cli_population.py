"""``samara-ctrl population``: a study over many samaras, written to a folder.

::

    samara-ctrl population norberg --n 100000 --vary mass=10%,chord=5% \\
        --study trim,stability --jobs 2 --out study/
    samara-ctrl population norberg --table seeds.csv --study trim,stability,transient --out s/

The folder gets ``population.csv`` (``population.parquet`` with pyarrow), the
figures, ``summary.json`` and ``summary.html``.  Files already in the folder
are replaced only if an earlier ``samara-ctrl population`` wrote them and they
are unchanged since (or with ``--force``).
"""

from __future__ import annotations

import math
import sys

from samara_ctrl.errors import InputError

__all__ = ["add_parser", "cmd_population"]


def _int(lo):
    def parse(text):
        import argparse
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
        if v < lo and not (lo == 1 and v == -1 and parse.allow_all):
            raise argparse.ArgumentTypeError(f"must be >= {lo}, got {v}")
        return v
    parse.allow_all = False
    return parse


def _jobs(text):
    p = _int(1)
    p.allow_all = True
    return p(text)


def _options(pairs) -> dict:
    """``--option KEY=VALUE`` pairs as study options (numbers and comma lists parsed)."""
    out = {}
    for item in pairs or ():
        if "=" not in item:
            raise InputError(f"--option {item!r}: give KEY=VALUE, e.g. gust_sigma=0.3")
        key, val = (s.strip() for s in item.split("=", 1))
        vals = [v.strip() for v in val.split(",")]
        parsed = []
        for v in vals:
            try:
                parsed.append(float(v))
            except ValueError:
                parsed.append(v)
        out[key] = parsed[0] if len(parsed) == 1 and "," not in val else tuple(parsed)
    return out


def add_parser(sub) -> None:
    """Register the ``population`` command on an argparse subparsers object.

    Parameters
    ----------
    sub : argparse._SubParsersAction
    """
    from samara_ctrl.population.registry import STUDY_NAMES
    sp = sub.add_parser("population", help="a study over many samaras (trim, stability, "
                                           "transient, closed loop)")
    sp.add_argument("specimen", metavar="SPECIMEN",
                    help="catalogue name or .toml path: the members vary around it (with "
                         "--table: the values of parameters the table leaves out)")
    sp.add_argument("--n", type=_int(1), default=1000, metavar="N", help="members (default 1000)")
    sp.add_argument("--vary", default="", metavar="NAME=SPREAD,...",
                    help="spreads, e.g. mass=10%%,chord=uniform:5%%,f=lognormal:10%%,"
                         "psi=normal:2deg (normal when no kind is given; %% is relative)")
    sp.add_argument("--table", default=None, metavar="FILE.csv",
                    help="members from a table of specimens instead (columns: parameter "
                         "names in SI units, optional psi, cd0_input, w); read only")
    sp.add_argument("--study", default="trim,stability", metavar="NAMES",
                    help=f"comma-separated studies from {', '.join(STUDY_NAMES)} "
                         f"(default trim,stability; trim always runs)")
    sp.add_argument("--option", action="append", metavar="KEY=VALUE",
                    help="a study option, repeatable (e.g. t_end=3, controllers=lqr,mpc, "
                         "scenarios=heave-step,gust, gust_sigma=0.3)")
    sp.add_argument("--seed", type=_int(0), default=0, help="sampling seed (default 0)")
    sp.add_argument("--resample", action="store_true",
                    help="redraw non-physical members instead of refusing the spread (the "
                         "summary counts them)")
    sp.add_argument("--psi", type=float, default=0.0, metavar="DEG",
                    help="nominal feathering angle psi (deg), default 0")
    sp.add_argument("--cd0", type=float, default=None,
                    help="nominal drag coefficient input (default: the specimen's)")
    sp.add_argument("--jobs", type=_jobs, default=1, metavar="J",
                    help="local worker processes (-1: one per core); default 1 (serial)")
    sp.add_argument("--scheduler", default=None, metavar="ADDRESS",
                    help="a Dask scheduler (tcp://host:8786): run the chunks on that cluster")
    sp.add_argument("--chunk-size", type=_int(1), default=None, metavar="M",
                    help="members per chunk (memory per worker is O(M)); default by study: "
                         "4096 trim/stability, 64 transient, 4 closed-loop")
    sp.add_argument("--out", required=True, metavar="DIR",
                    help="folder for population.csv, the figures and summary.html")
    sp.add_argument("--scatter", default=None, metavar="X,Y",
                    help="columns of the scatter figure (default descent_speed,phi_dot_rev_s)")
    sp.add_argument("--force", action="store_true",
                    help="replace files in DIR that an earlier population study did not write")
    sp.add_argument("--quiet", action="store_true", help="no progress bar")
    sp.set_defaults(func=cmd_population)


def cmd_population(args) -> int:
    """Run ``samara-ctrl population`` (see the module docstring).

    Parameters
    ----------
    args : argparse.Namespace

    Returns
    -------
    int
        0 (errors of single members are counted in the summary, not fatal).
    """
    from samara_ctrl.population import Population, run_study, write_study
    from samara_ctrl.output_files import Manifest
    from samara_ctrl.population.outputs import TOOL, output_names
    from samara_ctrl.population.run import parse_studies
    studies = parse_studies(args.study)                      # before any work
    scatter = None
    if args.scatter:
        scatter = tuple(s.strip() for s in args.scatter.split(","))
        if len(scatter) != 2:
            raise InputError(f"--scatter {args.scatter!r}: give two columns, X,Y")
    if args.table:
        if args.vary:
            raise InputError("--table and --vary exclude each other (a table lists its members)")
        pop = Population.from_table(args.table, base=args.specimen)
    else:
        pop = Population.sample(args.specimen, args.n, args.vary, seed=args.seed,
                                psi=math.radians(args.psi), cd0=args.cd0,
                                resample=args.resample)
    inputs = [args.specimen] + ([args.table] if args.table else [])
    # refuse an unsafe folder before the study runs (the figures come after a long run)
    Manifest(args.out, TOOL).check(output_names(scatter or True), inputs=inputs,
                                   force=args.force)
    res = run_study(pop, studies, options=_options(args.option), n_jobs=args.jobs,
                    scheduler=args.scheduler, chunk_size=args.chunk_size,
                    progress=not args.quiet)
    if scatter:
        for c in scatter:
            res[c]                   # noqa: B018 - an unknown column is named before writing
    paths = write_study(res, args.out, force=args.force, inputs=inputs, scatter=scatter)
    s = res.summary()
    print(f"{pop.source}: {len(res)} members, {res.n_failed} with errors, "
          f"{res.info['wall_s']:.3g} s on {res.info['engine']} ({res.info['workers']} "
          f"worker(s))")
    if pop.resampled:
        print("  resampled (not physical at the first draw): "
              + ", ".join(f"{k} {v}" for k, v in pop.resampled.items()))
    if "stable" in res.columns:
        print(f"  {res.fraction('stable')}")
    if "descent_speed" in s["statistics"]:
        d = s["statistics"]["descent_speed"]
        print(f"  descent speed median {d['median']:.4g} m/s (5-95 %: {d['p5']:.4g} to "
              f"{d['p95']:.4g})")
    for kind, n in res.errors(3).items():
        print(f"  {n} x {kind}", file=sys.stdout)
    for p in paths:
        print(f"  wrote {p}")
    return 0
