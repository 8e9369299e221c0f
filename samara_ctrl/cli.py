"""The ``samara-ctrl`` command line.

Errors are reported as one line on stderr with exit status 1 (2 for usage
errors), never as a traceback.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys

from samara_ctrl.errors import SamaraError
from samara_ctrl.output_files import atomic_write, check_outputs, save_figure

from .cli_args import _deg, _positive, _sigma, _x0

EXIT_ERROR = 1
#: Exit status of a command that ran but whose verdict is negative: a closed loop whose
#: criteria fail, a report of an unstable equilibrium.
EXIT_VERDICT = 3


#: ``--json -`` writes the JSON to stdout.
STDOUT = "-"


class CLIError(SamaraError):
    """A user-facing error: printed as one line, exit status 1."""


def _version() -> str:
    from samara_ctrl import __version__
    return __version__


def _specimen(arg):
    from samara_ctrl.plant import specimen
    return specimen(arg)


def _fmt_matrix(name, M, rows, cols):
    import numpy as np
    width = max(10, *(len(c) + 1 for c in cols))
    lines = [f"{name} =", " " * 12 + "".join(f"{c:>{width}}" for c in cols)]
    for r, row in zip(rows, np.atleast_2d(M)):
        lines.append(f"{r:>12}" + "".join(f"{v:>{width}.4g}" for v in row))
    return "\n".join(lines)


def cmd_trim(args):
    from samara_ctrl.plant import trim
    p = _specimen(args.specimen)
    outs = _json_outputs(args)
    tr = trim(p, psi=math.radians(args.psi), cd0=args.cd0, method=args.method)
    if args.json:
        _emit_json(tr.to_dict(), args.json, outs)
    else:
        print(tr)


def cmd_linearize(args):
    import numpy as np
    from samara_ctrl.plant import linearize, trim
    p = _specimen(args.specimen)
    outs = _json_outputs(args)
    tr = trim(p, psi=math.radians(args.psi), cd0=args.cd0)
    lin = linearize(tr)
    eig = np.linalg.eigvals(lin.A)
    eig = eig[np.argsort(eig.real)]
    names = dict(states=lin.state_labels, inputs=lin.input_labels, outputs=lin.output_labels)
    if args.json:
        _emit_json({
            "trim": tr.to_dict(), **names,
            "A": lin.A.tolist(), "B": lin.B.tolist(), "C": lin.C.tolist(), "D": lin.D.tolist(),
            "eigenvalues": [{"real": float(e.real), "imag": float(e.imag)} for e in eig],
        }, args.json, outs)
        return
    print(f"Linearisation of {p.name!r} about its trim (deviation variables, SI units):")
    print(f"  theta={tr.theta_deg:.3f} deg, phi_dot={tr.phi_dot_rev_s:.3f} rev/s, "
          f"v0={tr.v0:.4f} m/s, lambda={tr.lam:.4f}")
    print(_fmt_matrix("A", lin.A, names["states"], names["states"]))
    print(_fmt_matrix("B", lin.B, names["states"], names["inputs"]))
    print(_fmt_matrix("C", lin.C, names["outputs"], names["states"]))
    print(_fmt_matrix("D", lin.D, names["outputs"], names["inputs"]))
    print("eigenvalues of A:")
    for e in eig:
        print(f"  {e.real:+.4f} {e.imag:+.4f}j")


def cmd_simulate(args):
    from samara_ctrl.plant import simulation, trim
    json_path = None if args.json == STDOUT else args.json
    outs = check_outputs({"--csv": args.csv, "--plot": args.plot, "--json": json_path},
                         [args.specimen], force=args.force)
    say = _say(args)
    p = _specimen(args.specimen)
    psi = math.radians(args.psi)
    resp = simulation.simulate_arrays(p, t_end=args.t_end, x0=args.x0, psi=psi, cd0=args.cd0)
    try:
        tr = trim(p, psi=psi, cd0=args.cd0)
    except SamaraError as exc:  # a transient without an equilibrium is still a transient
        tr = None
        print(f"note: no trim to compare with ({exc})", file=sys.stderr)
    x = resp.states
    k = int(x[3].argmin())
    print(f"Simulated {p.name!r} for {args.t_end:g} s from x0={args.x0 or [0, 0, 0, 0]}:",
          file=say)
    print(f"  peak descent speed {-x[3, k]:.4f} m/s at t={resp.time[k]:.4g} s", file=say)
    print(f"  final: theta={math.degrees(x[0, -1]):.3f} deg, phi_dot={x[2, -1] / (2 * math.pi):.3f} "
          f"rev/s, v0={x[3, -1]:.4f} m/s", file=say)
    if tr is not None:
        print(f"  trim:  theta={tr.theta_deg:.3f} deg, phi_dot={tr.phi_dot_rev_s:.3f} rev/s, "
              f"v0={tr.v0:.4f} m/s", file=say)
    if args.json:
        _write_json({"specimen": p.name, "psi": psi, "cd0": p.cd0_input(args.cd0),
                     "t_end": args.t_end, "x0": list(map(float, x[:4, 0])),
                     "final": dict(zip(("theta", "theta_dot", "phi_dot", "v0"),
                                       map(float, x[:4, -1]))),
                     "peak_descent_speed": float(-x[3, k]), "peak_time": float(resp.time[k]),
                     "trim": None if tr is None else tr.to_dict()}, args.json, outs)
    if args.csv:
        with atomic_write(outs["--csv"], newline="") as fh:
            wr = csv.writer(fh)
            wr.writerow(["t", "theta", "theta_dot", "phi_dot", "v0"])
            for i in range(resp.time.size):
                wr.writerow([f"{resp.time[i]:.6g}"] + [f"{v:.10g}" for v in x[:4, i]])
        print(f"  wrote {args.csv}", file=say)
    if args.plot:
        def figure():
            from samara_ctrl.plots import plot_transient
            return plot_transient(resp, labels=["simulation"], trim=tr,
                                  title=f"{p.name}: transient from x0={args.x0 or 'rest'}")
        _save_plot(figure, outs["--plot"], args.plot, 120, file=say)


def _json_outputs(args, inputs=()):
    """The checked ``--json`` output of a command whose only output it is (``-``: stdout)."""
    path = None if args.json in (None, STDOUT) else args.json
    return check_outputs({"--json": path}, [args.specimen, *inputs], force=args.force)


def _emit_json(obj, shown, outs):
    """``--json -``: print ``obj`` as JSON; ``--json PATH``: write it there."""
    if shown == STDOUT:
        print(json.dumps(obj, indent=2))
    else:
        _write_json(obj, shown, outs)


def _write_json(obj, shown, outs):
    """Write ``obj`` as JSON to the checked ``--json`` output, if ``shown`` names a file, and say
    so; ``-`` prints it to stdout (the command's summary then goes to stderr)."""
    if shown == STDOUT:
        print(json.dumps(obj, indent=1, default=str))
    elif shown:
        with atomic_write(outs["--json"]) as fh:
            json.dump(obj, fh, indent=1)
        print(f"  wrote {shown}", file=sys.stderr if shown == STDOUT else sys.stdout)


def _say(args):
    """Where a command's summary goes: stderr when ``--json -`` claims stdout."""
    return sys.stderr if getattr(args, "json", None) == STDOUT else sys.stdout


def _save_plot(make_figure, path, shown, dpi, file=None):
    """Draw ``make_figure()`` off-screen (Agg), save it to ``path`` and say so."""
    import matplotlib
    matplotlib.use("Agg")
    save_figure(make_figure(), path, dpi=dpi)
    print(f"  wrote {shown}", file=file or sys.stdout)


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose usage errors are one line on stderr (exit 2)."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def cmd_report(args):
    from samara_ctrl.report import write_report
    json_path = None if args.json == STDOUT else args.json
    outs = check_outputs({"--json": json_path}, [args.specimen], force=args.force)
    say = _say(args)
    res = write_report(args.specimen, args.out, psi=math.radians(args.psi), cd0=args.cd0,
                       controller=args.controller, force=args.force)
    for p in res["paths"]:
        print(f"wrote {p}", file=say)
    d = res["json"]
    if args.json:                          # a copy of report.json where the user asks
        _write_json(d, args.json, outs)
    if not res["ok"]:
        raise CLIError(f"no equilibrium for {d['specimen']!r} (report written to {args.out}): "
                       f"{d['error']}")
    crit = d["criteria"]
    failing = [k for k, c in crit.items() if not c["holds"] and c.get("applies", True)]
    na = [k for k, c in crit.items() if not c.get("applies", True)]
    print(f"{d['specimen']}: {'STABLE' if d['stable'] else 'UNSTABLE'}; dominant eigenvalue "
          f"{d['dominant_eigenvalue']['real']:.3f}, rise time {d['rise_time']:.3f} s; "
          f"criteria failing: {', '.join(failing) if failing else 'none'}"
          + (f"; not applicable at psi != 0 (derived for psi = 0): {', '.join(na)}" if na else ""),
          file=say)
    return 0 if d["stable"] else EXIT_VERDICT


def cmd_closed_loop(args):
    from samara_ctrl.closed_loop import run_scenario
    if args.solver is not None and args.controller != "mpc":
        raise CLIError(f"--solver applies to --controller mpc only (got --controller "
                       f"{args.controller}); drop --solver")
    json_path = None if args.json == STDOUT else args.json
    outs = check_outputs({"--json": json_path, "--csv": args.csv, "--plot": args.plot},
                         [args.specimen], force=args.force)
    say = _say(args)
    out = run_scenario(args.specimen, args.scenario, args.controller, loop=args.loop,
                       t_end=args.t_end, solver=args.solver, sensors=args.sensors,
                       estimator=args.estimator)
    m, res = out["metrics"], out["result"]
    verdict = "criteria HOLD" if m["criteria_hold"] else "criteria FAIL"
    print(f"{m['specimen']} {m['scenario']} with {m['controller']} (loop {m['loop']}): {verdict}",
          file=say)
    if m["scenario"] == "gust":
        pd, ol = m["peak_deviation"], m["open_loop_peak_deviation"]
        print(f"  peak deviation: theta {pd['theta_deg']:.3f} deg (open loop {ol['theta_deg']:.3f}),"
              f" v0 {pd['v0']:.4f} m/s (open loop {ol['v0']:.4f})", file=say)
    else:
        st = m["settling_time"]
        print(f"  settling time {'never' if st is None else f'{st:.3f} s'}, overshoot "
              f"{m['overshoot']:.1f} %, steady error {m['steady_error']:.4g} {m['steady_error_unit']}",
              file=say)
    if m.get("estimation_rms") is not None:
        e = m["estimation_rms"]
        print(f"  output feedback ({m['estimator']} on {m['sensors']}): estimation RMS error "
              + ", ".join(f"{k} {v:.3g}" for k, v in e.items())
              + f"; estimator step median {m['estimator_time_ms']['median']:.2f} ms", file=say)
    s = m["solve_time_ms"]
    print(f"  input limit violation {m['input_limit_violation']:.3g}; fallbacks {m['fallbacks']}; "
          f"solve time median {s['median']:.2f} ms, p99 {s['p99']:.2f} ms, max {s['max']:.2f} ms",
          file=say)
    _write_json(m, args.json, outs)
    if args.csv:
        r = res.response
        with atomic_write(outs["--csv"], newline="") as fh:
            wr = csv.writer(fh)
            wr.writerow(["t"] + list(r.state_labels) + list(r.input_labels))
            for i in range(r.time.size):
                wr.writerow([f"{r.time[i]:.6g}"] + [f"{v:.10g}" for v in r.states[:, i]]
                            + [f"{v:.10g}" for v in r.inputs[:, i]])
        print(f"  wrote {args.csv}", file=say)
    if args.plot:
        def figure():
            from samara_ctrl.controllers import controlled_plant
            from samara_ctrl.plots import plot_closed_loop
            runs = [(m["controller"], res)]
            if "open_loop" in out:
                runs.append(("open loop", out["open_loop"]))
            return plot_closed_loop(runs, controlled_plant(args.specimen),
                                    title=f"{m['specimen']}: {m['scenario']}, {m['controller']} "
                                          f"(loop {m['loop']}) - {verdict}")
        _save_plot(figure, outs["--plot"], args.plot, 100, file=say)
    return 0 if m["criteria_hold"] else EXIT_VERDICT


def cmd_discover(args):
    from samara_ctrl.discovery import Discovery
    from samara_ctrl.flightdata import read_data_csv
    _discover_specimen(args)
    json_path = None if args.json == STDOUT else args.json
    outs = check_outputs({"--json": json_path, "--plot": args.plot,
                          "--plot-residuals": args.plot_residuals},
                         [args.specimen, *args.data], force=args.force)
    stream = _say(args)

    def say(*a):
        print(*a, file=stream)
    flights = [fl for p in args.data for fl in read_data_csv(p)]
    kinds = {fl.is_steady for fl in flights}
    if len(kinds) > 1:
        raise CLIError("discover: give either flight CSVs (with a 't' column) or steady-data "
                       "CSVs (no 't' column, one row per equilibrium), not both")
    if args.sigma is not None and not flights[0].is_steady:
        raise CLIError("--sigma applies to steady data only; a flight's noise is estimated from "
                       "its samples")
    if args.suggest_experiment and flights[0].is_steady:
        raise CLIError("--suggest-experiment applies to flights (CSV with a 't' column), not "
                       "to steady rows")
    d = Discovery(args.specimen, progress=not args.quiet).fit(flights, sigma=args.sigma)
    r = d.report()
    say(f"verdict: {r['verdict']}; effect: {r['effect']}")
    say(f"  {r['verdict_text']}")
    for k, v in r["parameters"].items():
        sd = v["stderr"]
        say(f"  {k} = {v['estimate']:.6g}" + (f" +- {sd:.2g}" if sd is not None else ""))
    say(f"  held-out gap (normalised RMS, all channels): {r['gap_before']['all']:.4g} -> "
          f"{r['gap_after']['all']:.4g}; noise floor {r['noise_floor']['all']:.4g}")
    loc = r["localisation"]
    say(f"  baseline residual is largest in channel {loc['worst_channel']}, phase "
          f"'{loc['worst_phase']}', equation {loc['worst_equation']}")
    if corr := r.get("correction"):
        sel = [t for t in corr.get("terms", []) if t["selected"]]
        say(f"  sparse correction not fitted: {corr['error']}" if "terms" not in corr else
            f"  sparse correction of the {corr['equation']} equation (a hypothesis, not a "
              f"named effect): " + (", ".join(
                  f"{t['name']} ({t['symbol']}) {t['coefficient']:.4g} +- {t['stderr']:.2g} "
                  f"{t['unit']}, selected in {100 * t['frequency']:.0f} % of resamples"
                  for t in sel) or "no term is selected stably"))
    if args.suggest_experiment:
        s = d.suggest_experiment()
        say("  next experiment: " + (s.text if s is not None else
                                       "none needed (one adequate effect, nothing equivalent "
                                       "or indistinguishable)"))
        r = d.report()
    _write_json(r, args.json, outs)
    if args.plot:
        _save_plot(d.plot, outs["--plot"], args.plot, 100, file=stream)
    if args.plot_residuals:
        _save_plot(d.plot_localisation, outs["--plot-residuals"], args.plot_residuals, 100,
                   file=stream)


def _discover_specimen(args):
    """``discover SPECIMEN DATA.csv ...``; the older ``--specimen SPEC`` still works (noted)."""
    if args.specimen_option is not None:
        print("samara-ctrl: note: 'discover --specimen SPEC' is deprecated; give the specimen "
              "first, as in every other subcommand: samara-ctrl discover SPEC DATA.csv ...",
              file=sys.stderr)
        args.specimen, args.data = args.specimen_option, list(args.items)
        return
    if len(args.items) < 2 or args.items[0].lower().endswith(".csv"):
        raise CLIError("discover needs the specimen first, then one or more data CSVs: "
                       "samara-ctrl discover SPECIMEN DATA.csv [DATA.csv ...]")
    args.specimen, args.data = args.items[0], list(args.items[1:])


def _force(sp):
    sp.add_argument("--force", action="store_true",
                    help="replace output files that already exist (an output is never allowed "
                         "to be one of the inputs or another output)")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="samara-ctrl",
        description="Samara autorotation model: trim, linearisation, simulation and stability report "
                    "(McConnell & Das 2023). SPECIMEN is a catalogue name (samara-1 ... "
                    "samara-5, norberg, holden-1, holden-2) or a specimen .toml path.")
    parser.add_argument("--version", action="version", version=f"samara-ctrl {_version()}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    def common(sp):
        sp.add_argument("specimen", metavar="SPECIMEN", help="catalogue name or .toml path")
        sp.add_argument("--psi", type=_deg, default=0.0, metavar="DEG",
                        help="feathering angle psi (deg), default 0")
        sp.add_argument("--cd0", type=float, default=None,
                        help="drag coefficient C_D0 input (default: the specimen's)")

    sp = sub.add_parser("trim", help="steady autorotation")
    common(sp)
    sp.add_argument("--json", metavar="OUT", nargs="?", const=STDOUT,
                    help="the trim as JSON: to stdout ('-' or no value) or to the file OUT")
    _force(sp)
    sp.add_argument("--method", choices=["paper", "newton"], default="paper")
    sp.set_defaults(func=cmd_trim)

    sp = sub.add_parser("linearize", help="exact linearisation about the trim")
    common(sp)
    sp.add_argument("--json", metavar="OUT", nargs="?", const=STDOUT,
                    help="the linearisation as JSON: to stdout ('-' or no value) or to OUT")
    _force(sp)
    sp.set_defaults(func=cmd_linearize)

    sp = sub.add_parser("simulate", help="transient simulation (CVODES)")
    common(sp)
    sp.add_argument("--x0", type=_x0, default=None, metavar="THETA,THETA_DOT,PHI_DOT,V0",
                    help="initial state in SI units (rad, rad/s, rad/s, m/s); default rest")
    sp.add_argument("--t-end", type=_positive, default=3.0, metavar="S", help="final time (s)")
    sp.add_argument("--csv", metavar="OUT", help="write t,theta,theta_dot,phi_dot,v0 (SI)")
    sp.add_argument("--plot", metavar="OUT.png", help="write a four-panel plot")
    sp.add_argument("--json", metavar="OUT", nargs="?", const=STDOUT,
                    help="the summary (final state, peak descent, trim) as JSON: to stdout "
                         "('-' or no value) or to OUT")
    _force(sp)
    sp.set_defaults(func=cmd_simulate)

    sp = sub.add_parser("report", help="stability margin report (HTML, Markdown, JSON)")
    common(sp)
    sp.add_argument("--out", required=True, metavar="DIR",
                    help="folder for report.html, report.md and report.json")
    sp.add_argument("--controller", choices=["lqr"], default=None,
                    help="add a controller section (LQR designs: poles and loop margins)")
    sp.add_argument("--json", metavar="OUT", nargs="?", const=STDOUT,
                    help="also the report's JSON: to stdout ('-' or no value) or to OUT")
    sp.add_argument("--force", action="store_true",
                    help="replace report files in DIR even if an earlier report did not write "
                         "them (without it, only files recorded unchanged in DIR's manifest are "
                         "replaced)")
    sp.set_defaults(func=cmd_report)

    sp = sub.add_parser("closed-loop", help="closed-loop scenario (open loop, LQR or MPC)")
    sp.add_argument("specimen", metavar="SPECIMEN", help="catalogue name or .toml path")
    sp.add_argument("--controller", choices=["open", "lqr", "mpc"], default="lqr")
    sp.add_argument("--scenario", choices=["heave-step", "pitch-step", "gust"], required=True)
    sp.add_argument("--loop", choices=["pitch", "heave", "heave-psi", "mimo"], default=None,
                    help="loop to close (default: heave for heave-step, pitch for pitch-step, "
                         "mimo for gust)")
    sp.add_argument("--solver", default=None, help="MPC solver (see samara_ctrl.controllers.mpc)")
    sp.add_argument("--t-end", type=_positive, default=4.0, metavar="S", help="duration (s)")
    sp.add_argument("--sensors", default=None, metavar="SET",
                    help="output feedback: the controller runs on an EKF estimate from this "
                         "sensor set (imu-baro, imu-range, imu-baro-accel, full-state, "
                         "gyro-only); default: the true state")
    sp.add_argument("--estimator", choices=["ekf", "mhe"], default=None,
                    help="output feedback's estimator (default ekf; mhe: moving horizon, "
                         "10 samples); alone it uses the default sensor set")
    sp.add_argument("--json", metavar="OUT", nargs="?", const=STDOUT,
                    help="write the metrics as JSON to OUT ('-' or no value: stdout, and the "
                         "summary to stderr)")
    sp.add_argument("--csv", metavar="OUT", help="write t, states and inputs (SI)")
    sp.add_argument("--plot", metavar="OUT.png", help="write a six-panel plot")
    _force(sp)
    sp.set_defaults(func=cmd_closed_loop)

    sp = sub.add_parser("discover", help="find the effect the model misses in flight data")
    sp.add_argument("items", nargs="+", metavar="SPECIMEN DATA.csv",
                    help="the specimen (catalogue name or .toml) with the nominal values, then "
                         "one CSV per flight (header with 't'), or steady data (no 't' column, "
                         "one row per measured equilibrium)")
    sp.add_argument("--specimen", dest="specimen_option", default=None, metavar="SPEC",
                    help="deprecated: the specimen as an option (give it first instead)")
    sp.add_argument("--sigma", type=_sigma, default=None, metavar="CH=REL,...",
                    help="steady data: relative noise per channel, e.g. "
                         "theta=0.01,phi_dot=0.02,v0=0.03 (default: unknown, estimated)")
    sp.add_argument("--json", metavar="OUT", nargs="?", const=STDOUT,
                    help="write the result as JSON to OUT ('-' or no value: stdout, and the "
                         "summary to stderr)")
    sp.add_argument("--plot", metavar="OUT.png", help="before/after overlay on held-out data")
    sp.add_argument("--plot-residuals", metavar="OUT.png",
                    help="localisation: the baseline residual / noise per channel and phase")
    sp.add_argument("--suggest-experiment", action="store_true",
                    help="when the verdict is not 'explained' or hypotheses are equivalent or "
                         "indistinguishable, propose the next flight (release state, psi, C_D0, "
                         "duration, channels) that best separates them")
    sp.add_argument("--quiet", action="store_true", help="no progress on stderr")
    _force(sp)
    sp.set_defaults(func=cmd_discover)
    from . import cli_basin, cli_export, cli_population   # commands with their own modules
    cli_population.add_parser(sub), cli_basin.add_parser(sub), cli_export.add_parser(sub)
    return parser


def main(argv=None) -> int:
    """Entry point of the ``samara-ctrl`` console script.

    Returns
    -------
    int
        0; 1 for an error (one line on stderr); 2 for a usage error; 3
        (:data:`EXIT_VERDICT`) when the command ran and its verdict is negative
        (closed-loop criteria FAIL, an UNSTABLE report).
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        status = args.func(args) or 0
    except SamaraError as exc:           # every error the toolbox raises on purpose
        print(f"samara-ctrl: error: {exc}", file=sys.stderr)
        return EXIT_ERROR
    except BrokenPipeError:            # e.g. piped into `head`: nothing left to report to
        return EXIT_ERROR
    except OSError as exc:
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"samara-ctrl: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return EXIT_ERROR
    return status


if __name__ == "__main__":
    sys.exit(main())
