"""``samara-ctrl basin``: the release-basin map of a specimen, written to a folder.

::

    samara-ctrl basin norberg --out basin/
    samara-ctrl basin norberg --axes theta0,v0 --range theta0=-60:80 --range v0=-4:1 \\
        --n 60x40 --fix phi_dot0=20 --t-end 3 --out basin/

The folder gets ``basin.csv`` (one row per release state), ``basin.png``
(the map) and ``basin.json`` (the whole :class:`~samara_ctrl.population.basin.BasinMap`).
Files already there are replaced only if an earlier ``samara-ctrl basin``
wrote them and they are unchanged since (the folder's manifest), or with
``--force``; the check is made before any work.
"""

from __future__ import annotations

import json
import math
import sys

from samara_ctrl.errors import InputError

__all__ = ["add_parser", "cmd_basin", "parse_axes", "parse_ranges", "parse_n", "parse_fixed"]

#: The files ``basin`` writes into its ``--out`` folder.
OUTPUT_FILES = ("basin.csv", "basin.png", "basin.json")
#: The manifest's tool name (a folder another command owns is not ours).
TOOL = "samara-ctrl basin"
#: Command-line axis names -> :data:`samara_ctrl.population.basin.AXES` keys.
CLI_AXES = {"theta0": "theta0_deg", "theta0_deg": "theta0_deg", "theta_dot0": "theta_dot0",
            "phi_dot0": "phi_dot0", "v0": "v0"}
_NAMES = "theta0 (deg), theta_dot0 (rad/s), phi_dot0 (rad/s), v0 (m/s)"


def _axis(name: str, where: str) -> str:
    key = CLI_AXES.get(name.strip())
    if key is None:
        raise InputError(f"{where}: unknown axis {name.strip()!r}; use one of {_NAMES}")
    return key


def parse_axes(text: str) -> tuple:
    """``--axes X,Y`` as two :data:`~samara_ctrl.population.basin.AXES` keys.

    Parameters
    ----------
    text : str
        E.g. ``"theta0,phi_dot0"``.

    Returns
    -------
    tuple of str

    Raises
    ------
    InputError
        If it is not two different known axes.
    """
    parts = [p for p in text.split(",")]
    if len(parts) != 2:
        raise InputError(f"--axes {text!r}: give two axes X,Y from {_NAMES}")
    axes = tuple(_axis(p, f"--axes {text!r}") for p in parts)
    if axes[0] == axes[1]:
        raise InputError(f"--axes {text!r}: the two axes must differ")
    return axes


def _number(text: str, where: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise InputError(f"{where}: {text.strip()!r} is not a number") from None
    if not math.isfinite(v):
        raise InputError(f"{where}: {text.strip()!r} is not finite")
    return v


def parse_ranges(items, axes) -> dict:
    """``--range AXIS=LO:HI`` items as ``{axis: (lo, hi)}`` for the gridded ``axes``.

    Parameters
    ----------
    items : list of str or None
        The ``--range`` values.
    axes : tuple of str
        The gridded axes (keys of ``AXES``).

    Returns
    -------
    dict

    Raises
    ------
    InputError
        If an item is malformed, names an axis that is not gridded, or has
        ``LO >= HI``.
    """
    out = {}
    for item in items or ():
        where = f"--range {item!r}"
        name, eq, span = item.partition("=")
        lo, colon, hi = span.partition(":")
        if not eq or not colon:
            raise InputError(f"{where}: give AXIS=LO:HI, e.g. theta0=-60:80")
        key = _axis(name, where)
        if key not in axes:
            raise InputError(f"{where}: {name.strip()!r} is not one of the --axes")
        lo, hi = _number(lo, where), _number(hi, where)
        if not lo < hi:
            raise InputError(f"{where}: LO must be below HI, got {lo:g}:{hi:g}")
        if key == "theta0_deg" and not (-90.0 < lo and hi < 90.0):
            raise InputError(f"{where}: theta0 must stay inside (-90, 90) deg")
        out[key] = (lo, hi)
    return out


def parse_n(text: str) -> tuple:
    """``--n NXxNY`` (or ``--n N`` for N x N) as ``(nx, ny)``.

    Parameters
    ----------
    text : str

    Returns
    -------
    tuple of int

    Raises
    ------
    InputError
        If it is malformed or a count is below 2.
    """
    parts = text.lower().split("x")
    if len(parts) == 1:
        parts = parts * 2
    try:
        nx, ny = (int(p) for p in parts)
    except ValueError:
        raise InputError(f"--n {text!r}: give NXxNY, e.g. 100x100, or N") from None
    if nx < 2 or ny < 2:
        raise InputError(f"--n {text!r}: each count must be >= 2 (a map needs two points "
                         f"per axis)")
    return nx, ny


def parse_fixed(text, axes) -> dict:
    """``--fix NAME=VALUE,...`` as ``{axis: value}`` for release variables not gridded.

    Parameters
    ----------
    text : str or None
        E.g. ``"v0=0,theta_dot0=0"``.
    axes : tuple of str
        The gridded axes.

    Returns
    -------
    dict

    Raises
    ------
    InputError
        If an item is malformed, unknown or a gridded axis.
    """
    out = {}
    for item in (text or "").split(",") if text else ():
        where = f"--fix {item!r}"
        name, eq, val = item.partition("=")
        if not eq:
            raise InputError(f"{where}: give NAME=VALUE, e.g. v0=0")
        key = _axis(name, where)
        if key in axes:
            raise InputError(f"{where}: {name.strip()!r} is gridded (--axes); fix only the "
                             f"others")
        out[key] = _number(val, where)
        if key == "theta0_deg" and not -90.0 < out[key] < 90.0:
            raise InputError(f"{where}: theta0 must be inside (-90, 90) deg")
    return out


def _jobs(text):
    import argparse
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {v}")
    return v


def add_parser(sub) -> None:
    """Register the ``basin`` command on an argparse subparsers object.

    Parameters
    ----------
    sub : argparse._SubParsersAction
    """
    from samara_ctrl import cli
    sp = sub.add_parser("basin", help="release-basin map: which release states reach "
                                      "autorotation, how fast, losing how much height")
    sp.add_argument("specimen", metavar="SPECIMEN", help="catalogue name or .toml path")
    sp.add_argument("--axes", default="theta0,phi_dot0", metavar="X,Y",
                    help=f"the two gridded release variables, from {_NAMES} "
                         f"(default theta0,phi_dot0)")
    sp.add_argument("--range", action="append", metavar="AXIS=LO:HI",
                    help="range of a gridded axis, repeatable (default theta0 -80:80 deg, "
                         "phi_dot0 -1..2 x the trim's phi_dot, theta_dot0 -1..1 x the trim's "
                         "phi_dot, v0 from 4 x the trim's descent speed down to 2 x it up)")
    sp.add_argument("--n", default="100x100", metavar="NXxNY",
                    help="grid points along X and Y (default 100x100)")
    sp.add_argument("--fix", default=None, metavar="NAME=VALUE,...",
                    help="release values of the variables not gridded (default: released at "
                         "rest, theta0 = 0)")
    sp.add_argument("--t-end", type=cli._positive, default=3.0, metavar="S",
                    help="duration of each run (s), default 3")
    sp.add_argument("--psi", type=cli._deg, default=0.0, metavar="DEG",
                    help="feathering angle psi (deg), default 0")
    sp.add_argument("--cd0", type=float, default=None,
                    help="drag coefficient C_D0 input (default: the specimen's)")
    sp.add_argument("--jobs", type=_jobs, default=None, metavar="J",
                    help="threads of the batched integrator (default: the CPUs available)")
    sp.add_argument("--out", required=True, metavar="DIR",
                    help="folder for basin.csv, basin.png and basin.json (created if missing)")
    sp.add_argument("--force", action="store_true",
                    help="replace basin files in DIR even if an earlier basin did not write "
                         "them (without it, only files recorded unchanged in DIR's manifest "
                         "are replaced)")
    sp.add_argument("--quiet", action="store_true", help="no progress on stderr")
    sp.set_defaults(func=cmd_basin)


def cmd_basin(args) -> int:
    """Run ``samara-ctrl basin`` (see the module docstring).

    Parameters
    ----------
    args : argparse.Namespace

    Returns
    -------
    int
        0.

    Raises
    ------
    InputError
        For a bad ``--axes``, ``--range``, ``--n`` or ``--fix`` (named).
    OutputFileError
        If a file in ``--out`` is not ours to replace.
    """
    from pathlib import Path

    from samara_ctrl.output_files import Manifest, OutputFileError, atomic_write_text, \
        save_figure
    from samara_ctrl.population.basin import basin
    axes = parse_axes(args.axes)
    ranges = parse_ranges(args.range, axes)
    n = parse_n(args.n)
    fixed = parse_fixed(args.fix, axes)
    out = Path(args.out)
    manifest = Manifest(out, TOOL)
    paths = manifest.check(OUTPUT_FILES, inputs=[args.specimen], force=args.force)
    bm = basin(args.specimen, axes=axes, ranges=ranges, n=n, fixed=fixed, t_end=args.t_end,
               psi=math.radians(args.psi), cd0=args.cd0, n_jobs=args.jobs,
               progress=not args.quiet)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputFileError(f"--out {out}: cannot create the folder ({exc.strerror})") \
            from None
    import matplotlib
    matplotlib.use("Agg")
    csv_path, png_path, json_path = paths
    bm.to_csv(csv_path)
    save_figure(bm.plot(), png_path, dpi=110)
    atomic_write_text(json_path, json.dumps(bm.to_dict(), indent=1, allow_nan=False))
    manifest.record(paths)
    c = bm.counts
    print(f"{bm.specimen}: {sum(c.values())} release states over {bm.axes[0]} x {bm.axes[1]}: "
          + ", ".join(f"{v} {k}" for k, v in c.items()))
    for note in bm.notes[1:]:
        print(f"  note: {note}", file=sys.stderr)
    for p in paths:
        print(f"  wrote {p}")
    return 0
