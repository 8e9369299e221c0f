"""Issue #15, defect 1: no command overwrites its inputs or an existing file.

Every case here destroyed data before the fix (exit status 0): an output
path equal to an input, two outputs on one path, an existing file replaced
silently, and the report's substring test for "its own" files.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import pytest

from samara_ctrl.cli import main
from samara_ctrl.output_files import (
    MANIFEST_NAME,
    Manifest,
    OutputFileError,
    atomic_write,
    check_outputs,
)
from samara_ctrl.report import FIGURE_FILES, MARKER, REPORT_FILES, ReportError, write_report

NORBERG_TOML = Path(__file__).resolve().parents[2] / "plant" / "data" / "specimens" / "norberg.toml"


def digest(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def run(capsys, *argv):
    try:
        rc = main([str(a) for a in argv])
    except SystemExit as exc:
        rc = exc.code
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.fixture
def spec(tmp_path):
    p = tmp_path / "s.toml"
    p.write_bytes(NORBERG_TOML.read_bytes())
    return p


@pytest.fixture
def flight_csv(tmp_path):
    from samara_ctrl.flightdata import generate_flight
    fl = generate_flight("norberg", "none", t_end=0.5, seed=1)
    return fl.to_csv(tmp_path / "f.csv")


def one_line_error(rc, err, *needles):
    assert rc == 1, err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    for n in needles:
        assert n in err, err


# --------------------------------------------------------------------------
# output = input
# --------------------------------------------------------------------------

def test_simulate_csv_onto_its_specimen_is_refused(capsys, spec):
    before = digest(spec)
    rc, out, err = run(capsys, "simulate", spec, "--csv", spec)
    one_line_error(rc, err, "--csv", "is also an input of this command")
    assert digest(spec) == before


def test_simulate_plot_onto_its_specimen_through_a_symlink_is_refused(capsys, spec, tmp_path):
    link = tmp_path / "link.png"
    link.symlink_to(spec)
    before = digest(spec)
    rc, out, err = run(capsys, "simulate", spec, "--plot", link, "--force")
    one_line_error(rc, err, "--plot", "is also an input")
    assert digest(spec) == before


def test_discover_json_onto_a_flight_is_refused(capsys, flight_csv):
    before = digest(flight_csv)
    rc, out, err = run(capsys, "discover", "norberg", flight_csv,
                       "--json", flight_csv, "--quiet")
    one_line_error(rc, err, "--json", "is also an input")
    assert digest(flight_csv) == before


def test_discover_plot_onto_a_hard_link_of_the_specimen_is_refused(capsys, spec, flight_csv,
                                                                   tmp_path):
    hard = tmp_path / "hard.png"
    os.link(spec, hard)
    before = digest(spec)
    rc, out, err = run(capsys, "discover", spec, flight_csv, "--plot", hard,
                       "--force", "--quiet")
    one_line_error(rc, err, "--plot", "is also an input")
    assert digest(spec) == before


def test_closed_loop_outputs_onto_the_specimen_are_refused(capsys, spec):
    before = digest(spec)
    for opt in ("--json", "--csv", "--plot"):
        rc, out, err = run(capsys, "closed-loop", spec, "--scenario", "heave-step", opt, spec)
        one_line_error(rc, err, opt, "is also an input")
    assert digest(spec) == before


# --------------------------------------------------------------------------
# output = another output
# --------------------------------------------------------------------------

def test_closed_loop_json_and_csv_on_one_path_is_refused(capsys, tmp_path):
    x = tmp_path / "x"
    rc, out, err = run(capsys, "closed-loop", "norberg", "--scenario", "heave-step",
                       "--json", x, "--csv", x)
    one_line_error(rc, err, "--csv", "is also given for --json")
    assert not x.exists()


def test_simulate_csv_and_plot_on_one_path_is_refused(capsys, tmp_path):
    x = tmp_path / "x.png"
    rc, out, err = run(capsys, "simulate", "norberg", "--csv", x, "--plot", x)
    one_line_error(rc, err, "--plot", "is also given for --csv")


# --------------------------------------------------------------------------
# existing outputs
# --------------------------------------------------------------------------

@pytest.mark.parametrize("argv", [
    ["simulate", "norberg", "--t-end", "0.2", "--csv"],
    ["simulate", "norberg", "--t-end", "0.2", "--plot"],
    ["closed-loop", "norberg", "--scenario", "heave-step", "--json"],
    ["discover", "norberg", "FLIGHT", "--json"],
])
def test_existing_output_is_kept_without_force(capsys, tmp_path, flight_csv, argv):
    target = tmp_path / "existing.out"
    target.write_text("precious")
    argv = [flight_csv if a == "FLIGHT" else a for a in argv]
    rc, out, err = run(capsys, *argv, target)
    one_line_error(rc, err, "exists; refusing to overwrite it", "--force")
    assert target.read_text() == "precious"


def test_force_replaces_an_existing_output(capsys, tmp_path):
    target = tmp_path / "sim.csv"
    target.write_text("old")
    rc, out, err = run(capsys, "simulate", "norberg", "--t-end", "0.2", "--csv", target,
                       "--force")
    assert rc == 0, err
    assert target.read_text().startswith("t,theta,theta_dot,phi_dot,v0")


def test_new_output_is_written_with_a_normal_mode_and_no_temp_left(capsys, tmp_path):
    target = tmp_path / "sim.csv"
    rc, out, err = run(capsys, "simulate", "norberg", "--t-end", "0.2", "--csv", target)
    assert rc == 0, err
    assert target.stat().st_mode & 0o644 == 0o644
    assert [p.name for p in tmp_path.iterdir()] == ["sim.csv"]


# --------------------------------------------------------------------------
# atomic writes
# --------------------------------------------------------------------------

def test_interrupted_write_leaves_the_old_file(tmp_path):
    target = tmp_path / "a.json"
    target.write_text("old contents")
    with pytest.raises(KeyboardInterrupt):
        with atomic_write(target) as fh:
            fh.write("half a new fi")
            raise KeyboardInterrupt
    assert target.read_text() == "old contents"
    assert [p.name for p in tmp_path.iterdir()] == ["a.json"]


def test_check_outputs_messages(tmp_path):
    with pytest.raises(OutputFileError, match=r"--csv .*: folder .*nowhere does not exist"):
        check_outputs({"--csv": tmp_path / "nowhere" / "a.csv"})
    with pytest.raises(OutputFileError, match=r"--csv .*: is a folder, not a file"):
        check_outputs({"--csv": tmp_path})
    assert check_outputs({"--csv": None, "--plot": tmp_path / "a.png"}) == {
        "--plot": tmp_path / "a.png"}


# --------------------------------------------------------------------------
# the report folder is owned by a manifest, not by a substring
# --------------------------------------------------------------------------

def test_report_never_overwrites_a_user_file_that_quotes_the_marker(tmp_path):
    user = tmp_path / "report.md"
    user.write_text(f"My notes. Our tool writes '<!-- {MARKER} -->' at the top.\n")
    before = digest(user)
    with pytest.raises(ReportError, match=r"report\.md: exists and was not written by "
                                          r"samara-ctrl into this folder.*--force"):
        write_report("norberg", tmp_path)
    assert digest(user) == before
    assert not (tmp_path / "report.html").exists()


def test_report_refreshes_its_own_files_but_not_edited_ones(tmp_path):
    write_report("samara-3", tmp_path)
    assert (tmp_path / MANIFEST_NAME).is_file()
    write_report("samara-3", tmp_path, psi=0.01)          # unchanged files: refreshed
    md = tmp_path / "report.md"
    md.write_text(md.read_text() + "\nmy edit\n")
    before = digest(md)
    with pytest.raises(ReportError, match=r"report\.md: exists and was changed since "
                                          r"samara-ctrl wrote it"):
        write_report("samara-3", tmp_path)
    assert digest(md) == before
    write_report("samara-3", tmp_path, force=True)        # asked for: replaced
    assert "my edit" not in md.read_text()
    assert Manifest(tmp_path, "samara-ctrl report").owns("report.md")


def test_report_refuses_a_foreign_manifest(tmp_path):
    (tmp_path / MANIFEST_NAME).write_text("not ours")
    with pytest.raises(ReportError, match="is not a samara-ctrl report manifest"):
        write_report("norberg", tmp_path)
    assert (tmp_path / MANIFEST_NAME).read_text() == "not ours"


def test_report_out_folder_holding_the_specimen_as_report_json(capsys, tmp_path):
    spec = tmp_path / "report.json"
    spec.write_bytes(NORBERG_TOML.read_bytes())
    before = digest(spec)
    rc, out, err = run(capsys, "report", spec, "--out", tmp_path, "--force")
    one_line_error(rc, err, "is also an input")
    assert digest(spec) == before


def test_cli_report_force(capsys, tmp_path):
    (tmp_path / "report.html").write_text("<html>someone else's</html>")
    rc, out, err = run(capsys, "report", "norberg", "--out", tmp_path)
    one_line_error(rc, err, "report.html: exists")
    rc, out, err = run(capsys, "report", "norberg", "--out", tmp_path, "--force")
    assert rc == 0, err
    assert json.loads((tmp_path / "report.json").read_text())["specimen"] == "norberg"
    assert set(json.loads((tmp_path / MANIFEST_NAME).read_text())["files"]) == (
        set(REPORT_FILES) | set(FIGURE_FILES.values()))
