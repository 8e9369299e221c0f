"""The ``samara-ctrl`` command line: outputs, files, and one-line errors.

Most tests run the CLI in-process through :func:`samara_ctrl.cli.main`
(fast); a few run ``python -m samara_ctrl.cli`` in a subprocess to check
the real exit status and that stderr is exactly one line, never a
traceback.
"""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from samara_ctrl.cli import main

NORBERG_TOML = Path(__file__).resolve().parents[2] / "plant" / "data" / "specimens" / "norberg.toml"
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
CSV_HEADER = "t,theta,theta_dot,phi_dot,v0"
X0 = [0.785, 0.175, 25.13, -0.4]


# --------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------

def run(capsys, *argv):
    """Run the CLI in-process; return (exit status, stdout, stderr)."""
    try:
        rc = main([str(a) for a in argv])
    except SystemExit as exc:            # argparse usage errors exit through SystemExit
        rc = exc.code
    out, err = capsys.readouterr()
    return rc, out, err


def run_subprocess(*argv, cwd):
    proc = subprocess.run([sys.executable, "-m", "samara_ctrl.cli", *map(str, argv)],
                          capture_output=True, text=True, cwd=cwd, timeout=120,
                          env={**os.environ, "MPLBACKEND": "Agg"})
    return proc.returncode, proc.stdout, proc.stderr


def assert_one_line_error(err, *fragments):
    """stderr is exactly one line, an error line, with each fragment in it."""
    assert "Traceback" not in err
    lines = err.splitlines()
    assert len(lines) == 1, f"stderr should be one line, got {len(lines)}:\n{err}"
    assert err.endswith("\n")
    line = lines[0]
    assert line.startswith("samara-ctrl") and "error: " in line, line
    for frag in fragments:
        assert frag in line, f"{frag!r} not in {line!r}"


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    if "matplotlib.pyplot" in sys.modules:
        sys.modules["matplotlib.pyplot"].close("all")


@pytest.fixture
def bad_toml(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text('name = "broken"\nmass = = 0.1\n')
    return path


@pytest.fixture
def bad_value_toml(tmp_path):
    path = tmp_path / "negative.toml"
    path.write_text(NORBERG_TOML.read_text().replace("mass = 0.00013", "mass = -0.00013"))
    return path


@pytest.fixture
def own_toml(tmp_path):
    """A copy of the Norberg specimen under another name, as a user's own file."""
    path = tmp_path / "my_seed.toml"
    path.write_text(NORBERG_TOML.read_text().replace('name = "norberg"', 'name = "my-seed"'))
    return path


def read_csv(path):
    text = path.read_text()
    rows = list(csv.reader(text.splitlines()))
    return text, rows[0], np.array(rows[1:], dtype=float)


# --------------------------------------------------------------------------
# trim
# --------------------------------------------------------------------------

def test_trim_text(capsys):
    rc, out, err = run(capsys, "trim", "norberg")
    assert rc == 0 and err == ""
    assert "Trim of 'norberg' at psi=0.000 deg" in out
    for word in ("theta", "phi_dot", "v0", "lambda", "residual"):
        assert word in out
    assert "theta_deg     = 20.000 deg" in out           # theta in degrees
    assert "rev/s" in out                  # phi_dot in rev/s


def test_trim_json(capsys):
    rc, out, err = run(capsys, "trim", "norberg", "--json")
    assert rc == 0 and err == ""
    d = json.loads(out)
    for key in ("theta", "theta_deg", "phi_dot", "phi_dot_rev_s", "v0", "lambda"):
        assert key in d and isinstance(d[key], float), key
    assert d["specimen"] == "norberg" and d["method"] == "paper"
    assert d["theta_deg"] == pytest.approx(20.0, abs=0.01)
    assert d["theta"] == pytest.approx(math.radians(d["theta_deg"]), rel=1e-12)
    assert d["phi_dot_rev_s"] == pytest.approx(d["phi_dot"] / (2 * math.pi), rel=1e-12)
    assert d["lambda"] == pytest.approx(-d["v0"] / (d["phi_dot"] * 0.035), rel=1e-9)
    assert d["phi_dot_rev_s"] == pytest.approx(13.3, abs=0.05)       # Table 2, modelled
    assert d["v0"] == pytest.approx(-0.82, abs=0.02)                 # Table 2, modelled
    assert d["psi"] == 0.0 and d["cd0"] == pytest.approx(0.124)
    assert d["residual"] < 1e-9


def test_trim_psi(capsys):
    rc, out, err = run(capsys, "trim", "norberg", "--psi", "5")
    assert rc == 0 and err == ""
    assert "psi=5.000 deg" in out
    rc, out, _ = run(capsys, "trim", "norberg", "--psi", "5", "--json")
    d = json.loads(out)
    assert d["psi_deg"] == pytest.approx(5.0) and d["psi"] == pytest.approx(math.radians(5))
    assert d["theta_deg"] > 20.0 + 1.0      # feathering raises the coning angle
    assert d["residual"] < 1e-9


def test_trim_newton_agrees_with_paper(capsys):
    _, out, _ = run(capsys, "trim", "norberg", "--psi", "5", "--json")
    paper = json.loads(out)
    rc, out, err = run(capsys, "trim", "norberg", "--psi", "5", "--json", "--method", "newton")
    assert rc == 0 and err == ""
    newton = json.loads(out)
    assert newton["method"] == "newton"
    for key in ("theta", "phi_dot", "v0", "lambda"):
        assert newton[key] == pytest.approx(paper[key], rel=1e-7)


def test_trim_cd0_override(capsys):
    rc, out, _ = run(capsys, "trim", "norberg", "--cd0", "0.2", "--json")
    assert rc == 0 and json.loads(out)["cd0"] == pytest.approx(0.2)


def test_trim_specimen_toml_path(capsys, own_toml):
    rc, out, err = run(capsys, "trim", own_toml, "--json")
    assert rc == 0 and err == ""
    d = json.loads(out)
    assert d["specimen"] == "my-seed"
    assert d["theta_deg"] == pytest.approx(20.0, abs=0.01)


def test_trim_specimen_relative_toml_path(capsys, own_toml, monkeypatch):
    monkeypatch.chdir(own_toml.parent)
    rc, out, err = run(capsys, "trim", own_toml.name)
    assert rc == 0 and err == ""
    assert "Trim of 'my-seed'" in out


def test_trim_other_catalogue_specimen(capsys):
    rc, out, _ = run(capsys, "trim", "samara-1", "--json")
    assert rc == 0 and json.loads(out)["specimen"] == "samara-1"


# --------------------------------------------------------------------------
# linearize
# --------------------------------------------------------------------------

def test_linearize_json(capsys):
    rc, out, err = run(capsys, "linearize", "norberg", "--json")
    assert rc == 0 and err == ""
    d = json.loads(out)
    A, B, C, D = (np.array(d[k], dtype=float) for k in "ABCD")
    assert A.shape == (4, 4) and B.shape == (4, 3)
    assert d["states"] == ["theta", "theta_dot", "phi_dot", "v0"]
    assert d["inputs"] == ["psi", "cd0", "w"]
    assert d["outputs"][:4] == d["states"] and "lambda" in d["outputs"]
    assert C.shape == (len(d["outputs"]), 4) and D.shape == (len(d["outputs"]), 3)
    assert np.all(np.isfinite(A)) and np.all(np.isfinite(B))
    assert np.allclose(C[:4], np.eye(4)) and np.allclose(D[:4], 0.0)
    eig = d["eigenvalues"]
    assert len(eig) == 4
    assert all(e["real"] < 0 for e in eig), eig
    got = np.sort_complex(np.array([e["real"] + 1j * e["imag"] for e in eig]))
    assert np.allclose(got, np.sort_complex(np.linalg.eigvals(A)), rtol=1e-9)
    assert d["trim"]["theta_deg"] == pytest.approx(20.0, abs=0.01)


def test_linearize_text(capsys):
    rc, out, err = run(capsys, "linearize", "norberg")
    assert rc == 0 and err == ""
    for part in ("Linearisation of 'norberg'", "A =", "B =", "C =", "D =", "eigenvalues of A:"):
        assert part in out
    eig_lines = out.split("eigenvalues of A:")[1].strip().splitlines()
    assert len(eig_lines) == 4
    assert all(line.split()[0].startswith("-") for line in eig_lines)


# --------------------------------------------------------------------------
# simulate
# --------------------------------------------------------------------------

def test_simulate_csv_and_plot(capsys, tmp_path):
    out_csv, out_png = tmp_path / "out.csv", tmp_path / "out.png"
    rc, out, err = run(capsys, "simulate", "norberg", "--t-end", "1",
                       "--csv", out_csv, "--plot", out_png)
    assert rc == 0 and err == ""
    assert f"wrote {out_csv}" in out and f"wrote {out_png}" in out
    text, header, data = read_csv(out_csv)
    assert text.splitlines()[0] == CSV_HEADER
    assert header == CSV_HEADER.split(",")
    assert data.shape == (1001, 5)
    assert data[0, 0] == 0.0 and data[-1, 0] == pytest.approx(1.0)
    assert np.all(np.diff(data[:, 0]) > 0)
    assert np.allclose(data[0, 1:], 0.0)             # default start: rest
    assert np.all(np.isfinite(data))
    assert data[-1, 1] == pytest.approx(math.radians(20.0), abs=math.radians(1.0))   # near trim
    png = out_png.read_bytes()
    assert len(png) > len(PNG_MAGIC) and png.startswith(PNG_MAGIC)


def test_simulate_x0(capsys, tmp_path):
    out_csv = tmp_path / "x0.csv"
    rc, out, err = run(capsys, "simulate", "norberg", "--x0", ",".join(map(str, X0)),
                       "--t-end", "0.2", "--csv", out_csv)
    assert rc == 0 and err == ""
    assert f"from x0={X0}" in out
    _, header, data = read_csv(out_csv)
    assert header == CSV_HEADER.split(",")
    assert data.shape == (201, 5)
    assert data[0, 1:] == pytest.approx(X0, rel=1e-9)


def test_simulate_text(capsys):
    rc, out, err = run(capsys, "simulate", "norberg", "--t-end", "0.1")
    assert rc == 0 and err == ""
    assert "Simulated 'norberg' for 0.1 s" in out
    assert "peak descent speed" in out and "trim:" in out


def test_simulate_without_trim_notes_it_on_one_line(capsys):
    """cd0 < 0 has no trim, but the transient still runs; stderr carries one note."""
    rc, out, err = run(capsys, "simulate", "norberg", "--t-end", "0.05", "--cd0", "-0.1")
    assert rc == 0
    assert "Simulated 'norberg'" in out and "trim:" not in out
    assert len(err.splitlines()) == 1 and err.startswith("note: no trim to compare with")
    assert "Eq. 27" in err and "Traceback" not in err


# --------------------------------------------------------------------------
# errors, in-process: exit status, one stderr line, a message that says why
# --------------------------------------------------------------------------

ERROR_CASES = [
    # (id, argv, exit status, fragments of the one stderr line)
    ("unknown-specimen", ["trim", "nosuch"], 1, ["unknown specimen 'nosuch'", "norberg"]),
    ("unknown-specimen-sim", ["simulate", "samara-9", "--t-end", "0.1"], 1,
     ["unknown specimen 'samara-9'"]),
    ("missing-file", ["trim", "{tmp}/missing.toml"], 1,
     ["{tmp}/missing.toml: specimen file not found"]),
    ("bad-toml", ["trim", "{bad_toml}"], 1, ["{bad_toml}: not valid TOML", "line 2"]),
    ("bad-value-toml", ["linearize", "{bad_value_toml}"], 1,
     ["{bad_value_toml}: 'mass' must be > 0 kg, got -0.00013"]),
    ("cd0-negative", ["trim", "norberg", "--cd0", "-0.1"], 1,
     ["no steady autorotation for specimen 'norberg'", "cd0=-0.1", "Eq. 27"]),
    ("cd0-zero-linearize", ["linearize", "norberg", "--cd0", "0"], 1, ["Eq. 27"]),
    ("cd0-nan", ["trim", "norberg", "--cd0", "nan"], 1, ["trim input 'cd0' must be finite"]),
    ("cd0-abc", ["trim", "norberg", "--cd0", "abc"], 2, ["argument --cd0", "'abc'"]),
    ("x0-short", ["simulate", "norberg", "--x0", "1,2"], 2,
     ["argument --x0", "needs 4 comma-separated", "got '1,2'"]),
    ("x0-long", ["simulate", "norberg", "--x0", "1,2,3,4,5"], 2, ["argument --x0", "needs 4"]),
    ("x0-word", ["simulate", "norberg", "--x0", "0.1,0,a,0"], 2, ["--x0 values must be numbers"]),
    ("x0-nan", ["simulate", "norberg", "--x0", "nan,0,0,0"], 2, ["--x0 values must be finite"]),
    ("x0-theta-95deg", ["simulate", "norberg", "--x0", f"{math.radians(95)},0,0,0"], 1,
     ["x0 theta must be in (-90, 90) deg, got 95 deg"]),
    ("t-end-negative", ["simulate", "norberg", "--t-end", "-1"], 2,
     ["argument --t-end", "expected a positive number, got '-1'"]),
    ("t-end-zero", ["simulate", "norberg", "--t-end", "0"], 2, ["argument --t-end", "'0'"]),
    ("t-end-nan", ["simulate", "norberg", "--t-end", "nan"], 2, ["argument --t-end", "'nan'"]),
    ("psi-abc", ["trim", "norberg", "--psi", "abc"], 2,
     ["argument --psi", "expected a number of degrees, got 'abc'"]),
    ("psi-inf", ["linearize", "norberg", "--psi", "inf"], 2, ["argument --psi", "finite"]),
    # refused at the edge, echoing the degrees typed (was: "got 1.5708 rad")
    ("psi-90", ["trim", "norberg", "--psi", "90"], 2, ["psi must be in (-90, 90) deg, got 90 deg"]),
    ("psi-95", ["report", "norberg", "--psi", "95", "--out", "{tmp}"], 2,
     ["psi must be in (-90, 90) deg, got 95 deg"]),
    ("method-bogus", ["trim", "norberg", "--method", "bogus"], 2,
     ["argument --method", "invalid choice: 'bogus'"]),
    ("csv-unwritable", ["simulate", "norberg", "--t-end", "0.05", "--csv", "/nonexistent_dir/x.csv"],
     1, ["--csv /nonexistent_dir/x.csv: folder /nonexistent_dir does not exist"]),
    ("csv-is-directory", ["simulate", "norberg", "--t-end", "0.05", "--csv", "{tmp}"], 1,
     ["--csv {tmp}: is a folder, not a file"]),
    ("plot-unwritable", ["simulate", "norberg", "--t-end", "0.05", "--plot", "/nonexistent_dir/x.png"],
     1, ["--plot /nonexistent_dir/x.png: folder /nonexistent_dir does not exist"]),
    ("no-command", [], 2, ["required"]),
    ("unknown-command", ["frobnicate", "norberg"], 2, ["invalid choice: 'frobnicate'"]),
    ("missing-specimen", ["trim"], 2, ["required", "SPECIMEN"]),
]


def _fill(items, subs):
    return [str(i).format(**subs) for i in items]


@pytest.fixture
def subs(tmp_path, bad_toml, bad_value_toml):
    assert not os.path.exists("/nonexistent_dir")
    return {"tmp": str(tmp_path), "bad_toml": str(bad_toml), "bad_value_toml": str(bad_value_toml)}


@pytest.mark.parametrize("argv, status, fragments",
                         [c[1:] for c in ERROR_CASES], ids=[c[0] for c in ERROR_CASES])
def test_error_in_process(capsys, subs, argv, status, fragments):
    rc, _, err = run(capsys, *_fill(argv, subs))
    assert rc == status, err
    assert_one_line_error(err, *_fill(fragments, subs))


def test_failed_run_writes_no_files(capsys, tmp_path, monkeypatch):
    """A failed run (bad specimen) creates no output file."""
    monkeypatch.chdir(tmp_path)
    rc, _, err = run(capsys, "simulate", "nosuch", "--csv", "out.csv", "--plot", "out.png")
    assert rc == 1 and len(err.splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------
# the real process: exit status and stderr
# --------------------------------------------------------------------------

def test_subprocess_trim_json(tmp_path):
    rc, out, err = run_subprocess("trim", "norberg", "--json", cwd=tmp_path)
    assert rc == 0, err
    assert err == ""
    assert json.loads(out)["theta_deg"] == pytest.approx(20.0, abs=0.01)


SUBPROCESS_CASES = ["unknown-specimen", "bad-toml", "cd0-negative", "x0-short", "t-end-negative",
                    "psi-abc", "csv-unwritable"]


@pytest.mark.parametrize("case", SUBPROCESS_CASES)
def test_error_subprocess(tmp_path, subs, case):
    _, argv, status, fragments = next(c for c in ERROR_CASES if c[0] == case)
    rc, _, err = run_subprocess(*_fill(argv, subs), cwd=tmp_path)
    assert rc == status != 0
    assert_one_line_error(err, *_fill(fragments, subs))


@pytest.mark.skipif(shutil.which("samara-ctrl") is None, reason="console script not on PATH")
def test_console_script_error(tmp_path):
    proc = subprocess.run(["samara-ctrl", "trim", "nosuch"], capture_output=True, text=True,
                          cwd=tmp_path, timeout=120)
    assert proc.returncode == 1
    assert_one_line_error(proc.stderr, "unknown specimen 'nosuch'")


# ---------------------------------------------------------------- one grammar (issue #11)
def test_version(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0 and capsys.readouterr().out.startswith("samara-ctrl ")


@pytest.mark.parametrize("sub", ["trim", "linearize"])
def test_json_dash_and_path(capsys, tmp_path, sub):
    rc, out, _ = run(capsys, sub, "norberg", "--json", "-")
    assert rc == 0 and json.loads(out)
    path = tmp_path / "o.json"
    rc, out, _ = run(capsys, sub, "norberg", "--json", str(path))
    assert rc == 0 and json.loads(path.read_text()) and f"wrote {path}" in out
    rc, _, err = run(capsys, sub, "norberg", "--json", str(path))
    assert rc == 1 and "exists" in err and len(err.strip().splitlines()) == 1


def test_closed_loop_json_to_stdout_keeps_stdout_json(capsys):
    rc, out, err = run(capsys, "closed-loop", "norberg", "--scenario", "heave-step",
                       "--controller", "lqr", "--t-end", "2.5", "--json", "-")
    assert rc in (0, 3)
    assert json.loads(out)["scenario"] == "heave-step" and "heave-step with" in err


def test_solver_with_lqr_is_an_error(capsys):
    rc, _, err = run(capsys, "closed-loop", "norberg", "--scenario", "gust", "--controller",
                     "lqr", "--solver", "ipopt")
    assert rc == 1 and "--solver applies to --controller mpc only" in err
    assert len(err.strip().splitlines()) == 1


def test_failed_closed_loop_criteria_exit_3(capsys):
    """The open loop does not track a heave step: criteria FAIL is exit status 3, not 0."""
    rc, out, _ = run(capsys, "closed-loop", "norberg", "--scenario", "heave-step",
                     "--controller", "open", "--t-end", "2.5")
    assert "criteria FAIL" in out and rc == 3


def test_discover_takes_the_specimen_first_and_notes_the_old_option(capsys, tmp_path):
    from samara_ctrl.flightdata import generate_flight
    p = tmp_path / "f.csv"
    generate_flight("norberg", seed=1).to_csv(p)
    rc, out, err = run(capsys, "discover", str(p), "--quiet")
    assert rc == 1 and "needs the specimen first" in err
    rc, out, err = run(capsys, "discover", "--specimen", "norberg", str(p), "--quiet")
    assert rc == 0 and "deprecated" in err and "verdict:" in out


@pytest.mark.parametrize("argv", [["simulate", "norberg", "--t-end", "0.3"],
                                  ["report", "norberg", "--out", "{tmp}/rep"]])
def test_json_everywhere(capsys, tmp_path, argv):
    """--json [OUT|-] on simulate and report too (#11: one grammar)."""
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    rc, out, err = run(capsys, *argv, "--json", "-")
    assert rc == 0 and json.loads(out)["specimen"] == "norberg"
    path = tmp_path / "copy.json"
    rc, out, err = run(capsys, *argv, "--json", str(path), "--force")
    assert rc == 0 and json.loads(path.read_text())["specimen"] == "norberg"


def test_closed_loop_with_sensors_reports_estimation_error(capsys):
    from samara_ctrl.cli import main
    rc = main(["closed-loop", "norberg", "--scenario", "heave-step", "--sensors", "imu-baro",
               "--json", "-"])
    cap = capsys.readouterr()
    assert rc == 0
    d = json.loads(cap.out)
    assert d["sensors"] == "imu-baro" and d["criteria_hold"]
    assert set(d["estimation_rms"]) >= {"theta", "theta_dot", "phi_dot", "v0"}
    assert "output feedback (EKF on imu-baro): estimation RMS error" in cap.err


def test_closed_loop_with_the_mhe(capsys):
    from samara_ctrl.cli import main
    rc = main(["closed-loop", "norberg", "--scenario", "pitch-step", "--estimator", "mhe",
               "--json", "-"])
    cap = capsys.readouterr()
    assert rc == 0
    d = json.loads(cap.out)
    assert d["estimator"] == "MHE" and d["sensors"] == "imu-baro" and d["criteria_hold"]
    assert "output feedback (MHE on imu-baro)" in cap.err
    with pytest.raises(SystemExit) as exc:                    # argparse: usage, status 2
        main(["closed-loop", "norberg", "--scenario", "pitch-step", "--estimator", "ukf"])
    assert exc.value.code == 2 and "--estimator" in capsys.readouterr().err


def test_closed_loop_refuses_sensors_that_hide_a_controlled_state(capsys):
    from samara_ctrl.cli import main
    rc = main(["closed-loop", "norberg", "--scenario", "heave-step", "--sensors", "gyro-only"])
    err = capsys.readouterr().err.strip()
    assert rc == 1 and len(err.splitlines()) == 1
    assert "'gyro-only'" in err and "v0 unobservable" in err
