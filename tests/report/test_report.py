"""The stability margin report: files, JSON keys, overwrite safety, failure
path, and a real render in headless Chromium."""

import json
import os
import re
import shutil
import subprocess

import pytest

from samara_ctrl.cli import main
from samara_ctrl.report import FIGURE_FILES, MARKER, REPORT_FILES, ReportError, write_report

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.fixture(scope="module")
def report_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    res = write_report("norberg", out)
    assert res["ok"]
    return out


def test_three_files_and_json_keys(report_dir):
    assert sorted(p.name for p in report_dir.iterdir()) == sorted(
        [*REPORT_FILES, *FIGURE_FILES.values(), ".samara-ctrl-manifest.json"])  # + the PNGs
    d = json.loads((report_dir / "report.json").read_text())
    for key in ("trim", "A", "eig_A", "eig_A_star", "eig_A_bar", "routh", "criteria",
                "cd0_bounds", "appendix_check"):
        assert key in d, key
    for c in d["criteria"].values():
        assert isinstance(c["holds"], bool) and isinstance(c["margin"], float)
    assert d["trim"]["theta_deg"] == pytest.approx(20.0, abs=1e-3)
    assert {e["name"] for e in d["appendix_check"]["entries"] if e["is_erratum"]} == {"A21", "A23"}
    assert d["fig10_sweep"]["summary"]["A_star_better_everywhere"] is True


def test_html_is_self_contained_with_figures(report_dir):
    html = (report_dir / "report.html").read_text()
    assert MARKER in html
    assert html.count("data:image/png;base64,") == 3
    assert "src='http" not in html and 'src="http' not in html
    for section in ("Routh", "Stability criteria", "C_D0 bounds", "Fig. 10", "Figs. 5",
                    "damping ratio", "time constant", "Appendix"):
        assert section in html, section
    md = (report_dir / "report.md").read_text()
    assert md.startswith(f"<!-- {MARKER} -->") and "| criterion |" in md


def test_markdown_links_png_files_beside_it_not_base64(report_dir):
    md = (report_dir / "report.md").read_text()
    assert "data:image" not in md and "base64" not in md
    assert len(md) < 40_000                                   # was 400 KB of base64
    links = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md)
    assert sorted(links) == sorted(FIGURE_FILES.values())
    manifest = json.loads((report_dir / ".samara-ctrl-manifest.json").read_text())
    for name in links:
        png = report_dir / name
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000
        assert name in manifest["files"]                       # owned, so a rerun may replace it


def test_report_never_overwrites_a_foreign_png(tmp_path):
    mine = tmp_path / FIGURE_FILES["fig10"]
    mine.write_bytes(b"my own picture")
    with pytest.raises(ReportError, match=r"report-fig10\.png: exists and was not written"):
        write_report("norberg", tmp_path)
    assert mine.read_bytes() == b"my own picture"
    assert not (tmp_path / "report.md").exists()


@pytest.mark.skipif(CHROMIUM is None and not os.environ.get("CI"),
                    reason="Debian's chromium is not installed (CI installs it)")
def test_html_renders_in_headless_chromium(report_dir, tmp_path):
    assert CHROMIUM, "chromium must be installed in CI (.ci/run installs it)"
    flags = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
             "--disable-background-networking", "--disable-component-update", "--disable-sync",
             f"--user-data-dir={tmp_path / 'profile'}"]
    url = (report_dir / "report.html").as_uri()
    dom = subprocess.run([CHROMIUM, *flags, "--dump-dom", url], capture_output=True,
                         text=True, timeout=120)
    assert dom.returncode == 0, dom.stderr[-2000:]
    assert 'data-figures-loaded="3"' in dom.stdout      # all three <img> decoded and sized
    assert "Stability margin report: norberg" in dom.stdout
    shot = tmp_path / "shot.png"
    proc = subprocess.run([CHROMIUM, *flags, "--window-size=1200,3000", f"--screenshot={shot}",
                           url], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and shot.stat().st_size > 50_000


def test_rewrites_its_own_files_but_never_unrelated_ones(tmp_path):
    keep = tmp_path / "notes.txt"
    keep.write_text("mine")
    write_report("samara-3", tmp_path)
    write_report("samara-3", tmp_path)                 # our own files: fine to refresh
    assert keep.read_text() == "mine"
    foreign = tmp_path / "other"
    foreign.mkdir()
    (foreign / "report.html").write_text("<html>someone else's</html>")
    with pytest.raises(ReportError, match=r"report\.html: exists and was not written by samara-ctrl"):
        write_report("norberg", foreign)
    assert (foreign / "report.html").read_text() == "<html>someone else's</html>"
    assert not (foreign / "report.json").exists()


def test_cli_report_on_toml_file(tmp_path, capsys):
    spec = tmp_path / "seed.toml"
    spec.write_text('name = "seed"\nmass = 1.3e-4\nradius = 0.035\nchord = 0.0096\n'
                    'f = 0.24\ncd0 = 0.13\n')
    before = spec.read_bytes()
    rc = main(["report", str(spec), "--out", str(tmp_path / "rep")])
    assert rc == 0
    assert "seed: STABLE" in capsys.readouterr().out
    assert spec.read_bytes() == before


def test_cli_report_without_equilibrium_says_why_and_fails(tmp_path, capsys):
    rc = main(["report", "norberg", "--cd0", "-0.1", "--out", str(tmp_path / "rep")])
    err = capsys.readouterr().err
    assert rc != 0
    assert err.count("\n") == 1 and "Eq. 27" in err
    d = json.loads((tmp_path / "rep" / "report.json").read_text())
    assert d["status"] == "no equilibrium" and "Eq. 27" in d["error"]
    assert "No equilibrium" in (tmp_path / "rep" / "report.html").read_text()


def test_report_controller_section(tmp_path):
    res = write_report("norberg", tmp_path, controller="lqr")
    d = res["json"]
    assert set(d["controller"]) == {"pitch", "heave", "mimo"}
    m = d["controller"]["pitch"]["margins"]["psi_cmd"]
    assert m["phase_margin_deg"] > 30 and m["disk_margin"] > 0.3
    html = (tmp_path / "report.html").read_text()
    assert "LQR loop margins" in html and "closed-loop poles" in html
