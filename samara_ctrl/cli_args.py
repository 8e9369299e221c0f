"""Argument types of the ``samara-ctrl`` commands (argparse ``type=`` functions).

Each raises :class:`argparse.ArgumentTypeError` with a message naming what
was expected, which argparse prints as one usage line (exit status 2).
"""

from __future__ import annotations

import argparse
import math

__all__ = ["deg", "positive", "x0", "sigma"]


def deg(arg: str) -> float:
    """A feathering angle in degrees, in (-90, 90).

    Parameters
    ----------
    arg : str

    Returns
    -------
    float

    Raises
    ------
    argparse.ArgumentTypeError
        If it is not a finite number in range.
    """
    try:
        val = float(arg)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of degrees, got {arg!r}") from None
    if not math.isfinite(val):
        raise argparse.ArgumentTypeError(f"expected a finite number of degrees, got {arg!r}")
    if not -90.0 < val < 90.0:
        raise argparse.ArgumentTypeError(f"psi must be in (-90, 90) deg, got {arg} deg")
    return val


def positive(arg: str) -> float:
    """A finite number > 0.

    Parameters
    ----------
    arg : str

    Returns
    -------
    float

    Raises
    ------
    argparse.ArgumentTypeError
        If it is not a finite positive number.
    """
    try:
        val = float(arg)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {arg!r}") from None
    if not (math.isfinite(val) and val > 0):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {arg!r}")
    return val


def x0(arg: str):
    """An initial state ``THETA,THETA_DOT,PHI_DOT,V0`` in SI units.

    Parameters
    ----------
    arg : str

    Returns
    -------
    list of float

    Raises
    ------
    argparse.ArgumentTypeError
        If it is not four finite numbers.
    """
    parts = arg.split(",")
    if len(parts) != 4:
        raise argparse.ArgumentTypeError(
            f"--x0 needs 4 comma-separated SI values THETA,THETA_DOT,PHI_DOT,V0 "
            f"(rad, rad/s, rad/s, m/s), got {arg!r}")
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        raise argparse.ArgumentTypeError(f"--x0 values must be numbers, got {arg!r}") from None
    if not all(math.isfinite(v) for v in vals):
        raise argparse.ArgumentTypeError(f"--x0 values must be finite, got {arg!r}")
    return vals


def sigma(text):
    """Relative noise per steady channel, ``theta=0.01,phi_dot=0.02,v0=0.03``.

    Parameters
    ----------
    text : str

    Returns
    -------
    dict

    Raises
    ------
    argparse.ArgumentTypeError
        For an unknown channel or a value that is not > 0.
    """
    out = {}
    for part in text.split(","):
        name, eq, val = part.partition("=")
        name = name.strip()
        if not eq or name not in ("theta", "phi_dot", "v0"):
            raise argparse.ArgumentTypeError(
                f"{part!r}: expected CHANNEL=REL with CHANNEL one of theta, phi_dot, v0")
        try:
            v = float(val)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{part!r}: {val!r} is not a number") from None
        if not (math.isfinite(v) and v > 0):
            raise argparse.ArgumentTypeError(f"{part!r}: the relative noise must be > 0")
        out[name] = v
    return out


_deg, _positive, _x0, _sigma = deg, positive, x0, sigma
