"""The one scalar check: a real number, finite, inside its range, or an error naming it.

Every public function that takes a scalar argument (a time, a step, an
input value, a tolerance) checks it with :func:`real`, so the messages read
the same everywhere: ``"<what> 't_end' must be a number > 0 (s), got -1"``.
"""

from __future__ import annotations

import math
import numbers

from samara_ctrl.errors import InputError, InputTypeError

__all__ = ["real"]


def _show(val) -> str:
    if isinstance(val, (int, float)):
        return repr(val)
    try:
        return repr(float(val)) if isinstance(val, numbers.Real) else repr(val)
    except (OverflowError, ValueError):
        return repr(val)


def real(name: str, val, *, gt=None, ge=None, lt=None, le=None, integer: bool = False,
         unit: str = "", what: str = "") -> float:
    """Return ``val`` as a float after checking it, or raise naming ``name``.

    Parameters
    ----------
    name : str
        The argument's name, as the user typed it.
    val : object
        The value.  Booleans are refused; numpy scalars are accepted.
    gt, ge, lt, le : float, optional
        Strict / non-strict bounds.
    integer : bool, optional
        Require a whole number (``2.0`` is accepted and returned as 2.0).
    unit : str, optional
        Unit, shown in the message (``"s"``, ``"rad"``).
    what : str, optional
        What the argument belongs to, e.g. ``"simulate"``; prefixed to the
        message.

    Returns
    -------
    float

    Raises
    ------
    InputTypeError
        If ``val`` is not a real number (or is a bool).
    InputError
        If it is not finite, not whole when ``integer``, or out of range.
    """
    head = f"{what} {name!r}" if what else f"{name!r}"
    conds = [f"{op} {b:g}" for op, b in ((">", gt), (">=", ge), ("<", lt), ("<=", le))
             if b is not None]
    kind = "an integer" if integer else "a number"
    need = f"{kind}{' ' + ' and '.join(conds) if conds else ''}{f' ({unit})' if unit else ''}"
    if isinstance(val, bool) or not isinstance(val, numbers.Real):
        raise InputTypeError(f"{head} must be {need}, got {val!r}")
    try:
        x = float(val)
    except (OverflowError, ValueError):
        raise InputError(f"{head} must be {need}, got {_show(val)} (too large for a float)") \
            from None
    if not math.isfinite(x):
        must = need if (conds or unit) else "finite"
        raise InputError(f"{head} must be {must}, got {_show(val)}")
    if integer and x != int(x):
        raise InputError(f"{head} must be {need}, got {_show(val)}")
    bad = ((gt is not None and not x > gt) or (ge is not None and not x >= ge)
           or (lt is not None and not x < lt) or (le is not None and not x <= le))
    if bad:
        raise InputError(f"{head} must be {need}, got {_show(val)}")
    return x
