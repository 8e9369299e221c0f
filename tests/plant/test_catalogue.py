"""The specimen catalogue: all eight specimens of Table 1, their provenance,
and the inferred chords."""

import math

import pytest

from samara_ctrl.plant import CATALOGUE, catalogue, infer_chord, specimen, specimen_info

TABLE1 = {   # m (kg), R (m), f_opt, C_D0,opt  (paper Table 1)
    "samara-1": (0.000031, 0.025, 0.209, 0.033), "samara-2": (0.000025, 0.025, 0.359, 0.224),
    "samara-3": (0.000022, 0.021, 0.402, 0.213), "samara-4": (0.000046, 0.023, 0.326, 0.872),
    "samara-5": (0.000038, 0.019, 0.329, 0.794), "norberg": (0.00013, 0.035, 0.238, 0.124),
    "holden-1": (0.000116, 0.034, 0.249, 0.219), "holden-2": (0.000236, 0.048, 0.684, 0.708),
}


def test_all_eight():
    assert tuple(catalogue()) == CATALOGUE and len(CATALOGUE) == 8


@pytest.mark.parametrize("name", CATALOGUE)
def test_table1_values_and_provenance(name):
    p = specimen(name)
    assert (p.mass, p.radius, p.f, p.cd0) == TABLE1[name]
    assert (p.r0, p.rf, p.rho) == (0.2, 0.9, 1.225)
    info = specimen_info(name)
    assert "Table 1" in info["provenance"]["table1"]
    assert "infer_chord" in info["provenance"]["chord"]
    for key in ("theta_exp_deg", "theta_mod_deg", "phi_dot_exp_rev_s", "phi_dot_mod_rev_s",
                "v0_exp", "v0_mod"):
        assert key in info["table2"]
    for key in ("psi_opt_deg", "theta_mod_deg", "phi_dot_mod_rev_s", "v0_mod", "f_opt", "cd0_opt"):
        assert key in info["table4"]


@pytest.mark.parametrize("name", CATALOGUE)
def test_stored_chord_is_the_inferred_one(name):
    p = specimen(name)
    theta = math.radians(specimen_info(name)["table2"]["theta_mod_deg"])
    assert infer_chord(p, theta) == pytest.approx(p.chord, rel=1e-8)
    assert 3e-3 < p.chord < 2e-2      # millimetres: a physically sensible maple-seed chord


def test_only_one_specimen_flagged_inconsistent():
    flagged = [n for n in CATALOGUE if "consistency" in specimen_info(n)["provenance"]]
    assert flagged == ["samara-2"]


def test_overrides_are_validated():
    assert specimen("norberg", cd0=0.2).cd0 == 0.2
    with pytest.raises(ValueError, match="'mass' must be > 0"):
        specimen("norberg", mass=0.0)


def test_infer_chord_rejects_bad_theta():
    with pytest.raises(ValueError, match=r"theta must be in \(0, pi/2\)"):
        infer_chord(specimen("norberg"), 2.0)
