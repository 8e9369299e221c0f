"""CLI fuzz (issue #15): every subcommand against every class of bad input.

Each subcommand that reads a specimen is run with every class of bad TOML;
``discover`` with every class of bad CSV; every subcommand that writes with
an output that is an input, an output shared by two options, and an output
that already exists.  The contract checked for each run:

* the exit status is not 0 (or the run is a clean success, e.g. a TOML with
  a UTF-8 byte-order mark, which is valid);
* a failure prints exactly one line on stderr, starting ``samara-ctrl:``,
  and never a traceback;
* the input files are byte-for-byte unchanged (SHA-256 before and after).

Runs are in-process (:func:`samara_ctrl.cli.main`, fast), so an uncaught
exception fails the test; a few run in a subprocess to check the real exit
status.
"""

from __future__ import annotations

import hashlib
import subprocess
import sys
from pathlib import Path

import pytest

from samara_ctrl.cli import main

NORBERG = (Path(__file__).resolve().parents[2] / "plant" / "data" / "specimens"
           / "norberg.toml").read_text()
GOOD_TOML = ('name = "seed"\nmass = 1.3e-4\nradius = 0.035\nchord = 0.0096\nf = 0.238\n'
             'cd0 = 0.124\n')

#: name -> bytes of a specimen file.  All are bad except "bom" (valid TOML
#: after the byte-order mark).
BAD_TOML = {
    "empty": b"",
    "binary": bytes(range(256)) * 4,
    "syntax": b"name = \"seed\nmass = = 3\n",
    "huge-int": GOOD_TOML.replace("mass = 1.3e-4", "mass = " + "9" * 400).encode(),
    "huge-float": GOOD_TOML.replace("mass = 1.3e-4", "mass = 1e400").encode(),
    "nan": GOOD_TOML.replace("mass = 1.3e-4", "mass = nan").encode(),
    "inf-chord": GOOD_TOML.replace("chord = 0.0096", "chord = inf").encode(),
    "negative": GOOD_TOML.replace("mass = 1.3e-4", "mass = -1.3e-4").encode(),
    "zero-radius": GOOD_TOML.replace("radius = 0.035", "radius = 0").encode(),
    "string": GOOD_TOML.replace("mass = 1.3e-4", 'mass = "heavy"').encode(),
    "bool": GOOD_TOML.replace("mass = 1.3e-4", "mass = true").encode(),
    "array": GOOD_TOML.replace("mass = 1.3e-4", "mass = [1, 2]").encode(),
    "table": GOOD_TOML.replace("mass = 1.3e-4\n", "").encode() + b"[mass]\nvalue = 1.3e-4\n",
    "date": GOOD_TOML.replace("mass = 1.3e-4", "mass = 2024-01-01").encode(),
    "missing": GOOD_TOML.replace("mass = 1.3e-4\n", "").encode(),
    "unknown-key": (GOOD_TOML + "colour = 3\n").encode(),
    "span": (GOOD_TOML + "r0 = 0.9\nrf = 0.2\n").encode(),
    "int-name": GOOD_TOML.replace('name = "seed"', "name = 5").encode(),
    "latin1": GOOD_TOML.encode() + "# m\xe4ple\n".encode("latin-1"),
    "bom": b"\xef\xbb\xbf" + GOOD_TOML.encode(),
}

FLIGHT_HEADER = "t,theta,theta_dot,phi_dot,v0\n"


def _flight_rows(n=40):
    return "".join(f"{0.01 * i:.2f},{0.3 + 0.001 * i},{0.01},{60 + i * 0.5},{-0.8 + 0.001 * i}\n"
                   for i in range(n))


#: name -> bytes of a flight / steady CSV; every one is bad.
BAD_CSV = {
    "empty": b"",
    "binary": bytes(range(256)) * 4,
    "header-only": FLIGHT_HEADER.encode(),
    "one-row": (FLIGHT_HEADER + "0,0.3,0,60,-0.8\n").encode(),
    "non-numeric": (FLIGHT_HEADER + _flight_rows(10) + "0.5,abc,0,60,-0.8\n").encode(),
    "nan": (FLIGHT_HEADER + _flight_rows(10) + "0.5,nan,0,60,-0.8\n").encode(),
    "huge": (FLIGHT_HEADER + _flight_rows(10) + "0.5,1e400,0,60,-0.8\n").encode(),
    "ragged": (FLIGHT_HEADER + _flight_rows(10) + "0.5,0.3\n").encode(),
    "unknown-column": ("t,theta,colour\n" + "0,0.3,1\n0.01,0.3,2\n").encode(),
    "duplicate-column": ("t,theta,theta\n" + "0,0.3,1\n0.01,0.3,2\n").encode(),
    "t-backwards": (FLIGHT_HEADER + "0.1,0.3,0,60,-0.8\n0.0,0.3,0,60,-0.8\n"
                    + _flight_rows(10)).encode(),
    "no-channels": ("t\n0\n0.01\n0.02\n").encode(),
    "latin1": FLIGHT_HEADER.encode() + "0,0.3,0,60,-0.8 # m\xe4ple\n".encode("latin-1"),
}


def sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest() if path.is_file() else "-"


def run(capsys, argv):
    try:
        rc = main([str(a) for a in argv])
    except SystemExit as exc:          # argparse usage errors
        rc = exc.code
    out, err = capsys.readouterr()
    return rc, out, err


def check(rc, err, inputs, hashes):
    """The contract: a clean success, or one error line; inputs unchanged."""
    assert "Traceback" not in err, err
    if rc != 0:
        lines = err.splitlines()
        assert len(lines) == 1, f"stderr should be one line:\n{err}"
        assert lines[0].startswith("samara-ctrl"), lines[0]
    for p, h in zip(inputs, hashes):
        assert sha(p) == h, f"{p} was modified"


def commands(spec, tmp):
    """Each subcommand that reads a specimen, writing (if at all) into ``tmp``."""
    return {
        "trim": ["trim", spec, "--json"],
        "linearize": ["linearize", spec],
        "simulate": ["simulate", spec, "--t-end", "0.1", "--csv", tmp / "s.csv"],
        "report": ["report", spec, "--out", tmp / "rep"],
        "closed-loop": ["closed-loop", spec, "--scenario", "heave-step", "--t-end", "2.5",
                        "--json", tmp / "c.json"],
        "discover": ["discover", spec, tmp / "f.csv", "--quiet"],
    }


@pytest.fixture
def flight_file(tmp_path):
    """A valid, short flight (never fitted here: every run fails before)."""
    from samara_ctrl.flightdata import generate_flight
    return generate_flight("norberg", "none", t_end=0.6, seed=3).to_csv(tmp_path / "f.csv")


@pytest.mark.parametrize("toml_case", sorted(BAD_TOML))
@pytest.mark.parametrize("sub", ["trim", "linearize", "simulate", "report", "closed-loop",
                                 "discover"])
def test_bad_specimen_file(capsys, tmp_path, flight_file, sub, toml_case):
    spec = tmp_path / "spec.toml"
    spec.write_bytes(BAD_TOML[toml_case])
    argv = commands(spec, tmp_path)[sub]
    if sub == "discover" and toml_case == "bom":
        # a valid specimen would start a real fit; pair it with a bad CSV instead
        flight_file.write_bytes(BAD_CSV["nan"])
    inputs = [spec, flight_file]
    hashes = [sha(p) for p in inputs]
    rc, out, err = run(capsys, argv)
    check(rc, err, inputs, hashes)
    if toml_case == "bom":
        if sub != "discover":
            assert rc == 0, err                 # a BOM is valid UTF-8 TOML
    else:
        assert rc != 0, f"bad specimen {toml_case!r} was accepted:\n{out}"
        assert str(spec) in err or "spec.toml" in err, err


@pytest.mark.parametrize("sub", ["trim", "linearize", "simulate", "report", "closed-loop",
                                 "discover"])
@pytest.mark.parametrize("where", ["directory", "missing"])
def test_specimen_path_not_a_file(capsys, tmp_path, flight_file, sub, where):
    spec = tmp_path / ("adir.toml" if where == "directory" else "missing.toml")
    if where == "directory":
        spec.mkdir()
    rc, out, err = run(capsys, commands(spec, tmp_path)[sub])
    check(rc, err, [flight_file], [sha(flight_file)])
    assert rc != 0 and "adir.toml" in err or "missing.toml" in err, err


@pytest.mark.parametrize("csv_case", sorted(BAD_CSV))
def test_bad_flight_file(capsys, tmp_path, csv_case):
    spec = tmp_path / "spec.toml"
    spec.write_text(NORBERG)
    data = tmp_path / "f.csv"
    data.write_bytes(BAD_CSV[csv_case])
    inputs = [spec, data]
    hashes = [sha(p) for p in inputs]
    rc, out, err = run(capsys, ["discover", spec, data, "--quiet",
                                "--json", tmp_path / "out.json"])
    check(rc, err, inputs, hashes)
    assert rc != 0, f"bad flight {csv_case!r} was accepted:\n{out}"
    assert "f.csv" in err, err
    assert not (tmp_path / "out.json").exists()


#: subcommand -> its output options
OUTPUTS = {
    "simulate": ["--csv", "--plot"],
    "closed-loop": ["--json", "--csv", "--plot"],
    "discover": ["--json", "--plot", "--plot-residuals"],
}


def base(sub, spec, data):
    return {"simulate": ["simulate", spec, "--t-end", "0.1"],
            "closed-loop": ["closed-loop", spec, "--scenario", "heave-step", "--t-end", "2.5"],
            "discover": ["discover", spec, data, "--quiet"]}[sub]


CASES = [(sub, opt) for sub, opts in OUTPUTS.items() for opt in opts]


@pytest.mark.parametrize("sub,opt", CASES)
@pytest.mark.parametrize("target", ["specimen", "data"])
def test_output_is_an_input(capsys, tmp_path, flight_file, sub, opt, target):
    if target == "data" and sub != "discover":
        pytest.skip("the flight file is not an input of this subcommand")
    spec = tmp_path / "spec.toml"
    spec.write_text(NORBERG)
    inputs = [spec, flight_file]
    hashes = [sha(p) for p in inputs]
    victim = spec if target == "specimen" else flight_file
    rc, out, err = run(capsys, base(sub, spec, flight_file) + [opt, victim, "--force"])
    check(rc, err, inputs, hashes)
    assert rc == 1 and "is also an input" in err, err


@pytest.mark.parametrize("sub,opt", CASES)
def test_output_is_another_output(capsys, tmp_path, flight_file, sub, opt):
    spec = tmp_path / "spec.toml"
    spec.write_text(NORBERG)
    other = next(o for o in OUTPUTS[sub] if o != opt)
    shared = tmp_path / "shared.out"
    rc, out, err = run(capsys, base(sub, spec, flight_file) + [other, shared, opt, shared])
    check(rc, err, [spec, flight_file], [sha(spec), sha(flight_file)])
    assert rc == 1 and "is also given for" in err, err
    assert not shared.exists()


@pytest.mark.parametrize("sub,opt", CASES)
def test_output_exists(capsys, tmp_path, flight_file, sub, opt):
    spec = tmp_path / "spec.toml"
    spec.write_text(NORBERG)
    existing = tmp_path / "existing.out"
    existing.write_text("keep me")
    rc, out, err = run(capsys, base(sub, spec, flight_file) + [opt, existing])
    check(rc, err, [spec, flight_file, existing], [sha(spec), sha(flight_file), sha(existing)])
    assert rc == 1 and "exists; refusing to overwrite it" in err, err


def test_report_output_folder_exists_with_foreign_files(capsys, tmp_path):
    out = tmp_path / "rep"
    out.mkdir()
    (out / "report.json").write_text("{}")
    rc, _, err = run(capsys, ["report", "norberg", "--out", out])
    check(rc, err, [out / "report.json"], [sha(out / "report.json")])
    assert rc == 1 and "report.json: exists" in err, err


@pytest.mark.parametrize("toml_case", ["huge-int", "binary", "latin1"])
def test_subprocess_exit_status_and_one_line(tmp_path, toml_case):
    spec = tmp_path / "spec.toml"
    spec.write_bytes(BAD_TOML[toml_case])
    proc = subprocess.run([sys.executable, "-m", "samara_ctrl.cli", "trim", str(spec)],
                          capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert proc.returncode == 1, proc.stderr
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr, proc.stderr
