"""The report read at a glance (issue #11): the summary card on the first screen,
units in every table, and the paper's psi = 0 criteria marked at psi != 0."""

import copy
import html as htmlmod
import math
import os
import re
import shutil
import subprocess

import numpy as np
import pytest

from samara_ctrl.report import build_report, render_html, render_markdown, write_report
from samara_ctrl.report_card import summary_card
from samara_ctrl.report_sections import NA_HOLDS, RELATIVE_MARGIN_TEXT, parameter_rows

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
needs_chromium = pytest.mark.skipif(CHROMIUM is None and not os.environ.get("CI"),
                                    reason="Debian's chromium is not installed (CI installs it)")
#: the card's border colour (report_card.CARD_CSS), looked for in the screenshot
CARD_RGB = (0x1F, 0x4E, 0x79)
PSI0_KEYS = {"eq33_A21", "eq33_A22", "eq36_trace", "eq36_det", "a34_negative", "eq44_cd0",
             "eig_A_star_1", "eig_A_star_2"}


@pytest.fixture(scope="module")
def nominal(tmp_path_factory):
    out = tmp_path_factory.mktemp("card")
    write_report("norberg", out)
    return out


@pytest.fixture(scope="module")
def at_psi17():
    """Norberg at psi = -17 deg, C_D0 = 4e-4 (the issue's example point)."""
    return build_report("norberg", psi=math.radians(-17.0), cd0=4e-4)


def _chromium(url, tmp_path, *extra):
    flags = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
             "--disable-background-networking", "--disable-component-update", "--disable-sync",
             "--hide-scrollbars", f"--user-data-dir={tmp_path / 'profile'}"]
    proc = subprocess.run([CHROMIUM, *flags, *extra, url], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return proc.stdout


def _table(page: str, heading: str):
    """Rows (lists of cell texts) of the first table after the <h2> starting with ``heading``."""
    i = page.index(f"<h2>{htmlmod.escape(heading)}")
    body = page[i:].split("</table>", 1)[0]
    return [[htmlmod.unescape(re.sub("<[^>]+>", "", c)) for c in
             re.findall(r"<t[hd][^>]*>(.*?)</t[hd]>", row)]
            for row in re.findall(r"<tr>(.*?)</tr>", body)]


# ----------------------------------------------------------------------
# 1. the card on the first screen
# ----------------------------------------------------------------------
@pytest.fixture(scope="module")
def psi17_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("card17")
    write_report("norberg", out, psi=math.radians(-17.0), cd0=4e-4)
    return out


@needs_chromium
@pytest.mark.parametrize("which", ["nominal", "psi17_dir"])
def test_summary_card_is_in_the_first_1000_px(which, request, tmp_path):
    assert CHROMIUM, "chromium must be installed in CI (.ci/run installs it)"
    folder = request.getfixturevalue(which)
    url = (folder / "report.html").as_uri()
    dom = _chromium(url, tmp_path, "--window-size=1280,1000", "--dump-dom")
    geo = {k: re.search(rf'data-{k}="([^"]+)"', dom)[1] for k in
           ("card-top", "card-bottom", "viewport")}
    # the layout width is 1280 px (the window's height minus its frame does not change the
    # layout, and the card's position is measured from the top of the page)
    assert geo["viewport"].startswith("1280x"), geo
    top, bottom = int(geo["card-top"]), int(geo["card-bottom"])
    assert 0 < top < bottom <= 1000, geo
    card = dom[dom.index("id=\"summary-card\""):].split("</section>", 1)[0]
    for needle in ("STABLE", "Dominant eigenvalue", "1/s", "damping ratio", "ms",
                   "Deciding margins", "Binding C_D0 bound", "Eq. 26", "Operating point",
                   "norberg", "rev/s", "ψ = 0 argument"):
        assert needle in card, needle
    assert ("ψ = 0°" in card) == (which == "nominal")
    assert ("not a stability test" in card) == (which != "nominal")
    # without relying on the script: the card's border (top and bottom edges) is in the
    # 1280 x 1000 screenshot
    from PIL import Image
    shot = tmp_path / "first_screen.png"
    _chromium(url, tmp_path, "--window-size=1280,1000", f"--screenshot={shot}")
    img = np.asarray(Image.open(shot).convert("RGB")).astype(int)
    assert img.shape[:2] == (1000, 1280)
    border = (np.abs(img - np.array(CARD_RGB)).sum(axis=2) < 30)
    edges = np.flatnonzero(border.sum(axis=1) > 600)           # rows crossing the page
    assert edges.size >= 2 and edges[-1] - edges[0] > 150, edges
    assert edges[-1] < 1000


def test_card_rows_carry_units_and_the_verdict_comes_from_the_eigenvalues(nominal):
    d = build_report("norberg")["json"]
    card = summary_card(d)
    rows = dict(card["rows"])
    assert card["verdict"] == "STABLE" and "eigenvalues of A_e" in card["basis"]
    assert rows["Dominant eigenvalue"] == (
        "-8.067 + 0j 1/s: damping ratio ζ = 1.000 (–), ω_n = 8.067 rad/s (1.284 Hz), time "
        "constant τ = 1/|Re λ| = 124 ms, rise time 1.8/ω_n = 0.223 s")
    assert "+8.067 1/s" in rows["Deciding margins"]
    assert rows["Binding C_D0 bound"].startswith("Eq. 44") and "≤ 1.173" in rows[
        "Binding C_D0 bound"]
    assert "θ = 20°" in rows["Operating point"] and "m/s" in rows["Operating point"]
    assert "8 of 8 criteria hold" in rows["ψ = 0 argument"]
    md = (nominal / "report.md").read_text()
    head = md.split("## ", 1)[0]                              # the card opens the Markdown
    assert "**Verdict: STABLE**" in head and "Binding C_D0 bound" in head


# ----------------------------------------------------------------------
# 2. (part) the relative margin is defined in the report
# ----------------------------------------------------------------------
def test_relative_margin_is_defined_in_the_report_text(nominal):
    page = (nominal / "report.html").read_text()
    assert htmlmod.escape(RELATIVE_MARGIN_TEXT) in page
    assert RELATIVE_MARGIN_TEXT in (nominal / "report.md").read_text()
    assert "relative margin (–)" in page


# ----------------------------------------------------------------------
# 3. units in the tables
# ----------------------------------------------------------------------
def test_parameter_table_has_a_unit_for_every_row(nominal, norberg):
    rows = _table((nominal / "report.html").read_text(), "Specimen parameters")
    assert rows[0][:4] == ["parameter", "description", "value (SI)", "unit"]
    keys = {r[0]: r for r in rows[1:]}
    assert set(keys) == set(norberg.to_dict()) - {"name"}
    for key, r in keys.items():
        assert r[3] and r[3] != "?", (key, r)
    assert keys["mass"][3] == "kg" and keys["radius"][3] == "m" and keys["rho"][3] == "kg/m³"
    assert keys["psi0"][3] == "rad" and keys["psi0"][4] == "0 deg"
    assert keys["rf"][4] == f"{0.9 * norberg.radius:.4g} m"
    # a parameter nobody knows shows '?', so that this test catches a new one
    assert parameter_rows({"name": "x", "mystery": 1.0})[0][3] == "?"


def test_every_quantity_table_says_its_units(nominal):
    page = (nominal / "report.html").read_text()
    trim_rows = _table(page, "Trim (steady autorotation)")
    assert trim_rows[0] == ["quantity", "value (SI)", "unit", "at the edge"]
    assert all(r[2] for r in trim_rows[1:])
    edge = {r[0]: r[3] for r in trim_rows[1:]}
    assert edge["θ (pitch)"].endswith(" deg") and edge["φ̇ (yaw rate)"].endswith(" rev/s")
    crit = _table(page, "Stability criteria")
    assert crit[0][6] == "unit" and all(r[6] and r[6] != "?" for r in crit[1:])
    units = {r[0]: r[6] for r in crit[1:]}
    assert units["eq33_A21"] == "1/s²" and units["eig_A"] == "1/s" and units["eq44_cd0"] == "–"
    for heading in ("Eigenvalues of A_e", "Characteristic polynomial", "C_D0 bounds at",
                    "Appendix A1–A12", "Fig. 10 sweep at"):
        hdr = _table(page, heading)[0]
        assert any("(" in h or h == "unit" for h in hdr[1:]), (heading, hdr)
    ap = _table(page, "Appendix A1–A12")
    assert all(r[1] for r in ap[1:]) and {r[0]: r[1] for r in ap[1:]}["A34"] == "rad/(m·s)"


# ----------------------------------------------------------------------
# 5. psi != 0: the paper's psi = 0 criteria are not stability evidence
# ----------------------------------------------------------------------
def test_psi0_criteria_are_marked_at_psi_minus_17_deg(at_psi17):
    d = at_psi17["json"]
    assert d["inputs"]["psi_deg"] == pytest.approx(-17.0)
    crit = d["criteria"]
    assert {k for k, c in crit.items() if c["role"] == "psi = 0 argument"} == PSI0_KEYS
    for k, c in crit.items():
        if k in PSI0_KEYS:
            assert c["applies"] is False and c["note"] == ("derived for ψ = 0; not a stability "
                                                           "test at this ψ"), k
        else:
            assert c["applies"] is True and c["note"] == "", k
    page = render_html(at_psi17)
    rows = {r[0]: r for r in _table(page, "Stability criteria")[1:]}
    for k in PSI0_KEYS:
        assert rows[k][4] == NA_HOLDS, rows[k]           # never "yes"
    assert rows["eig_A"][4] == "yes" and rows["eig_A"][3] == "stability test"
    bounds = {r[0]: r for r in _table(page, "C_D0 bounds at")[1:]}
    assert bounds["Eq. 44 (A34 < 0, conservative)"][-1] == NA_HOLDS
    card = summary_card(d)
    assert card["verdict"] == ("STABLE" if d["stable"] else "UNSTABLE")
    assert "eigenvalues of A_e" in card["basis"]
    assert any("not a stability test" in w for w in card["warnings"])
    rows = dict(card["rows"])
    assert rows["ψ = 0 argument"].startswith("not a stability test at ψ = -17°")
    assert rows["Binding C_D0 bound"].startswith("Eq. 26")
    assert "not a stability test at this ψ" in rows["Binding C_D0 bound"]
    md = render_markdown(at_psi17)
    assert md.count(NA_HOLDS) >= len(PSI0_KEYS)


def _unstable(content, psi_deg):
    """The report made to say A_e is unstable (eig +0.24 +- 23.6j, the issue's example)
    while every psi = 0 criterion holds: the rendering must follow the eigenvalues."""
    c = copy.deepcopy(content)
    d = c["json"]
    d["inputs"]["psi"], d["inputs"]["psi_deg"] = math.radians(psi_deg), psi_deg
    for crit in d["criteria"].values():
        if crit["role"] == "psi = 0 argument":
            crit.update(holds=True, margin=abs(crit["margin"]), applies=psi_deg == 0,
                        note="" if psi_deg == 0 else "derived for ψ = 0; not a stability test "
                                                     "at this ψ")
    eig = {"real": 0.24, "imag": 23.6, "damping": -0.24 / math.hypot(0.24, 23.6),
           "omega_n": math.hypot(0.24, 23.6), "time_constant": 1 / 0.24}
    d["dominant_eigenvalue"] = eig
    d["eig_A"][0] = eig
    d["stable"] = False
    d["criteria"]["eig_A"].update(holds=False, margin=-0.24)
    return c


@pytest.mark.parametrize("psi_deg", [-17.0, 0.0])
def test_unstable_equilibrium_whose_psi0_criteria_hold_reads_unstable(at_psi17, psi_deg):
    bad = _unstable(at_psi17, psi_deg)
    card = summary_card(bad["json"])
    assert card["verdict"] == "UNSTABLE" and not card["ok"]
    assert "non-negative real part" in card["basis"]
    assert "0.24 + 23.6j 1/s" in dict(card["rows"])["Dominant eigenvalue"]
    page = render_html(bad)
    assert "Verdict: <span class='bad'>UNSTABLE</span>" in page
    rows = {r[0]: r for r in _table(page, "Stability criteria")[1:]}
    assert rows["eig_A"][4] == "NO"
    if psi_deg:
        assert all(rows[k][4] == NA_HOLDS for k in PSI0_KEYS)
        assert any("not a stability test" in w for w in card["warnings"])
    else:                                   # at psi = 0 they hold, and the card says so
        assert any("yet A_e is unstable" in w for w in card["warnings"])
