"""Discrepancy workflow on steady data (measured equilibria) and on the paper's Table 2."""

import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from samara_ctrl.cli import main
from samara_ctrl.discovery import CANDIDATES, Discovery
from samara_ctrl.discovery import SteadyProblem
from samara_ctrl.discovery.calibration import experimental_rows, fit_catalogue
from samara_ctrl.flightdata import (Flight, FlightDataError, generate_flight, generate_steady,
                                    read_data_csv, write_steady_csv)
from samara_ctrl.plant import CATALOGUE, specimen, trim

PSI = [math.radians(a) for a in (-4, -2, 0, 2, 4)]
NORBERG = specimen("norberg")


def rows(effect, seed=0, noise=0.01, **kw):
    return generate_steady("norberg", effect, psi=PSI, noise=noise, seed=seed, **kw)


def table2():
    return experimental_rows()


# ---------------------------------------------------------------------------
# physics of the steady sensitivities
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("extra,value", [("k_lev", 1.1), ("psi0", 0.01), ("cds", 1e-4),
                                         ("w", 0.05)])
def test_equilibrium_sensitivity_matches_finite_differences(extra, value):
    """Implicit-function-theorem sensitivities (AD Jacobians) against central differences
    of the trim itself."""
    prob = SteadyProblem(rows("none"), [NORBERG] * len(PSI))
    names = [("f", 0), ("cd0", 0), (extra, None)]
    v = np.array([NORBERG.f * 1.1, NORBERG.cd0 * 0.9, value])
    idx = np.arange(len(PSI))
    _, dY = prob.predict(names, v, idx)
    for j in range(3):
        h = 1e-6 * max(abs(v[j]), 1e-3)
        vp, vm = v.copy(), v.copy()
        vp[j] += h
        vm[j] -= h
        fd = (prob.predict(names, vp, idx)[0] - prob.predict(names, vm, idx)[0]) / (2 * h)
        assert np.allclose(dY[:, :, j], fd, rtol=1e-5, atol=1e-7 * np.abs(fd).max())


def test_added_mass_has_no_steady_signature():
    """An equilibrium does not accelerate: m_a cannot move it (exactly)."""
    a = trim(NORBERG.replace(m_a=0.5 * NORBERG.mass))
    b = trim(NORBERG)
    assert np.allclose(a.x, b.x, rtol=1e-12, atol=1e-14)
    d = Discovery("norberg").fit(rows("added_mass"))
    entry = [c for c in d.report()["candidates"] if c["name"] == "added_mass"][0]
    assert entry["identifiable"] is False and "steady" in entry["note"]
    assert d.effect_ == "none"


# ---------------------------------------------------------------------------
# naming hidden effects in steady data
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("effect", ["none", "lev_lift", "roll_offset", "seed_drag", "updraft"])
def test_steady_names_the_hidden_effect(effect, seed):
    d = Discovery("norberg").fit(rows(effect, seed=seed))
    named = [d.effect_] + d.indistinguishable_
    assert effect in named, d.verdict_text_
    if effect == "none":
        assert d.effect_ == "none"
    else:
        # five equilibria carry less than three transients: at the default sizes the steady
        # signature (truth gap before) of roll_offset and seed_drag is only ~3.5x the 1 %
        # noise, so the bar here is a 4x shrink (measured 4.5-26x), not the transient 5x
        g = d.report()["gap_vs_truth"]
        assert g["before"]["all"] / g["after"]["all"] >= 4.0


@pytest.mark.parametrize("seed", [0, 1])
def test_repeated_rows_at_one_psi_cannot_tell_the_effects_apart(seed):
    """Rows at one psi only pin the mean (theta, phi_dot, v0): f, C_D0 and any one effect
    parameter fit those 3 values exactly, so every identifiable candidate explains them
    equally, and the workflow must say so instead of silently picking one."""
    data = generate_steady("norberg", "seed_drag", psi=[0.0] * 5, seed=seed)
    d = Discovery("norberg").fit(data)
    # the four single-form effects, and further forms of the LEV and seed-drag families
    told = {d.effect_, *d.indistinguishable_}
    assert told >= {"lev_lift", "roll_offset", "seed_drag", "updraft"}, told
    from samara_ctrl.plant.effects import EFFECTS
    assert all(EFFECTS[n].steady_identifiable and EFFECTS[n].kind != "sensor" for n in told)
    assert "cannot be told apart" in d.verdict_text_


def test_generated_steady_rows_share_one_effect():
    """One physical seed drag for all rows (converted at the psi = 0 trim)."""
    data = rows("seed_drag")
    assert len({r.metadata["parameters"]["cds"] for r in data}) == 1
    d = Discovery("norberg", candidates=["seed_drag"]).fit(
        generate_steady("norberg", "seed_drag", psi=PSI, noise=0.0))
    assert d.final_.parameters["cds"] == pytest.approx(data[0].metadata["parameters"]["cds"],
                                                       rel=1e-6)


def test_near_zero_measurement_and_numpy_sigma():
    r = rows("none")
    bad = [Flight(t=None, channels={**r[0].channels, "theta": 0.0}, source="z.csv:2")] + r[1:]
    with pytest.raises(ValueError, match=r"z.csv:2: measured theta = 0.0 is too close to 0"):
        Discovery("norberg").fit(bad)
    d = Discovery("norberg", candidates=["none"]).fit(
        r, sigma={"theta": np.float32(0.01), "phi_dot": np.float64(0.01), "v0": 0.01})
    assert d.noise_floor_["theta"] == pytest.approx(0.01)
    with pytest.raises(ValueError, match="positive relative noise"):
        Discovery("norberg").fit(r, sigma={"theta": True, "phi_dot": 0.01, "v0": 0.01})


def test_duplicate_sources_keep_every_row_in_the_localisation():
    d = Discovery("norberg", candidates=["none"]).fit(rows("none") + rows("none", seed=5))
    assert len(d.localisation_["rows"]) == 2 * len(PSI)


def test_shared_parameter_needs_two_informative_specimens():
    full = experimental_rows(["norberg"])
    thin = [Flight(t=None, channels={"theta": r.channels["theta"], "v0": r.channels["v0"]},
                   source=r.source) for r in experimental_rows(["samara-1", "samara-2"])]
    with pytest.raises(ValueError, match="needs at least 2 such specimens"):
        Discovery("norberg").fit(full + thin, specimens=["norberg", "samara-1", "samara-2"])
    with pytest.raises(ValueError, match="cannot determine f, C_D0 and an effect"):
        Discovery("norberg").required_effect(thin, specimens=["samara-1", "samara-2"])


def test_steady_estimate_uncertainty_and_plant():
    d = Discovery("norberg").fit(rows("updraft", seed=3))
    r = d.report()
    w = r["parameters"]["w"]
    assert abs(w["estimate"] - 0.15) < 4 * w["stderr"] + 0.005
    assert set(r["correlation"]) == {"f~cd0", "f~w", "cd0~w"}
    assert r["data"] == "steady" and d.updraft_ == w["estimate"]
    assert trim(d.params_, w=d.updraft_).residual < 1e-9
    json.dumps(r)


def test_steady_with_known_sigma_uses_chi2():
    d = Discovery("norberg").fit(rows("lev_lift"), sigma={"theta": 0.01, "phi_dot": 0.01,
                                                           "v0": 0.01})
    assert d.effect_ == "lev_lift"
    assert d.noise_floor_["all"] == pytest.approx(0.01)
    assert d.localisation_["unit"].endswith("(1 = at the noise floor)")


def test_steady_localisation_points_at_heave_for_updraft():
    loc = Discovery("norberg").fit(rows("updraft")).localisation_
    assert loc["worst_equation"] == "heave" and loc["worst_phase"] == "steady state"
    assert len(loc["rows"]) == len(PSI)


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(m=st.floats(0.6, 1.5), c=st.floats(0.7, 1.3), fs=st.floats(0.7, 1.4),
       cd0=st.floats(0.05, 0.8))
def test_noise_free_baseline_recovers_the_tunables(m, c, fs, cd0):
    """On effect-free, noise-free rows of a random specimen the calibration recovers the true
    f and C_D0 from a nominal start 30 % off, and leaves no residual."""
    true = NORBERG.replace(mass=NORBERG.mass * m, chord=NORBERG.chord * c, f=NORBERG.f * fs,
                           cd0=cd0)
    data = generate_steady(true, "none", psi=PSI[1:4], noise=0.0)
    start = true.replace(f=true.f * 1.3, cd0=cd0 * 0.7)
    d = Discovery(start, candidates=["none"]).fit(data)
    p = d.final_.parameters
    assert p["f"] == pytest.approx(true.f, rel=1e-6)
    assert p["cd0"] == pytest.approx(cd0, rel=1e-6)
    assert d.baseline_.chi2 < 1e-16


# ---------------------------------------------------------------------------
# the paper's Table 2 (real data)
# ---------------------------------------------------------------------------

@pytest.fixture(scope="module")
def table2_discovery():
    return Discovery("norberg").fit(table2(), specimens=list(CATALOGUE))


def test_table2_baseline_equals_the_independent_table1_refit(table2_discovery):
    """The pooled baseline (f, C_D0 per specimen) is the same least-squares problem as
    samara_ctrl.discovery.calibration's per-specimen Table 1 refit: same optimum, to 1e-6."""
    d = table2_discovery
    fits = fit_catalogue("table2")
    assert d.baseline_.chi2 == pytest.approx(sum(f.objective for f in fits), rel=1e-6)
    for f in fits:
        name = f.specimen
        assert d.baseline_.parameters[f"f[{name}]"] == pytest.approx(f.fitted["f"], rel=1e-4)
        assert d.baseline_.parameters[f"cd0[{name}]"] == pytest.approx(f.fitted["cd0"], rel=1e-4)


def test_table2_finding(table2_discovery):
    """What the workflow finds on Table 2 (reported in examples/discover_table2.py): no shared
    candidate is confirmed; the residual is largest in v0 (the heave equation)."""
    d = table2_discovery
    assert d.effect_ == "none"
    assert d.localisation_["worst_channel"] == "v0"
    assert d.localisation_["worst_equation"] == "heave"
    assert d.holdout_.startswith("leave one specimen out")


def test_required_roll_offset_matches_the_table4_refit(table2_discovery):
    """Per specimen, (f, C_D0, psi0) solved exactly is the Table 4 refit (f, C_D0, psi) of
    samara_ctrl.discovery.calibration, wherever that one is inside its +-15 deg bound."""
    req = table2_discovery.required_effect(table2(), list(CATALOGUE))
    for f in fit_catalogue("table4"):
        name = f.specimen
        psi0 = req[name]["roll_offset"]["value"]
        if abs(psi0) < math.radians(14.0):
            assert psi0 == pytest.approx(f.fitted["psi"], abs=1e-5), name
            assert req[name]["roll_offset"]["residual_rms"] < 1e-6


def test_required_seed_drag_hits_its_physical_bound_when_the_model_descends_too_slowly(
        table2_discovery):
    d = table2_discovery
    req = d.required_effect(table2(), list(CATALOGUE))
    for row in table2():
        name = row.source.split(":")[1]
        too_slow = d.localisation_["rows"][row.source]["v0"] > 0
        assert req[name]["seed_drag"]["at_bound"] == too_slow, name


# ---------------------------------------------------------------------------
# files, CLI and bad input
# ---------------------------------------------------------------------------

def test_cli_discover_steady_csv(tmp_path, capsys):
    p = tmp_path / "steady.csv"
    write_steady_csv(rows("updraft", seed=2), p)
    before = p.read_bytes()
    out = tmp_path / "d.json"
    rc = main(["discover", "norberg", str(p), "--json", str(out), "--quiet",
               "--plot", str(tmp_path / "d.png")])
    assert rc == 0
    r = json.loads(out.read_text())
    assert r["effect"] == "updraft" and r["data"] == "steady"
    assert (tmp_path / "d.png").stat().st_size > 10_000
    assert p.read_bytes() == before
    assert "effect: updraft" in capsys.readouterr().out


def test_cli_sigma_option(tmp_path, capsys):
    p = tmp_path / "steady.csv"
    write_steady_csv(rows("none"), p)
    rc = main(["discover", "norberg", str(p), "--quiet", "--sigma", "theta=0.01"])
    err = capsys.readouterr().err
    assert rc != 0 and err.count("\n") == 1 and "phi_dot" in err
    with pytest.raises(SystemExit) as exc:            # argparse: one line, status 2
        main(["discover", "norberg", str(p), "--quiet", "--sigma", "v0=-1"])
    assert exc.value.code == 2 and "must be > 0" in capsys.readouterr().err


def test_cli_too_few_steady_rows_is_one_line(tmp_path, capsys):
    p = tmp_path / "one.csv"
    write_steady_csv(rows("none")[:1], p)
    rc = main(["discover", "norberg", str(p), "--quiet"])
    err = capsys.readouterr().err
    assert rc != 0 and err.count("\n") == 1 and "too few" in err


def test_cli_rejects_a_mix_of_steady_and_transient(tmp_path, capsys):
    a, b = tmp_path / "s.csv", tmp_path / "f.csv"
    write_steady_csv(rows("none"), a)
    generate_flight("norberg").to_csv(b)
    rc = main(["discover", "norberg", str(a), str(b), "--quiet"])
    err = capsys.readouterr().err
    assert rc != 0 and "not both" in err


def test_read_data_csv_tells_the_kinds_apart(tmp_path):
    a, b, c = tmp_path / "s.csv", tmp_path / "f.csv", tmp_path / "no_t.csv"
    write_steady_csv(rows("none"), a)
    generate_flight("norberg").to_csv(b)
    assert len(read_data_csv(a)) == len(PSI) and all(r.is_steady for r in read_data_csv(a))
    assert not read_data_csv(b)[0].is_steady
    c.write_text("theta,theta_dot,v0\n0.3,0.1,-0.5\n0.31,0.1,-0.6\n")
    with pytest.raises(FlightDataError, match=r"no_t.csv, line 1: no 't' column.*theta_dot"):
        read_data_csv(c)


def test_bad_steady_arguments():
    d = Discovery("norberg")
    with pytest.raises(ValueError, match="not a mix"):
        d.fit(rows("none") + [generate_flight("norberg")])
    with pytest.raises(ValueError, match="one specimen per row"):
        d.fit(rows("none"), specimens=["norberg"])
    with pytest.raises(ValueError, match="steady rows only"):
        d.fit([generate_flight("norberg")], sigma={"v0": 0.01})
    with pytest.raises(ValueError, match=r"unknown sigma channel\(s\) \['z'\]"):
        d.fit(rows("none"), sigma={"z": 0.01, "theta": 0.01, "phi_dot": 0.01, "v0": 0.01})
    r = rows("none")
    bad = [Flight(t=None, channels=x.channels, inputs={"psi": x.inputs["psi"], "cd0": 0.1 * k + 0.1},
                  source=x.source) for k, x in enumerate(r)]
    with pytest.raises(ValueError, match="different 'cd0' inputs"):
        d.fit(bad)
    one = [Flight(t=None, channels={"v0": x.channels["v0"]}, source=f"s{k}")
           for k, x in enumerate(table2())]
    with pytest.raises(ValueError, match="needs at least 2 such specimens"):
        d.fit(one, specimens=list(CATALOGUE))


def test_generate_steady_checks():
    with pytest.raises(ValueError, match="radians"):
        generate_steady("norberg", psi=[10.0])
    with pytest.raises(ValueError, match="cannot drop 'theta_dot'"):
        generate_steady("norberg", drop=("theta_dot",))
    r = generate_steady("norberg", "none", psi=[0.0], noise=0.0)[0]
    assert r.channels["theta"] == pytest.approx(trim(NORBERG).theta, rel=1e-12)


def test_transient_time_varying_psi_is_refused():
    fl = generate_flight("norberg")
    psi = np.linspace(0, 0.05, fl.t.size)
    bad = Flight(t=fl.t, channels=fl.channels, inputs={"psi": psi}, source="ramp")
    with pytest.raises(ValueError, match="ramp: a time-varying 'psi'"):
        Discovery("norberg").fit([bad])


def test_candidates_constant():
    assert set(CANDIDATES) == {"none", "lev_lift", "lev_lift_only", "lev_drag", "lev_span",
                               "roll_offset", "seed_drag", "seed_drag_lin", "added_mass",
                               "updraft", "theta_bias", "phi_dot_bias", "v0_bias"}


def test_steady_adequacy_standardises_held_out_rows_by_their_predictive_spread():
    """A held-out row predicted by a fit to the other rows errs by its noise and by the
    fit's uncertainty there; standardised, a right model's chi2/N is ~1 (it was ~1.5 on
    five rows spanning psi, so right models were judged inadequate)."""
    from samara_ctrl.discovery.adequacy import steady_adequacy
    new, old = [], []
    for seed in range(10):
        rows = generate_steady("norberg", "updraft", 0.1, noise=0.01, seed=seed,
                               psi=[math.radians(d) for d in (-4, -2, 0, 2, 4)])
        d = Discovery("norberg", candidates=["updraft"]).fit(
            rows, sigma={"theta": 0.01, "phi_dot": 0.01, "v0": 0.01})
        new.append(steady_adequacy(d.problem_, "updraft")["chi2_per_n"])
        d.problem_.heldout_standardised["updraft"] = None
        old.append(steady_adequacy(d.problem_, "updraft")["chi2_per_n"])
    assert 0.7 < np.mean(new) < 1.35 and np.mean(new) < np.mean(old) - 0.2, (new, old)
