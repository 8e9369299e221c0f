"""Trim: residuals, the paper's procedure against Newton, python-control
interoperation, invariances, and the no-equilibrium errors."""

import math

import control as ct
import numpy as np
import pytest

from samara_ctrl.plant import (CATALOGUE, TrimError, get_model, samara_system, specimen, trim,
                               trim_batch)
from samara_ctrl.plant.equilibrium import RESIDUAL_TOL, scaled_residual


@pytest.mark.parametrize("name", CATALOGUE)
def test_catalogue_trim_residual_is_tiny(name, catalogue_trims):
    tr = catalogue_trims[name]
    xd = np.asarray(get_model().f(tr.x, tr.u, tr.params.vector())).ravel()
    assert scaled_residual(xd, tr.x, tr.params.vector())[0] < 1e-11
    assert tr.residual <= RESIDUAL_TOL
    assert tr.x[1] == 0.0 and tr.x[2] > 0 and tr.x[3] < 0 and tr.lam > 0


@pytest.mark.parametrize("psi_deg", [-15, -10, -5, -1, 0, 1, 5, 10, 15])
def test_paper_procedure_matches_newton_over_psi(norberg, psi_deg):
    a = trim(norberg, psi=math.radians(psi_deg))
    b = trim(norberg, psi=math.radians(psi_deg), method="newton")
    assert np.allclose(a.x, b.x, rtol=1e-9, atol=1e-12)
    assert b.residual <= RESIDUAL_TOL


def test_newton_from_user_guess(norberg, norberg_trim):
    guess = norberg_trim.x * np.array([1.1, 0, 0.9, 1.1])
    b = trim(norberg, method="newton", x0=guess)
    assert np.allclose(b.x, norberg_trim.x, rtol=1e-9)


def test_find_operating_point_agrees(norberg, norberg_trim):
    sys = samara_system(norberg)
    guess = norberg_trim.x * np.array([1.05, 0, 0.95, 1.05])
    op = ct.find_operating_point(sys, guess, norberg_trim.u, return_result=True)
    assert op.result.success
    assert np.allclose(op.states, norberg_trim.x, rtol=1e-7, atol=1e-9)


def test_lambda_depends_only_on_cd0_and_span(norberg):
    """Eq. 20 is scale-free: lambda does not change with m, R, f or the chord."""
    base = trim(norberg).lam
    for change in ({"mass": 2 * norberg.mass}, {"radius": 1.3 * norberg.radius},
                   {"f": 0.5}, {"chord": 0.7 * norberg.chord}):
        assert trim(norberg.replace(**change)).lam == pytest.approx(base, rel=1e-10)
    assert trim(norberg, cd0=0.3).lam != pytest.approx(base, rel=1e-3)


def test_wind_shifts_v0_only(norberg, norberg_trim):
    tr = trim(norberg, w=0.25)
    assert tr.v0 == pytest.approx(norberg_trim.v0 + 0.25, rel=1e-10)
    assert tr.theta == pytest.approx(norberg_trim.theta, rel=1e-10)
    assert tr.lam == pytest.approx(norberg_trim.lam, rel=1e-10)


def test_positive_psi_raises_pitch(norberg):
    """Fig. 5(b): steep positive correlation of theta with psi."""
    th = [trim(norberg, psi=math.radians(d)).theta_deg for d in (-10, -5, 0, 5, 10)]
    assert np.all(np.diff(th) > 0)
    assert th[-1] - th[0] > 20


def test_batch_equals_single():
    names = ["norberg", "holden-1", "samara-3"]
    ps = [specimen(n) for n in names]
    bt = trim_batch(np.column_stack([p.vector() for p in ps]), 0.0, [p.cd0 for p in ps], names=names)
    for k, p in enumerate(ps):
        assert np.allclose(bt.x[:, k], trim(p).x, rtol=1e-13)


def test_trim_result_views_and_json(norberg_trim):
    d = norberg_trim.to_dict()
    for key in ("theta", "theta_deg", "phi_dot", "phi_dot_rev_s", "v0", "lambda"):
        assert key in d
    assert d["theta_deg"] == pytest.approx(math.degrees(d["theta"]))
    assert d["phi_dot_rev_s"] == pytest.approx(d["phi_dot"] / (2 * math.pi))
    assert "theta" in str(norberg_trim) and norberg_trim.x_dict["v0"] == norberg_trim.v0


@pytest.mark.parametrize("cd0", [0.0, -0.05])
def test_nonpositive_cd0_has_no_autorotation(norberg, cd0):
    with pytest.raises(TrimError, match=r"C_D0 <= 0 admits no autorotation at psi = 0 \(Eq\. 27\)"):
        trim(norberg, cd0=cd0)
    with pytest.raises(TrimError, match="cd0="):
        trim(norberg, cd0=cd0, method="newton")


def test_huge_drag_has_no_root_and_says_what_was_tried(norberg):
    with pytest.raises(TrimError, match=r"lambda in \[1e-06, 10000\].*tried a 12-point.*"
                                        r"then a 61-point"):
        trim(norberg, cd0=1e6)


def test_batch_error_names_the_failing_specimen(norberg):
    p = np.column_stack([norberg.vector()] * 3)
    with pytest.raises(TrimError, match=r"specimen 'c'.*Eq\. 27"):
        trim_batch(p, 0.0, [0.1, 0.2, -0.1], names=["a", "b", "c"])
