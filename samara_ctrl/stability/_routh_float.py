"""The floating-point Routh array with running error bounds (the default path).

Private to :mod:`samara_ctrl.stability.routh`.  Every entry is a float
value with (a) its derivatives along a few fixed perturbations of the
polynomial's coefficients, which set the scale of the zero tests, and (b) a
bound on its accumulated rounding error.  A zero test is decided in floating
point only when the error bound makes the answer certain; otherwise, and
whenever a zero pivot needs an eps substitution or the entries leave the
range where the bounds hold, :class:`_NeedExact` is raised and the caller
recomputes the array in exact arithmetic
(:mod:`samara_ctrl.stability._routh_exact`).
"""

from __future__ import annotations

import math

import numpy as np
from samara_ctrl.errors import InputError

__all__: list = []        # private: use samara_ctrl.stability.routh.routh_array

_U = 2.0 ** -53           # unit roundoff
NDIR = 3                  # number of perturbation directions
ZD = np.zeros(NDIR)       # zero derivative


class _NeedExact(Exception):
    """The floating-point array cannot decide (the message says why)."""


def ldexp(x: float, k: int) -> float:
    """``x * 2**k``, overflowing to +-inf instead of raising."""
    try:
        return math.ldexp(x, k)
    except OverflowError:
        return math.inf if x > 0 else -math.inf


def size_of(dv) -> float:
    """Size of a derivative array (largest component)."""
    return float(np.max(np.abs(dv)))


def term_sizes(a: np.ndarray) -> np.ndarray:
    """Size of the terms that add up to each coefficient.

    ``a_k = +-a_0 e_k(roots)``; the sizes are the coefficients of
    ``|a_0| prod(s + |root|)`` (never below ``|a_k|``), i.e. the scale of the
    rounding errors of a coefficient vector computed from roots or from a
    matrix (``numpy.poly``).  Falls back to a frequency-balanced norm if the
    roots cannot be computed.
    """
    n = len(a) - 1
    try:
        with np.errstate(all="ignore"):
            r = np.roots(a)
            m = np.real(np.poly(-np.abs(r))) * abs(a[0]) if len(r) else np.array([abs(a[0])])
        if len(m) != n + 1 or not np.all(np.isfinite(m)):
            raise InputError("roots failed")
        return np.maximum(m, np.abs(a))
    except (ValueError, np.linalg.LinAlgError):
        # balance by s -> sigma s (first and last non-zero coefficient equal)
        nz = [k for k in range(n + 1) if a[k] != 0]
        mm = nz[-1]
        ls = (math.log2(abs(a[mm])) - math.log2(abs(a[0]))) / mm if mm > 0 else 0.0
        top = max(math.log2(abs(a[k])) - k * ls for k in nz)
        return np.array([ldexp(1.0, int(round(top + k * ls))) for k in range(n + 1)])


class _F:
    """A float entry: value ``v``, derivatives ``d``, rounding-error bound ``e``."""

    __slots__ = ("v", "d", "e")

    def __init__(self, v, d, e):
        self.v, self.d, self.e = v, d, e

    @property
    def is_zero(self) -> bool:
        return self.v == 0

    @property
    def sign(self) -> int:
        return 0 if self.v == 0 else (1 if self.v > 0 else -1)

    @property
    def value(self) -> float:
        return float(self.v) + 0.0


_ZERO = _F(0.0, ZD, 0.0)


def _mul(x: _F, y: _F) -> _F:
    if x.is_zero or y.is_zero:
        return _ZERO
    v = x.v * y.v
    if v == 0:                      # underflow
        return _ZERO
    d = ZD + x.d * (float(y.v) + 0.0) + (float(x.v) + 0.0) * y.d
    ax, ay = abs(x.v), abs(y.v)
    return _F(v, d, ax * y.e + x.e * ay + _U * (ax * ay))


def _sub(x: _F, y: _F, tol: float, state: dict) -> _F:
    """``x - y``, taken as zero when within ``tol`` of vanishing (for certain)."""
    if x.is_zero and y.is_zero:
        return _ZERO
    r, dr = x.v - y.v, x.d - y.d
    size = tol * size_of(dr)
    er = x.e + y.e + _U * abs(r)
    if abs(r) + er <= size:
        if r != 0 or er != 0:
            state["approx"] = True
        return _ZERO                # certainly negligible
    if abs(r) - er <= size:
        raise _NeedExact("an entry is too close to the zero threshold for floating point to "
                        "tell whether it vanishes")
    return _ZERO if r == 0 else _F(r, dr, er)


def _div(x: _F, y: _F) -> _F:
    if x.is_zero:
        return _ZERO
    q = x.v / y.v
    if q == 0:
        raise _NeedExact("an entry underflows")
    fy = float(y.v) + 0.0
    dq = (x.d - (q + 0.0) * y.d) / fy
    return _F(q, dq, (x.e + abs(q) * y.e) / abs(y.v) + _U * abs(q))


def build(a: list, dirs: list, tol: float, eps_val: float, E: int = 0) -> dict:
    """The Routh array of ``a`` in floating point with error bounds.

    Parameters
    ----------
    a : list of float
        Coefficients ``p / 2**E``, highest power first.
    dirs : list of ndarray
        Derivatives of each coefficient along the perturbation directions.
    tol : float
        Tolerance of the zero tests (relative perturbation).
    eps_val : float
        Unused here (no eps substitutions in floating point); kept so that
        both builders take the same arguments.
    E : int
        Shown numbers are multiplied by ``2**E``.

    Returns
    -------
    dict
        ``table`` (shown rows), ``signs`` and ``pivots`` (first column, in
        the units of ``a``), ``flags``, ``special`` (``("zero_row", power,
        exact, aux, m)`` or ``("eps", power)`` tuples), ``zero_rows``,
        ``pivot_zero``, ``aux_row``, ``aux`` (auxiliary polynomial of the
        first row of zeros, units of ``a``) and ``approx`` (a non-zero value
        was taken as zero).

    Raises
    ------
    _NeedExact
        If a zero pivot needs an eps substitution, a zero test cannot be
        decided, or an entry leaves ``1e-150 .. 1e150``.
    """
    n = len(a) - 1
    state = {"approx": False}
    special: list = []

    def width(power: int) -> int:
        return power // 2 + 1

    def coef(k: int) -> _F:
        return _F(a[k], dirs[k], 0) if k <= n and a[k] != 0 else _ZERO

    rows: list = [[coef(2 * j) for j in range(width(n))],
                  [coef(2 * j + 1) for j in range(width(n - 1))]]
    flags = ["", ""]
    zero_rows: list = []
    pivot_zero: list = [False, False]
    aux_row = None

    def fix(i: int) -> None:
        nonlocal aux_row
        power = n - i
        if all(e.is_zero for e in rows[i]):
            m = power + 1
            above = rows[i - 1]
            if aux_row is None:
                aux_row = i - 1
            zero_rows.append(i)
            rows[i] = [_mul(_F(m - 2 * j, ZD, 0), above[j]) for j in range(width(power))]
            flags[i] = "aux'"
            pivot_zero[i] = True
            special.append(("zero_row", power, True, _aux_coeffs(above, m), m))
        elif rows[i][0].is_zero:
            raise _NeedExact(f"row s^{power} has a zero first-column entry (the rest of the "
                            "row non-zero): its eps substitution needs the limit eps -> 0+, "
                            "which only the exact arithmetic takes")

    fix(1)
    for i in range(2, n + 1):
        up, mid = rows[i - 2], rows[i - 1]
        b0, a0 = mid[0], up[0]
        new = []
        try:
            for j in range(width(n - i)):
                aj = up[j + 1] if j + 1 < len(up) else _ZERO
                bj = mid[j + 1] if j + 1 < len(mid) else _ZERO
                new.append(_div(_sub(_mul(b0, aj), _mul(a0, bj), tol, state), b0))
        except _NeedExact as exc:
            raise _NeedExact(f"row s^{n - i}: {exc}") from None
        rows.append(new)
        flags.append("")
        pivot_zero.append(False)
        fix(i)
    for r in rows:
        for e in r:
            for v in (e.v, size_of(e.d)) if not e.is_zero else ():
                if v != 0 and not (1e-150 < abs(v) < 1e150):
                    raise _NeedExact("the entries span too wide a range (beyond 1e-150 .. "
                                    "1e150) for the floating-point error bounds")
    return {"table": [[ldexp(e.value, E) for e in r] for r in rows],
            "signs": [r[0].sign for r in rows], "pivots": [r[0].value for r in rows],
            "flags": flags, "special": special, "zero_rows": zero_rows,
            "pivot_zero": pivot_zero, "aux_row": aux_row,
            "aux": None if aux_row is None else _aux_coeffs(rows[aux_row], n - aux_row),
            "approx": state["approx"]}


def _aux_coeffs(row: list, m: int) -> list:
    """Auxiliary polynomial of degree ``m`` from a row (all powers, highest first)."""
    out = [0.0] * (m + 1)
    for j, e in enumerate(row[: m // 2 + 1]):
        out[2 * j] = e.value
    return out
