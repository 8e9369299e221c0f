"""The paper's printed numbers, each with the paper's value and a stated tolerance.

McConnell & Das (2023): Table 2 (modelled steady states), Table 4 (variable
psi), Sec. 3.4 / Figs. 7-8 (transients), Sec. 4 / Fig. 6(b) (lambda ~ 0.28).
"""

import math

import numpy as np
import pytest

from samara_ctrl.plant import CATALOGUE, simulate, specimen, specimen_info, trim

#: Table 2 specimen whose printed phi_dot_mod and v0_mod are mutually
#: inconsistent with its C_D0 (see its data file's provenance.consistency).
INCONSISTENT = "samara-2"
TOL_TABLE = 0.02          # 2 % relative (issue acceptance)


def _pe(model, paper):
    return abs(model - paper) / abs(paper)


@pytest.mark.parametrize("name", CATALOGUE)
def test_table2_modelled_values(name, catalogue_trims):
    """Trim with the inferred chord against Table 2's theta_mod, phi_dot_mod, v0_mod."""
    t2 = specimen_info(name)["table2"]
    tr = catalogue_trims[name]
    assert tr.theta_deg == pytest.approx(t2["theta_mod_deg"], abs=0.005)   # chord fixes theta
    if name == INCONSISTENT:
        # printed numbers cannot both be met: lambda depends on C_D0 only
        assert _pe(tr.phi_dot_rev_s, t2["phi_dot_mod_rev_s"]) > 0.03
        assert "INCONSISTENT" in specimen_info(name)["provenance"]["consistency"]
    else:
        assert _pe(tr.phi_dot_rev_s, t2["phi_dot_mod_rev_s"]) < TOL_TABLE
        assert _pe(tr.v0, t2["v0_mod"]) < TOL_TABLE


def test_table2_at_least_seven_of_eight(catalogue_trims):
    ok = 0
    for name in CATALOGUE:
        t2 = specimen_info(name)["table2"]
        tr = catalogue_trims[name]
        ok += (_pe(tr.phi_dot_rev_s, t2["phi_dot_mod_rev_s"]) < TOL_TABLE
               and _pe(tr.v0, t2["v0_mod"]) < TOL_TABLE)
    assert ok == 7


def test_samara2_inconsistency_is_in_lambda():
    """Table 2's lambda = -v0/(phi_dot R) for samara-2 is 0.311, the model's 0.339."""
    p = specimen(INCONSISTENT)
    t2 = specimen_info(INCONSISTENT)["table2"]
    lam_printed = -t2["v0_mod"] / (2 * math.pi * t2["phi_dot_mod_rev_s"] * p.radius)
    assert lam_printed == pytest.approx(0.3107, abs=5e-4)
    assert trim(p).lam == pytest.approx(0.3386, abs=5e-4)


@pytest.mark.parametrize("name", CATALOGUE)
def test_table4_variable_psi(name):
    """Table 4: trim at psi_opt with Table 4's f_opt, C_D0,opt (chord from Table 2)."""
    t4 = specimen_info(name)["table4"]
    p = specimen(name).replace(f=t4["f_opt"])
    tr = trim(p, psi=math.radians(t4["psi_opt_deg"]), cd0=t4["cd0_opt"])
    assert tr.theta_deg == pytest.approx(t4["theta_mod_deg"], abs=0.2)    # 0.2 deg
    if name != INCONSISTENT:
        assert _pe(tr.phi_dot_rev_s, t4["phi_dot_mod_rev_s"]) < TOL_TABLE
        assert _pe(tr.v0, t4["v0_mod"]) < TOL_TABLE


def test_norberg_lambda_near_028(norberg_trim):
    """Sec. 4 and Fig. 6(b): lambda ~ 0.28 for Norberg at psi = 0."""
    assert norberg_trim.lam == pytest.approx(0.28, abs=0.01)


CASE2 = [math.radians(45), 0.175, 4 * 2 * math.pi, -0.4]


@pytest.mark.parametrize("x0,label", [(None, "case 1 (rest)"), (CASE2, "case 2")])
def test_fig7_8_transients(norberg, norberg_trim, x0, label):
    """Sec. 3.4: peak descent speed at about 0.25 s, aggressive phase over by
    about 0.5 s, steady autorotation within about 1 s."""
    resp = simulate(norberg, t_end=3.0, x0=x0)
    t, x = resp.time, resp.states
    k = int(np.argmin(x[3]))
    assert 0.15 <= t[k] <= 0.30, f"{label}: peak descent at {t[k]:.3f} s"
    assert -x[3, k] > 1.3 * -norberg_trim.v0          # overshoots the terminal speed
    late = t >= 1.0
    for i, tol in ((0, 0.01), (2, 0.01), (3, 0.01)):   # within 1 % of trim after 1 s
        err = np.max(np.abs(x[i, late] - norberg_trim.x[i])) / abs(norberg_trim.x[i])
        assert err < tol, f"{label}: state {i} off by {err:.3%} after 1 s"
    mid = t >= 0.5                                      # the violent phase is over by 0.5 s
    assert np.max(np.abs(x[0, mid] - norberg_trim.theta)) < math.radians(3)
    assert np.allclose(x[:, -1], norberg_trim.x, rtol=1e-6, atol=1e-7)
