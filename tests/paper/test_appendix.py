"""The paper's Appendix (Eqs. A1-A12) against the exact AD Jacobian.

See ``samara_ctrl/stability/appendix.py`` and ``docs/appendix_errata.md``.
"""

import json
import math

import pytest

from samara_ctrl.stability.appendix import (
    ENTRIES, ERRATA, check_appendix, corrected_entries, printed_entries,
)
from samara_ctrl.plant import CATALOGUE, specimen, trim

#: The documented errata (docs/appendix_errata.md), fixed here on purpose.
DOCUMENTED_ERRATA = ("A21", "A23")
#: Smallest printed relative error of each erratum over the 8 specimens is
#: ~0.14 (A21) and ~0.010 (A23); each must stay clearly above 1e-3.
MIN_ERRATUM_REL = 1e-3
TOL = 1e-8


@pytest.fixture(scope="module")
def checks():
    return {name: check_appendix(trim(specimen(name))) for name in CATALOGUE}


def test_catalogue_has_eight_specimens():
    assert len(CATALOGUE) == 8


@pytest.mark.parametrize("name", CATALOGUE)
def test_corrected_entries_match_ad(checks, name):
    chk = checks[name]
    for e in chk.entries:
        assert e.rel_error_corrected < TOL, (name, e.name, e.corrected, e.ad)


@pytest.mark.parametrize("name", CATALOGUE)
def test_errata_are_exactly_the_documented_set(checks, name):
    chk = checks[name]
    assert chk.errata == DOCUMENTED_ERRATA
    assert tuple(ERRATA) == DOCUMENTED_ERRATA
    for entry in DOCUMENTED_ERRATA:
        assert chk[entry].rel_error_printed > MIN_ERRATUM_REL, (name, entry)
        assert chk[entry].note.startswith("erratum")


@pytest.mark.parametrize("name", CATALOGUE)
def test_correct_printed_entries_match_ad(checks, name):
    chk = checks[name]
    for e in chk.entries:
        if e.name in DOCUMENTED_ERRATA:
            continue
        assert e.rel_error_printed < TOL, (name, e.name, e.printed, e.ad)
        assert e.printed == e.corrected          # passed through


def test_norberg_errata_magnitudes(checks):
    chk = checks["norberg"]
    assert chk["A21"].rel_error_printed == pytest.approx(0.346, abs=5e-3)
    assert chk["A23"].rel_error_printed == pytest.approx(0.0454, abs=5e-4)


@pytest.mark.parametrize("name", CATALOGUE)
def test_trim_identities(checks, name):
    """A21 = -phi_dot^2 and A41 = -3 g tan(theta) at the trim (Eq. 13)."""
    tr = trim(specimen(name))
    chk = checks[name]
    assert chk["A21"].corrected == pytest.approx(-tr.phi_dot**2, rel=1e-8)
    assert chk["A41"].corrected == pytest.approx(
        -3 * tr.params.g * math.tan(tr.theta), rel=1e-8)


def test_air_relative_speed_with_wind():
    chk = check_appendix(trim(specimen("norberg"), w=0.3))
    assert chk.max_rel_error_corrected < TOL
    assert chk.errata == DOCUMENTED_ERRATA


@pytest.mark.parametrize("psi", [0.01, -0.02])
def test_psi_nonzero_raises(psi):
    tr = trim(specimen("norberg"), psi=psi)
    for fun in (printed_entries, corrected_entries, check_appendix):
        with pytest.raises(ValueError, match="psi"):
            fun(tr)


def test_outputs_are_complete_and_json_ready(checks):
    chk = checks["norberg"]
    tr = trim(specimen("norberg"))
    assert set(printed_entries(tr)) == set(ENTRIES)
    assert set(corrected_entries(tr)) == set(ENTRIES)
    d = json.loads(json.dumps(chk.to_dict()))
    assert d["errata"] == list(DOCUMENTED_ERRATA)
    assert [e["name"] for e in d["entries"]] == list(ENTRIES)
    text = str(chk)
    assert "A42" in text and "theta_dot" in text and "errata: A21, A23" in text
