"""Property-based tests over randomised physical parameters (hypothesis)."""

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from samara_ctrl.plant import TrimError, get_model, simulate, specimen, trim
from samara_ctrl.plant.equilibrium import scaled_residual

BASE = specimen("norberg")


def scale(lo=0.5, hi=1.5):
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


params = st.builds(
    lambda m, r, c, f, cd0, r0, rf: BASE.replace(
        mass=BASE.mass * m, radius=BASE.radius * r, chord=BASE.chord * c, f=BASE.f * f,
        cd0=cd0, r0=r0, rf=rf),
    scale(), scale(), scale(), scale(), st.floats(0.01, 1.5), st.floats(0.05, 0.35),
    st.floats(0.7, 1.0))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(p=params, psi=st.floats(-0.2, 0.2))
def test_trim_is_an_equilibrium_or_a_clear_error(p, psi):
    try:
        tr = trim(p, psi=psi)
    except TrimError as exc:
        assert "no steady autorotation" in str(exc)
        return
    xd = np.asarray(get_model().f(tr.x, tr.u, p.vector())).ravel()
    assert np.all(np.isfinite(tr.x))
    assert scaled_residual(xd, tr.x, p.vector())[0] < 1e-10
    assert tr.phi_dot > 0 and tr.lam > 0 and abs(tr.theta) < np.pi / 2


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(p=params)
def test_rest_start_never_nan(p):
    resp = simulate(p, t_end=1.0, n_points=201)
    assert np.all(np.isfinite(resp.states)) and np.all(np.isfinite(resp.outputs))


@settings(max_examples=30, deadline=None)
@given(p=params)
def test_paper_and_newton_agree(p):
    try:
        a = trim(p)
    except TrimError:
        return
    b = trim(p, method="newton")
    assert np.allclose(a.x, b.x, rtol=1e-8, atol=1e-10)
