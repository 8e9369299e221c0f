"""Routh-Hurwitz stability test for real polynomials.

:func:`routh_array` builds the Routh array of a real polynomial (coefficients
highest power first, as :func:`numpy.poly` returns them) and reads off the
number of right-half-plane roots from the sign changes in its first column.
The classical special cases are handled:

* **a zero first-column entry in a row that is not all zero** -- the entry is
  replaced by a small ``eps > 0`` and the signs are taken in the limit
  ``eps -> 0+``.  The limit is computed exactly: every entry is carried as a
  truncated Laurent series in ``eps`` (in rational arithmetic) and its sign
  is the sign of its lowest-order term.  The numbers shown are the series
  evaluated at a small numerical ``eps`` scaled to the coefficients;
* **a row of zeros** -- the polynomial shares roots with its mirror image
  ``p(-s)`` (roots on the imaginary axis and/or pairs ``+-r``).  The row is
  replaced by the coefficients of the derivative of the auxiliary polynomial
  formed from the row above; the auxiliary polynomial is recorded, and the
  number of its roots on the imaginary axis follows from the sign changes
  below it (its roots are symmetric about the origin, so
  ``n_imag = deg(aux) - 2 * n_rhp(aux)``).  After an eps substitution such a
  row may vanish only in the limit ``eps -> 0+``; it is treated the same way
  (the plain eps method would miscount imaginary-axis roots there);
* **a zero constant coefficient** (a root at ``s = 0``) shows up as a row of
  zeros at the bottom of the array; it is noted, and such a polynomial is
  never asymptotically stable.

Numerical model.  Coefficients are usually rounded (e.g. by
:func:`numpy.poly`), so an entry that should vanish comes out tiny.  Every
entry carries, besides its value, its derivatives along a few fixed
perturbations of the coefficients, each coefficient perturbed in proportion
to the size of the terms that add up to it (``|a_0| prod(s + |root|)``, the
scale of its rounding error).  An entry counts as zero when ``|value| <= tol
* |derivative|``: a perturbation of the coefficients of relative size ``tol``
could make it vanish.  The default ``tol`` is a few units of roundoff.
Regular arrays are computed in floating point with a running error bound;
whenever a decision is not certain in floating point, or an eps
substitution is needed, the array is recomputed in exact rational
arithmetic on the given coefficients.  If a zero decision contradicts the
numerically computed roots (a root clearly off the imaginary axis counted
on it, or the like), the array is evaluated exactly with ``tol = 0``.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np

__all__ = ["RouthResult", "routh_array"]

#: default tolerance of the zero tests (relative perturbation of the coefficients)
DEFAULT_TOL = 1e-15
#: default value of eps, relative to the largest |coefficient|
DEFAULT_EPS = 1e-6

_U = 2.0 ** -53           # unit roundoff
_INF = 1 << 40            # "exact": precision order that is never reached
_EXACT = _INF >> 1        # a series known to this order (or beyond) is exact
_FMAX = 1.7976931348623157e308
_SEED = 20240613          # fixed: results are reproducible


class _NeedExact(Exception):
    """The floating-point pass cannot decide (or needs eps): use exact arithmetic."""


@dataclass
class _Ctx:
    exact: bool           # Fractions (True) or floats with error bounds (False)
    tol: object           # float, or Fraction in exact mode
    nterms: int = 0       # series terms kept in exact mode
    strict: bool = True   # exact mode: a zero known only to finite order -> retry
    approx: bool = False  # set when a non-zero value was taken as zero


# ----------------------------------------------------------------------
# truncated Laurent series in eps, with derivatives and error bounds
# ----------------------------------------------------------------------
class _Series:
    """``eps**val * sum_k c[k] eps**k``, known up to (excluding) ``eps**prec``.

    ``c[0] != 0`` unless the series is zero (``c == []``: the value is known
    to vanish up to order ``prec``).  ``d[k]`` (a float array) holds the
    derivatives of ``c[k]`` along a few fixed perturbations of the
    coefficients, ``e[k]`` a bound on the rounding error of ``c[k]``
    (floating-point mode; 0 in exact mode).  Exact constants have
    ``prec >= _EXACT``.
    """

    __slots__ = ("val", "c", "d", "e", "prec")

    def __init__(self, val: int, c: list, d: list, e: list, prec: int):
        self.val, self.c, self.d, self.e = val, c, d, e
        self.prec = min(prec, _INF)

    @classmethod
    def const(cls, x, dx=None, ex=0) -> "_Series":
        if x == 0:
            return cls.zero()
        return cls(0, [x], [_ZD if dx is None else dx], [ex], _INF)

    @classmethod
    def zero(cls, prec: int = _INF) -> "_Series":
        return cls(prec, [], [], [], prec)

    @classmethod
    def eps(cls) -> "_Series":
        return cls(1, [1], [_ZD], [0], _INF)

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
        """(value, derivatives, error) of the coefficient of ``eps**k``."""
        i = k - self.val
        if 0 <= i < len(self.c):
            return self.c[i], self.d[i], self.e[i]
        return 0, _ZD, 0

    def __repr__(self) -> str:  # pragma: no cover - debugging aid
        return f"_Series(val={self.val}, c={self.c}, prec={self.prec})"


_NDIR = 3                 # number of perturbation directions
_ZD = np.zeros(_NDIR)     # zero derivative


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
        acc = _ZD
        for i in range(max(0, k - len(yc) + 1), min(k, len(xc) - 1) + 1):
            acc = acc + xd[i] * fy[k - i] + fx[i] * yd[k - i]
        out.append(acc)
    return out


def _pad(x: list, n: int, fill=0) -> list:
    return (list(x) + [fill] * n)[:n]


def _to_float(v) -> float:
    """``float(v)``, overflowing to +-inf instead of raising; no negative zero."""
    try:
        return float(v) + 0.0
    except OverflowError:
        return math.inf if v > 0 else -math.inf


def _size(dv) -> float:
    """Size of a derivative array (largest component)."""
    return float(np.max(np.abs(dv)))


def _trim(val: int, c: list, d: list, e: list, prec: int) -> _Series:
    """Drop leading zero coefficients (raising ``val``) and trailing ones."""
    i = 0
    while i < len(c) and c[i] == 0:
        i += 1
    j = len(c)
    while j > i and c[j - 1] == 0:
        j -= 1
    if i == j:
        return _Series.zero(prec)
    return _Series(val + i, c[i:j], d[i:j], e[i:j], prec)


def _mul(x: _Series, y: _Series, ctx: _Ctx) -> _Series:
    if x.is_zero or y.is_zero:
        px = x.prec + (y.val if not y.is_zero else y.prec)
        py = y.prec + (x.val if not x.is_zero else x.prec)
        return _Series.zero(min(px, py))
    val = x.val + y.val
    prec = min(x.prec + y.val, y.prec + x.val, _INF)
    n = max(min(prec - val, len(x.c) + len(y.c) - 1), 0)
    c = _pad(_conv(x.c, y.c, n), n)
    d = _dconv(x.c, x.d, y.c, y.d, n)
    if ctx.exact:
        e = [0] * n
    else:
        ax, ay = [abs(v) for v in x.c], [abs(v) for v in y.c]
        e = [p + q + _U * r for p, q, r in zip(_pad(_conv(ax, y.e, n), n),
                                               _pad(_conv(x.e, ay, n), n),
                                               _pad(_conv(ax, ay, n), n))]
    return _trim(val, c, d, e, prec)


def _sub(x: _Series, y: _Series, ctx: _Ctx) -> _Series:
    """``x - y``; coefficients within ``tol`` of vanishing become exact zeros."""
    prec = min(x.prec, y.prec)
    live = [s for s in (x, y) if not s.is_zero]
    if not live:
        return _Series.zero(prec)
    v = min(s.val for s in live)
    end = min(prec, max(s.val + len(s.c) for s in live))
    tol = ctx.tol
    c, d, e = [], [], []
    for k in range(v, end):
        xc, xd, xe = x.get(k)
        yc, yd, ye = y.get(k)
        r, dr = xc - yc, xd - yd
        size = tol * _size(dr)
        if ctx.exact:
            er = 0
            if r != 0 and abs(r) <= size:
                r, dr = 0, _ZD
                ctx.approx = True
        else:
            er = xe + ye + _U * abs(r)
            if abs(r) + er <= size:
                if r != 0 or er != 0:
                    ctx.approx = True
                r, dr, er = 0, _ZD, 0      # certainly negligible
            elif abs(r) - er <= size:
                raise _NeedExact           # floating point cannot tell
        c.append(r)
        d.append(dr)
        e.append(er)
    return _trim(v, c, d, e, prec)


def _div(x: _Series, y: _Series, ctx: _Ctx) -> _Series:
    if y.is_zero:  # pragma: no cover - pivots are never zero
        raise ZeroDivisionError("series division by zero")
    if x.is_zero:
        return _Series.zero(x.prec - y.val)
    val = x.val - y.val
    if len(y.c) == 1 and y.prec >= _EXACT:  # divisor c * eps**v
        y0, dy0, ey0 = y.c[0], y.d[0], y.e[0]
        fy0 = _to_float(y0)
        q = [ci / y0 for ci in x.c]
        dq = [(di - _to_float(qi) * dy0) / fy0 for di, qi in zip(x.d, q)]
        if ctx.exact:
            eq = [0] * len(q)
        else:
            eq = [(ei + abs(qi) * ey0) / abs(y0) + _U * abs(qi) for ei, qi in zip(x.e, q)]
        return _Series(val, q, dq, eq, x.prec - y.val)
    if not ctx.exact:  # pragma: no cover - floats never carry eps series
        raise _NeedExact
    n = max(min(x.prec - x.val, y.prec - y.val, ctx.nterms), 1)
    yc = _pad(y.c, n)
    inv = [1 / yc[0]]
    for k in range(1, n):
        inv.append(-sum(yc[j] * inv[k - j] for j in range(1, k + 1)) / yc[0])
    q = _pad(_conv(_pad(x.c, n), inv, n), n)
    # q' = (x' - q y') / y, to first order, in floats
    qy = _dconv(q, [_ZD] * n, _pad(y.c, n), _pad(y.d, n, _ZD), n)
    t = [a - b for a, b in zip(_pad(x.d, n, _ZD), qy)]
    finv = [_to_float(v) for v in inv]
    dq = []
    for k in range(n):
        acc = _ZD
        for i in range(k + 1):
            acc = acc + t[i] * finv[k - i]
        dq.append(acc)
    return _trim(val, q, dq, [0] * n, val + n)


# ----------------------------------------------------------------------
# result
# ----------------------------------------------------------------------
def _fmt(x: float) -> str:
    return f"{x:.6g}"


def _plural(n: int, word: str) -> str:
    return f"{n} {word}" + ("" if n == 1 else "s")


def _poly_str(coeffs) -> str:
    n = len(coeffs) - 1
    terms = []
    for i, c in enumerate(coeffs):
        if c == 0:
            continue
        k = n - i
        mag = abs(c)
        body = _fmt(mag) if (mag != 1 or k == 0) else ""
        if k >= 1:
            body += ("" if not body else " ") + ("s" if k == 1 else f"s^{k}")
        terms.append(("-" if c < 0 else "+", body))
    if not terms:  # pragma: no cover - leading coefficient is non-zero
        return "0"
    out = ("-" if terms[0][0] == "-" else "") + terms[0][1]
    for sgn, body in terms[1:]:
        out += f" {sgn} {body}"
    return out


@dataclass(frozen=True)
class RouthResult:
    """The Routh array of a real polynomial and what it says about stability.

    Attributes
    ----------
    coeffs : list of float
        The polynomial analysed, highest power first, with a positive leading
        coefficient (a negative one is normalised) and negligible coefficients
        set to zero (see `notes`).
    table : list of list of float
        The rows of the array, for the powers ``s^n, s^(n-1), ..., s^0`` (row
        ``i`` is labelled ``s^(n-i)`` and has ``(n - i) // 2 + 1`` entries).
        Entries that depend on ``eps`` are evaluated at `eps`; rows of zeros
        are shown already replaced by the derivative of the auxiliary
        polynomial.
    first_column : list of float
        ``[row[0] for row in table]``.
    signs : list of int
        Signs (+1, -1, or 0) of the first column in the limit ``eps -> 0+``
        (these, not the numerical `first_column`, are what is counted).
    sign_changes : int
        Number of sign changes in `signs`.
    n_rhp : int
        Number of roots in the open right half plane (= `sign_changes`).
    n_imag_axis : int
        Number of roots on the imaginary axis (including ``s = 0``), from
        the auxiliary polynomial of the first row of zeros; 0 if none.
    n_lhp : int
        Number of roots in the open left half plane.
    stable : bool
        Asymptotic stability: every root in the open left half plane.
    marginal : bool
        No right-half-plane roots and only *simple* imaginary-axis roots
        (bounded but not convergent responses).
    verdict : str
        One sentence summarising the result.
    special_cases : list of str
        The eps substitutions and rows of zeros met, row by row.
    notes : list of str
        Other remarks (sign normalisation, zero constant coefficient, ...).
    aux_polynomial : list of float or None
        Coefficients (highest power first, all powers) of the auxiliary
        polynomial of the first row of zeros; its roots are roots of the
        polynomial and are symmetric about the origin.  ``None`` if no row
        of zeros occurred.
    min_first_column_margin : float
        Smallest first-column entry divided by the largest ``|coefficient|``;
        entries that were zero (replaced by eps, or the pivot of a row of
        zeros) count as 0.  A signed margin: > 0 exactly when `stable`.
    eps : float
        The numerical value of eps used to evaluate eps-dependent entries.
    row_flags : list of str
        Per row: ``""``, ``"eps"`` (zero pivot replaced by eps) or ``"aux'"``
        (row of zeros replaced by the derivative of the auxiliary polynomial).
    """

    coeffs: list
    table: list
    first_column: list
    signs: list
    sign_changes: int
    n_rhp: int
    n_imag_axis: int
    n_lhp: int
    stable: bool
    marginal: bool
    verdict: str
    special_cases: list = field(default_factory=list)
    notes: list = field(default_factory=list)
    aux_polynomial: list | None = None
    min_first_column_margin: float = 0.0
    eps: float = 0.0
    row_flags: list = field(default_factory=list)

    @property
    def degree(self) -> int:
        """Degree of the polynomial."""
        return len(self.coeffs) - 1

    @property
    def row_labels(self) -> list:
        """``["s^n", ..., "s^0"]``, the labels of the rows of `table`."""
        n = self.degree
        return [f"s^{n - i}" for i in range(n + 1)]

    def to_dict(self) -> dict:
        """A JSON-ready dictionary (plain floats, ints, bools, strings and lists).

        An entry that overflows the range of floats (only for coefficients
        spanning hundreds of orders of magnitude) is given as ``None``.
        """
        def num(v):
            v = float(v)
            return v if math.isfinite(v) else None

        return {
            "coeffs": [float(c) for c in self.coeffs],
            "row_labels": self.row_labels,
            "table": [[num(v) for v in row] for row in self.table],
            "first_column": [num(v) for v in self.first_column],
            "signs": [int(s) for s in self.signs],
            "sign_changes": int(self.sign_changes),
            "n_rhp": int(self.n_rhp),
            "n_imag_axis": int(self.n_imag_axis),
            "n_lhp": int(self.n_lhp),
            "stable": bool(self.stable),
            "marginal": bool(self.marginal),
            "verdict": self.verdict,
            "special_cases": list(self.special_cases),
            "notes": list(self.notes),
            "aux_polynomial": (None if self.aux_polynomial is None
                               else [num(c) for c in self.aux_polynomial]),
            "min_first_column_margin": float(self.min_first_column_margin),
            "eps": float(self.eps),
            "row_flags": list(self.row_flags),
        }

    def __str__(self) -> str:
        labels = self.row_labels
        cells = [[_fmt(v) for v in row] for row in self.table]
        ncol = max(len(r) for r in cells)
        width = max(len(c) for r in cells for c in r)
        lw = max(len(lab) for lab in labels)
        lines = [f"Routh array of {_poly_str(self.coeffs)}"]
        for lab, row, sgn, flag in zip(labels, cells, self.signs, self.row_flags):
            body = "  ".join(c.rjust(width) for c in row + [""] * (ncol - len(row)))
            mark = {1: "+", -1: "-", 0: "0"}[sgn]
            extra = {"eps": "   (zero pivot -> eps)",
                     "aux'": "   (row of zeros -> aux')"}.get(flag, "")
            lines.append(f"{lab.ljust(lw)} | {body} | {mark}{extra}")
        lines.append("first-column signs: " + " ".join(
            {1: "+", -1: "-", 0: "0"}[s] for s in self.signs))
        for sc in self.special_cases:
            lines.append(f"special case: {sc}")
        for note in self.notes:
            lines.append(f"note: {note}")
        lines.append(self.verdict)
        return "\n".join(lines)


# ----------------------------------------------------------------------
# the test
# ----------------------------------------------------------------------
def _validate(coeffs) -> np.ndarray:
    if isinstance(coeffs, (str, bytes)):
        raise ValueError("coeffs must be a sequence of real numbers, got a string")
    try:
        seq = list(np.asarray(coeffs, dtype=object).ravel()) if np.ndim(coeffs) <= 1 else None
    except Exception as exc:  # pragma: no cover - exotic inputs
        raise ValueError(f"coeffs must be a sequence of real numbers ({exc})") from None
    if seq is None:
        raise ValueError(f"coeffs must be one-dimensional, got shape {np.shape(coeffs)}")
    if np.ndim(coeffs) == 0:
        raise ValueError("coeffs must be a sequence of coefficients, got a scalar")
    if len(seq) == 0:
        raise ValueError("coeffs is empty: need at least 2 coefficients (degree >= 1)")
    out = []
    for i, c in enumerate(seq):
        if isinstance(c, (bool, np.bool_)) or not isinstance(c, numbers.Number):
            raise ValueError(f"coefficient {i} ({c!r}) is not a real number")
        if isinstance(c, numbers.Complex) and not isinstance(c, numbers.Real):
            if complex(c).imag != 0:
                raise ValueError(f"coefficient {i} ({c!r}) is not real: the Routh test "
                                 "applies to real polynomials only")
            c = complex(c).real
        c = float(c)
        if not math.isfinite(c):
            raise ValueError(f"coefficient {i} is not finite ({c!r})")
        out.append(c)
    if len(out) < 2:
        raise ValueError(f"need at least 2 coefficients (degree >= 1), got {len(out)}")
    if out[0] == 0:
        raise ValueError("leading coefficient is zero: strip leading zeros so that "
                         "coeffs[0] is the non-zero coefficient of the highest power")
    return np.array(out, dtype=float)


def routh_array(coeffs, *, eps: float | None = None, tol: float | None = None) -> RouthResult:
    """Routh-Hurwitz stability test of a real polynomial.

    Parameters
    ----------
    coeffs : array_like of float
        Coefficients, highest power first (as :func:`numpy.poly` returns
        them), degree >= 1.  The leading coefficient must be non-zero; if it
        is negative the polynomial is multiplied by -1 (same roots).
    eps : float, optional
        Numerical value used to *display* entries that depend on the eps of
        a zero-pivot substitution.  Default ``1e-6 * max|coeffs|``.  The
        signs (and hence the verdict) do not depend on it: they are the exact
        limits ``eps -> 0+``.
    tol : float, optional
        Tolerance of the zero tests, as a relative perturbation of the
        coefficients (default ``1e-15``, a few units of roundoff).  An entry
        is zero when a perturbation of the coefficients of relative size
        `tol` (each scaled like its rounding error) could make it vanish, so
        rounded data (e.g. ``numpy.poly`` of imaginary-axis roots) keeps its
        exact structure.  Raise it for coefficients known less accurately;
        ``tol=0`` makes every test exact (the array of the coefficients
        exactly as given).

    Returns
    -------
    RouthResult
        The array, the limit signs of its first column, the numbers of
        right-half-plane / imaginary-axis / left-half-plane roots, and a
        verdict.

    Raises
    ------
    ValueError
        If `coeffs` is empty, has fewer than two entries, is not
        one-dimensional, contains a non-finite or non-real value, or has a
        zero leading coefficient; or if `eps` is not a positive finite
        number or `tol` not a number in ``[0, 1)``.

    Notes
    -----
    Row ``s^k`` is computed from the two rows above, ``a`` (``s^(k+2)``) and
    ``b`` (``s^(k+1)``), as ``r_j = (b_0 a_(j+1) - a_0 b_(j+1)) / b_0``.

    * Zero pivot, rest of the row non-zero: the pivot is replaced by eps and
      the signs below are those of the limit ``eps -> 0+``.
    * Row of zeros at ``s^(m-1)`` (exactly, or only in the limit
      ``eps -> 0+``): the auxiliary polynomial ``A(s)`` is read from row
      ``s^m``; the row is replaced by the coefficients of ``A'(s)``.  Sign
      changes from row ``s^m`` down count the roots of ``A`` in the right
      half plane, so ``A`` has ``m - 2 n_rhp(A)`` roots on the imaginary
      axis.  A further row of zeros below means ``A`` has repeated roots;
      when there are no right-half-plane roots these are repeated
      imaginary-axis roots (unstable, not marginal).
    * Zero constant coefficient: a root at ``s = 0``, found as a row of zeros
      at ``s^0``; such a polynomial is at best marginally stable.
    * Coefficients that are negligible (below `tol` times the size of the
      terms that make them up) are treated as zero, with a note.
    * Zero decisions that contradict the numerically computed roots are
      dropped: the array is then evaluated exactly (``tol = 0``), with a note.

    Examples
    --------
    >>> from samara_ctrl.routh import routh_array
    >>> r = routh_array([1, 2, 3, 1])          # s^3 + 2 s^2 + 3 s + 1
    >>> r.stable, r.n_rhp
    (True, 0)
    >>> r.verdict
    'stable: all 4 first-column entries positive'
    >>> routh_array([1, 1, 2, 8]).n_rhp      # s^3 + s^2 + 2 s + 8
    2
    >>> r = routh_array([1, 1, 2, 2, 3])     # zero pivot at s^2 -> eps
    >>> r.signs, r.n_rhp
    ([1, 1, 1, -1, 1], 2)
    >>> r = routh_array([1, 0, 5, 0, 4])     # (s^2 + 1)(s^2 + 4)
    >>> r.n_imag_axis, r.stable, r.marginal
    (4, False, True)
    >>> r.aux_polynomial
    [1.0, 0.0, 5.0, 0.0, 4.0]
    >>> print(routh_array([1, 2, 3, 4, 5]))  # doctest: +NORMALIZE_WHITESPACE
    Routh array of s^4 + 2 s^3 + 3 s^2 + 4 s + 5
    s^4 |  1  3  5 | +
    s^3 |  2  4    | +
    s^2 |  1  5    | +
    s^1 | -6       | -
    s^0 |  5       | +
    first-column signs: + + + - +
    unstable: 2 sign changes -> 2 roots in the right half plane
    """
    a = _validate(coeffs)
    notes: list = []
    if a[0] < 0:
        a = -a
        notes.append("leading coefficient was negative: polynomial multiplied by -1 "
                     "(same roots)")
    a = a + 0.0  # no negative zeros
    n = len(a) - 1
    scale = float(np.max(np.abs(a)))
    if tol is None:
        tol = DEFAULT_TOL
    if isinstance(tol, bool) or not (isinstance(tol, numbers.Real) and math.isfinite(tol)
                                     and 0 <= tol < 1):
        raise ValueError(f"tol must be a finite number in [0, 1), got {tol!r}")
    tol = float(tol)
    if eps is None:
        eps_val = DEFAULT_EPS * scale
    else:
        if isinstance(eps, bool) or not (isinstance(eps, numbers.Real)
                                         and math.isfinite(eps) and eps > 0):
            raise ValueError(f"eps must be a positive finite number, got {eps!r}")
        eps_val = float(eps)

    res = _run(a, tol, eps_val)
    if res["approx"]:
        # the tolerance made decisions: check them against the numerically
        # computed roots, and fall back to exact arithmetic if they contradict
        # roots that are clearly off the imaginary axis
        bounds = _root_bounds(a)
        if bounds is not None and not _consistent(res, bounds):
            exact = _run(a, 0.0, eps_val)
            if _consistent(exact, bounds):
                exact["notes"].append(
                    f"the zero tests at tol = {tol:.3g} contradicted the computed roots "
                    "(clearly off the imaginary axis): the array was evaluated exactly "
                    "(tol = 0) instead")
                res = exact
    notes += res["notes"]

    n_rhp, n_imag, repeated = res["n_rhp"], res["n_imag"], res["repeated"]
    n_lhp = n - n_rhp - n_imag
    stable = n_rhp == 0 and n_imag == 0
    marginal = n_rhp == 0 and n_imag > 0 and not repeated

    if stable:
        verdict = f"stable: all {n + 1} first-column entries positive"
    elif n_rhp > 0:
        verdict = (f"unstable: {_plural(n_rhp, 'sign change')} -> "
                   f"{_plural(n_rhp, 'root')} in the right half plane")
        if n_imag:
            verdict += f", {_plural(n_imag, 'root')} on the imaginary axis"
    elif marginal:
        verdict = ("marginally stable (not asymptotically stable): no right-half-plane "
                   f"roots, {_plural(n_imag, 'simple root')} on the imaginary axis")
    else:
        verdict = (f"unstable: no right-half-plane roots but {n_imag} roots on the "
                   "imaginary axis, some repeated")

    return RouthResult(
        coeffs=res["coeffs"],
        table=res["table"],
        first_column=[r[0] for r in res["table"]],
        signs=res["signs"],
        sign_changes=n_rhp,
        n_rhp=n_rhp,
        n_imag_axis=n_imag,
        n_lhp=n_lhp,
        stable=stable,
        marginal=marginal,
        verdict=verdict,
        special_cases=res["special"],
        notes=notes,
        aux_polynomial=res["aux"],
        min_first_column_margin=res["margin"],
        eps=eps_val,
        row_flags=res["flags"],
    )


def _run(a: np.ndarray, tol: float, eps_val: float) -> dict:
    """One evaluation of the array at tolerance ``tol`` (see :func:`routh_array`)."""
    n = len(a) - 1
    notes: list = []
    # work on p / 2**E (exact), so that entries and derivatives stay near 1
    big = max(range(n + 1), key=lambda k: abs(a[k]))
    E = math.frexp(a[big])[1]
    a_s = np.array([math.ldexp(float(x), -E) for x in a])
    eps_s = math.ldexp(eps_val, -E)
    sizes = _term_sizes(a_s)
    flushed = [k for k in range(1, n + 1) if a_s[k] != 0 and abs(a_s[k]) <= tol * sizes[k]]
    if flushed:
        notes.append("negligible coefficient(s) treated as zero (below tol times the size "
                     "of the terms that make them up): "
                     + ", ".join(f"s^{n - k} ({_fmt(float(a[k]))})" for k in flushed))
        a = a.copy()
        a[flushed] = 0.0
        a_s[flushed] = 0.0

    k_origin = 0
    while a[n - k_origin] == 0:
        k_origin += 1
    if k_origin:
        notes.append("zero constant coefficient: s = 0 is a root"
                     + (f" of multiplicity {k_origin}" if k_origin > 1 else "")
                     + " -> not asymptotically stable")

    # perturbation directions: random signs and sizes, scaled like the
    # rounding errors of each coefficient
    rng = np.random.default_rng(_SEED)
    dirs = rng.uniform(0.5, 1.5, (n + 1, _NDIR)) * rng.choice([-1.0, 1.0], (n + 1, _NDIR))
    dirs = [row * sz for row, sz in zip(dirs, sizes)]
    a_s = [float(x) for x in a_s]
    ctx = _Ctx(False, tol)
    try:
        built = _build(list(zip(a_s, dirs)), ctx, eps_s, E)
        if not _healthy(built["rows"]):
            raise _NeedExact
    except _NeedExact:
        # eps substitutions, undecidable zero tests or an extreme dynamic
        # range: exact rational arithmetic on the given floats
        ea = [(Fraction(x), dv) for x, dv in zip(a_s, dirs)]
        ftol = Fraction(tol)
        try:
            ctx = _Ctx(True, ftol, n + 4)
            built = _build(ea, ctx, eps_s, E)
        except _NeedExact:
            # an entry vanished to every order kept: try twice as many orders,
            # and take what still vanishes as zero
            ctx = _Ctx(True, ftol, 2 * n + 8, strict=False)
            built = _build(ea, ctx, eps_s, E)
    rows, table = built["rows"], built["table"]
    zero_rows, pivot_zero, aux_row = built["zero_rows"], built["pivot_zero"], built["aux_row"]

    signs = [r[0].sign for r in rows]
    changes = sum(1 for s, t in zip(signs, signs[1:]) if s * t < 0)
    # limit signs should agree with the displayed values, else eps is too large
    if any(s != (1 if r[0] > 0 else -1 if r[0] < 0 else 0) for s, r in zip(signs, table)):
        notes.append(f"eps = {eps_val:.3g} is too large for the displayed table to show the "
                     "limit signs; the signs used are the exact limits eps -> 0+")

    aux_coeffs = None
    n_imag = 0
    repeated = False
    if aux_row is not None:
        m = n - aux_row
        aux_coeffs = [_ldexp(v, E) for v in _aux_coeffs(rows[aux_row], m, eps_s)]
        sub = signs[aux_row:]
        n_rhp_aux = sum(1 for s, t in zip(sub, sub[1:]) if s * t < 0)
        n_imag = m - 2 * n_rhp_aux
        repeated = len(zero_rows) > 1
        if n_imag > 0 and repeated and n_rhp_aux == 0:
            notes.append("a second row of zeros below the first: the auxiliary polynomial "
                         "has repeated roots, i.e. repeated imaginary-axis roots")

    margin_col = [0.0 if pz else r[0].at(eps_s) for r, pz in zip(rows, pivot_zero)]
    margin = min(max(min(margin_col) / max(abs(v) for v in a_s), -_FMAX), _FMAX)
    return {"coeffs": [float(c) for c in a], "table": table, "signs": signs,
            "n_rhp": changes, "n_imag": n_imag, "repeated": repeated, "aux": aux_coeffs,
            "special": built["special"], "flags": built["flags"], "notes": notes,
            "margin": float(margin), "approx": bool(flushed) or ctx.approx}


def _root_bounds(a: np.ndarray):
    """``(clear_rhp, clear_lhp)``: numbers of computed roots clearly off the axis.

    A root counts as clearly in a half plane when ``|Re z| > 1e-6 |z|`` (well
    above the accuracy of :func:`numpy.roots`, even for double roots).
    ``None`` if the roots cannot be computed.
    """
    try:
        with np.errstate(all="ignore"):
            r = np.roots(a)
    except (ValueError, np.linalg.LinAlgError):  # pragma: no cover - defensive
        return None
    if len(r) != len(a) - 1 or not np.all(np.isfinite(r)):
        return None
    clear = np.abs(r.real) > 1e-6 * np.abs(r)
    return int(np.sum(clear & (r.real > 0))), int(np.sum(clear & (r.real < 0)))


def _consistent(res: dict, bounds: tuple) -> bool:
    n = len(res["coeffs"]) - 1
    rhp, lhp = bounds
    return res["n_rhp"] >= rhp and n - res["n_rhp"] - res["n_imag"] >= lhp


def _build(a: list, ctx: _Ctx, eps_val: float, E: int = 0) -> dict:
    """The Routh array of ``a`` (pairs value, derivative) as eps series, with bookkeeping.

    In floating-point mode (``not ctx.exact``) an eps substitution raises
    :class:`_NeedExact`.  In exact mode series keep ``ctx.nterms`` terms, and
    :class:`_NeedExact` means that was not enough (unless not ``ctx.strict``:
    then an entry that vanishes to every order kept is zero).  The
    coefficients are ``p / 2**E``: shown numbers are multiplied back.
    """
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
            raise _NeedExact  # a zero known only to finite order: need more terms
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
            rows[i] = [_mul(_Series.const(m - 2 * j), above[j], ctx)
                       for j in range(width(power))]
            flags[i] = "aux'"
            pivot_zero[i] = True
            what = ("is all zeros" if exact_zero else
                    "vanishes in the limit eps -> 0+ (a row of zeros)")
            special.append(
                f"row s^{power} {what}: replaced by the derivative of the auxiliary "
                f"polynomial {_poly_str([_ldexp(v, E) for v in _aux_coeffs(above, m, eps_val)])}"
                f" from row s^{m}")
        elif row[0].is_zero:
            if not ctx.exact:
                raise _NeedExact
            row[0] = _Series.eps()
            flags[i] = "eps"
            pivot_zero[i] = True
            special.append(f"row s^{power}: zero first-column entry (rest of the row "
                           "non-zero) replaced by eps, signs taken as eps -> 0+")

    def shown(r: list) -> list:
        return [_ldexp(e.at(eps_val), E) for e in r]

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
            num = _sub(_mul(b0, aj, ctx), _mul(a0, bj, ctx), ctx)
            new.append(_div(num, b0, ctx))
        rows.append(new)
        flags.append("")
        pivot_zero.append(False)
        fix(i)  # may also rescale rows[i - 1] (already shown) to its eps -> 0+ limit
        table.append(shown(rows[i]))
    return {"rows": rows, "table": table, "flags": flags, "special": special,
            "zero_rows": zero_rows, "pivot_zero": pivot_zero, "aux_row": aux_row}


def _term_sizes(a: np.ndarray) -> np.ndarray:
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
            raise ValueError("roots failed")
        return np.maximum(m, np.abs(a))
    except (ValueError, np.linalg.LinAlgError):
        # balance by s -> sigma s (first and last non-zero coefficient equal)
        nz = [k for k in range(n + 1) if a[k] != 0]
        mm = nz[-1]
        ls = (math.log2(abs(a[mm])) - math.log2(abs(a[0]))) / mm if mm > 0 else 0.0
        top = max(math.log2(abs(a[k])) - k * ls for k in nz)
        return np.array([_ldexp(1.0, int(round(top + k * ls))) for k in range(n + 1)])


def _ldexp(x: float, k: int) -> float:
    """``x * 2**k``, overflowing to +-inf instead of raising."""
    try:
        return math.ldexp(x, k)
    except OverflowError:
        return math.inf if x > 0 else -math.inf


def _healthy(rows: list) -> bool:
    """Whether every float entry (and derivative) stays well inside the range of floats."""
    for r in rows:
        for e in r:
            for v in list(e.c) + [_size(dv) for dv in e.d]:
                if v != 0 and not (1e-150 < abs(v) < 1e150):
                    return False
    return True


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
