"""The exact Routh array: truncated Laurent series in eps with rational coefficients.

Private to :mod:`samara_ctrl.stability.routh`, which uses it when the
floating-point array (:mod:`samara_ctrl.stability._routh_float`) cannot
decide (an undecidable zero test, an extreme dynamic range) or when a zero
pivot needs an eps substitution, or always with ``routh_array(...,
exact=True)``.

Every entry is a truncated Laurent series in eps (:class:`_Series`) whose
coefficients are :class:`fractions.Fraction` computed from the given float
coefficients without rounding; its sign in the limit ``eps -> 0+`` is the
sign of its lowest-order term.  Beside the exact value, each coefficient
carries (in floats) its derivatives along a few fixed perturbations of the
polynomial's coefficients, so that the zero tests at ``tol > 0`` mean the
same as in floating point: a value is zero when a relative perturbation of
size ``tol`` could make it vanish.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from ._routh_float import ZD, ldexp, size_of

__all__: list = []        # private: use samara_ctrl.stability.routh.routh_array

_INF = 1 << 40            # "exact": precision order that is never reached
_EXACT = _INF >> 1        # a series known to this order (or beyond) is exact


class _MoreTerms(Exception):
    """An entry vanished to every order kept: more series terms are needed."""


@dataclass
class _Ctx:
    tol: Fraction          # tolerance of the zero tests
    nterms: int            # series terms kept
    strict: bool = True    # a zero known only to finite order -> _MoreTerms
    approx: bool = False   # set when a non-zero value was taken as zero


# ----------------------------------------------------------------------
# truncated Laurent series in eps, with derivatives
# ----------------------------------------------------------------------
class _Series:
    """``eps**val * sum_k c[k] eps**k``, known up to (excluding) ``eps**prec``.

    ``c[0] != 0`` unless the series is zero (``c == []``: the value is known
    to vanish up to order ``prec``).  ``d[k]`` (a float array) holds the
    derivatives of ``c[k]`` along a few fixed perturbations of the
    coefficients.  Exact constants have ``prec >= _EXACT``.
    """

    __slots__ = ("val", "c", "d", "prec")

    def __init__(self, val: int, c: list, d: list, prec: int):
        self.val, self.c, self.d = val, c, d
        self.prec = min(prec, _INF)

    @classmethod
    def const(cls, x, dx=None) -> "_Series":
        if x == 0:
            return cls.zero()
        return cls(0, [x], [ZD if dx is None else dx], _INF)

    @classmethod
    def zero(cls, prec: int = _INF) -> "_Series":
        return cls(prec, [], [], prec)

    @classmethod
    def eps(cls) -> "_Series":
        return cls(1, [1], [ZD], _INF)

    @property
    def is_zero(self) -> bool:
        return not self.c

    @property
    def sign(self) -> int:
        return 0 if not self.c else (1 if self.c[0] > 0 else -1)

    @property
    def exact_constant(self) -> bool:
        return self.prec >= _EXACT and (not self.c or (self.val == 0 and len(self.c) == 1))

    def at(self, e: float) -> float:
        """The series evaluated at ``eps = e``."""
        if not self.c:
            return 0.0
        if isinstance(self.c[0], Fraction):
            e = Fraction(e)
        try:
            return _to_float(sum(ck * e ** (self.val + k) for k, ck in enumerate(self.c)))
        except OverflowError:
            return math.inf if self.sign > 0 else -math.inf

    def get(self, k: int):
        """(value, derivatives) of the coefficient of ``eps**k``."""
        i = k - self.val
        if 0 <= i < len(self.c):
            return self.c[i], self.d[i]
        return 0, ZD

    def __repr__(self) -> str:  # pragma: no cover - debugging aid
        return f"_Series(val={self.val}, c={self.c}, prec={self.prec})"


def _conv(x: list, y: list, n: int) -> list:
    """First ``n`` coefficients of the product of two coefficient lists."""
    out = []
    for k in range(min(n, len(x) + len(y) - 1)):
        lo, hi = max(0, k - len(y) + 1), min(k, len(x) - 1)
        out.append(sum(x[i] * y[k - i] for i in range(lo, hi + 1)))
    return out


def _dconv(xc: list, xd: list, yc: list, yd: list, n: int) -> list:
    """Derivatives of the first ``n`` coefficients of the product (floats)."""
    fx = [_to_float(v) for v in xc]
    fy = [_to_float(v) for v in yc]
    out = []
    for k in range(n):
        acc = ZD
        for i in range(max(0, k - len(yc) + 1), min(k, len(xc) - 1) + 1):
            acc = acc + _times(xd[i], fy[k - i]) + _times(yd[k - i], fx[i])
        out.append(acc)
    return out


def _times(v, f: float):
    """``v * f`` for a derivative vector ``v``, with ``0 * inf = 0``: a zero derivative
    stays zero when the float of a coefficient overflows (``f`` infinite)."""
    if math.isfinite(f):
        return v * f
    with np.errstate(invalid="ignore"):
        return np.where(np.asarray(v) == 0, 0.0, v * f)


def _pad(x: list, n: int, fill=0) -> list:
    return (list(x) + [fill] * n)[:n]


def _to_float(v) -> float:
    """``float(v)``, overflowing to +-inf instead of raising; no negative zero."""
    try:
        return float(v) + 0.0
    except OverflowError:
        return math.inf if v > 0 else -math.inf


def _trim(val: int, c: list, d: list, prec: int) -> _Series:
    """Drop leading zero coefficients (raising ``val``) and trailing ones."""
    i = 0
    while i < len(c) and c[i] == 0:
        i += 1
    j = len(c)
    while j > i and c[j - 1] == 0:
        j -= 1
    if i == j:
        return _Series.zero(prec)
    return _Series(val + i, c[i:j], d[i:j], prec)


def _mul(x: _Series, y: _Series) -> _Series:
    if x.is_zero or y.is_zero:
        px = x.prec + (y.val if not y.is_zero else y.prec)
        py = y.prec + (x.val if not x.is_zero else x.prec)
        return _Series.zero(min(px, py))
    val = x.val + y.val
    prec = min(x.prec + y.val, y.prec + x.val, _INF)
    n = max(min(prec - val, len(x.c) + len(y.c) - 1), 0)
    c = _pad(_conv(x.c, y.c, n), n)
    d = _dconv(x.c, x.d, y.c, y.d, n)
    return _trim(val, c, d, prec)


def _sub(x: _Series, y: _Series, ctx: _Ctx) -> _Series:
    """``x - y``; coefficients within ``tol`` of vanishing become exact zeros."""
    prec = min(x.prec, y.prec)
    live = [s for s in (x, y) if not s.is_zero]
    if not live:
        return _Series.zero(prec)
    v = min(s.val for s in live)
    end = min(prec, max(s.val + len(s.c) for s in live))
    c, d = [], []
    for k in range(v, end):
        xc, xd = x.get(k)
        yc, yd = y.get(k)
        r, dr = xc - yc, xd - yd
        size = ctx.tol * size_of(dr)
        if r != 0 and abs(r) <= size:
            r, dr = 0, ZD
            ctx.approx = True
        c.append(r)
        d.append(dr)
    return _trim(v, c, d, prec)


def _div(x: _Series, y: _Series, ctx: _Ctx) -> _Series:
    if y.is_zero:  # pragma: no cover - pivots are never zero
        raise ZeroDivisionError("series division by zero")
    if x.is_zero:
        return _Series.zero(x.prec - y.val)
    val = x.val - y.val
    if len(y.c) == 1 and y.prec >= _EXACT:  # divisor c * eps**v
        y0, dy0 = y.c[0], y.d[0]
        fy0 = _to_float(y0)
        q = [ci / y0 for ci in x.c]
        dq = [(di - _times(dy0, _to_float(qi))) / fy0 for di, qi in zip(x.d, q)]
        return _Series(val, q, dq, x.prec - y.val)
    n = max(min(x.prec - x.val, y.prec - y.val, ctx.nterms), 1)
    yc = _pad(y.c, n)
    inv = [1 / yc[0]]
    for k in range(1, n):
        inv.append(-sum(yc[j] * inv[k - j] for j in range(1, k + 1)) / yc[0])
    q = _pad(_conv(_pad(x.c, n), inv, n), n)
    # q' = (x' - q y') / y, to first order, in floats
    qy = _dconv(q, [ZD] * n, _pad(y.c, n), _pad(y.d, n, ZD), n)
    t = [a - b for a, b in zip(_pad(x.d, n, ZD), qy)]
    finv = [_to_float(v) for v in inv]
    dq = []
    for k in range(n):
        acc = ZD
        for i in range(k + 1):
            acc = acc + _times(t[i], finv[k - i])
        dq.append(acc)
    return _trim(val, q, dq, val + n)


# ----------------------------------------------------------------------
# the array
# ----------------------------------------------------------------------
def build(a: list, dirs: list, tol: float, eps_val: float, E: int = 0) -> dict:
    """The Routh array of ``a`` in exact arithmetic, eps substitutions included.

    Parameters
    ----------
    a : list of float
        Coefficients ``p / 2**E``, highest power first (used exactly, as
        fractions).
    dirs : list of ndarray
        Derivatives of each coefficient along the perturbation directions.
    tol : float
        Tolerance of the zero tests (relative perturbation).
    eps_val : float
        Value of eps at which eps-dependent entries are shown (in the units
        of ``a``).
    E : int
        Shown numbers are multiplied by ``2**E``.

    Returns
    -------
    dict
        As :func:`samara_ctrl.stability._routh_float.build`.

    Notes
    -----
    Series keep ``n + 4`` terms; if an entry vanishes to every order kept,
    the array is rebuilt with ``2 n + 8`` terms and what still vanishes is
    taken as zero.
    """
    ea = [(Fraction(x), dv) for x, dv in zip(a, dirs)]
    n = len(a) - 1
    ftol = Fraction(tol)
    try:
        return _build(ea, _Ctx(ftol, n + 4), eps_val, E)
    except _MoreTerms:
        return _build(ea, _Ctx(ftol, 2 * n + 8, strict=False), eps_val, E)


def _build(a: list, ctx: _Ctx, eps_val: float, E: int) -> dict:
    n = len(a) - 1
    special: list = []

    def width(power: int) -> int:
        return power // 2 + 1

    def coef(k: int) -> _Series:
        return _Series.const(*a[k]) if k <= n else _Series.zero()

    rows: list = [[coef(2 * j) for j in range(width(n))],
                  [coef(2 * j + 1) for j in range(width(n - 1))]]
    flags = ["", ""]
    zero_rows: list = []      # row indices replaced by aux'
    pivot_zero: list = [False, False]
    aux_row = None

    def fix(i: int) -> None:
        nonlocal aux_row
        power = n - i
        row = rows[i]
        if ctx.strict and any(e.is_zero and e.prec < _EXACT for e in row):
            raise _MoreTerms  # a zero known only to finite order
        exact_zero = all(e.is_zero for e in row)
        # after an eps substitution a row of zeros can be hidden: it only
        # vanishes in the limit eps -> 0+ (every entry of positive order)
        limit_zero = not exact_zero and all(e.is_zero or e.val > 0 for e in row)
        if exact_zero or limit_zero:
            m = power + 1
            above = rows[i - 1]
            lim = _limit_row(above)
            if lim is not None:
                above = rows[i - 1] = lim
            if aux_row is None:
                aux_row = i - 1
            zero_rows.append(i)
            rows[i] = [_mul(_Series.const(m - 2 * j), above[j]) for j in range(width(power))]
            flags[i] = "aux'"
            pivot_zero[i] = True
            special.append(("zero_row", power, exact_zero, _aux_coeffs(above, m, eps_val), m))
        elif row[0].is_zero:
            row[0] = _Series.eps()
            flags[i] = "eps"
            pivot_zero[i] = True
            special.append(("eps", power))

    def shown(r: list) -> list:
        return [ldexp(e.at(eps_val), E) for e in r]

    fix(1)
    table = [shown(rows[0]), shown(rows[1])]
    for i in range(2, n + 1):
        power = n - i
        up, mid = rows[i - 2], rows[i - 1]
        b0, a0 = mid[0], up[0]
        new = []
        for j in range(width(power)):
            aj = up[j + 1] if j + 1 < len(up) else _Series.zero()
            bj = mid[j + 1] if j + 1 < len(mid) else _Series.zero()
            new.append(_div(_sub(_mul(b0, aj), _mul(a0, bj), ctx), b0, ctx))
        rows.append(new)
        flags.append("")
        pivot_zero.append(False)
        fix(i)  # may also rescale rows[i - 1] (already shown) to its eps -> 0+ limit
        table.append(shown(rows[i]))
    aux = None if aux_row is None else _aux_coeffs(rows[aux_row], n - aux_row, eps_val)
    return {"table": table, "signs": [r[0].sign for r in rows],
            "pivots": [r[0].at(eps_val) for r in rows], "flags": flags, "special": special,
            "zero_rows": zero_rows, "pivot_zero": pivot_zero, "aux_row": aux_row, "aux": aux,
            "approx": ctx.approx}


def _limit_row(row: list):
    """``row`` scaled by a positive power of eps, in the limit eps -> 0+.

    Returns exact constants, or ``None`` if the row is already exact or if its
    pivot would vanish in the limit (then the series are kept as they are).
    """
    if all(e.exact_constant for e in row):
        return None
    vmin = min(e.val for e in row if not e.is_zero)
    if row[0].is_zero or row[0].val != vmin:
        return None
    return [_Series.const(e.c[0], e.d[0]) if (not e.is_zero and e.val == vmin)
            else _Series.zero() for e in row]


def _aux_coeffs(row: list, m: int, eps_val: float) -> list:
    """Auxiliary polynomial of degree ``m`` from a row (all powers, highest first).

    Coefficients that depend on eps are taken in the limit eps -> 0+ after
    dividing by the lowest power of eps in the row (a positive scaling).
    """
    entries = [e for e in row if not e.is_zero]
    vmin = min(e.val for e in entries) if entries else 0
    exact = all(x.exact_constant for x in row)
    out = [0.0] * (m + 1)
    for j, e in enumerate(row):
        if 2 * j > m:
            break
        if exact:
            v = e.at(eps_val)
        else:
            v = e.c[0] if (not e.is_zero and e.val == vmin) else 0
        out[2 * j] = _to_float(v)
    return out
