"""Stability analysis (paper Secs. 4-5): decompositions, Eq. 30, criteria,
bounds, the Sec. 5 claims and the Fig. 10 comparison."""

import math

import numpy as np
import pytest

from samara_ctrl.plant import CATALOGUE, TrimError, linearize, specimen, trim
from samara_ctrl.stability import (analyse, cd0_bound_eq26, cd0_bound_eq42, cd0_bound_eq44,
                                   charpoly_eq30, decompose, eig_distance, eigen_sweep,
                                   psi_sweep)


@pytest.fixture(scope="module")
def norberg_sa():
    return analyse("norberg")


def test_decompositions_are_eq31(norberg_sa):
    A = norberg_sa.A
    As, Ab = norberg_sa.A_star, norberg_sa.A_bar
    assert np.array_equal(As[:2, :2], A[:2, :2]) and np.array_equal(As[2:, 2:], A[2:, 2:])
    assert not As[:2, 2:].any() and not As[2:, :2].any()
    mask = np.array([[1, 1, 0, 1], [1, 1, 0, 1], [0, 0, 1, 0], [1, 1, 0, 1]], bool)
    assert np.array_equal(Ab[mask], A[mask]) and not Ab[~mask].any()
    assert np.array_equal(norberg_sa.A_star_1, A[:2, :2])
    assert np.array_equal(norberg_sa.A_star_2, A[2:, 2:])
    # A_bar's yaw state decouples: A33 is an eigenvalue of A_bar
    assert np.min(np.abs(np.array([e.value for e in norberg_sa.eig_A_bar]) - A[2, 2])) < 1e-9


@pytest.mark.parametrize("name", CATALOGUE)
def test_eq30_equals_matrix_charpoly(name):
    A = linearize(trim(specimen(name))).A
    assert np.allclose(charpoly_eq30(A), np.poly(A), rtol=1e-12)


def test_eq30_on_random_matrices():
    rng = np.random.default_rng(1)
    for _ in range(20):
        A = rng.normal(size=(4, 4))
        A[0] = [0, 1, 0, 0]
        assert np.allclose(charpoly_eq30(A), np.poly(A), rtol=1e-10, atol=1e-12)


def test_eigen_details(norberg_sa):
    for e in norberg_sa.eig_A:
        assert e.damping == pytest.approx(-e.value.real / abs(e.value))
        assert e.time_constant == pytest.approx(1 / abs(e.value.real))
    assert norberg_sa.eig_A[0].value.real >= norberg_sa.eig_A[-1].value.real


def test_sec5_claim_dominant_eigenvalue_and_rise_time(norberg_sa):
    """Sec. 5: 'the dominant eigenvalue of A_e is around -9', 'rise time of
    about 1.8/9 = 0.2 s'.  We get -8.07 and 0.223 s: within 15 % of both."""
    dom = norberg_sa.dominant.value
    assert abs(dom.imag) < 1e-9
    assert dom.real == pytest.approx(-9.0, rel=0.15)
    assert norberg_sa.rise_time == pytest.approx(0.2, rel=0.15)


def test_paper_bound_numbers():
    """Eq. 26: 2.45 and 3.08 at lambda = 0.25 and 0.28 (r0 = 0.2 R);
    Eq. 44: 0.93 and 1.14 (we get 1.149: the paper truncates)."""
    assert cd0_bound_eq26(0.25, 0.2) == pytest.approx(2.45, abs=0.005)
    assert cd0_bound_eq26(0.28, 0.2) == pytest.approx(3.08, abs=0.005)
    assert cd0_bound_eq44(0.25) == pytest.approx(0.93, abs=0.005)
    assert cd0_bound_eq44(0.28) == pytest.approx(1.14, abs=0.01)


def test_eq42_is_smallest_at_the_tip():
    chi = np.linspace(0.2, 0.9, 50)
    b = cd0_bound_eq42(0.28, chi)
    assert np.all(np.diff(b) < 0)
    assert b[-1] == pytest.approx(cd0_bound_eq44(0.28))


@pytest.mark.parametrize("name", CATALOGUE)
def test_catalogue_criteria(name):
    sa = analyse(name)
    c = sa.criteria
    assert sa.stable and c["eig_A"].holds and c["routh"].holds
    for key in ("eq33_A21", "eq33_A22", "eq36_trace", "eq36_det", "eq26_necessary", "eq44_cd0"):
        assert c[key].holds, (name, key, c[key])
        assert c[key].margin > 0
    # the paper's claim that its C_D0 values 'fall within the necessary range'
    assert sa.cd0_bounds["eq26"]["holds"] and sa.cd0_bounds["eq44"]["holds"]
    # Eq. 44 is sufficient for A34 < 0 (Eq. 41), which the exact Jacobian confirms
    assert c["a34_negative"].holds


def test_bounds_at_own_lambda_never_bind_for_norberg():
    """Finding: lambda at trim grows with C_D0, and the Eq. 26 / Eq. 44 bounds grow
    faster, so evaluated at the equilibrium's own lambda they hold for any C_D0 in
    [0.01, 50].  They only bind at a *fixed* lambda, as the paper uses them
    (lambda ~ 0.25-0.28)."""
    for cd0 in (0.01, 0.124, 1.0, 3.0, 10.0, 50.0):
        sa = analyse("norberg", cd0=cd0)
        for key in ("eq26_necessary", "eq44_cd0"):
            c = sa.criteria[key]
            assert c.holds and c.margin > 0
        assert sa.criteria["eq44_cd0"].margin == pytest.approx(
            cd0_bound_eq44(sa.trim.lam) - cd0)


def test_margin_is_negative_when_the_bound_fails():
    """At the paper's fixed lambda = 0.25 a C_D0 of 1.2 violates Eq. 44 (0.93)."""
    from samara_ctrl.stability import Criterion
    c = Criterion.of("eq44", "Eq. 44", "C_D0 <= bound", cd0_bound_eq44(0.25) - 1.2, 0.93)
    assert not c.holds and c.margin == pytest.approx(0.9259 - 1.2, abs=1e-3)


def test_a_star_beats_a_bar_over_fig10_sweep_and_catalogue():
    """Sec. 5 claims A_e* approximates A_e better than A_bar_e (Fig. 10).  Measured:
    largest bottleneck eigenvalue distance over the +-30 % sweep, for every specimen."""
    for name in CATALOGUE:
        s = eigen_sweep(name, n=21).summary()
        assert s["A_star"]["max_distance"] < s["A_bar"]["max_distance"], name
        assert s["fraction_A_star_better"] > 0.9, name
    s = eigen_sweep("norberg").summary()
    assert s["A_star"]["max_relative"] < 0.25 and s["A_bar"]["max_relative"] > 0.5


def test_eig_distance_matching():
    a = np.array([-1 + 0j, -2, -3 + 1j, -3 - 1j])
    assert eig_distance(a, a[::-1]) == 0.0
    assert eig_distance(a, a + 0.5) == pytest.approx(0.5)


def test_psi_sweep_figs_5_6():
    ps = psi_sweep("norberg", n=31)
    assert np.all(np.diff(ps.theta) > 0)                    # Fig. 5(b)
    i0 = 15
    assert ps.lam[i0] == pytest.approx(0.283, abs=0.001)     # Fig. 6(b) at psi = 0
    assert ps.phi_dot[0] > 1.5 * ps.phi_dot[i0]              # Fig. 5(a): large error at psi < 0
    assert ps.stable.all()


def test_no_equilibrium_raises_clear_error():
    with pytest.raises(TrimError, match="Eq. 27"):
        analyse("norberg", cd0=-0.1)


def test_to_dict_keys(norberg_sa):
    d = norberg_sa.to_dict()
    for key in ("trim", "A", "eig_A", "eig_A_star", "eig_A_bar", "routh", "criteria", "cd0_bounds"):
        assert key in d
    for c in d["criteria"].values():
        assert {"holds", "margin"} <= set(c)
    assert "STABLE" in str(norberg_sa)


@pytest.mark.parametrize("name", CATALOGUE)
def test_exact_trim_identities(name):
    """At a psi = 0 trim the Jacobian obeys A21 = -phi_dot^2 and A41 = -3 g tan(theta)
    (loads scale as phi_dot^2 cos^2 theta): Eq. 33's A21 < 0 holds at every trim."""
    tr = trim(specimen(name))
    A = linearize(tr).A
    assert A[1, 0] == pytest.approx(-tr.phi_dot**2, rel=1e-9)
    assert A[3, 0] == pytest.approx(-3 * tr.params.g * math.tan(tr.theta), rel=1e-9)


# ----------------------------------------------------------------------
# sweeps and report sections at the given inputs (issue #9: report --cd0 X)
# ----------------------------------------------------------------------
def test_sweeps_run_at_the_given_psi_and_cd0(norberg):
    base = eigen_sweep(norberg, parameters=("mass", "cd0"), n=5)
    assert (base.psi, base.cd0) == (0.0, norberg.cd0)
    cd0 = 1.3 * norberg.cd0
    psi = math.radians(5.0)
    s = eigen_sweep(norberg, parameters=("mass", "cd0"), n=5, psi=psi, cd0=cd0)
    assert (s.psi, s.cd0) == (psi, cd0)
    assert s.to_dict()["cd0"] == cd0 and s.to_dict()["psi"] == psi
    # the nominal (factor 1) point of each parameter is the analysis at (psi, cd0)
    ref = np.sort_complex(np.array([e.value for e in analyse(norberg, psi=psi, cd0=cd0).eig_A]))
    for k in range(2):
        assert np.sort_complex(s.eig["A"][k, 2]) == pytest.approx(ref, rel=1e-8)
    assert not np.allclose(s.eig["A"], base.eig["A"])
    ps = psi_sweep(norberg, n=3, cd0=cd0)
    assert ps.cd0 == cd0 and psi_sweep(norberg, n=3).cd0 == norberg.cd0
    assert ps.lam[1] == pytest.approx(trim(norberg, 0.0, cd0).lam, rel=1e-9)


def test_report_sections_are_computed_and_labelled_at_the_given_cd0(norberg):
    from samara_ctrl.report import build_report, render_markdown

    cd0 = 1.3 * norberg.cd0
    content = build_report(norberg, psi=0.0, cd0=cd0)
    d = content["json"]
    assert d["inputs"]["cd0"] == cd0 and d["cd0_bounds"]["cd0"] == pytest.approx(cd0)
    got = d["fig10_sweep"]["summary"]["A_star"]
    at = eigen_sweep(norberg, cd0=cd0).summary()["A_star"]
    default = eigen_sweep(norberg).summary()["A_star"]
    assert got == pytest.approx(at, rel=1e-12)          # the sweep used cd0 ...
    assert got != pytest.approx(default, rel=1e-3)      # ... not the specimen's own
    assert d["psi_sweep"]["lambda"] == pytest.approx(psi_sweep(norberg, cd0=cd0).lam.tolist())
    md = render_markdown(content)
    label = f"ψ = 0°, C_D0 = {cd0:.4g}"
    for title in ("## Inputs", "## Fig. 10 sweep at " + label, "## C_D0 bounds at the",
                  "## Fig. 10: eigenvalues under ±30% perturbations about " + label,
                  f"## Figs. 5–6: steady state over the feathering angle ψ at C_D0 = {cd0:.4g}",
                  "## Transient from rest (Figs. 7–8) at " + label):
        assert title in md, title
    assert f"{norberg.cd0:.4g}" not in md.split("## Fig. 10 sweep")[1].split("\n")[0]
