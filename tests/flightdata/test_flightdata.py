"""Flight data: CSV round trip, every bad-data check, read-only reading,
steady data, and the synthetic-flight generator (reproducibility, noise,
effect signatures of the default sizes)."""

from __future__ import annotations

import dataclasses
import math
import os
import re
import stat

import numpy as np
import pytest

from samara_ctrl.flightdata import (CHANNELS, DEFAULT_EFFECT_SIZE, DEFAULT_X0, EFFECTS,
                                    MIN_SAMPLES, MIN_SPAN_S, X0_DEFAULTS, Flight,
                                    FlightDataError, effect_parameters, effect_signature,
                                    generate_flight, read_flight_csv, read_steady_csv,
                                    write_steady_csv)
from samara_ctrl.plant import specimen

NOISE = 0.01


# --------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------

@pytest.fixture(scope="module")
def flight():
    """A noisy synthetic flight with every channel (the base of the bad files)."""
    return generate_flight("norberg", "none", with_position=True, seed=3)


def table(fl, cols=None):
    """(header, array) of a flight, optionally restricted to ``cols``."""
    cols = list(fl.columns) if cols is None else list(cols)
    data = {"t": fl.t, **fl.channels, **fl.inputs}
    return cols, np.column_stack([data[c] for c in cols])


def write(path, header, values=None, *, text=None):
    """Write a CSV from a header and an array (or raw text)."""
    if text is None:
        lines = [",".join(header)] + [",".join(repr(float(v)) for v in row) for row in values]
        text = "\n".join(lines) + "\n"
    path.write_text(text, encoding="utf-8")
    return path


def replace_line(path, lineno, new):
    lines = path.read_text().splitlines()
    lines[lineno - 1] = new
    path.write_text("\n".join(lines) + "\n")
    return path


def expect(fn, path, *fragments):
    """Call ``fn(path)``, expect FlightDataError whose message has the file and fragments."""
    with pytest.raises(FlightDataError) as info:
        fn(path)
    msg = str(info.value)
    assert msg.startswith(str(path)), msg
    for frag in fragments:
        assert re.search(frag, msg), f"{frag!r} not in {msg!r}"
    return info.value


# --------------------------------------------------------------------------
# round trip
# --------------------------------------------------------------------------

@pytest.mark.parametrize("effect", EFFECTS)
def test_round_trip(tmp_path, effect):
    f = generate_flight("norberg", effect, with_position=True, seed=7)
    path = f.to_csv(tmp_path / f"{effect}.csv")
    g = read_flight_csv(path)
    assert g.source == str(path)
    np.testing.assert_array_equal(g.t, f.t)
    assert list(g.channels) == list(f.channels) == list(CHANNELS)
    for k in f.channels:
        np.testing.assert_array_equal(g.channels[k], f.channels[k])   # repr: exact
    for k in f.inputs:
        np.testing.assert_array_equal(g.inputs[k], f.inputs[k])
    np.testing.assert_array_equal(g.x0, f.x0)
    assert g.truth is None and g.metadata == {}
    # the hidden effect is not written to the file
    assert effect not in path.read_text() or effect == "none"


def test_round_trip_dropped_channel_and_x0_defaults(tmp_path):
    f = generate_flight("norberg", "updraft", drop=("theta_dot", "v0"))
    g = read_flight_csv(f.to_csv(tmp_path / "f.csv"))
    assert list(g.channels) == ["theta", "phi_dot"]
    assert g.x0_measured == {"theta": True, "theta_dot": False, "phi_dot": True, "v0": False}
    assert g.x0[1] == X0_DEFAULTS["theta_dot"] == 0.0
    assert g.x0[3] == X0_DEFAULTS["v0"]
    assert g.x0[0] == g.channels["theta"][0] and g.x0[2] == g.channels["phi_dot"][0]


def test_to_csv_does_not_clobber(tmp_path, flight):
    path = flight.to_csv(tmp_path / "f.csv")
    before = path.read_bytes()
    with pytest.raises(FileExistsError, match="overwrite=True"):
        flight.to_csv(path)
    assert path.read_bytes() == before
    flight.to_csv(path, overwrite=True)


def test_flight_is_frozen(flight):
    with pytest.raises(dataclasses.FrozenInstanceError):
        flight.t = None
    with pytest.raises(ValueError):
        flight.channels["theta"][0] = 1.0        # arrays are read-only
    with pytest.raises(ValueError, match="unknown channel"):
        Flight(t=flight.t, channels={"thetta": flight.t})
    with pytest.raises(ValueError, match="samples"):
        Flight(t=flight.t, channels={"theta": flight.t[:-1]})


def test_comments_and_blank_lines_are_skipped_and_counted(tmp_path, flight):
    header, values = table(flight, ["t", "theta", "v0"])
    rows = [",".join(repr(float(v)) for v in r) for r in values]
    rows[9] = "abc," + rows[9].split(",", 1)[1]          # bad cell in the 10th sample
    text = "# lab drop 12, camera 2\n\n" + ",".join(header) + "\n" + "\n".join(rows) + "\n"
    path = write(tmp_path / "c.csv", None, text=text)
    # comment line 1, blank line 2, header line 3, sample k on line 3 + k
    expect(read_flight_csv, path, r", line 13: ", r"column 't': 'abc' is not a number")


# --------------------------------------------------------------------------
# bad transient data: every check names the file, the line and the problem
# --------------------------------------------------------------------------

def test_missing_file(tmp_path):
    expect(read_flight_csv, tmp_path / "nope.csv", r"nope\.csv: flight file not found")
    expect(read_steady_csv, tmp_path / "nope.csv", r"steady-data file not found")
    expect(read_flight_csv, tmp_path, r"not a file")


@pytest.mark.parametrize("text", ["", "\n\n", "# only a comment\n"])
def test_empty_file(tmp_path, text):
    path = write(tmp_path / "empty.csv", None, text=text)
    expect(read_flight_csv, path, r"empty\.csv: empty file: no header line")
    expect(read_steady_csv, path, r"empty file")


def test_header_only(tmp_path):
    path = write(tmp_path / "h.csv", None, text="t,theta,v0\n")
    expect(read_flight_csv, path, r", line 1: no data rows after the header")


def test_not_utf8(tmp_path):
    path = tmp_path / "bin.csv"
    path.write_bytes(b"t,theta\n\xff\xfe\x00\n")
    expect(read_flight_csv, path, r"not UTF-8 text")


def test_missing_time_column(tmp_path, flight):
    path = write(tmp_path / "not.csv", *table(flight, ["theta", "v0"]))
    expect(read_flight_csv, path, r", line 1: missing column 't'", r"read_steady_csv")


def test_no_measured_channel(tmp_path, flight):
    path = write(tmp_path / "inputs.csv", *table(flight, ["t", "psi", "cd0"]))
    expect(read_flight_csv, path, r", line 1: no measured channel", r"theta")


@pytest.mark.parametrize("bad, hint", [
    ("thetta", "theta"), ("Theta", "theta"), ("phidot", "phi_dot"),
    ("theta_deg", "theta"), ("theta [rad]", "theta"), ("phi_dot_rps", "phi_dot"),
    ("v_0", "v0"), ("time", "t")])
def test_unknown_column_suggests_closest(tmp_path, flight, bad, hint):
    header, values = table(flight, ["t", "theta", "phi_dot", "v0"])
    header = [bad if h == hint else h for h in header]
    if bad == "time":
        header = ["time", "theta", "phi_dot", "v0"]
    path = write(tmp_path / "u.csv", header, values)
    expect(read_flight_csv, path, r", line 1: unknown column " + re.escape(repr(bad)),
           r"did you mean " + repr(hint) + r"\?", r"; known columns \(SI units\)")


def test_unit_suffix_message(tmp_path, flight):
    header, values = table(flight, ["t", "theta", "v0"])
    path = write(tmp_path / "deg.csv", ["t", "theta_deg", "v0"], values)
    expect(read_flight_csv, path, r"unknown column 'theta_deg' \(column names carry no unit "
                                  r"suffix: name it 'theta', with values in rad\)")


def test_duplicate_column(tmp_path, flight):
    header, values = table(flight, ["t", "theta", "theta"])
    path = write(tmp_path / "d.csv", header, values)
    expect(read_flight_csv, path, r", line 1: column 'theta' appears twice \(columns 2 and 3\)")


@pytest.mark.parametrize("cell, problem", [
    ("abc", r"column 'v0': 'abc' is not a number"),
    ("", r"column 'v0': empty cell \(missing value\)"),
    ("nan", r"column 'v0': NaN \(missing value\)"),
    ("NaN", r"column 'v0': NaN"),
    ("inf", r"column 'v0': 'inf' is not finite"),
    ("1,2", r"5 cells, but the header names 4 columns"),
])
def test_bad_cell(tmp_path, flight, cell, problem):
    header, values = table(flight, ["t", "theta", "phi_dot", "v0"])
    path = write(tmp_path / "cell.csv", header, values)
    row = [repr(float(v)) for v in values[5]]          # sample 6 is on line 7
    replace_line(path, 7, ",".join(row[:3] + [cell]))
    expect(read_flight_csv, path, r"cell\.csv, line 7: " + problem)


def test_short_row(tmp_path, flight):
    header, values = table(flight, ["t", "theta", "v0"])
    path = write(tmp_path / "short.csv", header, values)
    replace_line(path, 4, "0.02,0.7")
    expect(read_flight_csv, path, r", line 4: 2 cells, but the header names 3 columns")


def test_times_going_backwards(tmp_path, flight):
    header, values = table(flight, ["t", "theta", "v0"])
    values = values.copy()
    values[[10, 11]] = values[[11, 10]]                # samples 11, 12 on lines 12, 13
    path = write(tmp_path / "back.csv", header, values)
    expect(read_flight_csv, path, r", line 13: time t=0\.1 s goes backwards from t=0\.11 s "
                                  r"on line 12; times must be strictly increasing")


def test_duplicate_time(tmp_path, flight):
    header, values = table(flight, ["t", "theta", "v0"])
    values = values.copy()
    values[20, 0] = values[19, 0]
    path = write(tmp_path / "dup.csv", header, values)
    expect(read_flight_csv, path, r", line 22: time t=0\.19 s repeats t=0\.19 s on line 21")


def test_too_few_samples(tmp_path):
    f = generate_flight("norberg", t_end=2.0, rate_hz=6)           # 13 samples over 2 s
    path = write(tmp_path / "few.csv", *table(f))
    assert f.n_samples < MIN_SAMPLES
    expect(read_flight_csv, path, r", lines 2-14: only 13 samples; a transient flight needs "
                                  r"at least 20")


def test_too_short(tmp_path):
    f = generate_flight("norberg", t_end=0.3)                       # 31 samples, 0.3 s
    path = write(tmp_path / "short.csv", *table(f))
    err = expect(read_flight_csv, path, r", lines 2-32: the flight spans only 0\.3 s",
                 r"at least 0\.5 s is needed to hold the initial transient")
    assert err.line == (2, 32) and MIN_SPAN_S == 0.5


def test_times_in_milliseconds(tmp_path, flight):
    header, values = table(flight, ["t", "theta", "v0"])
    values = values.copy()
    values[:, 0] *= 1000.0
    path = write(tmp_path / "ms.csv", header, values)
    expect(read_flight_csv, path, r"look like milliseconds")


@pytest.mark.parametrize("col", ["theta", "psi"])
def test_angles_in_degrees(tmp_path, col):
    f = generate_flight("norberg", psi=math.radians(2.0))
    header, values = table(f, ["t", "theta", "v0", "psi"])
    values = values.copy()
    j = header.index(col)
    values[:, j] = np.degrees(values[:, j])
    path = write(tmp_path / "deg.csv", header, values)
    expect(read_flight_csv, path, r"deg\.csv, line 2: column '" + col + r"': [0-9.]+ is beyond "
           r"\+-pi/2 rad", r"looks like degrees")


@pytest.mark.parametrize("col, factor, hint", [
    ("phi_dot", 1 / (2 * math.pi), r"'phi_dot' looks like rev/s"),
    ("phi", 180 / math.pi, r"'phi' looks like degrees"),
    ("phi", 1 / (2 * math.pi), r"'phi' looks like revolutions"),
    ("theta_dot", 180 / math.pi, r"'theta_dot' looks like deg/s"),
    ("z", 1000.0, r"'z' looks like mm"),
    ("z", -1.0, r"opposite sign"),
])
def test_inconsistent_units(tmp_path, flight, col, factor, hint):
    header, values = table(flight)
    values = values.copy()
    values[:, header.index(col)] *= factor
    path = write(tmp_path / "units.csv", header, values)
    expect(read_flight_csv, path, r", lines 2-152: d\(\w+\)/dt is [-0-9.]+ x the '\w+' column",
           hint)


def test_v0_positive_everywhere(tmp_path, flight):
    header, values = table(flight, ["t", "theta", "phi_dot", "v0"])
    values = values.copy()
    values[:, 3] *= -1.0
    path = write(tmp_path / "sign.csv", header, values)
    expect(read_flight_csv, path, r"sign\.csv, lines 2-152: v0 > 0 on every sample",
           r"sign-convention", r"v0 < 0 while descending")


def test_z_rising_without_v0(tmp_path, flight):
    header, values = table(flight, ["t", "theta", "z"])
    values = values.copy()
    values[:, 2] *= -1.0
    path = write(tmp_path / "zup.csv", header, values)
    expect(read_flight_csv, path, r", lines 2-152: z rises", r"positive up")


def test_noisy_generated_flights_pass_the_checks(tmp_path):
    """The heuristic unit/sign checks give no false alarm on honest data."""
    path = tmp_path / "ok.csv"
    for noise in (0.0, 0.05, 0.2):
        for effect in EFFECTS:
            f = generate_flight("norberg", effect, noise=noise, seed=11, with_position=True)
            read_flight_csv(f.to_csv(path, overwrite=True))


# --------------------------------------------------------------------------
# input files are never modified
# --------------------------------------------------------------------------

def test_reading_leaves_files_unmodified(tmp_path, flight):
    good = flight.to_csv(tmp_path / "good.csv")
    header, values = table(flight, ["t", "theta", "v0"])
    bad = write(tmp_path / "bad.csv", header, values)
    replace_line(bad, 9, "0.07,abc,-0.5")
    steady = write(tmp_path / "steady.csv", None,
                   text="theta,phi_dot,v0\n0.349,83.6,-0.83\n0.35,83.0,-0.82\n")
    files = [good, bad, steady]
    for p in files:
        os.utime(p, ns=(1_000_000_000, 1_000_000_000))      # a recognisable old mtime
        p.chmod(stat.S_IRUSR | stat.S_IRGRP | stat.S_IROTH)   # read-only: reading must work
    before = {p: (p.read_bytes(), p.stat().st_mtime_ns, p.stat().st_mode) for p in files}
    read_flight_csv(good)
    with pytest.raises(FlightDataError):
        read_flight_csv(bad)
    read_steady_csv(steady)
    with pytest.raises(FlightDataError):
        read_steady_csv(good)                                  # has a 't' column
    for p in files:
        assert (p.read_bytes(), p.stat().st_mtime_ns, p.stat().st_mode) == before[p]


# --------------------------------------------------------------------------
# steady data
# --------------------------------------------------------------------------

STEADY = ("# Table 2 style\n"
          "theta,phi_dot,v0,psi,cd0\n"
          "0.3491,81.68,-0.90,0.0,0.124\n"
          "\n"
          "0.3600,80.00,-0.85,0.003,0.13\n")


def test_read_steady(tmp_path):
    path = write(tmp_path / "steady.csv", None, text=STEADY)
    rows = read_steady_csv(path)
    assert len(rows) == 2
    r0, r1 = rows
    assert r0.is_steady and r0.t is None and r0.n_samples == 1
    assert r0.channels == {"theta": 0.3491, "phi_dot": 81.68, "v0": -0.90}
    assert r1.inputs == {"psi": 0.003, "cd0": 0.13}
    assert r0.source == f"{path}:3" and r1.source == f"{path}:5"
    np.testing.assert_array_equal(r0.x0, [0.3491, 0.0, 81.68, -0.90])    # theta_dot = 0
    # round trip, one row and many
    back = read_steady_csv(write_steady_csv(rows, tmp_path / "back.csv"))
    assert [b.channels for b in back] == [r.channels for r in rows]
    assert read_steady_csv(r1.to_csv(tmp_path / "one.csv"))[0].inputs == r1.inputs


def test_steady_partial_channels(tmp_path):
    path = write(tmp_path / "s.csv", None, text="v0,theta\n-0.8,0.35\n")
    (row,) = read_steady_csv(path)
    assert list(row.channels) == ["theta", "v0"]
    assert row.x0_measured["phi_dot"] is False and row.x0[2] == X0_DEFAULTS["phi_dot"]


@pytest.mark.parametrize("text, line, problem", [
    ("t,theta,v0\n0,0.3,-0.8\n", 1, r"unknown column 't' \(a steady file has no time column; "
                                    r"for a transient flight use read_flight_csv\)"),
    ("theta,theta_dot,v0\n0.3,0,-0.8\n", 1, r"unknown column 'theta_dot'.*0 at an equilibrium"),
    ("theta,phi_dot,vo\n0.3,80,-0.8\n", 1, r"unknown column 'vo'; did you mean 'v0'\?"),
    ("psi,cd0\n0,0.1\n", 1, r"no measured channel"),
    ("theta,phi_dot,v0\n", 1, r"no data rows"),
    ("theta,phi_dot,v0\n0.3,80,-0.8\n20.0,80,-0.8\n", 3,
     r"column 'theta': 20 is beyond \+-pi/2 rad.*looks like degrees"),
    ("theta,phi_dot,v0\n0.3,80,-0.8\n0.3,,-0.8\n", 3, r"column 'phi_dot': empty cell"),
    ("theta,phi_dot,v0\n0.3,80,-0.8\n0.3,fast,-0.8\n", 3,
     r"column 'phi_dot': 'fast' is not a number"),
    ("theta,phi_dot,v0\n0.3,80,-0.8\n0.3,80,0.8\n", 3,
     r"column 'v0': 0\.8 m/s >= 0: sign-convention problem\?"),
])
def test_bad_steady(tmp_path, text, line, problem):
    path = write(tmp_path / "steady.csv", None, text=text)
    expect(read_steady_csv, path, rf"steady\.csv, line {line}: " + problem)


def test_steady_rev_per_second(tmp_path):
    path = write(tmp_path / "revs.csv", None, text="theta,phi_dot,v0\n0.35,13.0,-0.9\n"
                                                    "0.42,12.4,-0.89\n")
    expect(read_steady_csv, path, r"revs\.csv, lines 2-3: column 'phi_dot': the fastest steady "
                                  r"spin is 13", r"looks like rev/s")


# --------------------------------------------------------------------------
# generator
# --------------------------------------------------------------------------

def test_generator_reproducible_per_seed():
    a = generate_flight("norberg", "seed_drag", seed=5, with_position=True)
    b = generate_flight("norberg", "seed_drag", seed=5, with_position=True)
    c = generate_flight("norberg", "seed_drag", seed=6, with_position=True)
    for k in a.channels:
        np.testing.assert_array_equal(a.channels[k], b.channels[k])
        assert not np.array_equal(a.channels[k], c.channels[k])
        np.testing.assert_array_equal(a.truth[k], c.truth[k])        # same clean signal
    # dropping a channel does not change the noise of the others
    d = generate_flight("norberg", "seed_drag", seed=5, with_position=True,
                        drop=("theta_dot", "phi"))
    assert list(d.channels) == ["theta", "phi_dot", "v0", "z"]
    for k in d.channels:
        np.testing.assert_array_equal(d.channels[k], a.channels[k])
    assert set(d.truth) == set(CHANNELS)            # truth keeps every state


def test_generator_sampling_noise_and_metadata():
    f = generate_flight("norberg", "roll_offset", t_end=1.5, rate_hz=100, noise=NOISE, seed=2)
    assert f.n_samples == 151 and f.t[1] == 0.01 and f.duration == 1.5
    assert f.source == "generated:norberg(seed=2)"           # does not name the effect
    np.testing.assert_allclose(f.metadata["x0_true"], DEFAULT_X0)
    np.testing.assert_allclose(f.truth["theta"][0], math.radians(45))
    assert f.metadata["effect"] == "roll_offset"
    assert f.metadata["parameters"] == {"psi0": math.radians(1.5)}
    for k, y in f.truth.items():
        scale = np.sqrt(np.mean(y**2))
        assert f.metadata["noise_std"][k] == pytest.approx(NOISE * scale)
        rel = np.std(f.channels[k] - y) / scale
        assert 0.7 * NOISE < rel < 1.3 * NOISE, (k, rel)
    np.testing.assert_array_equal(f.inputs["cd0"], specimen("norberg").cd0)
    clean = generate_flight("norberg", "roll_offset", noise=0.0)
    for k in clean.channels:
        np.testing.assert_array_equal(clean.channels[k], clean.truth[k])


def test_effect_parameters():
    p = specimen("norberg")
    assert effect_parameters(p, "none") == {}
    assert effect_parameters(p, "lev_lift") == {"k_lev": 1.25}
    assert effect_parameters(p, "added_mass") == {"m_a": pytest.approx(0.3 * p.mass)}
    assert effect_parameters(p, "updraft", 0.2) == {"w": 0.2}
    cds = effect_parameters(p, "seed_drag")["cds"]
    from samara_ctrl.plant import trim
    v = trim(p).v0
    assert 0.5 * p.rho * cds * v * v == pytest.approx(0.10 * p.mass * p.g)


def test_generator_bad_arguments():
    with pytest.raises(ValueError, match=r"unknown effect 'updraught'; did you mean 'updraft'"):
        generate_flight("norberg", "updraught")
    with pytest.raises(ValueError, match="effect 'none' takes no size"):
        generate_flight("norberg", "none", 0.2)
    with pytest.raises(ValueError, match=r"cannot drop 'thetadot'.*did you mean 'theta_dot'"):
        generate_flight("norberg", drop=("thetadot",))
    with pytest.raises(ValueError, match="leaves no measured channel"):
        generate_flight("norberg", drop=("theta", "theta_dot", "phi_dot", "v0"))
    with pytest.raises(ValueError, match="already carries effect parameter"):
        generate_flight(specimen("norberg", k_lev=1.1), "updraft")
    with pytest.raises(ValueError, match="radians, not degrees"):
        generate_flight("norberg", "roll_offset", 5.0)
    with pytest.raises(ValueError, match="noise"):
        generate_flight("norberg", noise=-0.1)


@pytest.mark.parametrize("effect", sorted(DEFAULT_EFFECT_SIZE))
def test_default_sizes_beat_five_times_the_noise(effect):
    """On norberg at 1 % noise the best channel shows the effect at >= 5x the
    noise RMS -- with all 4 states, and also with theta_dot dropped."""
    sig = effect_signature("norberg", effect)
    assert set(sig) == {"theta", "theta_dot", "phi_dot", "v0"}
    assert max(sig.values()) >= 5 * NOISE, sig
    assert max(v for k, v in sig.items() if k != "theta_dot") >= 5 * NOISE, sig
    # the same statement against the noise actually drawn by the generator
    f = generate_flight("norberg", effect, noise=NOISE, seed=0)
    ref = generate_flight("norberg", "none", noise=0.0)
    ratios = {k: np.sqrt(np.mean((f.truth[k] - ref.truth[k]) ** 2))
              / np.sqrt(np.mean((f.channels[k] - f.truth[k]) ** 2)) for k in f.channels}
    assert max(ratios.values()) >= 5, ratios


def test_effect_signature_options():
    sig = effect_signature("norberg", "updraft", 0.15, with_position=True, channels=("v0", "z"))
    assert list(sig) == ["v0", "z"] and sig["v0"] > 0.1
    assert max(effect_signature("norberg", "updraft", 0.0).values()) == 0.0
    with pytest.raises(ValueError, match="other than 'none'"):
        effect_signature("norberg", "none")
