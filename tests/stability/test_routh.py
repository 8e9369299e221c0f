"""Tests of the Routh-Hurwitz test (:mod:`samara_ctrl.stability.routh`)."""

import json
import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from samara_ctrl.stability import RouthResult, routh_array


# ----------------------------------------------------------------------
# textbook cases
# ----------------------------------------------------------------------
@pytest.mark.parametrize(
    "coeffs, n_rhp, n_imag, stable, marginal",
    [
        ([1, 2, 3, 1], 0, 0, True, False),                   # s^3+2s^2+3s+1
        ([1, 1, 2, 8], 2, 0, False, False),                  # s^3+s^2+2s+8
        ([1, 1, 2, 2, 3], 2, 0, False, False),               # zero pivot at s^2
        ([1, 2, 2, 4, 1, 2], 0, 4, False, False),            # (s+2)(s^2+1)^2: zero rows
        ([1, 0, 5, 0, 4], 0, 4, False, True),                # (s^2+1)(s^2+4)
        ([1, 0, 1], 0, 2, False, True),                      # s^2 + 1
        ([1, 1, 0], 0, 1, False, True),                      # s(s+1)
        ([1, 1, 0, 0], 0, 2, False, False),                  # s^2(s+1): double root at 0
        ([1, 0, 1, 1], 2, 0, False, False),                  # s^3+s+1: zero pivot at s^2
        ([1, 0, 0, 0, -1], 1, 2, False, False),              # s^4 - 1 = (s^2-1)(s^2+1)
        ([1, 1, -4, -4], 1, 0, False, False),                # (s+1)(s^2-4): mirrored roots
        ([2, 3], 0, 0, True, False),
        ([1, -1], 1, 0, False, False),
        ([1, 0], 0, 1, False, True),                         # s
        ([1, 6, 11, 6], 0, 0, True, False),                  # (s+1)(s+2)(s+3)
    ],
)
def test_textbook_cases(coeffs, n_rhp, n_imag, stable, marginal):
    r = routh_array(coeffs)
    assert isinstance(r, RouthResult)
    assert r.n_rhp == r.sign_changes == n_rhp
    assert r.n_imag_axis == n_imag
    assert r.n_lhp == len(coeffs) - 1 - n_rhp - n_imag
    assert r.stable is stable
    assert r.marginal is marginal
    assert (r.min_first_column_margin > 0) is stable
    assert len(r.table) == len(r.signs) == len(r.first_column) == len(coeffs)
    if n_rhp == 0 and n_imag == 0:
        assert r.verdict == f"stable: all {len(coeffs)} first-column entries positive"
    else:
        assert r.verdict.startswith(("unstable", "marginally stable"))


def test_stable_third_order_values():
    r = routh_array([1, 2, 3, 1])
    assert r.table == [[1.0, 3.0], [2.0, 1.0], [2.5], [1.0]]
    assert r.signs == [1, 1, 1, 1]
    assert r.special_cases == []
    assert r.aux_polynomial is None
    assert r.min_first_column_margin == pytest.approx(1 / 3)


def test_two_rhp_roots_verdict():
    r = routh_array([1, 1, 2, 8])
    assert r.first_column == [1.0, 1.0, -6.0, 8.0]
    assert r.signs == [1, 1, -1, 1]
    assert r.verdict == "unstable: 2 sign changes -> 2 roots in the right half plane"
    assert r.min_first_column_margin == pytest.approx(-6 / 8)


def test_single_sign_change_grammar():
    r = routh_array([1, 1, -4, -4])
    assert "1 sign change -> 1 root in" in r.verdict


def test_fourth_order_table_entry_by_entry():
    # s^4 + 2 s^3 + 3 s^2 + 4 s + 5, by hand:
    #   s^4 | 1  3  5
    #   s^3 | 2  4
    #   s^2 | (2*3 - 1*4)/2 = 1   (2*5 - 1*0)/2 = 5
    #   s^1 | (1*4 - 2*5)/1 = -6
    #   s^0 | 5
    r = routh_array([1, 2, 3, 4, 5])
    expected = [[1, 3, 5], [2, 4], [1, 5], [-6], [5]]
    assert len(r.table) == len(expected)
    for row, exp in zip(r.table, expected):
        assert len(row) == len(exp)
        for v, e in zip(row, exp):
            assert v == pytest.approx(e, abs=1e-12)
    assert r.row_labels == ["s^4", "s^3", "s^2", "s^1", "s^0"]
    assert r.signs == [1, 1, 1, -1, 1]
    assert r.n_rhp == 2
    text = str(r)
    lines = text.splitlines()
    rows = [ln for ln in lines if ln.startswith("s^")]
    assert [ln.split("|")[0].strip() for ln in rows] == ["s^4", "s^3", "s^2", "s^1", "s^0"]
    for ln, exp in zip(rows, expected):
        cells = [float(x) for x in ln.split("|")[1].split()]
        assert cells == pytest.approx(exp)
    assert [ln.split("|")[2].strip() for ln in rows] == ["+", "+", "+", "-", "+"]
    assert lines[-1] == r.verdict == "unstable: 2 sign changes -> 2 roots in the right half plane"
    assert "first-column signs: + + + - +" in text


def test_zero_pivot_eps_table_and_limit_signs():
    # s^4 + s^3 + 2 s^2 + 2 s + 3: s^2 row is [0, 3] -> [eps, 3]
    # s^1 = (eps*2 - 1*3)/eps = 2 - 3/eps -> -inf, s^0 = 3
    for eps in (1e-3, 1e-6, 1e-9):
        r = routh_array([1, 1, 2, 2, 3], eps=eps)
        assert r.table[2] == pytest.approx([eps, 3.0])
        assert r.table[3][0] == pytest.approx(2 - 3 / eps)
        assert r.table[4] == pytest.approx([3.0])
        assert r.signs == [1, 1, 1, -1, 1]
        assert r.n_rhp == 2 and r.n_imag_axis == 0
        assert r.row_flags[2] == "eps"
        assert len(r.special_cases) == 1 and "eps" in r.special_cases[0]
        assert "s^2" in r.special_cases[0]
    assert "zero pivot -> eps" in str(r)


def test_signs_are_exact_limits_not_numerical_values():
    # with a huge display eps the numbers may show wrong signs, the counted ones do not
    r = routh_array([1, 1, 2, 2, 3], eps=10.0)
    assert r.signs == [1, 1, 1, -1, 1]
    assert r.table[3][0] > 0  # 2 - 3/10
    assert r.n_rhp == 2
    assert any("too large" in n for n in r.notes)


def test_zero_row_auxiliary_polynomial():
    # s^5 + 2s^4 + 2s^3 + 4s^2 + s + 2 = (s + 2)(s^2 + 1)^2
    r = routh_array([1, 2, 2, 4, 1, 2])
    assert r.aux_polynomial == [2.0, 0.0, 4.0, 0.0, 2.0]
    # s^3 row replaced by d/ds (2 s^4 + 4 s^2 + 2) = 8 s^3 + 8 s
    assert r.table[2] == pytest.approx([8.0, 8.0])
    assert r.table[3] == pytest.approx([2.0, 2.0])   # (8*4 - 2*8)/8, (8*2 - 0)/8
    assert r.row_flags == ["", "", "aux'", "", "aux'", ""]
    assert r.n_imag_axis == 4 and r.n_rhp == 0
    assert not r.stable and not r.marginal           # repeated roots +-j
    assert "repeated" in r.verdict
    assert any("all zeros" in sc and "s^3" in sc for sc in r.special_cases)


def test_all_roots_on_imaginary_axis_marginal():
    r = routh_array([1, 0, 5, 0, 4])
    assert r.aux_polynomial == [1.0, 0.0, 5.0, 0.0, 4.0]
    assert r.table == [[1, 5, 4], [4, 10], [2.5, 4], [3.6], [4]]
    assert r.n_imag_axis == 4 and r.n_lhp == 0
    assert not r.stable and r.marginal
    assert r.verdict.startswith("marginally stable")
    assert r.min_first_column_margin == 0.0


def test_s_squared_plus_one():
    r = routh_array([1, 0, 1])
    assert r.table == [[1.0, 1.0], [2.0], [1.0]]
    assert r.aux_polynomial == [1.0, 0.0, 1.0]
    assert r.n_imag_axis == 2 and r.marginal and not r.stable


def test_zero_constant_coefficient():
    r = routh_array([1, 1, 0])       # s (s + 1)
    assert not r.stable
    assert r.n_imag_axis == 1 and r.n_lhp == 1 and r.n_rhp == 0
    assert any("s = 0" in n for n in r.notes)
    assert r.aux_polynomial == [1.0, 0.0]
    assert r.min_first_column_margin <= 0
    r2 = routh_array([1, 3, 2, 0, 0])  # s^2 (s + 1)(s + 2): double root at 0
    assert not r2.stable and not r2.marginal
    assert r2.n_imag_axis == 2 and r2.n_lhp == 2
    assert any("multiplicity 2" in n for n in r2.notes)


def test_hidden_zero_row_after_eps():
    # (s^2 + 1)(s^3 + s + 1): eps at s^4, then a row that vanishes only as eps -> 0
    p = np.polymul([1, 0, 1], [1, 0, 1, 1])
    r = routh_array(p)
    assert (r.n_rhp, r.n_imag_axis, r.n_lhp) == (2, 2, 1)
    p = np.polymul([1, 0, 1], [1, 1, 2, 2, 3])
    r = routh_array(p)
    assert (r.n_rhp, r.n_imag_axis, r.n_lhp) == (2, 2, 2)


def test_rounded_roots_still_show_imaginary_axis():
    # numpy.poly of non-representable roots: exact cancellations become near-zero
    roots = [0.3j, -0.3j, -0.1, 2.0, -3 + 1j, -3 - 1j]
    r = routh_array(np.real(np.poly(roots)))
    assert (r.n_rhp, r.n_imag_axis, r.n_lhp) == (1, 2, 3)


def test_rounded_zero_pivot_with_imaginary_roots():
    # zero pivot built from non-representable decimals, times (s^2 + 0.09)
    q = [1.0, 0.1, 0.3, 0.1 * 0.3, 0.7]
    p = np.polymul(q, [1.0, 0.0, 0.09])
    rq = np.roots(q)
    r = routh_array(p)
    assert r.n_rhp == int(np.sum(rq.real > 0))
    assert r.n_imag_axis == 2
    assert any("eps" in sc for sc in r.special_cases)


def test_extreme_dynamic_range_does_not_overflow():
    # s^3 + d s^2 + 1 has 2 RHP roots for every small d != 0; the standard
    # array holds -1/d, which overflows for d ~ 1e-309
    for d in (2.2e-309, -2.2e-309, 1e-200, 1e-20, -1e-20):
        r = routh_array([1.0, d, 0.0, 1.0])
        assert r.n_rhp == 2
        json.dumps(r.to_dict(), allow_nan=False)
    # the same with a coefficient that is not negligible: exact arithmetic
    r = routh_array([1e-170, 1.0, 1.0])
    assert r.stable
    r = routh_array([1e200, 2e200, 1e200 * 0.5])
    assert r.stable and r.table[1] == [2e200]


def test_legitimately_small_coefficient_is_kept():
    # s^7 + 1e-9 s^4 + s^2 + 1: the eps array holds 1/1e-9 terms that cancel
    # exactly; a relative-cancellation zero test would call the result zero
    c = [1.0, 0.0, 0.0, 1e-9, 0.0, 1.0, 0.0, 1.0]
    roots = np.roots(c)
    r = routh_array(c)
    assert r.n_rhp == int(np.sum(roots.real > 0)) == 4
    assert r.n_imag_axis == 0


def test_negligible_coefficient_is_dropped_with_note():
    r = routh_array([1.0, 0.0, 0.0, 2.6e-86, 0.0, 1.0, 0.0, 1.0])
    assert any("negligible" in n for n in r.notes)
    assert r.coeffs[3] == 0.0
    assert r.n_rhp == 4 and r.n_imag_axis == 0


def test_tolerance_checked_against_roots():
    # with a coarse tol the damping term 1e-5 s is dropped; the roots
    # -5e-6 +- 1j are clearly off the axis, so the exact array is used
    r = routh_array([1.0, 1e-5, 1.0], tol=1e-3)
    assert r.stable and r.n_lhp == 2
    assert any("contradicted" in n for n in r.notes)
    # a root 1e-8 (relatively) off the axis is within the tolerance
    r = routh_array([1.0, 2e-8, 1.0], tol=1e-3)
    assert r.marginal and r.n_imag_axis == 2
    # exact arithmetic on request
    assert routh_array([1.0, 2e-8, 1.0], tol=0).stable


def test_negative_leading_coefficient_normalised():
    r = routh_array([-1, -2, -3])
    assert r.coeffs == [1.0, 2.0, 3.0]
    assert r.stable
    assert any("negative" in n for n in r.notes)
    assert routh_array([-1, 1, 2]).n_rhp == 1   # -(s^2 - s - 2) = -(s-2)(s+1)


def test_positive_scaling_invariance():
    base = routh_array([1, 1, 2, 2, 3])
    for k in (1e-8, 3.0, 1e8):
        r = routh_array(np.array([1, 1, 2, 2, 3]) * k)
        assert r.signs == base.signs and r.n_rhp == base.n_rhp


def test_to_dict_json_ready():
    for c in ([1, 2, 3, 4, 5], [1, 1, 2, 2, 3], [1, 2, 2, 4, 1, 2], np.array([1.0, 0.0, 1.0])):
        d = routh_array(c).to_dict()
        text = json.dumps(d, allow_nan=False)
        back = json.loads(text)
        assert back["n_rhp"] == d["n_rhp"]
        for row in d["table"]:
            assert all(type(v) is float for v in row)
        assert all(type(v) is float for v in d["coeffs"] + d["first_column"])
        assert all(type(s) is int for s in d["signs"])
        assert type(d["min_first_column_margin"]) is float
        assert type(d["stable"]) is bool


def test_accepts_numpy_and_complex_with_zero_imag():
    r = routh_array(np.poly([-1, -2 + 1j, -2 - 1j]))
    assert r.stable
    r = routh_array(np.array([1 + 0j, 2 + 0j, 1 + 0j]))
    assert r.stable and r.coeffs == [1.0, 2.0, 1.0]


# ----------------------------------------------------------------------
# bad inputs
# ----------------------------------------------------------------------
@pytest.mark.parametrize(
    "coeffs, match",
    [
        ([], "empty"),
        ([3.0], "at least 2"),
        ([0, 1, 2], "leading coefficient is zero"),
        ([1, float("nan"), 2], "not finite"),
        ([1, 2, float("inf")], "not finite"),
        ([1, 1j, 2], "not real"),
        ([[1, 2], [3, 4]], "one-dimensional"),
        ("123", "string"),
        ([1, "a"], "not a real number"),
        ([1, None], "not a real number"),
        (5.0, "scalar"),
    ],
)
def test_bad_inputs(coeffs, match):
    with pytest.raises(ValueError, match=match):
        routh_array(coeffs)


@pytest.mark.parametrize("eps", [0.0, -1e-6, float("nan"), float("inf")])
def test_bad_eps(eps):
    with pytest.raises(ValueError, match="eps must be a positive finite number"):
        routh_array([1, 2, 3], eps=eps)


@pytest.mark.parametrize("tol", [-1e-3, 1.0, float("nan"), "0.1"])
def test_bad_tol(tol):
    with pytest.raises(ValueError, match="tol must be a finite number"):
        routh_array([1, 2, 3], tol=tol)


# ----------------------------------------------------------------------
# properties
# ----------------------------------------------------------------------
_mag = st.floats(min_value=0.1, max_value=10.0)
_real_root = st.tuples(st.sampled_from([-1.0, 1.0]), _mag).map(lambda t: t[0] * t[1])
# |Re z| / |z| = |u| >= 1e-3: bounded away from the imaginary axis, relatively
_cos = st.one_of(st.just(1e-3), st.floats(min_value=1e-3, max_value=1.0))
_pair = st.tuples(st.sampled_from([-1.0, 1.0]), _cos, _mag).map(
    lambda t: t[2] * complex(t[0] * t[1], math.sqrt(1.0 - t[1] ** 2)))


@settings(max_examples=200, deadline=None)
@given(reals=st.lists(_real_root, max_size=4), pairs=st.lists(_pair, max_size=3),
       lead=st.floats(min_value=-5.0, max_value=5.0).filter(lambda x: abs(x) > 0.1))
def test_rhp_count_matches_constructed_roots(reals, pairs, lead):
    roots = list(reals) + [z for p in pairs for z in (p, p.conjugate())]
    assume(len(roots) >= 1)
    coeffs = lead * np.real(np.poly(roots))
    r = routh_array(coeffs)
    n_pos = sum(1 for z in roots if np.real(z) > 0)
    assert r.n_rhp == n_pos
    assert r.n_imag_axis == 0
    assert r.stable == all(np.real(z) < 0 for z in roots)
    assert (r.min_first_column_margin > 0) == r.stable
    assert r.n_lhp == len(roots) - n_pos


@settings(max_examples=150, deadline=None)
@given(st.lists(st.floats(min_value=-10.0, max_value=10.0), min_size=2, max_size=9))
def test_rhp_count_matches_numpy_roots(coeffs):
    assume(abs(coeffs[0]) > 0.1)
    roots = np.roots(coeffs)
    assume(len(roots) == len(coeffs) - 1)
    assume(all(abs(z.real) > 1e-2 * max(1.0, abs(z)) for z in roots))
    r = routh_array(coeffs)
    assert r.n_rhp == int(np.sum(roots.real > 0))
    assert r.n_imag_axis == 0
    assert r.stable == bool(np.all(roots.real < 0))


@settings(max_examples=100, deadline=None)
@given(a=st.integers(1, 3), b=st.integers(-3, 3),
       tail=st.lists(st.integers(-3, 3), min_size=1, max_size=3),
       factors=st.lists(st.sampled_from(["jw1", "jw2", "mirror", "origin"]), max_size=2))
def test_special_cases_against_numpy(a, b, tail, factors):
    # q = s^n + a s^(n-1) + b s^(n-2) + a b s^(n-3) + ...: a zero pivot at s^(n-2);
    # times factors with roots symmetric about the origin (rows of zeros)
    q = [1.0, float(a), float(b), float(a * b)] + [float(t) for t in tail]
    if q[-1] == 0:
        q[-1] = 1.0
    rq = np.roots(q)
    assume(np.min(np.abs(rq.real)) > 1e-3)
    extra = {"jw1": ([1, 0, 1], [1j, -1j]), "jw2": ([1, 0, 4], [2j, -2j]),
             "mirror": ([1, 0, -4], [2.0, -2.0]), "origin": ([1, 0], [0.0])}
    p, roots = np.array(q), list(rq)
    for f in factors:
        p = np.polymul(p, extra[f][0])
        roots += extra[f][1]
    re = np.real(roots)
    r = routh_array(p)
    assert r.n_rhp == int(np.sum(re > 1e-9))
    assert r.n_imag_axis == int(np.sum(np.abs(re) <= 1e-9))
    assert not r.stable or (r.n_rhp == 0 and r.n_imag_axis == 0)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.integers(-3, 3), min_size=2, max_size=8),
       st.floats(min_value=1e-9, max_value=1e-4))
def test_verdict_independent_of_eps(coeffs, eps):
    assume(coeffs[0] != 0)
    r1 = routh_array(coeffs)
    r2 = routh_array(coeffs, eps=eps)
    assert r1.signs == r2.signs
    assert (r1.n_rhp, r1.n_imag_axis, r1.stable, r1.marginal) == \
        (r2.n_rhp, r2.n_imag_axis, r2.stable, r2.marginal)


# ----------------------------------------------------------------------
# the two arithmetics (exact="auto" | True | False)
# ----------------------------------------------------------------------
def _same_verdict(r1, r2, rel=1e-12):
    assert r1.signs == r2.signs
    assert (r1.n_rhp, r1.n_imag_axis, r1.n_lhp, r1.stable, r1.marginal, r1.verdict) == \
        (r2.n_rhp, r2.n_imag_axis, r2.n_lhp, r2.stable, r2.marginal, r2.verdict)
    assert r1.row_flags == r2.row_flags and r1.special_cases == r2.special_cases
    for a, b in zip(r1.table, r2.table) if rel is not None else ():
        assert a == pytest.approx(b, rel=rel, abs=rel * max(map(abs, a + b)))


@settings(max_examples=100, deadline=None)
@given(st.lists(st.floats(min_value=-10.0, max_value=10.0), min_size=2, max_size=9))
def test_exact_and_default_agree_on_regular_polynomials(coeffs):
    """Where floating point can decide alone, all three settings give the same answer."""
    assume(abs(coeffs[0]) > 0.1)
    default = routh_array(coeffs)
    try:
        floats = routh_array(coeffs, exact=False)
    except ValueError as exc:        # a case floating point cannot decide: it says so
        assert "exact=False" in str(exc)
        return
    exact = routh_array(coeffs, exact=True)
    assert (floats.signs, floats.verdict) == (default.signs, default.verdict)
    # same decisions; the numbers of an ill-conditioned float table may lose
    # digits by cancellation (the error bound keeps the signs right)
    _same_verdict(default, exact, rel=None)


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(st.floats(0.1, 5.0), st.floats(0.0, 5.0), st.booleans()),
                min_size=1, max_size=4))
def test_exact_and_float_agree_on_well_conditioned_polynomials(roots):
    """Roots clearly off the imaginary axis: the float path decides alone, to 1e-9.

    Roots mirrored across the imaginary axis (``z`` and ``-conj(z)``, e.g.
    ``-1 +- j`` with ``1 +- j``) make a zero pivot, which only the exact
    arithmetic can resolve, so the real parts are kept apart.
    """
    mags = sorted(re for re, _, _ in roots)
    assume(all(b - a > 0.05 for a, b in zip(mags, mags[1:])))
    zs = []
    for re, im, rhp in roots:
        z = complex(re if rhp else -re, im)
        zs += [z, z.conjugate()] if im > 0.1 else [complex(z.real)]
    coeffs = np.real(np.poly(zs))
    floats = routh_array(coeffs, exact=False)
    _same_verdict(routh_array(coeffs), floats, rel=0.0)
    _same_verdict(floats, routh_array(coeffs, exact=True), rel=1e-9)


@pytest.mark.parametrize("coeffs", [[1, 2, 3, 1], [1, 6, 11, 6], [1, 1, 2, 8],
                                    [1, 2, 2, 4, 1, 2], [1, 0, 5, 0, 4], [1, 1, 0, 0]])
def test_exact_and_default_agree_on_textbook_cases(coeffs):
    """Regular arrays and rows of zeros: the float path and the exact path agree."""
    default = routh_array(coeffs)
    _same_verdict(default, routh_array(coeffs, exact=True))
    _same_verdict(default, routh_array(coeffs, exact=False))


def test_default_uses_floats_unless_it_cannot_decide(monkeypatch):
    from samara_ctrl.stability import _routh_exact

    calls = []
    build = _routh_exact.build
    monkeypatch.setattr(_routh_exact, "build", lambda *a: calls.append(a) or build(*a))
    routh_array([1, 2, 3, 1])
    routh_array([1, 0, 5, 0, 4])             # row of zeros: floats suffice
    assert calls == []
    routh_array([1, 1, 2, 2, 3])             # zero pivot: needs eps -> exact
    assert len(calls) == 1
    routh_array([1, 2, 3, 1], exact=True)
    assert len(calls) == 2


def test_exact_false_on_a_zero_pivot_says_why():
    # s^4 + s^3 + 2 s^2 + 2 s + 3: the s^2 pivot is zero, only exact="auto"/True take eps
    with pytest.raises(ValueError, match=r"exact=False.*row s\^2 has a zero first-column "
                                         r"entry.*eps.*exact='auto'"):
        routh_array([1, 1, 2, 2, 3], exact=False)
    r = routh_array([1, 1, 2, 2, 3], exact=True)
    assert r.signs == [1, 1, 1, -1, 1] and r.row_flags[2] == "eps"


def test_exact_false_on_an_extreme_range_says_why():
    with pytest.raises(ValueError, match="exact=False.*range"):
        routh_array([1e-170, 1.0, 1.0], exact=False)
    assert routh_array([1e-170, 1.0, 1.0]).stable


@pytest.mark.parametrize("exact", ["yes", None, 1.0, "exact"])
def test_bad_exact(exact):
    with pytest.raises(ValueError, match="exact must be 'auto', True or False"):
        routh_array([1, 2, 3], exact=exact)


def test_coefficients_beyond_the_float_range_get_a_clear_error():
    """Scaling by the largest coefficient would underflow the leading one to 0 (was a
    'math domain error')."""
    with pytest.raises(ValueError, match=r"span more than floating point can hold.*rescale"):
        routh_array([1e-200, 1.0, 1e200])


def test_tiny_coefficient_overflow_gives_no_nan_warning():
    """A coefficient of 1e-220 overflows the float inverse of a pivot in the exact path's
    derivative bookkeeping; a zero derivative times that infinity stays zero (it had
    been 0 * inf = NaN: a RuntimeWarning in CI, found by hypothesis)."""
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = routh_array([1.0, 0.0, 1.0, 7.899908533611678e-220])
    assert not r.stable and r.n_rhp == 2
