"""``samara-ctrl export-controller``: a controller (and estimator) as self-contained C.

::

    samara-ctrl export-controller norberg --controller lqr --loop mimo --out flight_c/
    samara-ctrl export-controller norberg --controller lqr --estimator ekf --out flight_c/

The folder gets the CasADi-generated step functions
(``samara_ctrl_generated.c/.h``), the I/O contract header
(``samara_ctrl_controller.h``), a test harness (``harness.c``), sample inputs
and a README; the code is compiled with ``$CC`` (else gcc, else cc) and the
harness run to time the C step, unless ``--no-compile``.  Files already in
the folder are replaced only if an earlier export wrote them and they are
unchanged since (or with ``--force``).  See
:mod:`samara_ctrl.controllers.export`.
"""

from __future__ import annotations

import math

from samara_ctrl.errors import InputError

__all__ = ["add_parser", "cmd_export"]


def _reference(text):
    """``THETA_DEG,V0`` as ``(theta_ref (rad), v0_ref (m/s))``."""
    import argparse
    parts = text.split(",")
    try:
        th, v0 = (float(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"give THETA_DEG,V0 (e.g. 20,-0.75), got {text!r}") \
            from None
    return math.radians(th), v0


def add_parser(sub) -> None:
    """Register the ``export-controller`` command on an argparse subparsers object.

    Parameters
    ----------
    sub : argparse._SubParsersAction
    """
    sp = sub.add_parser("export-controller",
                        help="write a controller (and the EKF) as self-contained C with a "
                             "header, a test harness and a README")
    sp.add_argument("specimen", metavar="SPECIMEN", help="catalogue name or .toml path")
    sp.add_argument("--controller", choices=["lqr", "mpc"], default="lqr",
                    help="controller to export (default lqr; mpc needs the compiled RTI step)")
    sp.add_argument("--estimator", choices=["ekf"], default=None,
                    help="also export the extended Kalman filter step")
    sp.add_argument("--loop", choices=["pitch", "heave", "heave-psi", "mimo"], default="mimo",
                    help="loop (default mimo)")
    sp.add_argument("--dt", type=float, default=0.02, metavar="S",
                    help="sample time (s), default 0.02 (50 Hz)")
    sp.add_argument("--reference", action="append", type=_reference, default=None,
                    metavar="THETA_DEG,V0",
                    help="an LQR reference whose Python target is stored in the C step "
                         "(repeatable; default the heave- and pitch-step targets)")
    sp.add_argument("--qpsol", choices=["qrqp", "hpipm"], default="hpipm",
                    help="QP solver of the exported MPC step (default hpipm, the Python "
                         "step's: links libhpipm/libblasfeo; qrqp is plain C but fails a few "
                         "calls Python solves)")
    sp.add_argument("--out", required=True, metavar="DIR", help="output folder")
    sp.add_argument("--force", action="store_true",
                    help="replace files in DIR that an earlier export did not write")
    sp.add_argument("--no-compile", action="store_true",
                    help="write the sources only (no C compiler needed)")
    sp.set_defaults(func=cmd_export)


def cmd_export(args) -> int:
    """Run ``samara-ctrl export-controller`` (see the module docstring).

    Parameters
    ----------
    args : argparse.Namespace

    Returns
    -------
    int
        0.
    """
    from samara_ctrl.controllers.export import export_controller
    if not math.isfinite(args.dt) or args.dt <= 0:
        raise InputError(f"--dt must be a positive number of seconds, got {args.dt!r}")
    res = export_controller(args.specimen, args.controller, loop=args.loop, dt=args.dt,
                            estimator=args.estimator, out=args.out, force=args.force,
                            compile=not args.no_compile, references=args.reference,
                            qpsol=args.qpsol)
    print(f"exported {', '.join(res.steps)} ({args.specimen}, loop {args.loop}, "
          f"dt {args.dt:g} s) to {res.out}")
    print(res.summary())
    for p in res.files:
        print(f"  wrote {p}")
    return 0
