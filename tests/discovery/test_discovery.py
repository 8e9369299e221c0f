"""Discrepancy workflow on data with a hidden effect (issue #5, core)."""

import json
import math

import numpy as np
import pytest

from samara_ctrl.cli import main
from samara_ctrl.discovery import CANDIDATES, Discovery
from samara_ctrl.flightdata import DEFAULT_EFFECT_SIZE, effect_parameters, generate_flight
from samara_ctrl.plant import linearize, trim

X0S = [None, [math.radians(30), 0.0, 2 * 2 * math.pi, -0.2],
       [math.radians(10), 0.5, 8 * 2 * math.pi, -1.0]]


def flights(effect, seed=0, noise=0.01, drop=(), size=None, spec="norberg"):
    return [generate_flight(spec, effect, size, seed=seed + j, x0=X0S[j], noise=noise, drop=drop)
            for j in range(3)]


_CACHE = {}


def discover(effect, **kw):
    key = (effect, tuple(sorted(kw.items())))
    if key not in _CACHE:
        _CACHE[key] = Discovery("norberg").fit(flights(effect, **kw))
    return _CACHE[key]


@pytest.mark.parametrize("seed", [0, 30])
@pytest.mark.parametrize("effect", list(CANDIDATES))
def test_names_the_hidden_effect_and_shrinks_the_gap(effect, seed):
    """Every candidate (and none) over two noise seeds, 1 % noise, default sizes."""
    d = discover(effect, seed=seed)
    r = d.report()
    # an effect with an exact equivalent (a v0 sensor bias and an updraft) may be named by
    # its equivalent, the equivalence being reported
    equivalent = {frozenset(q["effects"]) for q in r["equivalences"]}
    assert r["effect"] == effect or frozenset((r["effect"], effect)) in equivalent, \
        r["verdict_text"]
    g = r["gap_vs_truth"]
    if effect != "none":
        assert g["before"]["all"] / g["after"]["all"] >= 5.0      # issue: >= 5x at default size
        assert r["gap_after"]["all"] < r["gap_before"]["all"]
    for key in ("effect", "parameters", "gap_before", "gap_after", "candidates", "localisation"):
        assert key in r
    json.dumps(r)


@pytest.mark.parametrize("effect", ["seed_drag", "roll_offset"])
def test_without_theta_dot_and_other_seed(effect):
    d = discover(effect, seed=7, drop=("theta_dot",))
    assert d.effect_ == effect, d.verdict_text_


@pytest.mark.parametrize("effect", ["lev_lift", "seed_drag", "updraft"])
def test_estimate_and_uncertainty(effect):
    d = discover(effect)
    name = CANDIDATES[effect]
    p = d.final_.parameters[name]
    sd = d.final_.stderr[name]
    truth = (DEFAULT_EFFECT_SIZE["updraft"] if effect == "updraft"
             else effect_parameters("norberg", effect)[name])
    assert sd > 0 and abs(p - truth) < 5 * sd + 0.02 * abs(truth)
    assert set(d.final_.correlation) >= {"f~cd0", f"f~{name}", f"cd0~{name}"}
    assert all(-1 <= v <= 1 for v in d.final_.correlation.values())


def test_augmented_plant_trims_and_linearises():
    d = discover("seed_drag")
    assert d.params_.cds > 0
    tr = trim(d.params_)
    assert tr.residual < 1e-9
    assert np.all(np.linalg.eigvals(linearize(tr).A).real < 0)


def test_added_mass_found_although_the_last_flight_starts_near_trim():
    """Leave-one-flight-out: the third flight starts near trim and alone shows little of a
    heave-dynamics effect; 2 % noise without theta_dot (the case a single held-out flight
    missed)."""
    d = Discovery("norberg").fit(flights("added_mass", seed=270, noise=0.02,
                                         drop=("theta_dot",)))
    assert d.effect_ == "added_mass", d.verdict_text_
    assert d.holdout_.startswith("leave one flight out (3 folds)")


def test_plot_flight_argument():
    d = discover("updraft")
    import matplotlib
    matplotlib.use("Agg")
    fig = d.plot(flight=2)
    assert "seed=2" in fig._suptitle.get_text()
    with pytest.raises(ValueError, match="flight=5 is out of range"):
        d.plot(flight=5)


def test_augmented_plant_runs_in_the_controllers():
    """The discovered plant (seed drag added) goes straight into the LQR heave loop."""
    from samara_ctrl.closed_loop import run_scenario
    d = discover("seed_drag")
    out = run_scenario(d.params_, "heave-step", "lqr")
    assert out["metrics"]["criteria_hold"] and out["metrics"]["settled"]


def test_localisation_points_at_the_heave_equation_for_updraft():
    loc = discover("updraft").localisation_
    assert loc["worst_equation"] == "heave" and loc["channels"]["v0"] > 5
    assert set(loc["phases"]) == {"first transient", "settling", "steady state"}


def test_weak_effect_is_not_confirmed():
    d = Discovery("norberg").fit(flights("seed_drag", seed=3, noise=0.05,
                                         size=0.05 * DEFAULT_EFFECT_SIZE["seed_drag"]))
    assert d.effect_ == "none"
    assert "no effect" in d.verdict_text_ and "too weak" not in d.verdict_text_


def test_cli_discover(tmp_path, capsys):
    paths = []
    for j, fl in enumerate(flights("updraft")):
        p = tmp_path / f"f{j}.csv"
        fl.to_csv(p)
        paths.append(str(p))
    before = [open(p, "rb").read() for p in paths]
    out = tmp_path / "d.json"
    rc = main(["discover", "norberg", *paths, "--json", str(out), "--quiet",
               "--plot", str(tmp_path / "d.png"), "--plot-residuals", str(tmp_path / "r.png")])
    assert rc == 0
    r = json.loads(out.read_text())
    assert r["effect"] == "updraft" and (tmp_path / "d.png").stat().st_size > 10_000
    assert (tmp_path / "r.png").stat().st_size > 10_000
    assert [open(p, "rb").read() for p in paths] == before
    assert "effect: updraft" in capsys.readouterr().out


def test_cli_discover_bad_csv_one_line(tmp_path, capsys):
    p = tmp_path / "bad.csv"
    p.write_text("t,thetta\n0,0.1\n")
    rc = main(["discover", "norberg", str(p), "--quiet"])
    err = capsys.readouterr().err
    assert rc != 0 and err.count("\n") == 1 and "bad.csv" in err and "thetta" in err


def test_unknown_candidate():
    with pytest.raises(ValueError, match=r"unknown candidate\(s\) \['wind'\]"):
        Discovery("norberg", candidates=["wind"])
