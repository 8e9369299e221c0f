"""One evaluation of the Routh array (private to :mod:`samara_ctrl.stability.routh`).

:func:`_run` scales the polynomial by a power of two, flushes negligible
coefficients, draws the fixed perturbation directions of the zero tests,
and builds the array in floating point (:mod:`._routh_float`) or, when a
decision is uncertain or an eps substitution is needed, in exact rational
arithmetic (:mod:`._routh_exact`).  :func:`_root_bounds` and
:func:`_consistent` check a result against the numerically computed roots.
"""

from __future__ import annotations

import math

import numpy as np

from samara_ctrl.errors import InputError

from . import _routh_exact, _routh_float
from ._routh_float import NDIR, _NeedExact, ldexp, term_sizes

_FMAX = 1.7976931348623157e308
_SEED = 20240613          # fixed: results are reproducible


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


def _run(a: np.ndarray, tol: float, eps_val: float, exact, fallible: bool = False):
    """One evaluation of the array at tolerance ``tol`` (see :func:`routh_array`).

    ``exact`` chooses the arithmetic.  With ``exact=False`` a case that needs
    the exact arithmetic raises `ValueError`, or returns ``None`` if
    ``fallible``.
    """
    n = len(a) - 1
    notes: list = []
    # work on p / 2**E (exact), so that entries and derivatives stay near 1
    big = max(range(n + 1), key=lambda k: abs(a[k]))
    E = math.frexp(a[big])[1]
    a_s = np.array([math.ldexp(float(x), -E) for x in a])
    if a_s[0] == 0.0:
        raise InputError(
            f"the coefficients span more than floating point can hold at once (leading "
            f"coefficient {float(a[0]):.3g} against the largest {float(a[big]):.3g}): rescale "
            f"the polynomial's variable (s -> k s) so that its coefficients are closer in size")
    eps_s = math.ldexp(eps_val, -E)
    sizes = term_sizes(a_s)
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
    dirs = rng.uniform(0.5, 1.5, (n + 1, NDIR)) * rng.choice([-1.0, 1.0], (n + 1, NDIR))
    dirs = [row * sz for row, sz in zip(dirs, sizes)]
    a_s = [float(x) for x in a_s]
    try:
        if exact is True:
            raise _NeedExact("exact=True")
        built = _routh_float.build(a_s, dirs, tol, eps_s, E)
    except _NeedExact as exc:
        # eps substitutions, undecidable zero tests or an extreme dynamic
        # range: exact rational arithmetic on the given floats
        if exact is False:
            if fallible:
                return None
            raise InputError(f"routh_array(exact=False) cannot evaluate this array in "
                             f"floating point: {exc}; use exact='auto' (the default) or "
                             "exact=True") from None
        built = _routh_exact.build(a_s, dirs, tol, eps_s, E)
    table, signs, aux_row = built["table"], built["signs"], built["aux_row"]
    special = [_special_text(sc, E) for sc in built["special"]]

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
        aux_coeffs = [ldexp(v, E) for v in built["aux"]]
        sub = signs[aux_row:]
        n_rhp_aux = sum(1 for s, t in zip(sub, sub[1:]) if s * t < 0)
        n_imag = m - 2 * n_rhp_aux
        repeated = len(built["zero_rows"]) > 1
        if n_imag > 0 and repeated and n_rhp_aux == 0:
            notes.append("a second row of zeros below the first: the auxiliary polynomial "
                         "has repeated roots, i.e. repeated imaginary-axis roots")

    margin_col = [0.0 if pz else v for v, pz in zip(built["pivots"], built["pivot_zero"])]
    margin = min(max(min(margin_col) / max(abs(v) for v in a_s), -_FMAX), _FMAX)
    return {"coeffs": [float(c) for c in a], "table": table, "signs": signs,
            "n_rhp": changes, "n_imag": n_imag, "repeated": repeated, "aux": aux_coeffs,
            "special": special, "flags": built["flags"], "notes": notes,
            "margin": float(margin), "approx": bool(flushed) or built["approx"]}


def _special_text(sc: tuple, E: int) -> str:
    """The sentence of one special case recorded by a builder."""
    if sc[0] == "eps":
        return (f"row s^{sc[1]}: zero first-column entry (rest of the row non-zero) "
                "replaced by eps, signs taken as eps -> 0+")
    _, power, exact_zero, aux, m = sc
    what = "is all zeros" if exact_zero else "vanishes in the limit eps -> 0+ (a row of zeros)"
    return (f"row s^{power} {what}: replaced by the derivative of the auxiliary polynomial "
            f"{_poly_str([ldexp(v, E) for v in aux])} from row s^{m}")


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
