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
entry carries, besides its value, its derivative along a fixed perturbation
of the coefficients of relative size 1 (normwise, after balancing the
coefficients by a frequency scaling ``s -> sigma s``).  An entry counts as
zero when ``|value| <= tol * |derivative|``: a relative perturbation of the
coefficients of size ``tol`` could make it vanish.  Regular arrays are
computed in floating point with a running error bound; whenever a decision
is not certain in floating point, or an eps substitution is needed, the
array is recomputed in exact rational arithmetic on the given coefficients.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np

__all__ = ["RouthResult", "routh_array"]

#: default tolerance of the zero tests (relative perturbation of the coefficients)
DEFAULT_TOL = 1e-12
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


# ----------------------------------------------------------------------
# truncated Laurent series in eps, with derivatives and error bounds
# ----------------------------------------------------------------------
class _Series:
    """``eps**val * sum_k c[k] eps**k``, known up to (excluding) ``eps**prec``.

    ``c[0] != 0`` unless the series is zero (``c == []``: the value is known
    to vanish up to order ``prec``).  ``d[k]`` is the derivative of ``c[k]``
    along the perturbation of the coefficients, ``e[k]`` a bound on the
    rounding error of ``c[k]`` (floating-point mode; 0 in exact mode).
    Exact constants have ``prec >= _EXACT``.
    """

    __slots__ = ("val", "c", "d", "e", "prec")

    def __init__(self, val: int, c: list, d: list, e: list, prec: int):
        self.val, self.c, self.d, self.e = val, c, d, e
        self.prec = min(prec, _INF)

    @classmethod
    def const(cls, x, dx=0, ex=0) -> "_Series":
        return cls(0, [x], [dx], [ex], _INF) if x != 0 else cls.zero()

    @classmethod
    def zero(cls, prec: int = _INF) -> "_Series":
        return cls(prec, [], [], [], prec)

    @classmethod
    def eps(cls) -> "_Series":
        return cls(1, [1], [0], [0], _INF)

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
        """(value, derivative, error) of the coefficient of ``eps**k``."""
        i = k - self.val
        if 0 <= i < len(self.c):
            return self.c[i], self.d[i], self.e[i]
        return 0, 0, 0

    def __repr__(self) -> str:  # pragma: no cover - debugging aid
        return f"_Series(val={self.val}, c={self.c}, prec={self.prec})"


def _conv(x: list, y: list, n: int) -> list:
    """First ``n`` coefficients of the product of two coefficient lists."""
    out = []
    for k in range(min(n, len(x) + len(y) - 1)):
        lo, hi = max(0, k - len(y) + 1), min(k, len(x) - 1)
        out.append(sum(x[i] * y[k - i] for i in range(lo, hi + 1)))
    return out


def _pad(x: list, n: int) -> list:
    return (list(x) + [0] * n)[:n]


def _to_float(v) -> float:
    """``float(v)``, overflowing to +-inf instead of raising; no negative zero."""
    try:
        return float(v) + 0.0
    except OverflowError:
        return math.inf if v > 0 else -math.inf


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
    c = _conv(x.c, y.c, n)
    d = [p + q for p, q in zip(_pad(_conv(x.d, y.c, n), n), _pad(_conv(x.c, y.d, n), n))]
    if ctx.exact:
        e = [0] * len(c)
    else:
        ax, ay = [abs(v) for v in x.c], [abs(v) for v in y.c]
        e = [p + q + _U * r for p, q, r in zip(_pad(_conv(ax, y.e, n), n),
                                               _pad(_conv(x.e, ay, n), n),
                                               _pad(_conv(ax, ay, n), n))]
    return _trim(val, _pad(c, n), d, e, prec)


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
        if ctx.exact:
            er = 0
            if r != 0 and abs(r) <= tol * abs(dr):
                r = dr = 0
        else:
            er = xe + ye + _U * abs(r)
            if abs(r) + er <= tol * abs(dr):
                r = dr = er = 0            # certainly negligible
            elif abs(r) - er <= tol * abs(dr):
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
        q = [ci / y0 for ci in x.c]
        dq = [(di - qi * dy0) / y0 for di, qi in zip(x.d, q)]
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
    t = [p - r for p, r in zip(_pad(x.d, n), _pad(_conv(q, _pad(y.d, n), n), n))]
    dq = _pad(_conv(t, inv, n), n)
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
        coefficient (a negative one is normalised, see `notes`).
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
        coefficients (default ``1e-10``).  An entry is zero when a
        perturbation of the (balanced) coefficients of relative size `tol`
        could make it vanish, so rounded data (e.g. ``numpy.poly`` of
        imaginary roots) keeps its exact structure.  Roots within about
        `tol` (relatively) of the imaginary axis may be reported on it.
        ``tol=0`` makes every test exact.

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
    * Coefficients that are negligible (below `tol` relative to the others
      after balancing) are treated as zero, with a note.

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

    exps, flushed = _balance(a, tol)
    if flushed:
        notes.append("negligible coefficient(s) treated as zero (below tol after balancing "
                     "the coefficients by a frequency scaling s -> sigma s): "
                     + ", ".join(f"s^{n - k} ({_fmt(float(a[k]))})" for k in flushed))
        a = a.copy()
        a[flushed] = 0.0

    k_origin = 0
    while a[n - k_origin] == 0:
        k_origin += 1
    if k_origin:
        notes.append("zero constant coefficient: s = 0 is a root"
                     + (f" of multiplicity {k_origin}" if k_origin > 1 else "")
                     + " -> not asymptotically stable")

    # perturbation direction: random signs and sizes, of the balanced magnitude
    rng = np.random.default_rng(_SEED)
    dirs = rng.uniform(0.5, 1.5, n + 1) * rng.choice([-1.0, 1.0], n + 1)
    try:
        fa = [(float(x), math.ldexp(float(r), k)) for x, r, k in zip(a, dirs, exps)]
        built = _build(fa, _Ctx(False, tol), eps_val)
        if not _healthy(built["rows"]):
            raise _NeedExact
    except (_NeedExact, OverflowError):
        # eps substitutions, undecidable zero tests or an extreme dynamic
        # range: exact rational arithmetic on the given floats
        ea = [(Fraction(float(x)), Fraction(float(r)) * Fraction(2) ** k)
              for x, r, k in zip(a, dirs, exps)]
        ftol = Fraction(tol)
        try:
            built = _build(ea, _Ctx(True, ftol, n + 4), eps_val)
        except _NeedExact:
            # an entry vanished to every order kept: try twice as many orders,
            # and take what still vanishes as zero
            built = _build(ea, _Ctx(True, ftol, 2 * n + 8, strict=False), eps_val)
    rows, table, flags = built["rows"], built["table"], built["flags"]
    special = built["special"]
    zero_rows, pivot_zero, aux_row = built["zero_rows"], built["pivot_zero"], built["aux_row"]

    signs = [r[0].sign for r in rows]
    changes = sum(1 for s, t in zip(signs, signs[1:]) if s * t < 0)
    first = [r[0] for r in table]
    # limit signs should agree with the displayed values, else eps is too large
    if any(s != (1 if v > 0 else -1 if v < 0 else 0) for s, v in zip(signs, first)):
        notes.append(f"eps = {eps_val:.3g} is too large for the displayed table to show the "
                     "limit signs; the signs used are the exact limits eps -> 0+")

    n_rhp = changes
    aux_coeffs = None
    n_imag = 0
    repeated = False
    if aux_row is not None:
        m = n - aux_row
        aux_coeffs = _aux_coeffs(rows[aux_row], m, eps_val)
        sub = signs[aux_row:]
        n_rhp_aux = sum(1 for s, t in zip(sub, sub[1:]) if s * t < 0)
        n_imag = m - 2 * n_rhp_aux
        repeated = len(zero_rows) > 1
        if n_imag > 0 and repeated and n_rhp_aux == 0:
            notes.append("a second row of zeros below the first: the auxiliary polynomial "
                         "has repeated roots, i.e. repeated imaginary-axis roots")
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

    margin_col = [0.0 if pz else v for v, pz in zip(first, pivot_zero)]
    margin = min(max(min(margin_col) / scale, -_FMAX), _FMAX)

    return RouthResult(
        coeffs=[float(c) for c in a],
        table=table,
        first_column=first,
        signs=signs,
        sign_changes=changes,
        n_rhp=n_rhp,
        n_imag_axis=n_imag,
        n_lhp=n_lhp,
        stable=stable,
        marginal=marginal,
        verdict=verdict,
        special_cases=special,
        notes=notes,
        aux_polynomial=aux_coeffs,
        min_first_column_margin=float(margin),
        eps=eps_val,
        row_flags=flags,
    )


def _build(a: list, ctx: _Ctx, eps_val: float) -> dict:
    """The Routh array of ``a`` (pairs value, derivative) as eps series, with bookkeeping.

    In floating-point mode (``not ctx.exact``) an eps substitution raises
    :class:`_NeedExact`.  In exact mode series keep ``ctx.nterms`` terms, and
    :class:`_NeedExact` means that was not enough (unless not ``ctx.strict``:
    then an entry that vanishes to every order kept is zero).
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
                f"polynomial {_poly_str(_aux_coeffs(above, m, eps_val))} from row s^{m}")
        elif row[0].is_zero:
            if not ctx.exact:
                raise _NeedExact
            row[0] = _Series.eps()
            flags[i] = "eps"
            pivot_zero[i] = True
            special.append(f"row s^{power}: zero first-column entry (rest of the row "
                           "non-zero) replaced by eps, signs taken as eps -> 0+")

    def shown(r: list) -> list:
        return [e.at(eps_val) for e in r]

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


def _balance(a: np.ndarray, tol: float) -> tuple:
    """Balanced magnitudes (as powers of two) and negligible coefficients.

    The frequency scaling ``s -> sigma s`` (``a_k -> a_k sigma**(-k)``) makes
    the leading and the last non-zero coefficient equal in magnitude.  Returns
    ``(exps, flushed)``: ``2**exps[k]`` is the size of a relative perturbation
    of the balanced coefficient vector, mapped back to ``a_k``; ``flushed``
    lists the coefficients below ``tol`` times that (never the leading one).
    Computed with logarithms, so that nothing overflows.
    """
    n = len(a) - 1
    nz = [k for k in range(n + 1) if a[k] != 0]
    m = nz[-1]
    log_sigma = (math.log2(abs(a[m])) - math.log2(abs(a[0]))) / m if m > 0 else 0.0
    top = max(math.log2(abs(a[k])) - k * log_sigma for k in nz)
    exps = [int(round(top + k * log_sigma)) for k in range(n + 1)]
    if tol <= 0:
        return exps, []
    cut = math.log2(tol)
    flushed = [k for k in nz if k > 0
               and math.log2(abs(a[k])) - k * log_sigma <= top + cut]
    return exps, flushed


def _healthy(rows: list) -> bool:
    """Whether every float entry (and derivative) stays well inside the range of floats."""
    for r in rows:
        for e in r:
            for v in list(e.c) + list(e.d):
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
