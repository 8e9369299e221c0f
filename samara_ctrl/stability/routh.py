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
If a zero decision contradicts the numerically computed roots (a root
clearly off the imaginary axis counted on it, or the like), the array is
evaluated again with ``tol = 0``.

Two arithmetics (the ``exact`` option of :func:`routh_array`):

* floating point with a running error bound (the default path,
  :mod:`samara_ctrl.stability._routh_float`), for regular arrays and rows of
  zeros;
* exact rational arithmetic on the given coefficients, entries being
  truncated Laurent series in eps (:mod:`samara_ctrl.stability._routh_exact`),
  for eps substitutions, for zero tests that floating point cannot decide and
  for extreme dynamic ranges.  ``exact="auto"`` (the default) falls back to it
  only then; ``exact=True`` always uses it; ``exact=False`` never does, and
  raises instead.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field

import numpy as np

from ._routh_run import _consistent, _fmt, _plural, _poly_str, _root_bounds, _run
from samara_ctrl.errors import InputError
from samara_ctrl.results import JSONResult

__all__ = ["RouthResult", "routh_array"]

#: default tolerance of the zero tests (relative perturbation of the coefficients)
DEFAULT_TOL = 1e-15
#: default value of eps, relative to the largest |coefficient|
DEFAULT_EPS = 1e-6


# ----------------------------------------------------------------------
# result
# ----------------------------------------------------------------------
@dataclass(frozen=True)
class RouthResult(JSONResult):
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

    def _extra_dict(self) -> dict:
        """The row labels (``s^n`` ... ``s^0``) beside the fields.

        Entries that overflow the range of floats (only for coefficients
        spanning hundreds of orders of magnitude) are given as ``None`` by
        the JSON converter.
        """
        return {"row_labels": self.row_labels}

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
        raise InputError("coeffs must be a sequence of real numbers, got a string")
    try:
        seq = list(np.asarray(coeffs, dtype=object).ravel()) if np.ndim(coeffs) <= 1 else None
    except Exception as exc:  # pragma: no cover - exotic inputs
        raise InputError(f"coeffs must be a sequence of real numbers ({exc})") from None
    if seq is None:
        raise InputError(f"coeffs must be one-dimensional, got shape {np.shape(coeffs)}")
    if np.ndim(coeffs) == 0:
        raise InputError("coeffs must be a sequence of coefficients, got a scalar")
    if len(seq) == 0:
        raise InputError("coeffs is empty: need at least 2 coefficients (degree >= 1)")
    out = []
    for i, c in enumerate(seq):
        if isinstance(c, (bool, np.bool_)) or not isinstance(c, numbers.Number):
            raise InputError(f"coefficient {i} ({c!r}) is not a real number")
        if isinstance(c, numbers.Complex) and not isinstance(c, numbers.Real):
            if complex(c).imag != 0:
                raise InputError(f"coefficient {i} ({c!r}) is not real: the Routh test "
                                 "applies to real polynomials only")
            c = complex(c).real
        c = float(c)
        if not math.isfinite(c):
            raise InputError(f"coefficient {i} is not finite ({c!r})")
        out.append(c)
    if len(out) < 2:
        raise InputError(f"need at least 2 coefficients (degree >= 1), got {len(out)}")
    if out[0] == 0:
        raise InputError("leading coefficient is zero: strip leading zeros so that "
                         "coeffs[0] is the non-zero coefficient of the highest power")
    return np.array(out, dtype=float)


def routh_array(coeffs, *, eps: float | None = None, tol: float | None = None,
                exact: bool | str = "auto") -> RouthResult:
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
    exact : {"auto", True, False}, optional
        Arithmetic of the array.  ``"auto"`` (default): floating point with
        a running error bound, recomputed in exact rational arithmetic when
        a zero test is uncertain in floating point, a zero pivot needs an eps
        substitution, or the entries span too wide a range.  ``True``: exact
        arithmetic throughout (same signs and verdict; the shown numbers are
        correctly rounded).  ``False``: floating point only; a case that
        needs the exact arithmetic raises `ValueError` instead.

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
        zero leading coefficient; if `eps` is not a positive finite number,
        `tol` not a number in ``[0, 1)`` or `exact` not one of ``"auto"``,
        True, False; or, with ``exact=False``, if the array needs the exact
        arithmetic (the message says why, e.g. a zero pivot).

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
    >>> from samara_ctrl.stability import routh_array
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
        raise InputError(f"tol must be a finite number in [0, 1), got {tol!r}")
    tol = float(tol)
    if eps is None:
        eps_val = DEFAULT_EPS * scale
    else:
        if isinstance(eps, bool) or not (isinstance(eps, numbers.Real)
                                         and math.isfinite(eps) and eps > 0):
            raise InputError(f"eps must be a positive finite number, got {eps!r}")
        eps_val = float(eps)
    if not (isinstance(exact, bool) or exact == "auto"):
        raise InputError(f"exact must be 'auto', True or False, got {exact!r}")

    res = _run(a, tol, eps_val, exact)
    if res["approx"]:
        # the tolerance made decisions: check them against the numerically
        # computed roots, and fall back to exact arithmetic if they contradict
        # roots that are clearly off the imaginary axis
        bounds = _root_bounds(a)
        if bounds is not None and not _consistent(res, bounds):
            strict = _run(a, 0.0, eps_val, exact, fallible=True)
            if strict is not None and _consistent(strict, bounds):
                strict["notes"].append(
                    f"the zero tests at tol = {tol:.3g} contradicted the computed roots "
                    "(clearly off the imaginary axis): the array was evaluated exactly "
                    "(tol = 0) instead")
                res = strict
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
