"""Issue #10 items 4 and 6 inside the workflow: the sparse correction when nothing is
adequate, and the next experiment whose flight, once flown, lets the rerun name the effect."""

import json
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from samara_ctrl.cli import main
from samara_ctrl.discovery import Discovery
from samara_ctrl.flightdata import CHANNELS, Flight, generate_flight
from samara_ctrl.plant import as_params
from samara_ctrl.plant.model import get_model

X0S = [None, [math.radians(30), 0.0, 2 * 2 * math.pi, -0.2],
       [math.radians(10), 0.5, 8 * 2 * math.pi, -1.0]]
CASE2 = (math.radians(45.0), 0.175, 4.0 * 2.0 * math.pi, -0.4)


def pitch_damped_flights(d=80.0, noise=0.01, seed=0):
    """The hidden truth: the model's right-hand side plus a pitch damping -d theta_dot
    (an effect outside the registry), integrated by scipy."""
    p = as_params("norberg")
    f = get_model().f
    u = [0.0, p.cd0, 0.0]
    pv = p.vector()
    t = np.arange(301) / 100.0
    rng = np.random.default_rng(seed)
    out = []
    for x0 in X0S:
        def rhs(_, x):
            dx = np.asarray(f(x, u, pv)).ravel()
            dx[1] -= d * x[1]
            return dx
        X = solve_ivp(rhs, (0, t[-1]), CASE2 if x0 is None else x0, t_eval=t, method="LSODA",
                      rtol=1e-9, atol=1e-11).y
        ch = {c: X[i] + noise * np.sqrt(np.mean(X[i] ** 2)) * rng.standard_normal(t.size)
              for i, c in enumerate(("theta", "theta_dot", "phi_dot", "v0")) if c != "theta_dot"}
        out.append(Flight(t=t, channels=ch, inputs={}, source=f"pitch-damped d={d}"))
    return out


def test_unexplained_data_get_a_sparse_correction_not_a_name():
    d = Discovery("norberg").fit(pitch_damped_flights())
    assert d.verdict_ != "explained" and d.effect_ == "none", d.verdict_text_
    c = d.result_.correction
    assert c is not None and c["equation"] == "pitch" and "not a named effect" in c["note"]
    sel = {t["symbol"]: t for t in c["terms"] if t["selected"]}
    assert "theta_dot" in sel, c["terms"]
    t = sel["theta_dot"]
    assert t["coefficient"] < 0 and t["frequency"] >= c["rule"]["frequency"]
    assert c["residual_rms_after"] < c["residual_rms_before"]
    assert c["on_top_of"] == d.selected_
    json.dumps(d.report())


def test_explained_data_get_no_correction():
    fl = [generate_flight("norberg", "seed_drag", seed=j, x0=X0S[j]) for j in range(3)]
    d = Discovery("norberg").fit(fl)
    assert d.effect_ == "seed_drag" and d.result_.correction is None


def test_suggested_flight_lets_the_rerun_name_the_equivalent_effect():
    """A v0 sensor bias is equivalent to an updraft on theta, phi_dot, v0. The suggested
    flight, simulated with the true effect (the bias) and added, separates them."""
    fl = [generate_flight("norberg", "v0_bias", 0.1, seed=j, x0=X0S[j]) for j in range(3)]
    d = Discovery("norberg").fit(fl)
    assert {d.effect_, "v0_bias"} <= {"updraft", "v0_bias"}
    s = d.suggest_experiment()
    assert s is not None and s.extra_channel == "z" and s.separation_chi2 > 25
    assert d.report()["suggestion"]["extra_channel"] == "z"
    rs = s.release_state
    new = generate_flight("norberg", "v0_bias", 0.1, seed=11, x0=[rs[k] for k in
                          ("theta", "theta_dot", "phi_dot", "v0")], psi=s.psi, cd0=s.cd0,
                          t_end=s.duration_s, rate_hz=s.rate_hz, with_position=True,
                          drop=[c for c in CHANNELS if c not in s.channels])
    d2 = Discovery("norberg").fit(fl + [new])
    assert d2.effect_ == "v0_bias", d2.verdict_text_
    assert not d2.equivalences_


def test_nothing_to_separate_gives_no_suggestion():
    fl = [generate_flight("norberg", "seed_drag", seed=j, x0=X0S[j]) for j in range(3)]
    d = Discovery("norberg").fit(fl)
    if d.indistinguishable_ or d.equivalences_:
        pytest.skip("this data leaves candidates open")
    assert d.suggest_experiment() is None


def test_cli_suggest_experiment(tmp_path, capsys):
    paths = []
    for j in range(3):
        p = tmp_path / f"f{j}.csv"
        generate_flight("norberg", "v0_bias", 0.1, seed=j, x0=X0S[j]).to_csv(p)
        paths.append(p)
    out = tmp_path / "d.json"
    rc = main(["discover", "norberg", *map(str, paths), "--quiet",
               "--suggest-experiment", "--json", str(out)])
    text = capsys.readouterr().out
    assert rc == 0
    assert "next experiment: fly" in text and "measure z" in text
    r = json.loads(out.read_text())
    assert r["suggestion"]["extra_channel"] == "z" and r["equivalences"]


def test_cli_suggest_experiment_refuses_steady_rows(tmp_path, capsys):
    p = tmp_path / "rows.csv"
    p.write_text("theta,phi_dot,v0,psi\n0.35,83.6,-0.83,0\n0.36,80.0,-0.85,0.05\n")
    rc = main(["discover", "norberg", str(p), "--quiet", "--suggest-experiment"])
    err = capsys.readouterr().err
    assert rc != 0 and "--suggest-experiment applies to flights" in err
    assert len(err.strip().splitlines()) == 1


def test_sample_flights_in_examples_data(tmp_path, capsys):
    """The sample flights shipped in examples/data (written by the separately written model
    with a lift-only LEV gain 1.15 and a 0.05 m/s updraft) give the documented answer."""
    from pathlib import Path
    data = sorted((Path(__file__).resolve().parents[2] / "examples" / "data").glob("flight_*.csv"))
    assert len(data) == 3
    out = tmp_path / "d.json"
    rc = main(["discover", "norberg", *map(str, data), "--quiet", "--json", str(out)])
    capsys.readouterr()
    r = json.loads(out.read_text())
    assert rc == 0 and r["verdict"] == "explained"
    assert r["effects"] == ["lev_lift_only", "updraft"]
    assert abs(r["parameters"]["k_levl"]["estimate"] - 1.15) < 0.02
    assert abs(r["parameters"]["w"]["estimate"] - 0.05) < 0.005


def test_sample_steady_rows_in_examples_data(tmp_path, capsys):
    from pathlib import Path
    data = Path(__file__).resolve().parents[2] / "examples" / "data" / "steady_rows.csv"
    out = tmp_path / "s.json"
    rc = main(["discover", "norberg", str(data), "--quiet", "--json", str(out)])
    capsys.readouterr()
    r = json.loads(out.read_text())
    assert rc == 0 and r["effect"] == "updraft" and r["data"] == "steady"


@pytest.mark.parametrize("fail", [("pitch",), ("pitch", "yaw", "heave")])
def test_a_failed_sparse_refit_never_stops_the_verdict(monkeypatch, fail):
    """Found by the toolbox-generator benchmark: a sparse refit that left the model's domain
    (CVODES mxstep) raised out of Discovery.fit after the verdict was reached."""
    from samara_ctrl.discovery import sparse
    from samara_ctrl.discovery.problem import DiscoveryError
    real = sparse.sparse_correction

    def flaky(flights, params, eq, **kw):
        if eq in fail:
            raise DiscoveryError("CVODES failed on the refit")
        return real(flights, params, eq, **kw)

    monkeypatch.setattr(sparse, "sparse_correction", flaky)
    d = Discovery("norberg").fit(pitch_damped_flights())
    assert d.verdict_ != "explained" and d.effect_ == "none"
    corr = d.report()["correction"]
    if len(fail) == 3:
        assert "terms" not in corr and "pitch: CVODES failed" in corr["error"]
    else:
        assert corr["tried"]["pitch"] == {"error": "CVODES failed on the refit"}
        assert corr["equation"] != "pitch"
