"""Unit mix-ups, dead sensors, duplicates, estimates at a bound and flights without ``t``
are refused or flagged, not fitted (issue #15, defect 4).

Every corrupted data set is made from the generator and corrupted the way a user would:
one channel multiplied by a unit factor, a sensor frozen, a file given twice, a column
dropped.  The checks compare with the specimen's own trim (physics), so the legitimate
flights of the same specimen (effects, updrafts, noise, psi) must pass them.
"""

import math
import shutil

import numpy as np
import pytest

from samara_ctrl.cli import main
from samara_ctrl.discovery import MAX_STEADY_FOLDS, Discovery
from samara_ctrl.flightdata import (Flight, FlightDataError, check_flights, experimental_rows,
                                    generate_flight, generate_steady, read_data_csv,
                                    read_flight_csv, read_steady_csv, write_steady_csv)
from samara_ctrl.plant import CATALOGUE, specimen

NORBERG = specimen("norberg")
PSI = [math.radians(a) for a in (-4, -2, 0, 2, 4)]
REV = 2 * math.pi


def short_flight(seed=0, **kw):
    kw.setdefault("t_end", 0.8)
    return generate_flight("norberg", seed=seed, **kw)


def scaled(fl, channel, factor, source=None):
    """``fl`` with one channel multiplied by ``factor`` (a unit mix-up)."""
    ch = dict(fl.channels)
    ch[channel] = np.asarray(ch[channel]) * factor
    if fl.is_steady:
        return Flight(t=None, channels=ch, inputs=fl.inputs, source=source or fl.source)
    return Flight(t=fl.t, channels=ch, inputs=fl.inputs, source=source or fl.source)


# ---------------------------------------------------------------------------
# unit mix-ups, against the specimen's trim
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("channel,factor,unit,conversion", [
    ("phi_dot", 1 / REV, "rev/s", "x 2 pi"),
    ("phi_dot", 60 / REV, "rpm", "x 2 pi/60"),
    ("v0", 100.0, "cm/s", "/ 100"),
])
def test_transient_channel_in_a_foreign_unit_is_refused(tmp_path, channel, factor, unit,
                                                        conversion):
    """The CSV reader cannot know the spin of this specimen; Discovery can (its trim)."""
    path = tmp_path / "drop.csv"
    scaled(short_flight(), channel, factor).to_csv(path)
    flights = read_data_csv(path)                    # generic reader: nothing to compare with
    with pytest.raises(FlightDataError) as exc:
        Discovery("norberg", candidates=["none"]).fit(flights)
    msg = str(exc.value)
    assert msg.startswith(f"{path}: {channel} looks like {unit}")
    assert "median over the second half of the flight" in msg and "trim" in msg
    assert f"convert to {'rad/s' if channel == 'phi_dot' else 'm/s'} with {conversion}" in msg


def test_rev_per_second_message_gives_both_magnitudes(tmp_path):
    fl = scaled(short_flight(), "phi_dot", 1 / REV, source="f.csv")
    with pytest.raises(FlightDataError, match=r"f.csv: phi_dot looks like rev/s \(or Hz\): "
                                              r"its median .* is 13\.\d+ against the trim's "
                                              r"83\.6 rad/s \(specimen 'norberg' at psi = 0 deg\)"):
        check_flights([fl], NORBERG)


def test_theta_in_degrees_below_the_readers_range_is_refused():
    """|theta| < 90 on every sample passes the reader's degrees test when the coning angle is
    below 1.6 deg; the trim check sees the 57x anyway (Flight objects skip the reader)."""
    fl = scaled(short_flight(), "theta", 180 / math.pi, source="deg.csv")
    with pytest.raises(FlightDataError, match=r"deg.csv: theta looks like degrees.*x pi/180"):
        Discovery("norberg", candidates=["none"]).fit([fl])


def test_position_channels_are_compared_through_their_slope():
    """z in cm without v0 (the pair check needs both): its late slope is 100x the trim's."""
    fl = generate_flight("norberg", t_end=0.8, with_position=True, drop=("v0",))
    with pytest.raises(FlightDataError, match=r"z looks like cm: its slope .* against the "
                                              r"trim's v0 0\.8286 m/s"):
        check_flights([scaled(fl, "z", 100.0, source="z.csv")], NORBERG)


@pytest.mark.parametrize("channel,factor,unit", [("phi_dot", 60 / REV, "rpm"),
                                                 ("v0", 100.0, "cm/s")])
def test_steady_rows_in_a_foreign_unit_are_refused(tmp_path, capsys, channel, factor, unit):
    path = tmp_path / "steady.csv"
    write_steady_csv([scaled(r, channel, factor) for r in generate_steady("norberg", psi=PSI)],
                     path)
    rc = main(["discover", "norberg", str(path), "--quiet"])
    err = capsys.readouterr().err
    assert rc != 0 and err.count("\n") == 1
    assert f"{path}: {channel} looks like {unit}: its median over the file's 5 rows" in err


def test_legitimate_flights_pass_the_unit_check():
    """Real effects stay inside the band: LEV gain +-30 %, updrafts +-0.3 m/s, psi +-15 deg,
    5 % noise, a flight from rest of only 0.6 s, tunables f and C_D0 off the nominal."""
    cases = [dict(effect="lev_lift", size=1.3), dict(effect="lev_lift", size=0.7),
             dict(effect="updraft", size=0.3), dict(effect="updraft", size=-0.3),
             dict(effect="roll_offset", psi=math.radians(15)),
             dict(effect="none", psi=math.radians(-15)),
             dict(effect="seed_drag", x0=[0, 0, 0, 0], t_end=0.6),
             dict(effect="added_mass", with_position=True)]
    for k, kw in enumerate(cases):
        kw = {"t_end": 1.0, "noise": 0.05, "seed": k, **kw}
        check_flights([generate_flight("norberg", **kw)], NORBERG)
        off = NORBERG.replace(f=1.3 * NORBERG.f, cd0=0.5 * NORBERG.cd0)
        check_flights([generate_flight(off, **kw)], NORBERG)
    check_flights(generate_steady("norberg", "lev_lift", 1.3, psi=np.radians([-15, 0, 15]),
                                  noise=0.05), NORBERG)


def test_table2_real_rows_pass_the_unit_check():
    rows = experimental_rows()
    check_flights(rows, NORBERG, [specimen(n) for n in CATALOGUE])


# ---------------------------------------------------------------------------
# dead sensors
# ---------------------------------------------------------------------------

def test_constant_channel_in_a_file_is_refused(tmp_path):
    fl = short_flight()
    ch = dict(fl.channels)
    ch["v0"] = np.full(fl.t.size, -0.8)
    path = tmp_path / "frozen.csv"
    Flight(t=fl.t, channels=ch, inputs=fl.inputs).to_csv(path)
    with pytest.raises(FlightDataError, match=r"frozen.csv, lines 2-82: channel 'v0' is "
                                              r"constant \(-0.8 m/s\) on all 81 samples: a "
                                              r"frozen or disconnected sensor"):
        read_flight_csv(path)


def test_stuck_channel_is_refused():
    fl = short_flight()
    ch = dict(fl.channels)
    y = np.array(ch["phi_dot"])
    y[30:] = y[30]                                  # the sensor froze at sample 31
    ch["phi_dot"] = y
    bad = Flight(t=fl.t, channels=ch, inputs=fl.inputs, source="stuck.csv")
    with pytest.raises(FlightDataError, match=r"stuck.csv: channel 'phi_dot' is stuck at .* "
                                              r"for 51 of 81 consecutive samples"):
        Discovery("norberg", candidates=["none"]).fit([bad, short_flight(seed=1)])


def test_frozen_steady_column_is_refused(tmp_path):
    rows = generate_steady("norberg", psi=PSI)
    frozen = [Flight(t=None, channels={**r.channels, "theta": 0.35}, inputs=r.inputs)
              for r in rows]
    path = tmp_path / "s.csv"
    write_steady_csv(frozen, path)
    with pytest.raises(FlightDataError, match=r"s.csv, lines 2-6: column 'theta' has the same "
                                              r"value 0.35 rad in all 5 rows: a frozen sensor"):
        read_steady_csv(path)


# ---------------------------------------------------------------------------
# duplicated flights
# ---------------------------------------------------------------------------

def test_the_same_file_twice_is_refused(tmp_path, capsys):
    a = tmp_path / "a.csv"
    short_flight().to_csv(a)
    short_flight(seed=1).to_csv(tmp_path / "b.csv")
    rc = main(["discover", "norberg", str(a), str(tmp_path / "b.csv"), str(a),
               "--quiet"])
    err = capsys.readouterr().err
    assert rc != 0 and err.count("\n") == 1
    assert f"{a}: holds the same 81 samples" in err and f"as {a}: the same data given twice" in err


def test_identical_data_from_two_files_is_refused(tmp_path):
    a, b = tmp_path / "a.csv", tmp_path / "copy.csv"
    short_flight().to_csv(a)
    shutil.copy(a, b)
    flights = read_data_csv(a) + read_data_csv(b)
    with pytest.raises(FlightDataError, match=rf"^{b}: holds the same 81 samples of "
                                              rf"\['theta', 'theta_dot', 'phi_dot', 'v0'\] as "
                                              rf"{a}: the same data given twice"):
        Discovery("norberg", candidates=["none"]).fit(flights)


def test_duplicated_steady_rows_are_refused():
    rows = generate_steady("norberg", psi=PSI)
    with pytest.raises(FlightDataError, match=r"generated:norberg:row0: holds the same "
                                              r"equilibrium values and inputs as "
                                              r"generated:norberg:row0"):
        Discovery("norberg", candidates=["none"]).fit(rows + rows[:1])


# ---------------------------------------------------------------------------
# estimates at a bound
# ---------------------------------------------------------------------------

def test_estimate_at_a_bound_is_flagged():
    """A LEV gain of 4.5 is beyond the search range (k_lev <= 4): the fit ends at the bound,
    and the verdict and the report say so."""
    d = Discovery("norberg", candidates=["lev_lift"]).fit(
        generate_steady("norberg", "lev_lift", 4.5, psi=PSI))
    r = d.report()
    assert r["effect"] == "lev_lift"
    assert r["at_bound"] == [{"parameter": "k_lev", "estimate": pytest.approx(4.0),
                              "bound": "upper", "limit": 4.0}]
    assert "caution: estimate(s) at a bound of the search range: k_lev = 4 (its upper bound 4)" \
        in r["verdict_text"]
    lev = [c for c in r["candidates"] if c["name"] == "lev_lift"][0]
    assert lev["at_bound"] == ["k_lev"]
    assert d.final_.at_bound == r["at_bound"]


def test_estimates_inside_the_range_are_not_flagged():
    d = Discovery("norberg", candidates=["lev_lift"]).fit(
        generate_steady("norberg", "lev_lift", psi=PSI))
    assert d.report()["at_bound"] == [] and "caution" not in d.verdict_


# ---------------------------------------------------------------------------
# a flight without its t column is not steady data
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("kw,n", [({}, 151),                       # 1.5 s at 100 Hz
                                  ({"t_end": 0.5, "x0": [0, 0, 0, 0], "noise": 0.05}, 51)])
def test_flight_without_t_is_not_read_as_equilibria(tmp_path, kw, n):
    fl = generate_flight("norberg", **kw)
    keep = {k: v for k, v in fl.channels.items() if k != "theta_dot"}
    path = tmp_path / "no_t.csv"
    write_steady_csv([Flight(t=None, channels={k: v[i] for k, v in keep.items()},
                             inputs={k: v[i] for k, v in fl.inputs.items()})
                      for i in range(fl.t.size)], path)
    with pytest.raises(FlightDataError) as exc:
        read_data_csv(path)
    msg = str(exc.value)
    assert msg.startswith(f"{path}, lines 2-{n + 1}: no 't' column, but its {n} rows at psi = 0")
    assert "drift smoothly" in msg and "the samples of a flight; add its time column 't'" in msg


def test_transient_samples_given_as_steady_rows_are_refused():
    """A few rows (too few for the drift test) from the start of a flight: the trim says they
    are not equilibria."""
    fl = generate_flight("norberg", t_end=0.2)
    rows = [Flight(t=None, channels={c: fl.channels[c][i] for c in ("theta", "phi_dot", "v0")},
                   source=f"early.csv:{i + 2}") for i in range(0, 20, 4)]
    with pytest.raises(FlightDataError, match=r"early.csv:2: phi_dot = 2\d\.\d+ rad/s is 0\.3\d* x "
                                              r"the 83\.6 rad/s .* not an equilibrium; if the "
                                              r"rows are samples of a flight, add its time "
                                              r"column 't'"):
        Discovery("norberg", candidates=["none"]).fit(rows)


def test_many_repeated_equilibria_are_still_steady(tmp_path):
    """Rows at one psi that scatter (no drift) are equilibria, however many; a long table
    is split into a bounded number of folds."""
    path = tmp_path / "many.csv"
    write_steady_csv(generate_steady("norberg", psi=[0.0] * 45 + PSI, seed=3), path)
    rows = read_data_csv(path)
    assert len(rows) == 50 and all(r.is_steady for r in rows)
    d = Discovery("norberg", candidates=["none"]).fit(rows)
    assert d.holdout_ == f"{MAX_STEADY_FOLDS} interleaved folds of 50 rows (leave one fold out)"
