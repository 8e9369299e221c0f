"""The release-basin map (issue #12): classification, batching, failures, files, bad input."""

from __future__ import annotations

import argparse
import json
import math

import numpy as np
import pytest

from samara_ctrl.errors import InputError, SamaraError
from samara_ctrl.population.basin import AUTOROTATES, NO_SETTLE, TUMBLES, basin

SMALL = dict(n=(6, 5), t_end=1.5)


@pytest.fixture(scope="module")
def small_map():
    """6 x 5 states over the default axes: most autorotate, the low-spin corners tumble."""
    return basin("norberg", ranges={"theta0_deg": (-75.0, 80.0), "phi_dot0": (-60.0, 160.0)},
                 **SMALL)


def test_released_at_the_trim_autorotates_at_once(norberg_trim):
    th, _, ph, v0 = norberg_trim.x
    th_deg = math.degrees(th)
    bm = basin("norberg", ranges={"theta0_deg": (th_deg - 1.0, th_deg + 1.0),
                                  "phi_dot0": (0.99 * ph, 1.01 * ph)},
               n=(3, 3), fixed={"v0": v0}, t_end=1.0)
    assert bm.code[1, 1] == AUTOROTATES
    assert bm.time_to_autorotation[1, 1] == 0.0
    assert abs(bm.height_lost[1, 1]) < 1e-12
    assert bm.counts == {"autorotates": 9, "tumbles": 0, "doesn't settle": 0}
    assert abs(bm.peak_descent_speed[1, 1] + v0) < 1e-3        # it keeps falling at -v0*
    from matplotlib.figure import Figure
    ax = Figure().subplots()
    bm.plot(ax)
    assert "trim" in [t.get_text() for t in ax.get_legend().get_texts()]   # in this slice


def test_tumbles_at_release_and_in_flight():
    # theta0 = 85 deg is beyond the 80 deg limit at t = 0; from 60 deg a pitch-up of 20 rad/s
    # carries theta past 80 deg in flight; from 60 deg at rest it recovers
    bm = basin("norberg", axes=("theta0_deg", "theta_dot0"),
               ranges={"theta0_deg": (60.0, 85.0), "theta_dot0": (0.0, 20.0)}, n=(2, 2),
               t_end=3.0)
    assert bm.code.tolist() == [[AUTOROTATES, TUMBLES], [TUMBLES, TUMBLES]]
    assert bm.tumble_time[0, 1] == 0.0 and bm.tumble_time[1, 1] == 0.0
    assert 0.0 < bm.tumble_time[1, 0] < 0.5
    assert np.isnan(bm.time_to_autorotation[bm.code != AUTOROTATES]).all()
    assert np.isfinite(bm.height_lost).all() and not bm.failed.any()


def test_a_cell_is_the_transient_of_simulate_arrays(small_map):
    from samara_ctrl.plant import simulate_arrays
    bm = small_map
    i, j = 1, 2
    t, X = bm.trajectory(i, j)
    x0 = np.concatenate([bm.release_state(i, j), [0.0, 0.0]])
    s = bm.settings
    ref = simulate_arrays("norberg", x0=x0, t_eval=t, with_position=True, rtol=s["rtol"],
                          atol=s["atol"])
    assert (s["rtol"], s["atol"]) == (1e-6, 1e-8)        # the map's default tolerances
    assert np.abs(X - ref.states).max() < 1e-8
    # the cell's numbers from that transient, by the rules of the docstring
    xs = np.array([bm.trim[k] for k in ("theta", "theta_dot", "phi_dot", "v0")])
    th, thd, ph, v, z = (ref.states[k] for k in (0, 1, 2, 3, 5))
    # the transient study's neighbourhood: 1 deg, 10 deg/s, 2 % and 2 %
    inside = ((np.abs(th - xs[0]) <= math.radians(1.0))
              & (np.abs(thd - xs[1]) <= math.radians(10.0))
              & (np.abs(ph - xs[2]) <= 0.02 * abs(xs[2]))
              & (np.abs(v - xs[3]) <= 0.02 * abs(xs[3])))
    assert inside[-1] and np.degrees(np.abs(th)).max() < 80.0
    k = int(np.flatnonzero(~inside)[-1]) + 1
    assert bm.code[i, j] == AUTOROTATES
    assert bm.time_to_autorotation[i, j] == t[k]
    assert abs(bm.height_lost[i, j] + z[k]) < 1e-8
    assert abs(bm.peak_descent_speed[i, j] - (-v).max()) < 1e-8


def test_the_map_does_not_depend_on_chunks_or_threads(small_map):
    kw = dict(ranges={"theta0_deg": (-75.0, 80.0), "phi_dot0": (-60.0, 160.0)}, **SMALL)
    other = basin("norberg", chunk=7, n_jobs=1, **kw)
    third = basin("norberg", chunk=4, n_jobs=2, **kw)
    for b in (other, third):
        for name in ("code", "time_to_autorotation", "height_lost", "peak_descent_speed",
                     "tumble_time", "failed"):
            assert np.array_equal(getattr(b, name), getattr(small_map, name), equal_nan=True), name
    assert small_map.counts["tumbles"] > 0 and small_map.counts["autorotates"] > 20


def test_a_failed_integration_is_classified_never_nan(capfd):
    # from |theta| = 89.999 deg pitching further out CVODES fails at the singularity; the
    # state after it in the same thread is run again and is unaffected
    kw = dict(axes=("theta0_deg", "theta_dot0"),
              ranges={"theta0_deg": (-89.999, 20.0), "theta_dot0": (-1.0, 0.0)}, n=(2, 2),
              t_end=0.5)
    bm = basin("norberg", theta_limit_deg=89.9999, n_jobs=1, **kw)
    assert bm.failed[0, 0] and bm.code[0, 0] == NO_SETTLE
    assert not bm.failed[0, 1] and not bm.failed[1, 1]
    assert any("CVODES failed" in n for n in bm.notes)
    for other in (basin("norberg", theta_limit_deg=89.9999, chunk=1, **kw),
                  basin("norberg", theta_limit_deg=89.9999, chunk=4, n_jobs=2, **kw)):
        assert np.array_equal(other.height_lost, bm.height_lost, equal_nan=True)
        assert np.array_equal(other.time_to_autorotation, bm.time_to_autorotation,
                              equal_nan=True)
        assert np.array_equal(other.code, bm.code)
    assert np.isfinite(bm.height_lost).all() and np.isfinite(bm.peak_descent_speed).all()
    # past the (default) tumble limit before failing: tumbles
    tumbling = basin("norberg", **kw)
    assert tumbling.failed[0, 0] and tumbling.code[0, 0] == TUMBLES
    assert "CasADi" not in capfd.readouterr().err           # the C-level dumps are silenced


def test_result_object_json_csv_and_figure(small_map, tmp_path):
    bm = small_map
    d = json.loads(bm.to_json())
    assert d["counts"] == bm.counts and d["axes"] == ["theta0_deg", "phi_dot0"]
    assert len(d["code"]) == 5 and len(d["code"][0]) == 6 and "params" not in d
    rows = bm.to_csv(tmp_path / "b.csv").read_text().splitlines()
    assert rows[0].startswith("theta0_deg,theta_dot0,phi_dot0,v0,class,code")
    assert len(rows) == 31
    fig = bm.plot()
    ax = fig.axes[0]
    assert ax.get_xlabel() == "release pitch $\\theta_0$ (deg)"
    assert "(rad/s)" in ax.get_ylabel()
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert any(lab.startswith("tumbles") for lab in labels)
    assert "trim, projected (the fixed values differ)" in labels      # released with v0 = 0
    assert "norberg" in fig._suptitle.get_text()


@pytest.mark.parametrize("kw, message", [
    (dict(axes=("theta0_deg", "spin")), "unknown axis 'spin'"),
    (dict(axes=("v0", "v0")), "two different axes"),
    (dict(ranges={"phi_dot0": (5.0, 1.0)}), "low < high"),
    (dict(ranges={"v0": (0.0, 1.0)}), "'v0' is not one of the gridded axes"),
    (dict(ranges={"theta0_deg": (-95.0, 10.0)}), "inside (-90, 90) deg"),
    (dict(n=(1, 5)), "'n[0]' must be an integer >= 2"),
    (dict(n=1), "'n[0]' must be an integer >= 2"),
    (dict(t_end=0.0), "'t_end' must be a number > 0 (s)"),
    (dict(t_end=-1.0), "'t_end' must be a number > 0 (s)"),
    (dict(fixed={"phi_dot0": 1.0}), "'phi_dot0' is a gridded axis"),
    (dict(fixed={"psi": 1.0}), "unknown release variable 'psi'"),
    (dict(theta_limit_deg=95.0), "'theta_limit_deg' must be a number > 0 and < 90"),
    (dict(tolerance={"z": 1.0}), "unknown key 'z'"),
])
def test_bad_input_is_refused_with_its_name(kw, message):
    with pytest.raises(InputError) as exc:
        basin("norberg", **kw)
    assert message in str(exc.value)


def _cli(argv):
    """The basin command on a parser of its own (the lead wires it into samara-ctrl)."""
    from samara_ctrl import cli, cli_basin
    parser = cli._Parser(prog="samara-ctrl")
    cli_basin.add_parser(parser.add_subparsers(dest="command", required=True,
                                               parser_class=cli._Parser))
    args = parser.parse_args(argv)
    return args.func(args)


def test_cli_writes_three_files_and_refuses_a_file_it_did_not_write(tmp_path, capsys):
    out = tmp_path / "b"
    argv = ["basin", "norberg", "--n", "4x3", "--t-end", "1", "--range", "theta0=-60:80",
            "--fix", "v0=0,theta_dot0=0", "--out", str(out), "--quiet"]
    assert _cli(argv) == 0
    names = {p.name for p in out.iterdir()}
    assert {"basin.csv", "basin.png", "basin.json"} <= names
    d = json.loads((out / "basin.json").read_text())
    assert d["x"][0] == -60.0 and sum(d["counts"].values()) == 12
    assert "wrote" in capsys.readouterr().out
    assert _cli(argv) == 0                                   # ours, unchanged: replaced
    (out / "basin.png").write_bytes(b"someone else's picture")
    with pytest.raises(SamaraError, match="basin.png: exists and was changed"):
        _cli(argv)
    other = tmp_path / "c"
    other.mkdir()
    (other / "basin.csv").write_text("precious\n")
    with pytest.raises(SamaraError, match="was not written by samara-ctrl"):
        _cli(argv[:-3] + ["--out", str(other), "--quiet"])
    assert (other / "basin.csv").read_text() == "precious\n"
    assert _cli(argv[:-3] + ["--out", str(other), "--quiet", "--force"]) == 0


@pytest.mark.parametrize("extra, message", [
    (["--axes", "theta0,spin"], "--axes 'theta0,spin': unknown axis 'spin'"),
    (["--range", "v0=0:1"], "--range 'v0=0:1': 'v0' is not one of the --axes"),
    (["--range", "theta0=5:1"], "LO must be below HI"),
    (["--range", "theta0=5"], "give AXIS=LO:HI"),
    (["--n", "1x5"], "--n '1x5': each count must be >= 2"),
    (["--n", "ten"], "--n 'ten': give NXxNY"),
    (["--fix", "phi_dot0=3"], "'phi_dot0' is gridded"),
    (["--fix", "v0=fast"], "'fast' is not a number"),
    (["--range", "theta0=-95:10"], "--range 'theta0=-95:10': theta0 must stay inside (-90, 90)"),
    (["--axes", "v0,phi_dot0", "--fix", "theta0=90"], "--fix 'theta0=90': theta0 must be"),
])
def test_cli_bad_input_names_the_argument(tmp_path, extra, message):
    with pytest.raises(InputError) as exc:
        _cli(["basin", "norberg", "--out", str(tmp_path / "x"), "--quiet", *extra])
    assert message in str(exc.value)
    assert not (tmp_path / "x").exists()


def test_cli_t_end_must_be_positive(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        _cli(["basin", "norberg", "--t-end", "0", "--out", str(tmp_path)])
    assert exc.value.code == 2 and "positive" in capsys.readouterr().err


def test_cli_main_turns_errors_into_one_line(tmp_path, capsys, monkeypatch):
    from samara_ctrl import cli, cli_basin
    build = cli.build_parser

    def with_basin():
        parser = build()
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        if "basin" not in sub.choices:
            cli_basin.add_parser(sub)
        return parser
    monkeypatch.setattr(cli, "build_parser", with_basin)
    assert cli.main(["basin", "norberg", "--n", "1x4", "--out", str(tmp_path)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["samara-ctrl: error: --n '1x4': each count must be >= 2 (a map needs two "
                   "points per axis)"]
