"""Issue #10, items 2 and 3: effect families, several effects, equivalences, robust errors.

The two-effect data are written here with the toolbox's model carrying two effect
parameters at once (the synthetic generator hides ONE effect); the benchmark
(``benchmarks/bench_discovery_independent.py``) tests the same on data from a
separately written model.
"""

import math

import numpy as np
import pytest

from samara_ctrl.discovery import Discovery
from samara_ctrl.discovery.structure import (equivalences, projected, robust_covariance,
                                             screen)
from samara_ctrl.flightdata import Flight, generate_flight
from samara_ctrl.plant import as_params, simulate
from samara_ctrl.plant.effects import EFFECTS, FAMILIES

X0S = [None, [math.radians(30), 0.0, 2 * 2 * math.pi, -0.2],
       [math.radians(10), 0.5, 8 * 2 * math.pi, -1.0]]
CASE2 = (math.radians(45.0), 0.175, 4.0 * 2.0 * math.pi, -0.4)


def two_effect_flights(changes, w=0.0, noise=0.01, seed=0, rho=0.0, spec="norberg"):
    """Three flights of the model with ``changes`` (parameters) and updraft ``w``."""
    p = as_params(spec).replace(**changes)
    rng = np.random.default_rng(seed)
    t = np.arange(151) / 100.0
    out = []
    for x0 in X0S:
        r = simulate(p, t_eval=t, x0=CASE2 if x0 is None else x0, w=w)
        X = np.asarray(r.states)
        chans = {}
        for i, c in enumerate(("theta", "theta_dot", "phi_dot", "v0")):
            sig = noise * float(np.sqrt(np.mean(X[i] ** 2)))
            e = rng.standard_normal(t.size)
            if rho:
                for k in range(1, t.size):
                    e[k] = rho * e[k - 1] + math.sqrt(1 - rho * rho) * e[k]
            chans[c] = X[i] + sig * e
        out.append(Flight(t=t, channels=chans, inputs={}, source=f"two-effect {changes} w={w}"))
    return out


_CACHE = {}


def fitted(key, make):
    if key not in _CACHE:
        _CACHE[key] = Discovery("norberg").fit(make())
    return _CACHE[key]


def test_registry_families_group_the_forms():
    assert set(FAMILIES["lev"]) == {"lev_lift", "lev_lift_only", "lev_drag", "lev_span"}
    assert set(FAMILIES["seed_drag"]) == {"seed_drag", "seed_drag_lin"}
    assert {EFFECTS[n].channel for n in FAMILIES["sensor_bias"]} == {"theta", "phi_dot", "v0"}


def test_neutral_new_forms_leave_the_model_bit_identical():
    """The new LEV and drag forms at their neutral values change nothing, to the bit."""
    p = as_params("norberg")
    t = np.linspace(0, 1, 51)
    a = np.asarray(simulate(p, t_eval=t).states)
    b = np.asarray(simulate(p.replace(k_levl=1.0, k_levd=1.0, k_lspan=0.0, cdl=0.0),
                            t_eval=t).states)
    assert np.array_equal(a, b)


def test_lift_only_and_drag_only_gains_compose_to_the_toolbox_gain():
    """k_levl * k_levd forms: lift-only k and drag-only k together are k_lev = k."""
    p = as_params("norberg")
    t = np.linspace(0, 1, 51)
    a = np.asarray(simulate(p.replace(k_lev=1.2), t_eval=t).states)
    b = np.asarray(simulate(p.replace(k_levl=1.2, k_levd=1.2), t_eval=t).states)
    assert np.max(np.abs(a - b) / (np.abs(a) + 1e-9)) < 1e-8


def test_two_effects_lift_only_lev_and_updraft_both_named():
    d = fitted("levw", lambda: two_effect_flights({"k_levl": 1.2}, w=0.12, seed=3))
    assert set(d.effects_) == {"lev_lift_only", "updraft"}, d.verdict_text_
    assert d.verdict_ == "explained"
    assert [s["model"] for s in d.path_] == ["lev_lift_only", d.effect_]
    est = d.final_.parameters
    for sym, truth in (("k_levl", 1.2), ("w", 0.12)):
        se = d.final_.stderr_robust[sym]
        assert abs(est[sym] - truth) < 5 * se + 0.01 * abs(truth), (sym, est[sym], se)
    # the updraft has an exact equivalent (a v0 sensor bias), reported with its separator
    eq = [q for q in d.result_.equivalences if set(q["effects"]) == {"updraft", "v0_bias"}]
    assert eq and eq[0]["separated_by"] == ["z"]
    assert "measuring z would separate them" in d.verdict_text_


def test_two_effects_added_mass_and_roll_offset_both_named():
    d = fitted("massroll", lambda: two_effect_flights(
        {"m_a": 0.3 * as_params("norberg").mass, "psi0": math.radians(1.5)}, seed=5))
    assert set(d.effects_) == {"added_mass", "roll_offset"}, d.verdict_text_


def test_calibration_shift_is_reported():
    """Calibration and discrepancy are confounded: f and C_D0 move when effects are added."""
    d = fitted("levw", lambda: two_effect_flights({"k_levl": 1.2}, w=0.12, seed=3))
    cs = d.result_.calibration_shift
    assert cs["model"] == d.effect_
    for k in ("f", "cd0"):
        assert cs[k]["with_effects"] - cs[k]["baseline"] == pytest.approx(cs[k]["change"])
        assert cs[k]["baseline"] == pytest.approx(d.baseline_.parameters[k])
    # with the right effects the calibration returns to the specimen's (truth: norberg)
    p = as_params("norberg")
    assert abs(cs["cd0"]["with_effects"] - p.cd0) < abs(cs["cd0"]["baseline"] - p.cd0)


def test_v0_bias_and_updraft_are_found_equivalent_from_the_model():
    flights = [generate_flight("norberg", "v0_bias", 0.1, seed=j, x0=X0S[j]) for j in range(3)]
    d = Discovery("norberg").fit(flights)
    r = d.report()
    assert r["effect"] in ("updraft", "v0_bias") and r["verdict"] == "explained"
    q = [q for q in r["equivalences"] if set(q["effects"]) == {"updraft", "v0_bias"}]
    assert q and q[0]["one_minus_cos"] < 1e-5 and q[0]["separated_by"] == ["z"]
    # with z measured the two are told apart and the bias is named
    flz = [generate_flight("norberg", "v0_bias", 0.1, seed=j, x0=X0S[j], with_position=True)
           for j in range(3)]
    dz = Discovery("norberg").fit(flz)
    assert dz.effect_ == "v0_bias", dz.verdict_text_
    assert not [q for q in dz.equivalences_ if "updraft" in q["effects"]]


def test_robust_standard_errors_widen_under_coloured_noise():
    """AR(1) rho = 0.9: the white-noise standard error is sqrt((1+rho)/(1-rho)) ~ 4.4x too
    small; the sandwich is not."""
    d = fitted("ar1", lambda: two_effect_flights({"k_lev": 1.2}, noise=0.01, seed=11,
                                                 rho=0.9))
    assert "lev_lift" in d.effects_
    fr = d.final_
    assert fr.stderr_robust["k_lev"] > 2.0 * fr.stderr["k_lev"]


def test_screened_candidates_carry_the_score_test():
    d = fitted("levw", lambda: two_effect_flights({"k_levl": 1.2}, w=0.12, seed=3))
    out = [c for c in d.result_.candidates if c.get("screened_out")]
    assert out and all(c["predicted_chi2_drop"] >= 0 and ("score test" in c["note"] or
                                                          "imitates exactly" in c["note"])
                       for c in out)
    # an exact equivalent is never fitted a second time: scored as its twin or screened with it
    v0b = [c for c in d.result_.candidates if c["name"].endswith("v0_bias")]
    assert v0b and all("predicts exactly what" in c["note"] or "imitates exactly" in c["note"]
                       for c in v0b)


def test_score_test_predicts_a_small_effect_s_chi2_drop():
    """For a small effect the one-step prediction matches the fitted chi2 drop."""
    flights = [generate_flight("norberg", "updraft", 0.03, seed=j, x0=X0S[j]) for j in range(3)]
    from samara_ctrl.discovery.transient import TransientProblem
    prob = TransientProblem(as_params("norberg"), flights)
    base = prob.fit("none")
    pred = prob.screen(base, ["updraft"])["drop"]["updraft"]
    actual = base.chi2 - prob.fit("updraft").chi2
    assert actual > 50
    assert pred == pytest.approx(actual, rel=0.2)


# ----------------------------------------------------------------------------- linear algebra
def test_projected_removes_the_span():
    rng = np.random.default_rng(0)
    J0 = rng.standard_normal((50, 3))
    c = J0 @ [1.0, -2.0, 0.5] + 1e-3 * rng.standard_normal(50)
    p = projected(J0, c[:, None])[:, 0]
    assert np.allclose(J0.T @ p, 0, atol=1e-12)
    assert np.linalg.norm(p) < 1e-2


def test_screen_and_equivalences_on_known_columns():
    rng = np.random.default_rng(1)
    J0 = rng.standard_normal((200, 2))
    a = rng.standard_normal(200)
    b = 3.0 * a + J0 @ [0.3, 0.1]               # identical to a once J0 is refitted
    c = rng.standard_normal(200)
    r = 0.5 * a + 0.01 * rng.standard_normal(200)
    drop = screen(r, J0, {"a": a, "b": b, "c": c, "zero": J0[:, 0]})
    assert drop["a"] == pytest.approx(drop["b"]) and drop["a"] > 100 * drop["c"]
    assert drop["zero"] == 0.0
    rows = {"measured": np.ones(200, bool)}
    eq = equivalences(J0, {"a": a, "b": b, "c": c}, ["a"], rows)
    assert [q["effects"] for q in eq] == [["a", "b"]]


def test_robust_covariance_matches_the_classic_one_for_white_residuals():
    rng = np.random.default_rng(2)
    J = rng.standard_normal((4000, 2))
    r = rng.standard_normal(4000)
    classic = np.linalg.inv(J.T @ J)
    rob = robust_covariance(J, r, [4000])
    assert np.allclose(np.diag(rob), np.diag(classic), rtol=0.15)


def test_one_step_folds_agree_with_refitted_folds():
    """The cheap held-out scheme (one Gauss-Newton step per fold) against refitting every
    fold: held-out chi2 within 1 % for the baseline and the candidates."""
    from samara_ctrl.discovery.transient import TransientProblem
    flights = [generate_flight("norberg", "added_mass", 0.2, seed=j, noise=0.02, x0=X0S[j])
               for j in range(3)]
    prob = TransientProblem(as_params("norberg"), flights)
    for name in ("none", "added_mass", "lev_lift"):
        fit = prob.fit(name)
        prob.holdout_refit = True
        exact = prob.score(name, fit)["holdout_chi2"]
        prob.holdout_refit = False
        step = prob.score(name, fit)["holdout_chi2"]
        assert step == pytest.approx(exact, rel=0.01), name
