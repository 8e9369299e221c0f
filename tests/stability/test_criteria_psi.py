"""The paper's Sec. 5 criteria are a psi = 0 argument (issue #11): each criterion
says what it is evidence of, and at psi != 0 the psi = 0 ones are marked."""

import math

import pytest

from samara_ctrl.stability import PSI0_NOTE, ROLES, Criterion, analyse

PSI0 = {"eq33_A21", "eq33_A22", "eq36_trace", "eq36_det", "a34_negative", "eq44_cd0",
        "eig_A_star_1", "eig_A_star_2"}


def test_roles_at_psi_zero(norberg_trim):
    sa = analyse(norberg_trim)
    roles = {k: c.role for k, c in sa.criteria.items()}
    assert set(roles.values()) <= set(ROLES)
    assert {k for k, r in roles.items() if r == "psi = 0 argument"} == PSI0
    assert roles["eig_A"] == roles["routh"] == "stability test"
    assert roles["eq26_necessary"] == "existence condition"       # Eq. 23 holds at any psi
    assert all(c.applies and c.note == "" for c in sa.criteria.values())
    d = sa.to_dict()["criteria"]["eq33_A21"]
    assert d["role"] == "psi = 0 argument" and d["applies"] is True and d["note"] == ""


def test_psi0_criteria_marked_at_minus_17_deg(norberg):
    sa = analyse(norberg, psi=math.radians(-17.0), cd0=4e-4)
    for k, c in sa.criteria.items():
        if k in PSI0:
            assert not c.applies and c.note == PSI0_NOTE, k
        else:
            assert c.applies and c.note == "", k
    assert PSI0_NOTE == "derived for ψ = 0; not a stability test at this ψ"
    text = str(sa)
    assert text.count("[n/a]") == len(PSI0) and PSI0_NOTE in text
    # the verdict is the eigenvalues' (here stable: dominant -2.72, see the report test for
    # an unstable one)
    assert sa.stable == (max(e.value.real for e in sa.eig_A) < 0)
    assert sa.criteria["eig_A"].holds == sa.stable


def test_roll_offset_counts_as_psi(norberg):
    sa = analyse(norberg.replace(psi0=math.radians(2.0)), psi=0.0)
    assert not sa.criteria["eq33_A21"].applies
    assert sa.criteria["eig_A"].applies


def test_criterion_of_marks_only_psi0_arguments():
    c = Criterion.of("x", "Eq. 33", "A21 < 0", 1.0, 2.0, role="psi = 0 argument", psi=0.1)
    assert (c.holds, c.applies, c.note, c.relative) == (True, False, PSI0_NOTE, 0.5)
    c = Criterion.of("x", "Eq. 29", "stable", 1.0, 2.0, psi=0.1)
    assert c.applies and c.role == "stability test"
    with pytest.raises(TypeError):
        Criterion.of("x", "Eq. 29", "stable", 1.0)


def test_eq44_is_an_inclusive_bound():
    """The paper's Eq. 44 reads C_D0 <= bound: a zero margin holds (it was checked strictly)."""
    from samara_ctrl.stability.criteria import Criterion
    c = Criterion.of("eq44_cd0", "Eq. 44", "C_D0 <= b", 0.0, 1.0, inclusive=True)
    assert c.holds
    assert not Criterion.of("eq36_trace", "Eq. 36", "A33 + A44 < 0", 0.0, 1.0).holds
